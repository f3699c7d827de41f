"""Single-frame baseline: the pose from each box alone, with no temporal fusion.

For every box, a nonlinear least-squares fit (``scipy.optimize.least_squares``, trust-region
reflective) over the 6-D pose ``x = [p (3,), dtheta (3,)]`` with ``q = exp(dtheta) * q0`` minimises

    | box_residual(pi_K(points under (p, q)), z) / meas_std |^2      (5 box numbers)
  + | (R(q) up - R(q0) up) / upright_std |^2                          (classes with an ``up`` axis)
  + | dtheta / rotation_prior_std |^2                                 (weak prior, see below)

where ``pi_K`` projects the class's points with distortion and takes their minimum-area rectangle
(the same measurement model as the filter), and ``(p0, q0)`` is the single-box initialisation of
:func:`raptor.filter.init_pose_from_box` (depth from the known size, centre back-projected, class
rules such as upright). Five box numbers cannot determine six pose parameters, so the weak prior
on ``dtheta`` keeps the unobservable directions (e.g. rotation about a symmetry axis) at the
initialisation instead of letting them wander; the upright prior is the class rule ("upright",
as the issue allows for both trackers). No information from other frames is used.

The Jacobian is a forward difference evaluated for all six perturbations in one vectorised call
of the measurement model.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from raptor.baselines._common import BaselineResult, pose_table
from raptor.camera import Camera
from raptor.filter import init_pose_from_box
from raptor.geometry import (
    box_residual,
    matrix_from_quat,
    min_area_rect,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
    transform_points,
)
from raptor.io import BoxTable, Sequence
from raptor.objects import ObjectClass


@dataclass(frozen=True)
class SingleFrameConfig:
    """Settings of the single-frame estimator.

    Attributes:
        upright_std_rad: 1-sigma of the upright prior on the class's ``up`` axis (radians, as
            the length of the difference of unit vectors); ``inf`` disables it.
        rotation_prior_std_rad: 1-sigma of the weak prior that keeps the rotation near the
            initialisation along unobservable directions.
        min_depth_m: lower bound of the object's depth (keeps it in front of the camera).
        max_nfev: iteration limit of the solver.
        diff_step: forward-difference step (metres for position, radians for rotation).
    """

    upright_std_rad: float = 0.25
    rotation_prior_std_rad: float = 1.0
    min_depth_m: float = 0.05
    max_nfev: int = 50
    diff_step: float = 1e-5


@dataclass(frozen=True)
class SingleFrameEstimate:
    """The fitted pose of one box.

    Attributes:
        position: (3,) ``p_cam_obj`` metres.
        quat_xyzw: (4,) ``q_cam_obj``.
        cost: final value of half the sum of squared normalised residuals.
        nfev: number of residual evaluations.
        success: the solver's convergence flag.
    """

    position: np.ndarray
    quat_xyzw: np.ndarray
    cost: float
    nfev: int
    success: bool


def _meas_std(obj: ObjectClass) -> np.ndarray:
    return np.asarray(obj.noise.meas_std, dtype=np.float64)


def predicted_boxes(
    obj: ObjectClass, camera: Camera, p_cam_obj: np.ndarray, q_cam_obj: np.ndarray
) -> np.ndarray:
    """Measurement model ``pi_K``: ``(B, 3)``, ``(B, 4)`` poses -> ``(B, 5)`` min-area boxes."""
    pts_cam = transform_points(p_cam_obj, q_cam_obj, obj.points)  # (B, n, 3)
    return min_area_rect(camera.project(pts_cam))


def estimate_pose(
    obj: ObjectClass,
    camera: Camera,
    box: np.ndarray,
    config: SingleFrameConfig = SingleFrameConfig(),
) -> SingleFrameEstimate:
    """Fit the pose of ``obj`` to one angled box ``(5,)`` (see the module docstring)."""
    z = np.asarray(box, dtype=np.float64)
    p0, q0 = init_pose_from_box(obj, camera, z)
    p0 = np.asarray(p0, dtype=np.float64)
    q0 = quat_normalize(np.asarray(q0, dtype=np.float64))
    std = _meas_std(obj)
    up = obj.up_axis
    use_up = up is not None and np.isfinite(config.upright_std_rad)
    up_prior = matrix_from_quat(q0) @ up if up is not None else None
    p0[2] = max(p0[2], config.min_depth_m * 1.5)

    def residuals(X: np.ndarray) -> np.ndarray:
        """(B, 6) parameters -> (B, r) normalised residuals."""
        q = quat_multiply(quat_from_rotvec(X[:, 3:]), q0)
        r_box = box_residual(predicted_boxes(obj, camera, X[:, :3], q), z) / std
        parts = [r_box]
        if use_up:
            assert up is not None and up_prior is not None
            parts.append((matrix_from_quat(q) @ up - up_prior) / config.upright_std_rad)
        parts.append(X[:, 3:] / config.rotation_prior_std_rad)
        return np.concatenate(parts, axis=1)

    h = config.diff_step

    def fun(x: np.ndarray) -> np.ndarray:
        return residuals(x[None, :])[0]

    def jac(x: np.ndarray) -> np.ndarray:
        X = np.concatenate([x[None, :], x[None, :] + h * np.eye(6)], axis=0)
        R = residuals(X)
        return (R[1:] - R[0]).T / h

    lower = np.full(6, -np.inf)
    lower[2] = config.min_depth_m
    x0 = np.concatenate([p0, np.zeros(3)])
    sol = least_squares(
        fun, x0, jac=jac, bounds=(lower, np.full(6, np.inf)), method="trf",
        max_nfev=config.max_nfev, x_scale="jac",
    )
    q = quat_normalize(quat_multiply(quat_from_rotvec(sol.x[3:]), q0))
    return SingleFrameEstimate(
        position=np.array(sol.x[:3]), quat_xyzw=q, cost=float(sol.cost), nfev=int(sol.nfev),
        success=bool(sol.success),
    )


def track_single_frame(
    sequence: Sequence,
    boxes: BoxTable | None = None,
    config: SingleFrameConfig = SingleFrameConfig(),
) -> BaselineResult:
    """Run :func:`estimate_pose` on every box of ``sequence`` (or ``boxes``).

    Frames without a box of an object get no row (there is nothing to estimate from).
    """
    if boxes is None:
        boxes = sequence.boxes
    if boxes is None:
        return BaselineResult(pose_table([]), np.zeros(0))
    ts_of = dict(
        zip(sequence.frames.frame.tolist(), sequence.frames.timestamp.tolist(), strict=True)
    )
    order = np.lexsort((boxes.object_id, boxes.frame))
    rows = []
    times = np.zeros(len(order))
    for k, i in enumerate(order.tolist()):
        obj = sequence.classes[str(boxes.class_name[i])]
        t0 = time.perf_counter()
        est = estimate_pose(obj, sequence.camera, boxes.box[i], config)
        times[k] = time.perf_counter() - t0
        frame = int(boxes.frame[i])
        rows.append(
            (frame, float(ts_of.get(frame, boxes.timestamp[i])), int(boxes.object_id[i]),
             obj.name, obj.from_centre(est.position, est.quat_xyzw), est.quat_xyzw, "tracking")
        )
    return BaselineResult(pose_table(rows), times)
