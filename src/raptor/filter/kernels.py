"""Fused numba kernels of the UKF hot path (sigma points, dynamics, projection, min-area rectangle,
unscented statistics, update).

Every kernel works on plain float64 arrays and has a pure-numpy reference in
:mod:`raptor.filter.measurement` / :mod:`raptor.filter.ukf` (``backend="numpy"``) that the tests
compare it with. Conventions:

* state ``x (13,) = [p (3), v (3), q (4, xyzw), w (3)]``, all in the camera frame
  (``p = p_cam_obj``, ``q = q_cam_obj``, ``v = dp/dt``, ``w`` the angular velocity, camera frame);
* error state ``dx (12,) = [dp, dv, dtheta, dw]`` where the rotation error is a rotation vector
  applied on the LEFT, in the camera frame: ``q = exp(dtheta) * q_mean``;
* sigma points ``X (2n+1, 13)``: ``X[0] = x``, ``X[1+i] = x [+] gamma L[:, i]``,
  ``X[1+n+i] = x [+] -gamma L[:, i]`` with ``L L^T = P`` (columns of the lower Cholesky factor);
* boxes ``(5,) = [cx, cy, w, h, angle]`` (px, rad, angle from +u toward +v).

The kernels are compiled on first use with ``cache=True`` (a few seconds once, then loaded from the
on-disk cache).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

N_ERR = 12
N_STATE = 13
N_SIGMA = 2 * N_ERR + 1

#: Dynamics model ids with a compiled kernel (see :mod:`raptor.filter.dynamics`).
DYN_CONSTANT_VELOCITY = 0
DYN_STATIC = 1
DYN_HEADING = 2
DYN_QUADROTOR = 3

#: Gate outcomes of :func:`gate_status_kernel` (mapped to :class:`raptor.filter.GateStatus`).
GATE_ACCEPTED = 0
GATE_OUTLIER = 1
GATE_NEAR_EDGE = 2
GATE_INVALID = 3
GATE_DIVERGED = 4

_HALF_PI = 0.5 * math.pi
#: fastmath flags: contraction and reassociation only (no finite-math assumptions, so inf/NaN
#: comparisons stay correct).
_FM = {"contract", "reassoc", "arcp", "nsz"}
_QUARTER_PI = 0.25 * math.pi


# ----------------------------------------------------------------------------- quaternions (xyzw)


@njit(cache=True, fastmath=_FM)
def q_mul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - jitted
    """Hamilton product ``out = a * b`` (xyzw)."""
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    out[0] = aw * bx + ax * bw + ay * bz - az * by
    out[1] = aw * by - ax * bz + ay * bw + az * bx
    out[2] = aw * bz + ax * by - ay * bx + az * bw
    out[3] = aw * bw - ax * bx - ay * by - az * bz


@njit(cache=True, fastmath=_FM)
def q_exp(rv0: float, rv1: float, rv2: float, out: np.ndarray) -> None:  # pragma: no cover
    """Unit quaternion of rotation vector ``rv`` (exp map), safe near zero."""
    th = math.sqrt(rv0 * rv0 + rv1 * rv1 + rv2 * rv2)
    if th < 1e-8:
        s = 0.5 - th * th / 48.0
        c = 1.0 - th * th / 8.0
    else:
        s = math.sin(0.5 * th) / th
        c = math.cos(0.5 * th)
    out[0] = s * rv0
    out[1] = s * rv1
    out[2] = s * rv2
    out[3] = c
    n = math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    for k in range(4):
        out[k] /= n


@njit(cache=True, fastmath=_FM)
def q_log(q: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Rotation vector of unit quaternion ``q`` (log map, shortest: angle <= pi)."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-8:
        f = 2.0 / w * (1.0 - s * s / (3.0 * w * w)) if w > 0.0 else 2.0
    else:
        f = 2.0 * math.atan2(s, w) / s
    out[0] = f * x
    out[1] = f * y
    out[2] = f * z


@njit(cache=True, fastmath=_FM)
def q_to_mat(q: np.ndarray, R: np.ndarray) -> None:  # pragma: no cover
    """Rotation matrix ``R (3, 3)`` of unit quaternion ``q`` (xyzw): ``v_cam = R v_obj``."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - z * w)
    R[0, 2] = 2.0 * (x * z + y * w)
    R[1, 0] = 2.0 * (x * y + z * w)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - x * w)
    R[2, 0] = 2.0 * (x * z - y * w)
    R[2, 1] = 2.0 * (y * z + x * w)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


# ----------------------------------------------------------------------------- linear algebra


@njit(cache=True, fastmath=_FM)
def cholesky_lower(A: np.ndarray, L: np.ndarray) -> bool:  # pragma: no cover
    """Lower Cholesky factor ``L L^T = A`` of a symmetric matrix; False when A is not SPD."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            L[i, j] = 0.0
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not (s > 0.0) or not math.isfinite(s):
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return True


@njit(cache=True, fastmath=_FM)
def chol_solve(L: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Solve ``L L^T out = b`` for a vector ``b`` given the lower Cholesky factor ``L``."""
    n = L.shape[0]
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= L[i, k] * out[k]
        out[i] = t / L[i, i]
    for i in range(n - 1, -1, -1):
        t = out[i]
        for k in range(i + 1, n):
            t -= L[k, i] * out[k]
        out[i] = t / L[i, i]


# ----------------------------------------------------------------------------- state manifold


@njit(cache=True, fastmath=_FM)
def boxplus(x: np.ndarray, dx: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """``out = x [+] dx``: vector parts added, rotation ``q_out = exp(dtheta) * q`` (left)."""
    for k in range(6):
        out[k] = x[k] + dx[k]
    rv0, rv1, rv2 = dx[6], dx[7], dx[8]
    th = math.sqrt(rv0 * rv0 + rv1 * rv1 + rv2 * rv2)
    if th < 1e-8:
        sn = 0.5 - th * th / 48.0
        c = 1.0 - th * th / 8.0
    else:
        sn = math.sin(0.5 * th) / th
        c = math.cos(0.5 * th)
    ax, ay, az, aw = sn * rv0, sn * rv1, sn * rv2, c
    bx, by, bz, bw = x[6], x[7], x[8], x[9]
    qx = aw * bx + ax * bw + ay * bz - az * by
    qy = aw * by - ax * bz + ay * bw + az * bx
    qz = aw * bz + ax * by - ay * bx + az * bw
    qw = aw * bw - ax * bx - ay * by - az * bz
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    out[6] = qx / n
    out[7] = qy / n
    out[8] = qz / n
    out[9] = qw / n
    for k in range(3):
        out[10 + k] = x[10 + k] + dx[9 + k]


@njit(cache=True, fastmath=_FM)
def sigma_points(
    x: np.ndarray, L: np.ndarray, gamma: float, X: np.ndarray
) -> None:  # pragma: no cover
    """Fill ``X (2n+1, 13)`` from the columns of ``L`` (``L L^T = P``), scaled by ``gamma``."""
    n = L.shape[0]
    for k in range(N_STATE):
        X[0, k] = x[k]
    d = np.empty(n)
    for i in range(n):
        for r in range(n):
            d[r] = gamma * L[r, i]
        boxplus(x, d, X[1 + i])
        for r in range(n):
            d[r] = -d[r]
        boxplus(x, d, X[1 + n + i])


@njit(cache=True, fastmath=_FM)
def quat_mean(
    Q: np.ndarray, Wm: np.ndarray, q0: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover
    """Weighted intrinsic (Karcher) mean of unit quaternions ``Q (N, 4)`` starting at ``q0``.

    Iterates ``q <- exp(sum_i Wm_i log(Q_i q^-1)) q`` (left, camera-frame deviations) until the
    step is below 1e-12 rad. Never averages components.
    """
    qm = q0.copy()
    qi = np.empty(4)
    conj = np.empty(4)
    rv = np.empty(3)
    dq = np.empty(4)
    for _ in range(30):
        conj[0], conj[1], conj[2], conj[3] = -qm[0], -qm[1], -qm[2], qm[3]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for i in range(Q.shape[0]):
            q_mul(Q[i], conj, qi)
            q_log(qi, rv)
            s0 += Wm[i] * rv[0]
            s1 += Wm[i] * rv[1]
            s2 += Wm[i] * rv[2]
        q_exp(s0, s1, s2, dq)
        q_mul(dq, qm, qi)
        qm[:] = qi
        if s0 * s0 + s1 * s1 + s2 * s2 < 1e-24:
            break
    out[:] = qm


@njit(cache=True, fastmath=_FM)
def unscented_state(
    X: np.ndarray, Wm: np.ndarray, Wc: np.ndarray, x_out: np.ndarray, P_out: np.ndarray
) -> None:  # pragma: no cover
    """Mean ``x_out (13,)`` and covariance ``P_out (12, 12)`` of state sigma points ``X``."""
    N = X.shape[0]
    for k in range(N_STATE):
        x_out[k] = 0.0
    for i in range(N):
        for k in range(6):
            x_out[k] += Wm[i] * X[i, k]
        for k in range(10, 13):
            x_out[k] += Wm[i] * X[i, k]
    qm = np.empty(4)
    quat_mean(X[:, 6:10], Wm, X[0, 6:10], qm)
    x_out[6:10] = qm
    D = np.empty((N, N_ERR))
    conj = np.array([-qm[0], -qm[1], -qm[2], qm[3]])
    qi = np.empty(4)
    rv = np.empty(3)
    for i in range(N):
        for k in range(6):
            D[i, k] = X[i, k] - x_out[k]
        q_mul(X[i, 6:10], conj, qi)
        q_log(qi, rv)
        D[i, 6] = rv[0]
        D[i, 7] = rv[1]
        D[i, 8] = rv[2]
        for k in range(3):
            D[i, 9 + k] = X[i, 10 + k] - x_out[10 + k]
    for r in range(N_ERR):
        for c in range(r, N_ERR):
            s = 0.0
            for i in range(N):
                s += Wc[i] * D[i, r] * D[i, c]
            P_out[r, c] = s
            P_out[c, r] = s


@njit(cache=True, fastmath=_FM)
def propagate(
    X: np.ndarray, dt: float, model: int, out: np.ndarray, dyn: np.ndarray
) -> None:  # pragma: no cover
    """Propagate state sigma points ``X (N, 13)`` over ``dt`` with a compiled dynamics model.

    * ``DYN_CONSTANT_VELOCITY``: ``p += v dt``, ``q = exp(w dt) q``; v, w constant.
    * ``DYN_STATIC``: pose constant (v and w are carried unchanged and do not act).
    * ``DYN_HEADING``: like constant velocity, but the velocity is the speed along the body +x axis
      (the heading) before the step, re-aimed along the heading after it.
    * ``DYN_QUADROTOR``: constant velocity plus the thrust-tilt acceleration
      ``a = g (u / max(u . up, 0.5) - up)``, ``u = R(q) a_up``, with ``dyn (7,) =
      [up (3), a_up (3), g]`` (the world's up in the filter frame, the body up axis, gravity);
      ``p += v dt + a dt^2 / 2``, ``v += a dt`` (:class:`raptor.filter.dynamics.Quadrotor`).
    """
    dq = np.empty(4)
    R = np.empty((3, 3))
    a = np.zeros(3)
    s = 0.0
    for i in range(X.shape[0]):
        for k in range(N_STATE):
            out[i, k] = X[i, k]
        if model == DYN_STATIC:
            continue
        if model == DYN_HEADING:
            q_to_mat(X[i, 6:10], R)
            s = X[i, 3] * R[0, 0] + X[i, 4] * R[1, 0] + X[i, 5] * R[2, 0]
        if model == DYN_QUADROTOR:
            q_to_mat(X[i, 6:10], R)
            c = 0.0
            for k in range(3):
                a[k] = R[k, 0] * dyn[3] + R[k, 1] * dyn[4] + R[k, 2] * dyn[5]
                c += a[k] * dyn[k]
            c = max(c, 0.5)
            for k in range(3):
                a[k] = dyn[6] * (a[k] / c - dyn[k])
                out[i, 3 + k] = X[i, 3 + k] + a[k] * dt
        for k in range(3):
            out[i, k] = X[i, k] + X[i, 3 + k] * dt + 0.5 * a[k] * dt * dt
        q_exp(X[i, 10] * dt, X[i, 11] * dt, X[i, 12] * dt, dq)
        q_mul(dq, X[i, 6:10], out[i, 6:10])
        if model == DYN_HEADING:
            q_to_mat(out[i, 6:10], R)
            for k in range(3):
                out[i, 3 + k] = s * R[k, 0]


@njit(cache=True, fastmath=_FM)
def predict_kernel(
    x: np.ndarray,
    P: np.ndarray,
    Q: np.ndarray,
    dt: float,
    model: int,
    gamma: float,
    Wm: np.ndarray,
    Wc: np.ndarray,
    x_out: np.ndarray,
    P_out: np.ndarray,
    sym_axis: np.ndarray,
    pin_var: float,
    q_ref: np.ndarray,
    dyn: np.ndarray,
) -> int:  # pragma: no cover
    """Unscented prediction (``dyn``: the model's parameters, see :func:`propagate`): sigma
    points of (x, P), propagate, mean/covariance, ``+ Q``, then
    (when ``pin_var > 0``) :func:`pin_symmetry` about the object axis ``sym_axis``.

    Returns 0 on success, 1 when the input P is not positive definite (outputs untouched), 2 when
    the predicted covariance is not (the caller repairs it and pins); ``+ 8`` when the symmetry
    reference must be re-anchored.
    """
    L = np.empty((N_ERR, N_ERR))
    if not cholesky_lower(P, L):
        return 1
    X = np.empty((N_SIGMA, N_STATE))
    sigma_points(x, L, gamma, X)
    Y = np.empty((N_SIGMA, N_STATE))
    propagate(X, dt, model, Y, dyn)
    unscented_state(Y, Wm, Wc, x_out, P_out)
    for r in range(N_ERR):
        for c in range(N_ERR):
            P_out[r, c] += Q[r, c]
    if not cholesky_lower(P_out, L):
        return 2
    if pin_var > 0.0 and not pin_symmetry(x_out, P_out, sym_axis, pin_var, q_ref):
        return 8
    return 0


# ----------------------------------------------------------------------------- measurement model


@njit(cache=True, fastmath=_FM)
def project_points(
    p: np.ndarray,
    q: np.ndarray,
    pts: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    uv: np.ndarray,
    R: np.ndarray,
    z_min: float,
) -> None:  # pragma: no cover
    """Project object points ``pts (n, 3)`` under ``T_cam_obj = (p, q)`` with plumb_bob
    distortion into raw pixels ``uv (n, 2)``; ``R (3, 3)`` is scratch space. Depths below
    ``z_min`` are clamped to it."""
    q_to_mat(q, R)
    k1, k2, p1, p2, k3 = dist[0], dist[1], dist[2], dist[3], dist[4]
    fx, s, cx, fy, cy = K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2]
    for j in range(pts.shape[0]):
        X = R[0, 0] * pts[j, 0] + R[0, 1] * pts[j, 1] + R[0, 2] * pts[j, 2] + p[0]
        Y = R[1, 0] * pts[j, 0] + R[1, 1] * pts[j, 1] + R[1, 2] * pts[j, 2] + p[1]
        Z = R[2, 0] * pts[j, 0] + R[2, 1] * pts[j, 1] + R[2, 2] * pts[j, 2] + p[2]
        if Z < z_min:
            Z = z_min
        iz = 1.0 / Z
        xn = X * iz
        yn = Y * iz
        r2 = xn * xn + yn * yn
        rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = xn * rad + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
        yd = yn * rad + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
        uv[j, 0] = fx * xd + s * yd + cx
        uv[j, 1] = fy * yd + cy


@njit(cache=True, fastmath=_FM)
def min_area_rect(uv: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Minimum-area rectangle of ``uv (n, 2)`` -> ``out (5,)`` (allocating wrapper of
    :func:`min_area_rect_buf`)."""
    n = uv.shape[0]
    min_area_rect_buf(uv, out, np.arange(n), np.empty((2, 3 * n + 3)))


@njit(cache=True, fastmath=_FM)
def min_area_rect_buf(
    uv: np.ndarray, out: np.ndarray, order: np.ndarray, work: np.ndarray
) -> None:  # pragma: no cover
    """Minimum-area enclosing rectangle of points ``uv (n, 2)`` -> ``out (5,)``.

    Convex hull (Andrew's monotone chain on the points sorted by (u, v)), then rotating calipers:
    the optimum has a side collinear with a hull edge, and for successive edges the extreme points
    advance monotonically, so all edges cost O(h). ``out = [cx, cy, w, h, angle]`` in canonical
    form (angle in ``[-pi/4, pi/4)``), like :func:`raptor.geometry.min_area_rect`.
    ``order (n,)`` int must hold a permutation of ``0..n-1`` on entry and holds the points' order
    by (u, v) on exit: passing the previous call's order for a similar point set (the next sigma
    point) makes the insertion sort nearly linear; the result does not depend on it.
    ``work (2, 3n + 3)`` float is scratch space.
    """
    n = uv.shape[0]
    # lexicographic insertion sort of indices by (u, v), starting from the given permutation:
    # n is small (tens of points) and nearly sorted when it comes from a similar point set
    for i in range(1, n):
        t = order[i]
        tu = uv[t, 0]
        tv = uv[t, 1]
        j = i - 1
        while j >= 0 and (uv[order[j], 0] > tu or (uv[order[j], 0] == tu and uv[order[j], 1] > tv)):
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = t
    hx = work[0]
    hy = work[1]
    m = 0
    for t in range(n):
        px = uv[order[t], 0]
        py = uv[order[t], 1]
        while (
            m >= 2
            and (hx[m - 1] - hx[m - 2]) * (py - hy[m - 2])
            - (hy[m - 1] - hy[m - 2]) * (px - hx[m - 2])
            <= 0.0
        ):
            m -= 1
        hx[m] = px
        hy[m] = py
        m += 1
    lower = m + 1
    for t in range(n - 2, -1, -1):
        px = uv[order[t], 0]
        py = uv[order[t], 1]
        while (
            m >= lower
            and (hx[m - 1] - hx[m - 2]) * (py - hy[m - 2])
            - (hy[m - 1] - hy[m - 2]) * (px - hx[m - 2])
            <= 0.0
        ):
            m -= 1
        hx[m] = px
        hy[m] = py
        m += 1
    m -= 1  # the last point repeats the first
    if m < 2:
        # all points coincide (or n == 1): degenerate rectangle
        out[0] = uv[0, 0]
        out[1] = uv[0, 1]
        out[2] = 0.0
        out[3] = 0.0
        out[4] = 0.0
        return
    # repeat the hull three times so the advancing indices (at most one lap each) need no modulo
    for k in range(2 * m + 1):
        hx[m + k] = hx[k]
        hy[m + k] = hy[k]
    top = 3 * m
    # edges are used unnormalised (no sqrt or division per edge): the projections onto e and its
    # normal are |e| times the true ones, so the area is (ds dt) / |e|^2 and the extreme-point
    # comparisons are unchanged
    best = np.inf
    be = -1
    b_s0 = b_s1 = b_t0 = b_t1 = b_l2 = 0.0
    jt = 0
    jmax = 0
    jmin = 0
    started = False
    for e in range(m):
        ex = hx[e + 1] - hx[e]
        ey = hy[e + 1] - hy[e]
        l2 = ex * ex + ey * ey
        if l2 <= 0.0:
            continue
        if not started:
            started = True
            jt = jmax = jmin = 0
            bt = -ey * hx[0] + ex * hy[0]
            bs = ex * hx[0] + ey * hy[0]
            bsm = bs
            for k in range(1, m):
                tk = -ey * hx[k] + ex * hy[k]
                sk = ex * hx[k] + ey * hy[k]
                if tk > bt:
                    bt = tk
                    jt = k
                if sk > bs:
                    bs = sk
                    jmax = k
                if sk < bsm:
                    bsm = sk
                    jmin = k
        else:
            # advance each extreme point while the next hull point is at least as extreme
            while jt < top and -ey * hx[jt + 1] + ex * hy[jt + 1] >= -ey * hx[jt] + ex * hy[jt]:
                jt += 1
            while (
                jmax < top
                and ex * hx[jmax + 1] + ey * hy[jmax + 1] >= ex * hx[jmax] + ey * hy[jmax]
            ):
                jmax += 1
            while (
                jmin < top
                and ex * hx[jmin + 1] + ey * hy[jmin + 1] <= ex * hx[jmin] + ey * hy[jmin]
            ):
                jmin += 1
        tmin = -ey * hx[e] + ex * hy[e]
        tmax = -ey * hx[jt] + ex * hy[jt]
        smax = ex * hx[jmax] + ey * hy[jmax]
        smin = ex * hx[jmin] + ey * hy[jmin]
        area_l2 = (smax - smin) * (tmax - tmin)
        if area_l2 < best * l2 * (1.0 - 1e-12):
            best = area_l2 / l2
            be = e
            b_s0, b_s1, b_t0, b_t1, b_l2 = smin, smax, tmin, tmax, l2
    if be < 0:  # every hull edge has zero length: all points coincide
        out[0] = uv[0, 0]
        out[1] = uv[0, 1]
        out[2] = 0.0
        out[3] = 0.0
        out[4] = 0.0
        return
    ln = math.sqrt(b_l2)
    ex = (hx[be + 1] - hx[be]) / ln
    ey = (hy[be + 1] - hy[be]) / ln
    sc = 0.5 * (b_s0 + b_s1) / ln
    tc = 0.5 * (b_t0 + b_t1) / ln
    out[0] = ex * sc - ey * tc
    out[1] = ey * sc + ex * tc
    out[2] = (b_s1 - b_s0) / ln
    out[3] = (b_t1 - b_t0) / ln
    out[4] = math.atan2(ey, ex)
    canonicalize_box(out)


@njit(cache=True, fastmath=_FM)
def canonicalize_box(box: np.ndarray) -> None:  # pragma: no cover
    """In place: the representation with angle in ``[-pi/4, pi/4)`` (as geometry.canonical_box)."""
    a = box[4]
    k = math.floor((a + _QUARTER_PI) / _HALF_PI)
    r = a - k * _HALF_PI
    if r >= _QUARTER_PI:
        k += 1.0
        r -= _HALF_PI
    elif r < -_QUARTER_PI:
        k -= 1.0
        r += _HALF_PI
    if int(k) & 1:
        w = box[2]
        box[2] = box[3]
        box[3] = w
    box[4] = r


@njit(cache=True, fastmath=_FM)
def wrap_angle(a: float) -> float:  # pragma: no cover
    """Wrap to ``[-pi, pi)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True, fastmath=_FM)
def box_residual(z: np.ndarray, z_ref: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """``z - z_ref`` after choosing the representation of ``z`` whose angle is nearest ``z_ref``'s.

    Mirrors :func:`raptor.geometry.box_residual` exactly (the tests compare them): the angle
    difference is split into ``k * pi/2 + da`` with ``da`` in ``[-pi/4, pi/4)``; an odd ``k``
    swaps w and h of ``z``.
    """
    d = z[4] - z_ref[4]
    k = math.floor((d + _QUARTER_PI) / _HALF_PI)
    r = d - k * _HALF_PI
    if r >= _QUARTER_PI:
        k += 1.0
        r -= _HALF_PI
    elif r < -_QUARTER_PI:
        k -= 1.0
        r += _HALF_PI
    if int(k) & 1:
        out[2] = z[3] - z_ref[2]
        out[3] = z[2] - z_ref[3]
    else:
        out[2] = z[2] - z_ref[2]
        out[3] = z[3] - z_ref[3]
    out[0] = z[0] - z_ref[0]
    out[1] = z[1] - z_ref[1]
    out[4] = r


@njit(cache=True, fastmath=_FM)
def measure_kernel(
    x: np.ndarray,
    P: np.ndarray,
    pts: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    R: np.ndarray,
    gamma: float,
    Wm: np.ndarray,
    Wc: np.ndarray,
    z_hat: np.ndarray,
    S: np.ndarray,
    Pxz: np.ndarray,
) -> bool:  # pragma: no cover
    """Unscented measurement prediction: ``z_hat (5,)``, ``S (5, 5)`` (including ``R``) and the
    cross covariance ``Pxz (12, 5)`` of the box of the points ``pts`` under the state ``(x, P)``.

    The sigma points' deviations from x are exactly ``+-gamma L[:, i]`` (symmetric pairs have the
    mean x on the manifold too), so Pxz needs no log maps. Returns False when P is not SPD.
    """
    L = np.empty((N_ERR, N_ERR))
    if not cholesky_lower(P, L):
        return False
    X = np.empty((N_SIGMA, N_STATE))
    sigma_points(x, L, gamma, X)
    n = pts.shape[0]
    uv = np.empty((n, 2))
    Z = np.empty((N_SIGMA, 5))
    Rm = np.empty((3, 3))
    order = np.arange(n)  # kept from one sigma point to the next (nearly sorted)
    work = np.empty((2, 3 * n + 3))
    # sigma points whose object would lie (partly) behind the camera, which a wide position
    # spread produces, are clamped at a tenth of the mean depth so their boxes stay finite
    z_min = max(1e-6, 0.1 * x[2])
    for i in range(N_SIGMA):
        project_points(X[i, 0:3], X[i, 6:10], pts, K, dist, uv, Rm, z_min)
        min_area_rect_buf(uv, Z[i], order, work)
    # box mean about Z[0] (residuals, then add), as geometry.box_mean
    r = np.empty(5)
    acc = np.zeros(5)
    for i in range(N_SIGMA):
        box_residual(Z[i], Z[0], r)
        for k in range(5):
            acc[k] += Wm[i] * r[k]
    for k in range(5):
        z_hat[k] = Z[0, k] + acc[k]
    Rz = np.empty((N_SIGMA, 5))
    for i in range(N_SIGMA):
        box_residual(Z[i], z_hat, Rz[i])
    for a in range(5):
        for b in range(a, 5):
            s = R[a, b]
            for i in range(N_SIGMA):
                s += Wc[i] * Rz[i, a] * Rz[i, b]
            S[a, b] = s
            S[b, a] = s
    for row in range(N_ERR):
        for b in range(5):
            s = 0.0
            for i in range(N_ERR):
                s += Wc[1 + i] * gamma * L[row, i] * (Rz[1 + i, b] - Rz[1 + N_ERR + i, b])
            Pxz[row, b] = s
    return True


@njit(cache=True, fastmath=_FM)
def mahalanobis2(r: np.ndarray, S: np.ndarray) -> float:  # pragma: no cover
    """Squared Mahalanobis distance ``r^T S^-1 r``; ``inf`` when S is not SPD."""
    m = r.shape[0]
    L = np.empty((m, m))
    if not cholesky_lower(S, L):
        return np.inf
    y = np.empty(m)
    for i in range(m):
        t = r[i]
        for k in range(i):
            t -= L[i, k] * y[k]
        y[i] = t / L[i, i]
    d2 = 0.0
    for i in range(m):
        d2 += y[i] * y[i]
    return d2


@njit(cache=True, fastmath=_FM)
def update_kernel(
    x: np.ndarray,
    P: np.ndarray,
    r: np.ndarray,
    S: np.ndarray,
    Pxz: np.ndarray,
    x_out: np.ndarray,
    P_out: np.ndarray,
    sym_axis: np.ndarray,
    pin_var: float,
    q_ref: np.ndarray,
) -> int:  # pragma: no cover
    """Kalman update with innovation ``r (5,)``: ``K = Pxz S^-1``, ``x_out = x [+] K r``,
    ``P_out = P - K S K^T`` (= ``P - K Pxz^T``), symmetrised, then (when ``pin_var > 0``)
    :func:`pin_symmetry`.

    Returns 0 on success, 1 when S is not positive definite (outputs untouched), 2 when the
    updated covariance is not (the caller repairs it and pins); ``+ 8`` when the symmetry
    reference must be re-anchored."""
    m = S.shape[0]
    Ls = np.empty((m, m))
    if not cholesky_lower(S, Ls):
        return 1
    # K^T = S^-1 Pxz^T, column by column
    Kt = np.empty((m, N_ERR))
    col = np.empty(m)
    sol = np.empty(m)
    for row in range(N_ERR):
        for b in range(m):
            col[b] = Pxz[row, b]
        chol_solve(Ls, col, sol)
        for b in range(m):
            Kt[b, row] = sol[b]
    dx = np.zeros(N_ERR)
    for row in range(N_ERR):
        s = 0.0
        for b in range(m):
            s += Kt[b, row] * r[b]
        dx[row] = s
    boxplus(x, dx, x_out)
    for a in range(N_ERR):
        for c in range(a, N_ERR):
            s = 0.0
            for b in range(m):
                s += Pxz[a, b] * Kt[b, c] + Pxz[c, b] * Kt[b, a]
            v = P[a, c] - 0.5 * s
            P_out[a, c] = v
            P_out[c, a] = v
    L = np.empty((N_ERR, N_ERR))
    if not cholesky_lower(P_out, L):
        return 2
    if pin_var > 0.0 and not pin_symmetry(x_out, P_out, sym_axis, pin_var, q_ref):
        return 8
    return 0


@njit(cache=True, fastmath=_FM)
def pin_symmetry(
    x: np.ndarray, P: np.ndarray, axis_obj: np.ndarray, pin_var: float, q_ref: np.ndarray
) -> bool:  # pragma: no cover
    """In place: pin the unobservable rotation about a symmetry axis and re-canonicalise q.

    With ``u = R(q) axis_obj`` (the symmetry axis in the camera frame) and ``Pi = I - u u^T``:
    ``P <- T P T^T + pin_var (u u^T)`` on the dtheta and dw blocks (``T = diag(I, I, Pi, Pi)``),
    ``w <- Pi w``, and ``q <- swing(R(q_ref) axis -> u) * q_ref`` (the minimal rotation taking the
    reference pose's axis to the current one), which removes the arbitrary twist about the axis.
    Returns False (q left unchanged) when the axis is nearly opposite the reference's; the caller
    then re-anchors the reference.
    """
    R = np.empty((3, 3))
    q_to_mat(x[6:10], R)
    u = np.empty(3)
    for i in range(3):
        u[i] = R[i, 0] * axis_obj[0] + R[i, 1] * axis_obj[1] + R[i, 2] * axis_obj[2]
    nu = math.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
    for i in range(3):
        u[i] /= nu
    Pi = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            Pi[i, j] = (1.0 if i == j else 0.0) - u[i] * u[j]
    # P <- T P T^T with T = diag(I, I, Pi, Pi): rows of the two rotation blocks, then columns
    tmp = np.empty(3)
    for b in (6, 9):
        for c in range(N_ERR):
            for i in range(3):
                tmp[i] = Pi[i, 0] * P[b, c] + Pi[i, 1] * P[b + 1, c] + Pi[i, 2] * P[b + 2, c]
            for i in range(3):
                P[b + i, c] = tmp[i]
    for b in (6, 9):
        for r in range(N_ERR):
            for i in range(3):
                tmp[i] = P[r, b] * Pi[i, 0] + P[r, b + 1] * Pi[i, 1] + P[r, b + 2] * Pi[i, 2]
            for i in range(3):
                P[r, b + i] = tmp[i]
    for b in (6, 9):
        for i in range(3):
            for j in range(3):
                P[b + i, b + j] += pin_var * u[i] * u[j]
    for i in range(N_ERR):
        for j in range(i + 1, N_ERR):
            v = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = v
            P[j, i] = v
    ww = x[10] * u[0] + x[11] * u[1] + x[12] * u[2]
    for k in range(3):
        x[10 + k] -= ww * u[k]
    q_to_mat(q_ref, R)
    a = np.empty(3)
    for i in range(3):
        a[i] = R[i, 0] * axis_obj[0] + R[i, 1] * axis_obj[1] + R[i, 2] * axis_obj[2]
    c = a[0] * u[0] + a[1] * u[1] + a[2] * u[2]
    if c < -0.9:
        return False
    sw = np.empty(4)
    sw[0] = a[1] * u[2] - a[2] * u[1]
    sw[1] = a[2] * u[0] - a[0] * u[2]
    sw[2] = a[0] * u[1] - a[1] * u[0]
    sw[3] = 1.0 + c
    ns = math.sqrt(sw[0] ** 2 + sw[1] ** 2 + sw[2] ** 2 + sw[3] ** 2)
    for k in range(4):
        sw[k] /= ns
    qn = np.empty(4)
    q_mul(sw, q_ref, qn)
    x[6:10] = qn
    return True


@njit(cache=True, fastmath=_FM)
def gate_kernel(
    z: np.ndarray,
    z_hat: np.ndarray,
    S: np.ndarray,
    width: float,
    height: float,
    margin: float,
    r: np.ndarray,
    edge: np.ndarray,
) -> float:  # pragma: no cover
    """Innovation ``r = box_residual(z, z_hat)``, edge z-scores ``edge (4,)`` (left, top, right,
    bottom; see :func:`raptor.filter.gating.edge_z_scores`) and the returned squared Mahalanobis
    distance (``inf`` when S is not SPD)."""
    box_residual(z, z_hat, r)
    d2 = mahalanobis2(r, S)
    cx, cy, w, h, a = z_hat[0], z_hat[1], z_hat[2], z_hat[3], z_hat[4]
    c = math.cos(a)
    sn = math.sin(a)
    sc = 1.0 if c >= 0.0 else -1.0
    ss = 0.0 if sn == 0.0 else (1.0 if sn > 0.0 else -1.0)
    ex = 0.5 * (abs(w * c) + abs(h * sn))
    ey = 0.5 * (abs(w * sn) + abs(h * c))
    J = np.zeros((4, 5))
    dex = (0.5 * abs(c), 0.5 * abs(sn), 0.5 * (-w * sn * sc + h * c * ss))
    dey = (0.5 * abs(sn), 0.5 * abs(c), 0.5 * (w * c * ss - h * sn * sc))
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    J[2, 0] = 1.0
    J[3, 1] = 1.0
    for k in range(3):
        J[0, 2 + k] = -dex[k]
        J[1, 2 + k] = -dey[k]
        J[2, 2 + k] = dex[k]
        J[3, 2 + k] = dey[k]
    dist = ((cx - ex) - margin, (cy - ey) - margin, (width - 1.0 - margin) - (cx + ex),
            (height - 1.0 - margin) - (cy + ey))  # fmt: skip
    for e in range(4):
        v = 0.0
        for i in range(5):
            for j in range(5):
                v += J[e, i] * S[i, j] * J[e, j]
        edge[e] = dist[e] / math.sqrt(max(v, 1e-12))
    return d2


@njit(cache=True, fastmath=_FM)
def gate_status_kernel(
    z: np.ndarray,
    z_hat: np.ndarray,
    S: np.ndarray,
    width: float,
    height: float,
    margin: float,
    threshold: float,
    edge_threshold: float,
    r: np.ndarray,
    edge: np.ndarray,
    d2_out: np.ndarray,
) -> int:  # pragma: no cover
    """The whole gate of :meth:`raptor.filter.PoseUKF.gate` in one call: returns
    ``GATE_ACCEPTED``, ``GATE_OUTLIER`` (``d2 > threshold``), ``GATE_NEAR_EDGE`` (some edge
    z-score below ``edge_threshold``), ``GATE_INVALID`` (``z`` not finite or w, h <= 0; ``r`` and
    ``d2`` not meaningful) or ``GATE_DIVERGED`` (``z_hat`` or ``S`` not finite; nothing written).
    ``r (5,)``, ``edge (4,)`` and ``d2_out (1,)`` as :func:`gate_kernel`."""
    for k in range(5):
        if not math.isfinite(z_hat[k]):
            return GATE_DIVERGED
        for j in range(5):
            if not math.isfinite(S[k, j]):
                return GATE_DIVERGED
    d2 = gate_kernel(z, z_hat, S, width, height, margin, r, edge)
    d2_out[0] = d2
    for k in range(5):
        if not math.isfinite(z[k]):
            return GATE_INVALID
    if not (z[2] > 0.0 and z[3] > 0.0):
        return GATE_INVALID
    if not d2 <= threshold:
        return GATE_OUTLIER
    emin = min(min(edge[0], edge[1]), min(edge[2], edge[3]))
    if emin < edge_threshold:
        return GATE_NEAR_EDGE
    return GATE_ACCEPTED


@njit(cache=True, fastmath=_FM)
def exceeds_caps_at(
    P: np.ndarray, distance: float, cap_k: np.ndarray
) -> bool:  # pragma: no cover
    """:func:`exceeds_caps` with the caps of :meth:`raptor.filter.PoseUKF._limit_covariance`:
    ``cap_k (6,) = [pos_rel, vel_rel, rot, rate, max_distance, min_distance]``; ``distance``
    is the one the relative caps scale with (``PoseUKF._cap_distance``: ``|p|``), clamped to
    ``[min_distance, max_distance]``."""
    d = min(max(distance, cap_k[5]), cap_k[4])
    for k in range(3):
        if P[k, k] > (cap_k[0] * d) ** 2 or P[3 + k, 3 + k] > (cap_k[1] * d) ** 2:
            return True
        if P[6 + k, 6 + k] > cap_k[2] ** 2 or P[9 + k, 9 + k] > cap_k[3] ** 2:
            return True
    return False


@njit(cache=True, fastmath=_FM)
def exceeds_caps(P: np.ndarray, caps: np.ndarray) -> bool:  # pragma: no cover
    """True when a diagonal entry of block ``b`` (rows ``3b:3b+3``) of ``P`` exceeds ``caps[b]``."""
    for b in range(4):
        for k in range(3):
            if P[3 * b + k, 3 * b + k] > caps[b]:
                return True
    return False


@njit(cache=True, fastmath=_FM)
def max_variance_ratio(S: np.ndarray, R: np.ndarray) -> float:  # pragma: no cover
    """``max_i S_ii / R_ii``."""
    m = 0.0
    for i in range(S.shape[0]):
        m = max(m, S[i, i] / R[i, i])
    return m


# ----------------------------------------------------------------------------- ego motion, prior


@njit(cache=True, fastmath=_FM)
def mat_to_quat(R: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Unit quaternion (xyzw, w >= 0) of a rotation matrix (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        out[3] = 0.25 * s
        out[0] = (R[2, 1] - R[1, 2]) / s
        out[1] = (R[0, 2] - R[2, 0]) / s
        out[2] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + R[0, 0] - R[1, 1] - R[2, 2], 1e-300))
        out[3] = (R[2, 1] - R[1, 2]) / s
        out[0] = 0.25 * s
        out[1] = (R[0, 1] + R[1, 0]) / s
        out[2] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + R[1, 1] - R[0, 0] - R[2, 2], 1e-300))
        out[3] = (R[0, 2] - R[2, 0]) / s
        out[0] = (R[0, 1] + R[1, 0]) / s
        out[1] = 0.25 * s
        out[2] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + R[2, 2] - R[0, 0] - R[1, 1], 1e-300))
        out[3] = (R[1, 0] - R[0, 1]) / s
        out[0] = (R[0, 2] + R[2, 0]) / s
        out[1] = (R[1, 2] + R[2, 1]) / s
        out[2] = 0.25 * s
    n = math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    sg = 1.0 if out[3] >= 0.0 else -1.0
    for k in range(4):
        out[k] = sg * out[k] / n


@njit(cache=True, fastmath=_FM)
def transform_kernel(
    x: np.ndarray, P: np.ndarray, R: np.ndarray, t: np.ndarray, q_ref: np.ndarray
) -> None:  # pragma: no cover
    """In place: re-express state and covariance in a new frame ``(R, t)`` (see
    :meth:`raptor.filter.PoseUKF.transform_frame`): ``p <- R p + t``, ``v, w <- R v, R w``,
    ``q, q_ref <- q_R q, q_R q_ref``, ``P <- B P B^T`` with ``B = diag(R, R, R, R)``."""
    q_r = np.empty(4)
    mat_to_quat(R, q_r)
    tmp = np.empty(4)
    for b in (0, 3, 10):
        for k in range(3):
            tmp[k] = R[k, 0] * x[b] + R[k, 1] * x[b + 1] + R[k, 2] * x[b + 2]
        for k in range(3):
            x[b + k] = tmp[k] + (t[k] if b == 0 else 0.0)
    for qv in (x[6:10], q_ref):
        q_mul(q_r, qv, tmp)
        n = math.sqrt(tmp[0] ** 2 + tmp[1] ** 2 + tmp[2] ** 2 + tmp[3] ** 2)
        for k in range(4):
            qv[k] = tmp[k] / n
    M = np.empty((N_ERR, N_ERR))  # M = P B^T, then P = B M
    for i in range(N_ERR):
        for bj in range(4):
            for c in range(3):
                s = 0.0
                for k in range(3):
                    s += P[i, 3 * bj + k] * R[c, k]
                M[i, 3 * bj + c] = s
    for bi in range(4):
        for r in range(3):
            for j in range(N_ERR):
                s = 0.0
                for k in range(3):
                    s += R[r, k] * M[3 * bi + k, j]
                P[3 * bi + r, j] = s
    for i in range(N_ERR):
        for j in range(i + 1, N_ERR):
            s = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = s
            P[j, i] = s


@njit(cache=True, fastmath=_FM)
def upright_kernel(
    x: np.ndarray,
    P: np.ndarray,
    up_obj: np.ndarray,
    g: np.ndarray,
    var: float,
    x_out: np.ndarray,
    P_out: np.ndarray,
    sym_axis: np.ndarray,
    pin_var: float,
    q_ref: np.ndarray,
) -> int:  # pragma: no cover
    """Upright pseudo-measurement ``R(q) up_obj = g`` (unit ``g``, noise ``var I``): EKF update
    with ``H = -[u]x`` on the rotation block (see :meth:`raptor.filter.PoseUKF.update_upright`),
    then symmetry pinning. Returns 0 on success, 1 when S is singular (outputs untouched), 2 when
    the new covariance is not SPD (the caller repairs and pins), ``+ 8`` to re-anchor q_ref."""
    Rq = np.empty((3, 3))
    q_to_mat(x[6:10], Rq)
    u = np.empty(3)
    for k in range(3):
        u[k] = Rq[k, 0] * up_obj[0] + Rq[k, 1] * up_obj[1] + Rq[k, 2] * up_obj[2]
    Hs = np.empty((3, 3))  # -[u]x
    Hs[0, 0], Hs[0, 1], Hs[0, 2] = 0.0, u[2], -u[1]
    Hs[1, 0], Hs[1, 1], Hs[1, 2] = -u[2], 0.0, u[0]
    Hs[2, 0], Hs[2, 1], Hs[2, 2] = u[1], -u[0], 0.0
    PHt = np.empty((N_ERR, 3))
    for i in range(N_ERR):
        for c in range(3):
            s = 0.0
            for k in range(3):
                s += P[i, 6 + k] * Hs[c, k]
            PHt[i, c] = s
    S = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            s = 0.0
            for k in range(3):
                s += Hs[r, k] * PHt[6 + k, c]
            S[r, c] = s + (var if r == c else 0.0)
    L = np.empty((3, 3))
    if not cholesky_lower(S, L):
        return 1
    # Kt = S^-1 PHt^T (3, N_ERR), column by column
    Kt = np.empty((3, N_ERR))
    col = np.empty(3)
    sol = np.empty(3)
    for i in range(N_ERR):
        for c in range(3):
            col[c] = PHt[i, c]
        chol_solve(L, col, sol)
        for c in range(3):
            Kt[c, i] = sol[c]
    dx = np.empty(N_ERR)
    for i in range(N_ERR):
        s = 0.0
        for c in range(3):
            s += Kt[c, i] * (g[c] - u[c])
        dx[i] = s
    boxplus(x, dx, x_out)
    for i in range(N_ERR):
        for j in range(i, N_ERR):
            s = 0.0
            for c in range(3):
                s += PHt[i, c] * Kt[c, j]
            P_out[i, j] = P[i, j] - 0.5 * s
    for i in range(N_ERR):
        for j in range(i, N_ERR):
            s2 = 0.0
            for c in range(3):
                s2 += PHt[j, c] * Kt[c, i]
            v = P_out[i, j] - 0.5 * s2
            P_out[i, j] = v
            P_out[j, i] = v
    Lp = np.empty((N_ERR, N_ERR))
    if not cholesky_lower(P_out, Lp):
        return 2
    if pin_var > 0.0 and not pin_symmetry(x_out, P_out, sym_axis, pin_var, q_ref):
        return 8
    return 0
