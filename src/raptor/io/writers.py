"""Writers of the sequence's CSV files: timestamps with nanosecond resolution (``%.9f`` without
trailing zeros), other floats with ``%.10g``; identical tables give byte-identical files."""

from __future__ import annotations

from collections.abc import Sequence as _Seq
from pathlib import Path

import numpy as np

from raptor.io.columns import (
    BOXES_COLUMNS,
    FRAMES_COLUMNS,
    GT_BOXES_COLUMNS,
    GT_COLUMNS,
    INIT_COLUMNS,
    POSE_STATUSES,
    POSE_STD_COLUMNS,
    POSES_COLUMNS,
    PathLike,
    PoseKind,
)
from raptor.io.formatting import float_cells, format_timestamp, int_cells, text_cells
from raptor.io.tables import BoxTable, FrameTable, GtBoxTable, PoseTable


def _write_csv(path: PathLike, header: _Seq[str], columns: _Seq[list[str]]) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    parts = [",".join(header)]
    if columns and columns[0]:
        parts.extend(",".join(r) for r in zip(*columns, strict=True))
    p.write_text("\n".join(parts) + "\n", encoding="utf-8", newline="")


def _require_finite(name: str, arr: np.ndarray, where: np.ndarray | None = None) -> None:
    bad = ~np.isfinite(arr)
    if arr.ndim > 1:
        bad = bad.any(axis=tuple(range(1, arr.ndim)))
    if where is not None:
        bad &= where
    if bad.any():
        raise ValueError(f"{name} has non-finite values (row {int(np.flatnonzero(bad)[0])})")


def write_frames(path: PathLike, frames: FrameTable) -> None:
    """Write frames.csv."""
    _require_finite("timestamp", frames.timestamp)
    _write_csv(path, FRAMES_COLUMNS,
               [int_cells(frames.frame), float_cells(frames.timestamp, format_timestamp)])


def write_boxes(path: PathLike, boxes: BoxTable) -> None:
    """Write boxes.csv (rows in table order)."""
    _require_finite("box", boxes.box)
    _require_finite("score", boxes.score)
    _require_finite("timestamp", boxes.timestamp)
    cols = [int_cells(boxes.frame), float_cells(boxes.timestamp, format_timestamp),
            int_cells(boxes.object_id), text_cells(boxes.class_name)]
    cols += [float_cells(boxes.box[:, k]) for k in range(5)]
    cols.append(float_cells(boxes.score))
    _write_csv(path, BOXES_COLUMNS, cols)


def write_poses(path: PathLike, poses: PoseTable, *, kind: PoseKind | None = None) -> None:
    """Write gt.csv (``kind="gt"``), init.csv (``"init"``) or poses.csv (``"poses"``).

    ``kind`` None means ``"poses"`` when the table has a status column, else ``"gt"``. poses.csv
    and init.csv get the std columns when the table has them (gt.csv never); ``lost`` rows get
    empty pose and std columns.
    """
    if kind is None:
        kind = "poses" if poses.status is not None else "gt"
    lost: np.ndarray | None = None
    if kind == "poses":
        if poses.status is None:
            raise ValueError("poses.csv needs a status column")
        bad = ~np.isin(poses.status, np.array(POSE_STATUSES))
        if bad.any():
            raise ValueError(f"unknown status {str(poses.status[np.flatnonzero(bad)[0]])!r}")
        lost = poses.status == "lost"
    valid = None if lost is None else ~lost
    _require_finite("position", poses.position, valid)
    _require_finite("quat_xyzw", poses.quat_xyzw, valid)
    pose_cols = [float_cells(poses.position[:, k], empty=lost) for k in range(3)]
    pose_cols += [float_cells(poses.quat_xyzw[:, k], empty=lost) for k in range(4)]
    head = [int_cells(poses.frame), float_cells(poses.timestamp, format_timestamp),
            int_cells(poses.object_id), text_cells(poses.class_name)]
    std_cols: list[list[str]] = []
    if kind != "gt" and poses.position_std is not None and poses.rotation_std is not None:
        std = np.concatenate([poses.position_std, poses.rotation_std], axis=1)
        _require_finite("std", std, valid)
        std_cols = [float_cells(std[:, k], empty=lost) for k in range(6)]
    std_header = POSE_STD_COLUMNS if std_cols else ()
    if kind == "init":
        _write_csv(path, (*INIT_COLUMNS, *std_header), [head[2], head[3], head[0], *pose_cols,
                                                        *std_cols])
        return
    _require_finite("timestamp", poses.timestamp)
    if kind == "gt":
        _write_csv(path, GT_COLUMNS, [*head, *pose_cols])
        return
    assert poses.status is not None
    cols = [*head, *pose_cols, text_cells(poses.status), *std_cols]
    _write_csv(path, (*POSES_COLUMNS, *std_header), cols)


def write_gt_boxes(path: PathLike, gt_boxes: GtBoxTable) -> None:
    """Write gt_boxes.csv."""
    for name in ("visible", "aabb", "box"):
        _require_finite(name, getattr(gt_boxes, name))
    pempty = np.isnan(gt_boxes.points_box).all(axis=1)
    _require_finite("points_box", gt_boxes.points_box, ~pempty)
    cols = [int_cells(gt_boxes.frame), int_cells(gt_boxes.object_id),
            text_cells(gt_boxes.class_name), float_cells(gt_boxes.visible)]
    cols += [float_cells(gt_boxes.aabb[:, k]) for k in range(4)]
    cols += [float_cells(gt_boxes.box[:, k]) for k in range(5)]
    cols += [float_cells(gt_boxes.points_box[:, k], empty=pempty) for k in range(5)]
    _write_csv(path, GT_BOXES_COLUMNS, cols)
