"""Compiled measurement model and gate: projection of the object points, the unscented box
prediction ``(z_hat, S, P_xz)`` and the chi-square / image-edge gate.

Conventions: :mod:`raptor.filter.kernels`; numpy twins in :mod:`raptor.filter.measurement` and
:mod:`raptor.filter.gating`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from raptor.filter.codes import GateCode

from .boxes import box_residual, min_area_rect_buf, rect_work_size
from .core import FASTMATH as _FM
from .core import N_ERR, N_SIGMA, N_STATE, cholesky_lower, mahalanobis2, q_to_mat, sigma_points

#: :class:`raptor.filter.codes.GateCode` as plain ints (compiled as constants)
GATE_ACCEPTED = int(GateCode.ACCEPTED)
GATE_OUTLIER = int(GateCode.OUTLIER)
GATE_NEAR_EDGE = int(GateCode.NEAR_EDGE)
GATE_INVALID = int(GateCode.INVALID)
GATE_DIVERGED = int(GateCode.DIVERGED)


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
    work = np.empty((2, rect_work_size(n)))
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
    """The whole gate of :meth:`raptor.filter.PoseUKF.gate` in one call: returns a
    :class:`raptor.filter.codes.GateCode`: ``ACCEPTED``, ``OUTLIER`` (``d2 > threshold``),
    ``NEAR_EDGE`` (some edge z-score below ``edge_threshold``), ``INVALID`` (``z`` not finite or
    w, h <= 0; ``r`` and ``d2`` not meaningful) or ``DIVERGED`` (``z_hat`` or ``S`` not finite;
    nothing written).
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
