"""Readers of the sequence's CSV files (frames.csv, boxes.csv, gt.csv / init.csv / poses.csv,
gt_boxes.csv). Every reader validates what it reads and raises
:class:`~raptor.errors.InputError` naming the file, the 1-based line (header = line 1) and the
problem."""

from __future__ import annotations

from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from raptor.errors import InputError, num
from raptor.io._checks import (
    check_class_consistent,
    check_classes,
    check_frames,
    check_quats,
    check_timestamps,
    check_unique,
    class_names,
    first_true,
)
from raptor.io._csv import CsvFile, read_csv, require_columns
from raptor.io.columns import (
    BOXES_COLUMNS,
    FRAMES_COLUMNS,
    GT_BOXES_COLUMNS,
    GT_COLUMNS,
    INIT_COLUMNS,
    POSE_STATUSES,
    POSE_STD_COLUMNS,
    POSES_COLUMNS,
    POSITION_COLUMNS,
    QUATERNION_COLUMNS,
    PathLike,
    PoseKind,
)
from raptor.io.tables import BoxTable, FrameTable, GtBoxTable, PoseTable


def read_frames(path: PathLike) -> FrameTable:
    """Read frames.csv (``frame,timestamp``): frames must be 0, 1, 2, ... in order and
    timestamps finite and strictly increasing."""
    return read_frames_with_lines(path)[0]


def read_frames_with_lines(path: PathLike) -> tuple[FrameTable, np.ndarray]:
    """:func:`read_frames` and the 1-based file line of every row."""
    c = read_csv(path, FRAMES_COLUMNS, "frames.csv")
    if c.n == 0:
        raise InputError("no frames (the file has only a header)", c.path, c.header_line)
    frame = c.ints("frame")
    ts = c.floats("timestamp")
    i = first_true(frame != np.arange(c.n))
    if i is not None:
        raise c.fail(
            f"frame indices must be 0, 1, 2, ... in order: expected {i}, got {num(frame[i])}", i
        )
    d = np.diff(ts)
    j = first_true(~(d > 0))
    if j is not None:
        raise c.fail(
            f"timestamps must strictly increase: {num(ts[j + 1])} after {num(ts[j])} "
            f"(line {c.lines[j]})",
            j + 1,
        )
    return FrameTable(frame, ts), c.lines


def read_boxes(
    path: PathLike,
    *,
    frames: FrameTable | None = None,
    classes: Mapping[str, Any] | Collection[str] | None = None,
) -> BoxTable:
    """Read boxes.csv (``frame,timestamp,object_id,class,cx,cy,w,h,angle,score``).

    Checks: integers for frame/object_id, finite numbers, w > 0 and h > 0, score in [0, 1], at
    most one row per (frame, object_id), one class per object_id. With ``frames`` also that every
    frame is in frames.csv with a matching timestamp (the table then holds frames.csv's
    timestamps); with ``classes`` (names or a class dict) that every class is known.
    """
    c = read_csv(path, BOXES_COLUMNS, Path(path).name)
    frame = c.ints("frame")
    object_id = c.ints("object_id")
    class_name = c.text("class")
    ts = c.floats("timestamp")
    box = c.float_block(("cx", "cy", "w", "h", "angle"))
    score = c.floats("score")
    check_frames(c, frame, frames)
    for k, name in ((2, "w"), (3, "h")):
        i = first_true(box[:, k] <= 0)
        if i is not None:
            raise c.fail(f"box {name} must be > 0, got {num(box[i, k])}", i)
    i = first_true((score < 0) | (score > 1))
    if i is not None:
        raise c.fail(f"score must be in [0, 1], got {num(score[i])}", i)
    check_classes(c, class_name, class_names(classes))
    check_unique(c, (frame, object_id), "frame, object_id")
    check_class_consistent(c, object_id, class_name)
    ts = check_timestamps(c, frame, ts, frames)
    return BoxTable(frame, ts, object_id, class_name, box, score)


def _pose_kind(c: CsvFile) -> PoseKind:
    if c.has("status"):
        return "poses"
    if c.has("timestamp"):
        return "gt"
    return "init"


def read_poses(
    path: PathLike,
    *,
    kind: PoseKind | None = None,
    frames: FrameTable | None = None,
    classes: Mapping[str, Any] | Collection[str] | None = None,
) -> PoseTable:
    """Read gt.csv, init.csv or poses.csv into a :class:`PoseTable`.

    Args:
        path: The CSV file.
        kind: ``"gt"`` (gt.csv columns), ``"init"`` (init.csv: no timestamp, one row per object)
            or ``"poses"`` (tracking output with ``status`` and optional std columns). None picks
            it from the header (``status`` -> poses, ``timestamp`` -> gt, else init).
        frames: When given, frames must be in it and timestamps match it (init.csv's timestamps
            are taken from it; without it they are NaN).
        classes: When given (names or a class dict), every class must be one of them.

    Quaternions whose norm is within 1e-3 of 1 are renormalised, others rejected. In poses.csv a
    ``lost`` row must have empty pose (and std) columns, read as NaN.
    """
    return read_poses_with_lines(path, kind, frames, classes)[0]


def read_poses_with_lines(
    path: PathLike,
    kind: PoseKind | None,
    frames: FrameTable | None,
    classes: Mapping[str, Any] | Collection[str] | None,
) -> tuple[PoseTable, np.ndarray]:
    """:func:`read_poses` and the 1-based file line of every row."""
    p = Path(path)
    c = read_csv(p, (), p.name)
    if kind is None:
        kind = _pose_kind(c)
    required = {"gt": GT_COLUMNS, "init": INIT_COLUMNS, "poses": POSES_COLUMNS}[kind]
    require_columns(p, p.name, c.header, c.header_line, required)
    frame = c.ints("frame")
    object_id = c.ints("object_id")
    class_name = c.text("class")
    status: np.ndarray | None = None
    lost: np.ndarray | None = None
    if kind == "poses":
        status = c.text("status")
        i = first_true(~np.isin(status, np.array(POSE_STATUSES)))
        if i is not None:
            raise c.fail(
                f"status must be one of {', '.join(POSE_STATUSES)}, got '{status[i]}'", i
            )
        lost = status == "lost"
    ts = c.floats("timestamp") if kind != "init" else np.full(c.n, np.nan)
    names = (*POSITION_COLUMNS, *QUATERNION_COLUMNS)
    if lost is not None and lost.any():
        cols = [c.strings(n) for n in names]
        for i in np.flatnonzero(lost).tolist():
            if any(col[i].strip().lower() not in ("", "nan") for col in cols):
                raise c.fail("a 'lost' row must have empty pose columns (tx..qw)", i)
    pose = c.float_block(names, allow_empty=lost)
    position, quat = pose[:, :3], pose[:, 3:]
    quat = check_quats(c, quat, None if lost is None else ~lost)
    position_std = rotation_std = None
    present = [n for n in POSE_STD_COLUMNS if c.has(n)]
    if kind in ("poses", "init") and present:
        if len(present) != len(POSE_STD_COLUMNS):
            missing = [n for n in POSE_STD_COLUMNS if not c.has(n)]
            raise InputError(
                f"std columns incomplete, missing {', '.join(missing)}",
                p,
                c.header_line,
            )
        std = c.float_block(POSE_STD_COLUMNS, allow_empty=lost)
        i = first_true(np.any(std < 0, axis=1))
        if i is not None:
            raise c.fail("std columns must be >= 0", i)
        position_std, rotation_std = std[:, :3], std[:, 3:]
    check_frames(c, frame, frames)
    check_classes(c, class_name, class_names(classes))
    if kind == "init":
        check_unique(c, (object_id,), "object_id")
        if frames is not None:
            ts = frames.timestamp[frame]
    else:
        check_unique(c, (frame, object_id), "frame, object_id")
        ts = check_timestamps(c, frame, ts, frames)
    check_class_consistent(c, object_id, class_name)
    table = PoseTable(frame, ts, object_id, class_name, position, quat, status,
                      position_std, rotation_std)
    return table, c.lines


def read_gt_boxes(
    path: PathLike,
    *,
    frames: FrameTable | None = None,
    classes: Mapping[str, Any] | Collection[str] | None = None,
) -> GtBoxTable:
    """Read gt_boxes.csv (``frame,object_id,class,visible,x0,y0,x1,y1,cx,cy,w,h,angle,pcx,pcy,
    pw,ph,pangle``). Checks finite numbers, visible in [0, 1], x0 <= x1, y0 <= y1, sides >= 0,
    one row per (frame, object_id), and (when given) frames and classes. The five points-box
    columns may all be empty (a point behind the camera): read as NaN."""
    c = read_csv(path, GT_BOXES_COLUMNS, Path(path).name)
    frame = c.ints("frame")
    object_id = c.ints("object_id")
    class_name = c.text("class")
    visible = c.floats("visible")
    aabb = c.float_block(("x0", "y0", "x1", "y1"))
    box = c.float_block(("cx", "cy", "w", "h", "angle"))
    pnames = ("pcx", "pcy", "pw", "ph", "pangle")
    pempty = np.ones(c.n, dtype=bool)
    for n in pnames:
        pempty &= np.char.str_len(np.char.strip(np.array(c.strings(n), dtype=np.str_))) == 0
    pbox = c.float_block(pnames, allow_empty=pempty)
    check_frames(c, frame, frames)
    i = first_true((visible < 0) | (visible > 1))
    if i is not None:
        raise c.fail(f"visible must be in [0, 1], got {num(visible[i])}", i)
    i = first_true((aabb[:, 2] < aabb[:, 0]) | (aabb[:, 3] < aabb[:, 1]))
    if i is not None:
        raise c.fail("axis-aligned box needs x0 <= x1 and y0 <= y1", i)
    for arr, cols in ((box, ("w", "h")), (pbox, ("pw", "ph"))):
        for k, name in zip((2, 3), cols, strict=True):
            i = first_true(arr[:, k] < 0)
            if i is not None:
                raise c.fail(f"{name} must be >= 0, got {num(arr[i, k])}", i)
    check_classes(c, class_name, class_names(classes))
    check_unique(c, (frame, object_id), "frame, object_id")
    check_class_consistent(c, object_id, class_name)
    return GtBoxTable(frame, object_id, class_name, visible, aabb, box, pbox)
