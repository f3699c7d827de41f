"""Noise-free synthetic scenes for the filter tests (built with raptor.geometry only)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from raptor.camera import Camera
from raptor.geometry import matrix_from_quat, min_area_rect, quat_from_matrix, transform_points
from raptor.objects import ObjectClass


@dataclass(frozen=True)
class Orbit:
    """Ground truth of a camera orbiting a static object: ``t (m,)``, ``p (m, 3)``, ``q (m, 4)``
    (T_cam_obj, xyzw) and the noise-free boxes ``(m, 5)``."""

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    boxes: np.ndarray


def camera() -> Camera:
    return Camera.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480, dist=[0.02, -0.01, 0, 0, 0])


def boxes_of(obj: ObjectClass, cam: Camera, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Min-area boxes ``(m, 5)`` of the object's points under poses ``p (m, 3)``, ``q (m, 4)``."""
    return min_area_rect(cam.project(transform_points(p, q, obj.points)))


def tabletop_orbit(
    obj: ObjectClass,
    cam: Camera,
    *,
    radius: float = 0.7,
    elevation: float = 0.5,
    rate: float = 0.5,
    fps: float = 30.0,
    duration: float = 12.0,
    yaw0: float = 0.3,
) -> Orbit:
    """Camera orbiting (at ``rate`` rad/s) and looking at an upright object at the world origin.

    World z is up; the object's up axis (its y for the tabletop classes) points along world z.
    """
    t = np.arange(0.0, duration, 1.0 / fps)
    up_w = np.array([0.0, 0.0, 1.0])
    # object frame: y -> world z, x -> world (cos yaw0, sin yaw0, 0)
    xo = np.array([np.cos(yaw0), np.sin(yaw0), 0.0])
    R_wo = np.stack([xo, up_w, np.cross(xo, up_w)], axis=1)
    phi = rate * t
    c = radius * np.stack(
        [
            np.cos(elevation) * np.cos(phi),
            np.cos(elevation) * np.sin(phi),
            np.full_like(phi, np.sin(elevation)),
        ],
        axis=1,
    )
    z = -c / np.linalg.norm(c, axis=1, keepdims=True)
    x = np.cross(z, up_w)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    R_wc = np.stack([x, y, z], axis=2)  # (m, 3, 3) columns
    R_co = np.einsum("mji,jk->mik", R_wc, R_wo)
    p = np.einsum("mji,mj->mi", R_wc, -c)
    q = quat_from_matrix(R_co)
    return Orbit(t=t, p=p, q=q, boxes=boxes_of(obj, cam, p, q))


def rotation_error_deg(
    q_est: np.ndarray, q_true: np.ndarray, axis: np.ndarray | None = None
) -> float:
    """Geodesic angle (deg), or the angle between the rotated symmetry axes given ``axis``."""
    Re, Rt = matrix_from_quat(q_est), matrix_from_quat(q_true)
    if axis is not None:
        c = float(np.clip((Re @ axis) @ (Rt @ axis), -1.0, 1.0))
    else:
        c = float(np.clip((np.trace(Re @ Rt.T) - 1.0) / 2.0, -1.0, 1.0))
    return float(np.degrees(np.arccos(c)))
