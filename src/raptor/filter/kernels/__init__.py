"""Fused numba kernels of the UKF hot path, by stage.

* :mod:`.core`: quaternions, linear algebra, the state manifold (boxplus, sigma points, quaternion
  mean, unscented statistics), symmetry pinning and the common end of a step;
* :mod:`.boxes`: the minimum-area rectangle, canonical box form, box residual;
* :mod:`.predict`: dynamics propagation and the unscented prediction;
* :mod:`.measure`: projection, the unscented measurement prediction and the gate;
* :mod:`.update`: the Kalman update, the upright prior, the change of camera frame and the
  covariance-cap checks.

Every kernel works on plain float64 arrays and has a pure-numpy reference
(:mod:`raptor.filter.manifold`, :mod:`raptor.filter.measurement`, :mod:`raptor.filter.gating`,
:class:`raptor.filter.ops.NumpyOps`, ``backend="numpy"``) that the tests compare it with. Step
kernels return :class:`raptor.filter.codes.StepCode` / :class:`~raptor.filter.codes.GateCode`
values as plain ints. Conventions:

* state ``x (13,) = [p (3), v (3), q (4, xyzw), w (3)]``, all in the camera frame
  (``p = p_cam_obj``, ``q = q_cam_obj``, ``v = dp/dt``, ``w`` the angular velocity, camera frame);
* error state ``dx (12,) = [dp, dv, dtheta, dw]`` where the rotation error is a rotation vector
  applied on the LEFT, in the camera frame: ``q = exp(dtheta) * q_mean``;
* sigma points ``X (2n+1, 13)``: ``X[0] = x``, ``X[1+i] = x [+] gamma L[:, i]``,
  ``X[1+n+i] = x [+] -gamma L[:, i]`` with ``L L^T = P`` (columns of the lower Cholesky factor);
* boxes ``(5,) = [cx, cy, w, h, angle]`` (px, rad, angle from +u toward +v).

All are compiled with the fastmath flags :data:`~.core.FASTMATH` on first use with
``cache=True`` (a few seconds once, then loaded from the on-disk cache). Importing this package
needs numba.
"""

from __future__ import annotations

from .boxes import (
    box_residual,
    canonicalize_box,
    min_area_rect,
    min_area_rect_buf,
    rect_work_size,
)
from .core import (
    FASTMATH,
    N_ERR,
    N_SIGMA,
    N_STATE,
    boxplus,
    chol_solve,
    cholesky_lower,
    finish_step,
    mahalanobis2,
    mat_to_quat,
    pin_symmetry,
    q_exp,
    q_log,
    q_mul,
    q_to_mat,
    quat_mean,
    sigma_points,
    solve_gain,
    unscented_state,
)
from .measure import gate_kernel, gate_status_kernel, measure_kernel, project_points
from .predict import predict_kernel, propagate
from .update import (
    exceeds_caps_at,
    max_variance_ratio,
    transform_kernel,
    update_kernel,
    upright_kernel,
)

__all__ = [
    "FASTMATH",
    "N_ERR",
    "N_SIGMA",
    "N_STATE",
    "box_residual",
    "boxplus",
    "canonicalize_box",
    "chol_solve",
    "cholesky_lower",
    "exceeds_caps_at",
    "finish_step",
    "gate_kernel",
    "gate_status_kernel",
    "mahalanobis2",
    "mat_to_quat",
    "max_variance_ratio",
    "measure_kernel",
    "min_area_rect",
    "min_area_rect_buf",
    "pin_symmetry",
    "predict_kernel",
    "project_points",
    "propagate",
    "q_exp",
    "q_log",
    "q_mul",
    "q_to_mat",
    "quat_mean",
    "rect_work_size",
    "sigma_points",
    "solve_gain",
    "transform_kernel",
    "unscented_state",
    "update_kernel",
    "upright_kernel",
]
