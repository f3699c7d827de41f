"""State manifold of the pose UKF (pure numpy reference; the compiled twins are in
:mod:`raptor.filter.kernels`).

* State ``x (13,) = [p (3), v (3), q (4, xyzw), w (3)]`` in the camera frame: ``p = p_cam_obj``,
  ``q = q_cam_obj``, ``v = dp/dt``, ``w`` the angular velocity expressed in the camera frame
  (``dq/dt = 1/2 [w, 0] * q``).
* Error state ``dx (12,) = [dp, dv, dtheta, dw]``. The rotation error is a rotation vector applied
  on the LEFT and expressed in the CAMERA frame: ``q = exp(dtheta) * q_mean``.
* ``x [+] dx`` (:func:`boxplus`) and ``x [-] x_ref`` (:func:`boxminus`) map between the two; the
  rotation part never adds or subtracts quaternion components.
"""

from __future__ import annotations

import numpy as np

from raptor.geometry import (
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
    quat_to_rotvec,
)

__all__ = [
    "boxminus",
    "boxplus",
    "nearest_spd",
    "quat_mean",
    "scaled_ut_weights",
    "sigma_points",
    "state_mean_cov",
]

FloatArray = np.ndarray


def boxplus(x: FloatArray, dx: FloatArray) -> FloatArray:
    """``x (..., 13) [+] dx (..., 12)`` -> ``(..., 13)``: ``q = exp(dtheta) * q_x``."""
    x = np.asarray(x, dtype=np.float64)
    dx = np.asarray(dx, dtype=np.float64)
    out = np.empty((*np.broadcast_shapes(x.shape[:-1], dx.shape[:-1]), 13))
    out[..., 0:6] = x[..., 0:6] + dx[..., 0:6]
    out[..., 6:10] = quat_normalize(quat_multiply(quat_from_rotvec(dx[..., 6:9]), x[..., 6:10]))
    out[..., 10:13] = x[..., 10:13] + dx[..., 9:12]
    return out


def boxminus(x: FloatArray, x_ref: FloatArray) -> FloatArray:
    """``x (..., 13) [-] x_ref (..., 13)`` -> ``(..., 12)``: ``dtheta = log(q_x * q_ref^-1)``."""
    x = np.asarray(x, dtype=np.float64)
    x_ref = np.asarray(x_ref, dtype=np.float64)
    d = np.empty((*np.broadcast_shapes(x.shape[:-1], x_ref.shape[:-1]), 12))
    d[..., 0:6] = x[..., 0:6] - x_ref[..., 0:6]
    d[..., 6:9] = quat_to_rotvec(quat_multiply(x[..., 6:10], quat_conjugate(x_ref[..., 6:10])))
    d[..., 9:12] = x[..., 10:13] - x_ref[..., 10:13]
    return d


def scaled_ut_weights(
    n: int, alpha: float, beta: float, kappa: float
) -> tuple[float, FloatArray, FloatArray]:
    """Scaled unscented transform (Julier 2002): ``(gamma, Wm (2n+1,), Wc (2n+1,))``.

    ``lambda = alpha^2 (n + kappa) - n``, ``gamma = sqrt(n + lambda)`` (the sigma-point spread in
    standard deviations), ``Wm_0 = lambda / (n + lambda)``, ``Wc_0 = Wm_0 + 1 - alpha^2 + beta``,
    ``Wm_i = Wc_i = 1 / (2 (n + lambda))``.
    """
    lam = alpha**2 * (n + kappa) - n
    if n + lam <= 0:
        raise ValueError(f"alpha={alpha}, kappa={kappa} give n + lambda = {n + lam} <= 0")
    wm = np.full(2 * n + 1, 0.5 / (n + lam))
    wc = wm.copy()
    wm[0] = lam / (n + lam)
    wc[0] = wm[0] + 1.0 - alpha**2 + beta
    return float(np.sqrt(n + lam)), wm, wc


def sigma_points(x: FloatArray, L: FloatArray, gamma: float) -> FloatArray:
    """Sigma points ``(2n+1, 13)`` of state ``x (13,)`` from the COLUMNS of ``L`` (``L L^T = P``).

    ``X_0 = x``, ``X_i = x [+] gamma L[:, i]``, ``X_{n+i} = x [+] -gamma L[:, i]``.
    """
    d = gamma * np.asarray(L).T  # row i = column i of L
    dx = np.concatenate([np.zeros((1, L.shape[0])), d, -d], axis=0)
    return boxplus(np.asarray(x)[None, :], dx)


def quat_mean(
    qs: FloatArray, weights: FloatArray, q0: FloatArray | None = None, iters: int = 30
) -> FloatArray:
    """Weighted intrinsic mean of unit quaternions ``qs (N, 4)`` (weights may be negative).

    Gauss-Newton on the manifold: ``q <- exp(sum_i w_i log(q_i q^-1)) q`` from ``q0`` (default
    ``qs[0]``) until the step is below 1e-12 rad. Sign-invariant (``q`` and ``-q`` agree).
    """
    qs = np.asarray(qs, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    qm = np.array(qs[0] if q0 is None else q0, dtype=np.float64)
    for _ in range(iters):
        rv = quat_to_rotvec(quat_multiply(qs, quat_conjugate(qm)[None, :]))
        step = w @ rv
        qm = quat_normalize(quat_multiply(quat_from_rotvec(step), qm))
        if float(step @ step) < 1e-24:
            break
    return qm


def state_mean_cov(X: FloatArray, wm: FloatArray, wc: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mean ``(13,)`` and covariance ``(12, 12)`` of state sigma points ``X (N, 13)``."""
    x = np.empty(13)
    x[0:6] = wm @ X[:, 0:6]
    x[10:13] = wm @ X[:, 10:13]
    x[6:10] = quat_mean(X[:, 6:10], wm)
    D = boxminus(X, x[None, :])
    P = (D * wc[:, None]).T @ D
    return x, 0.5 * (P + P.T)


def nearest_spd(P: FloatArray, min_eig: float = 1e-12) -> FloatArray:
    """Symmetric positive-definite matrix nearest ``P`` (symmetrise, clip eigenvalues).

    Eigenvalues are clipped at ``max(min_eig, 1e-12 * max|eig|)``; non-finite input raises
    ``FloatingPointError``.
    """
    P = np.asarray(P, dtype=np.float64)
    if not np.all(np.isfinite(P)):
        raise FloatingPointError("covariance has non-finite entries")
    S = 0.5 * (P + P.T)
    vals, vecs = np.linalg.eigh(S)
    floor = max(min_eig, 1e-12 * float(np.max(np.abs(vals))))
    vals = np.maximum(vals, floor)
    out = (vecs * vals) @ vecs.T
    return 0.5 * (out + out.T)


def pin_symmetry(
    x: FloatArray, P: FloatArray, axis_obj: FloatArray, pin_var: float, q_ref: FloatArray
) -> tuple[FloatArray, FloatArray, bool]:
    """Numpy twin of :func:`raptor.filter.kernels.pin_symmetry` -> ``(x, P, canonicalised)``."""
    from raptor.geometry import matrix_from_quat

    x = np.array(x, dtype=np.float64)
    u = matrix_from_quat(x[6:10]) @ axis_obj
    u = u / np.linalg.norm(u)
    Pi = np.eye(3) - np.outer(u, u)
    T = np.eye(12)
    T[6:9, 6:9] = Pi
    T[9:12, 9:12] = Pi
    Pn = T @ P @ T.T
    Pn[6:9, 6:9] += pin_var * np.outer(u, u)
    Pn[9:12, 9:12] += pin_var * np.outer(u, u)
    x[10:13] = Pi @ x[10:13]
    a = matrix_from_quat(q_ref) @ axis_obj
    c = float(a @ u)
    if c < -0.9:
        return x, 0.5 * (Pn + Pn.T), False
    sw = np.concatenate([np.cross(a, u), [1.0 + c]])
    x[6:10] = quat_normalize(quat_multiply(sw / np.linalg.norm(sw), q_ref))
    return x, 0.5 * (Pn + Pn.T), True
