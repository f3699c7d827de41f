"""The sequence format's column names, status values and tolerances (docs/FORMAT.md)."""

from __future__ import annotations

import os
from typing import Literal

#: A path argument: a string or an ``os.PathLike``.
PathLike = str | os.PathLike[str]
#: Which pose file a :class:`~raptor.io.PoseTable` is read from or written as.
PoseKind = Literal["gt", "init", "poses"]

#: Required columns of each CSV file, in the order writers write them.
FRAMES_COLUMNS: tuple[str, ...] = ("frame", "timestamp")
BOXES_COLUMNS: tuple[str, ...] = (
    "frame", "timestamp", "object_id", "class", "cx", "cy", "w", "h", "angle", "score",
)
INIT_COLUMNS: tuple[str, ...] = (
    "object_id", "class", "frame", "tx", "ty", "tz", "qx", "qy", "qz", "qw",
)
GT_COLUMNS: tuple[str, ...] = (
    "frame", "timestamp", "object_id", "class", "tx", "ty", "tz", "qx", "qy", "qz", "qw",
)
POSES_COLUMNS: tuple[str, ...] = (*GT_COLUMNS, "status")
#: Optional extra columns of poses.csv written by raptor (1-sigma, metres and radians; the
#: rotation part is the rotation-vector perturbation of the UKF).
POSE_STD_COLUMNS: tuple[str, ...] = ("std_tx", "std_ty", "std_tz", "std_rx", "std_ry", "std_rz")
GT_BOXES_COLUMNS: tuple[str, ...] = (
    "frame", "object_id", "class", "visible", "x0", "y0", "x1", "y1",
    "cx", "cy", "w", "h", "angle", "pcx", "pcy", "pw", "ph", "pangle",
)
#: Values of poses.csv's ``status`` column.
POSE_STATUSES: tuple[str, ...] = ("tracking", "predicted", "lost")

#: Largest allowed deviation of a quaternion's norm from 1; within it readers renormalise.
QUAT_NORM_TOL = 1e-3
#: Largest allowed difference (s) between a row's timestamp and frames.csv's for that frame.
TIMESTAMP_TOL = 1e-6
#: Below this deviation of a quaternion's norm from 1 readers leave it as read (keeps a write and
#: a read idempotent).
QUAT_RENORM_EPS = 1e-9

#: Pose columns of the CSV files: position, then quaternion (scalar last).
POSITION_COLUMNS: tuple[str, ...] = ("tx", "ty", "tz")
QUATERNION_COLUMNS: tuple[str, ...] = ("qx", "qy", "qz", "qw")
