"""Initial pose and covariance of a track: from a single box, or from a given pose (init.csv).

From a single box ``[cx, cy, w, h, angle]``:

1. **Orientation, upright rule.** When the class has an ``up`` axis, the object's up axis is aligned
   with the camera's ``-y`` (camera level, object upright) and a body axis perpendicular to it with
   the camera's ``+x``; otherwise the object frame starts aligned with the camera frame.
2. **Centre.** The box centre is undistorted and back-projected: ``p = depth * [x_n, y_n, 1]``.
3. **Depth from size.** A first guess ``depth = f * size / box size`` (largest object extent over
   the largest box side) is refined by projecting the points: the box area scales as
   ``1 / depth^2``, so ``depth <- depth * sqrt(area_pred / area_meas)`` (three iterations).
4. **Roll from the box angle.** When both the measured and the predicted boxes are clearly
   elongated (sides differing by > 15 %), the object is turned about the viewing ray by the angle
   part of ``box_residual(z, z_pred)`` (within +-45 deg), then the depth is refined once more.

Initial covariances (error state ``[dp, dv, dtheta, dw]``, see docs/FILTER.md):

* from a box: along the viewing ray ``sigma = UKFConfig.box_init.depth_rel_std * depth`` (the
  single-box depth error scales with depth); across it
  ``sigma = depth * meas_std_c / f + 0.1 * max(size)`` (the box centre is not exactly the
  projection of the object's origin); rotation ``box_init.rot_std`` about every axis except the
  up axis (yaw, unobservable from one box), which gets ``box_init.yaw_std``; velocity and angular
  rate from the class noise.
* from a pose: ``init_pos_std`` and ``init_rot_std`` of the class, or the given overrides (the
  back-end passes init.csv's optional ``std_*`` columns: the uncertainty the source of the initial
  pose states), velocity and angular rate as above.
"""

from __future__ import annotations

import math

import numpy as np

from raptor.camera import Camera
from raptor.geometry import (
    box_residual,
    canonical_box,
    matrix_from_quat,
    quat_from_matrix,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
)
from raptor.objects import ObjectClass

from .measurement import predict_boxes

__all__ = [
    "box_init_covariance",
    "init_pose_from_box",
    "pose_init_covariance",
    "upright_quaternion",
]

FloatArray = np.ndarray


def upright_quaternion(obj: ObjectClass) -> FloatArray:
    """``q_cam_obj (4,)`` of the upright rule: up axis -> camera ``-y``, a perpendicular body axis
    -> camera ``+x``; identity when the class has no up axis."""
    up = obj.up_axis
    if up is None:
        return np.array([0.0, 0.0, 0.0, 1.0])
    up = np.asarray(up, dtype=np.float64)
    k = int(np.argmin(np.abs(up)))  # a body axis not parallel to up
    f = np.zeros(3)
    f[k] = 1.0
    f = f - (f @ up) * up
    f /= np.linalg.norm(f)
    t = np.cross(up, f)
    body = np.stack([up, f, t], axis=1)  # columns in the object frame
    cam_up, cam_f = np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    cam = np.stack([cam_up, cam_f, np.cross(cam_up, cam_f)], axis=1)
    R = cam @ body.T
    return quat_normalize(quat_from_matrix(R))


def _box_at(obj: ObjectClass, camera: Camera, p: FloatArray, q: FloatArray) -> FloatArray:
    X = np.zeros((1, 13))
    X[0, 0:3] = p
    X[0, 6:10] = q
    return predict_boxes(X, obj.points, camera)[0]


def _refine_depth(
    obj: ObjectClass,
    camera: Camera,
    ray: FloatArray,
    q: FloatArray,
    depth: float,
    area: float,
    iters: int,
) -> float:
    for _ in range(iters):
        zp = _box_at(obj, camera, depth * ray, q)
        a_pred = max(float(zp[2] * zp[3]), 1e-12)
        depth *= math.sqrt(a_pred / area)
    return depth


def init_pose_from_box(
    obj: ObjectClass, camera: Camera, box: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Pose ``(p_cam_obj (3,), q_cam_obj (4,) xyzw)`` explaining a single box (module docstring).

    Raises:
        ValueError: for a non-finite box or one with ``w <= 0`` or ``h <= 0``.
    """
    z = canonical_box(np.asarray(box, dtype=np.float64).reshape(5))
    if not np.all(np.isfinite(z)) or z[2] <= 0 or z[3] <= 0:
        raise ValueError(f"cannot initialise from box {np.asarray(box).tolist()}")
    xy = camera.normalized_from_pixels(z[0:2])
    ray = np.array([xy[0], xy[1], 1.0])
    q = upright_quaternion(obj)
    area = float(z[2] * z[3])
    depth = camera.fx * max(obj.size) / max(z[2], z[3])
    depth = _refine_depth(obj, camera, ray, q, depth, area, 3)
    zp = _box_at(obj, camera, depth * ray, q)
    elong_meas = abs(z[2] - z[3]) / max(z[2], z[3])
    elong_pred = abs(zp[2] - zp[3]) / max(zp[2], zp[3])
    if elong_meas > 0.15 and elong_pred > 0.15:
        roll = float(box_residual(z, zp)[4])
        axis = ray / np.linalg.norm(ray)
        q = quat_normalize(quat_multiply(quat_from_rotvec(roll * axis), q))
        depth = _refine_depth(obj, camera, ray, q, depth, area, 1)
    return depth * ray, q


def _velocity_blocks(obj: ObjectClass, P: FloatArray) -> None:
    P[3:6, 3:6] = np.eye(3) * obj.noise.init_vel_std**2
    P[9:12, 9:12] = np.eye(3) * obj.noise.init_angvel_std**2


def pose_init_covariance(
    obj: ObjectClass,
    pos_std: float | FloatArray | None = None,
    rot_std: float | FloatArray | None = None,
) -> FloatArray:
    """Initial ``P (12, 12)`` for a given pose: class ``init_pos_std`` / ``init_rot_std`` (or the
    overrides: a number, or ``(3,)`` per-axis std-devs as init.csv's ``std_*`` columns give them),
    ``init_vel_std`` and ``init_angvel_std``; diagonal."""
    P = np.zeros((12, 12))
    ps = np.broadcast_to(
        np.asarray(obj.noise.init_pos_std if pos_std is None else pos_std, dtype=np.float64), (3,)
    )
    rs = np.broadcast_to(
        np.asarray(obj.noise.init_rot_std if rot_std is None else rot_std, dtype=np.float64), (3,)
    )
    P[0:3, 0:3] = np.diag(np.maximum(ps, 1e-6) ** 2)
    P[6:9, 6:9] = np.diag(np.maximum(rs, 1e-6) ** 2)
    _velocity_blocks(obj, P)
    for k in (3, 4, 5, 9, 10, 11):
        P[k, k] = max(P[k, k], 1e-12)
    return P


def box_init_covariance(
    obj: ObjectClass,
    camera: Camera,
    p: FloatArray,
    q: FloatArray,
    *,
    depth_rel_std: float,
    rot_std: float,
    yaw_std: float,
    lateral_rel: float = 0.1,
) -> FloatArray:
    """Initial ``P (12, 12)`` of a single-box initialisation at ``(p, q)`` (module docstring)."""
    P = np.zeros((12, 12))
    depth = float(np.linalg.norm(p))
    ray = np.asarray(p, dtype=np.float64) / depth
    s_depth = depth_rel_std * float(p[2])
    s_lat = float(p[2]) * obj.noise.meas_std[0] / camera.fx + lateral_rel * max(obj.size)
    s_lat = max(s_lat, 1e-4)
    P[0:3, 0:3] = s_lat**2 * np.eye(3) + (s_depth**2 - s_lat**2) * np.outer(ray, ray)
    Pr = rot_std**2 * np.eye(3)
    up = obj.up_axis
    if up is not None:
        u = matrix_from_quat(q) @ np.asarray(up, dtype=np.float64)
        Pr = Pr + (yaw_std**2 - rot_std**2) * np.outer(u, u)
    else:
        Pr = yaw_std**2 * np.eye(3)
    P[6:9, 6:9] = Pr
    _velocity_blocks(obj, P)
    for k in (3, 4, 5, 9, 10, 11):
        P[k, k] = max(P[k, k], 1e-12)
    return 0.5 * (P + P.T)
