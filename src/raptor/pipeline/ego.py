"""The camera's own motion (ego poses): camera poses ``T_world_cam`` from a TUM file.

A camera pose is passed around as ``cam = (R_world_cam (3, 3), p_world_cam (3,))``.
:func:`cam_now_from_cam_prev` gives the frame change a filter's state takes when the camera
moves, ``T_cam_now_cam_prev = inv(T_world_cam_now) T_world_cam_prev``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from raptor.errors import InputError
from raptor.geometry import matrix_from_quat, quat_normalize
from raptor.io import TumTrajectory, read_tum

#: A camera pose ``(R_world_cam (3, 3), p_world_cam (3,))``.
CameraPose = tuple[np.ndarray, np.ndarray]

#: The file ``--ego auto`` and :func:`resolve_ego_poses` look for in a sequence.
SEQUENCE_EGO_FILE = "camera_poses.txt"


def load_ego_trajectory(path: str | Path) -> TumTrajectory:
    """Camera poses ``T_world_cam`` from a TUM file, validated (increasing timestamps).

    Raises:
        InputError: the file has no poses, or its timestamps do not strictly increase.
    """
    traj = read_tum(path)
    if len(traj) < 1:
        raise InputError("the camera-pose file has no poses", Path(path))
    if len(traj) > 1 and not np.all(np.diff(traj.timestamp) > 0):
        raise InputError("camera-pose timestamps must strictly increase", Path(path))
    return traj


def camera_pose_at(traj: TumTrajectory, t: float) -> CameraPose:
    """``(R_world_cam (3, 3), p_world_cam (3,))`` of a TUM trajectory at time ``t`` (linear
    position, normalised-lerp rotation between the neighbouring poses; clamped at the ends)."""
    ts = np.asarray(traj.timestamp, dtype=np.float64)
    if len(ts) == 1 or t <= ts[0]:
        return matrix_from_quat(traj.quat_xyzw[0]), np.array(traj.position[0], dtype=float)
    if t >= ts[-1]:
        return matrix_from_quat(traj.quat_xyzw[-1]), np.array(traj.position[-1], dtype=float)
    i = int(np.searchsorted(ts, t, side="right")) - 1
    a = (t - ts[i]) / (ts[i + 1] - ts[i])
    p = (1.0 - a) * traj.position[i] + a * traj.position[i + 1]
    q0 = np.asarray(traj.quat_xyzw[i], dtype=float)
    q1 = np.asarray(traj.quat_xyzw[i + 1], dtype=float)
    if float(q0 @ q1) < 0.0:
        q1 = -q1
    return matrix_from_quat(quat_normalize((1.0 - a) * q0 + a * q1)), np.asarray(p, dtype=float)


def cam_now_from_cam_prev(cam_prev: CameraPose, cam_now: CameraPose
                          ) -> tuple[np.ndarray, np.ndarray]:
    """``(R_now_prev (3, 3), t_now_prev (3,))`` of ``T_cam_now_cam_prev``: a point ``x_prev``
    in the previous camera frame is ``R_now_prev @ x_prev + t_now_prev`` in the new one."""
    (R_prev, p_prev), (R_now, p_now) = cam_prev, cam_now
    return R_now.T @ R_prev, R_now.T @ (p_prev - p_now)


def sequence_ego_poses(root: str | Path) -> Path | None:
    """``root/camera_poses.txt`` when the sequence has one, else None."""
    p = Path(root) / SEQUENCE_EGO_FILE
    return p if p.is_file() else None


def resolve_ego_poses(spec: str | Path | None, root: str | Path | None) -> Path | None:
    """The camera-pose file that ``spec`` names: None (no ego poses), ``"auto"`` (the
    sequence's ``root/camera_poses.txt``) or a TUM file path.

    Raises:
        InputError: ``auto`` without a sequence or without its camera_poses.txt, or a path that
            does not exist.
    """
    if spec is None:
        return None
    if str(spec) == "auto":
        path = None if root is None else sequence_ego_poses(root)
        if path is None:
            where = Path(root) / SEQUENCE_EGO_FILE if root is not None else None
            raise InputError(f"--ego auto needs the sequence's {SEQUENCE_EGO_FILE}", where)
        return path
    path = Path(spec)
    if not path.is_file():
        raise InputError("--ego: no such camera-pose file", path)
    return path
