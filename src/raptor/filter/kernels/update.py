"""Compiled update steps: the Kalman update with a box, the upright pseudo-measurement, the
change of camera frame (ego motion) and the covariance-cap checks.

Conventions: :mod:`raptor.filter.kernels`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .core import FASTMATH as _FM
from .core import (
    N_ERR,
    STEP_INPUT_NOT_SPD,
    boxplus,
    cholesky_lower,
    finish_step,
    mat_to_quat,
    q_mul,
    q_to_mat,
    solve_gain,
)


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

    Returns a :class:`raptor.filter.codes.StepCode`: ``INPUT_NOT_SPD`` when S is not positive
    definite (outputs untouched), else as :func:`finish_step`."""
    m = S.shape[0]
    Ls = np.empty((m, m))
    if not cholesky_lower(S, Ls):
        return STEP_INPUT_NOT_SPD
    Kt = np.empty((m, N_ERR))  # K^T = S^-1 Pxz^T
    solve_gain(Ls, Pxz, Kt)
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
    return finish_step(x_out, P_out, sym_axis, pin_var, q_ref)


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
    then symmetry pinning. Returns a :class:`raptor.filter.codes.StepCode`: ``INPUT_NOT_SPD``
    when S is singular (outputs untouched), else as :func:`finish_step`."""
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
        return STEP_INPUT_NOT_SPD
    Kt = np.empty((3, N_ERR))  # K^T = S^-1 PHt^T
    solve_gain(L, PHt, Kt)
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
    return finish_step(x_out, P_out, sym_axis, pin_var, q_ref)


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
def exceeds_caps_at(
    P: np.ndarray, distance: float, cap_k: np.ndarray
) -> bool:  # pragma: no cover
    """Whether a diagonal entry of ``P (12, 12)`` exceeds the covariance caps
    (:class:`raptor.filter.CovarianceCaps`):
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
def max_variance_ratio(S: np.ndarray, R: np.ndarray) -> float:  # pragma: no cover
    """``max_i S_ii / R_ii``."""
    m = 0.0
    for i in range(S.shape[0]):
        m = max(m, S[i, i] / R[i, i])
    return m
