"""Compiled prediction: propagation of the sigma points by the dynamics models with a kernel
(:class:`raptor.filter.codes.DynamicsKernel`) and the unscented prediction step.

Conventions: :mod:`raptor.filter.kernels`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from raptor.filter.codes import DynamicsKernel

from .core import FASTMATH as _FM
from .core import (
    N_ERR,
    N_SIGMA,
    N_STATE,
    STEP_INPUT_NOT_SPD,
    cholesky_lower,
    finish_step,
    q_exp,
    q_mul,
    q_to_mat,
    sigma_points,
    unscented_state,
)

_STATIC = int(DynamicsKernel.STATIC)
_HEADING = int(DynamicsKernel.HEADING)
_QUADROTOR = int(DynamicsKernel.QUADROTOR)


@njit(cache=True, fastmath=_FM)
def propagate(
    X: np.ndarray, dt: float, model: int, out: np.ndarray, dyn: np.ndarray
) -> None:  # pragma: no cover
    """Propagate state sigma points ``X (N, 13)`` over ``dt`` with the compiled dynamics model
    ``model`` (:class:`raptor.filter.codes.DynamicsKernel`).

    * ``CONSTANT_VELOCITY``: ``p += v dt``, ``q = exp(w dt) q``; v, w constant.
    * ``STATIC``: pose constant (v and w are carried unchanged and do not act).
    * ``HEADING``: like constant velocity, but the velocity is the speed along the body +x axis
      (the heading) before the step, re-aimed along the heading after it.
    * ``QUADROTOR``: constant velocity plus the thrust-tilt acceleration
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
        if model == _STATIC:
            continue
        if model == _HEADING:
            q_to_mat(X[i, 6:10], R)
            s = X[i, 3] * R[0, 0] + X[i, 4] * R[1, 0] + X[i, 5] * R[2, 0]
        if model == _QUADROTOR:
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
        if model == _HEADING:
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

    Returns a :class:`raptor.filter.codes.StepCode`: ``INPUT_NOT_SPD`` when P is not positive
    definite (outputs untouched), else as :func:`finish_step`.
    """
    L = np.empty((N_ERR, N_ERR))
    if not cholesky_lower(P, L):
        return STEP_INPUT_NOT_SPD
    X = np.empty((N_SIGMA, N_STATE))
    sigma_points(x, L, gamma, X)
    Y = np.empty((N_SIGMA, N_STATE))
    propagate(X, dt, model, Y, dyn)
    unscented_state(Y, Wm, Wc, x_out, P_out)
    for r in range(N_ERR):
        for c in range(N_ERR):
            P_out[r, c] += Q[r, c]
    return finish_step(x_out, P_out, sym_axis, pin_var, q_ref)
