"""Compiled building blocks shared by the kernels: quaternions (xyzw), linear algebra, the state
manifold, unscented statistics, symmetry pinning and the common end of a filter step.

Conventions: :mod:`raptor.filter.kernels`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from raptor.filter.codes import StepCode

N_ERR = 12
N_STATE = 13
N_SIGMA = 2 * N_ERR + 1

#: fastmath flags: contraction and reassociation only (no finite-math assumptions, so inf/NaN
#: comparisons stay correct).
FASTMATH = {"contract", "reassoc", "arcp", "nsz"}

#: :class:`raptor.filter.codes.StepCode` as plain ints (compiled as constants)
STEP_OK = int(StepCode.OK)
STEP_INPUT_NOT_SPD = int(StepCode.INPUT_NOT_SPD)
STEP_OUTPUT_NOT_SPD = int(StepCode.OUTPUT_NOT_SPD)
STEP_REANCHOR = int(StepCode.REANCHOR)

_FM = FASTMATH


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
def finish_step(
    x_out: np.ndarray, P_out: np.ndarray, sym_axis: np.ndarray, pin_var: float, q_ref: np.ndarray
) -> int:  # pragma: no cover
    """The common end of a step that wrote ``x_out (13,)``, ``P_out (12, 12)``: check that
    ``P_out`` is SPD (else ``STEP_OUTPUT_NOT_SPD``, unpinned), then (when ``pin_var > 0``)
    :func:`pin_symmetry` about ``sym_axis`` (``STEP_REANCHOR`` when the axis turned too far from
    ``q_ref``'s); ``STEP_OK`` otherwise."""
    L = np.empty((N_ERR, N_ERR))
    if not cholesky_lower(P_out, L):
        return STEP_OUTPUT_NOT_SPD
    if pin_var > 0.0 and not pin_symmetry(x_out, P_out, sym_axis, pin_var, q_ref):
        return STEP_REANCHOR
    return STEP_OK


@njit(cache=True, fastmath=_FM)
def solve_gain(L: np.ndarray, Pxz: np.ndarray, Kt: np.ndarray) -> None:  # pragma: no cover
    """Transposed Kalman gain ``Kt (m, 12) = S^-1 Pxz^T`` column by column, from the lower
    Cholesky factor ``L (m, m)`` of ``S`` and the cross covariance ``Pxz (12, m)``."""
    m = L.shape[0]
    col = np.empty(m)
    sol = np.empty(m)
    for row in range(N_ERR):
        for b in range(m):
            col[b] = Pxz[row, b]
        chol_solve(L, col, sol)
        for b in range(m):
            Kt[b, row] = sol[b]
