"""Sequence directory reader/writer with validation, and the typed tables it produces.

A sequence is a directory (see docs/FORMAT.md for the full contract)::

    SEQ/camera.yaml  objects.yaml  frames.csv  [images/]  [boxes.csv]  [init.csv]  [gt.csv]
        [gt_boxes.csv]

Tables are frozen dataclasses of numpy columns, one entry per CSV row, in file order:

* :class:`FrameTable`  - frames.csv (``frame (m,)``, ``timestamp (m,)``)
* :class:`BoxTable`    - boxes.csv (angled-box measurements ``box (m, 5)``)
* :class:`PoseTable`   - gt.csv, init.csv and poses.csv (``position (m, 3)``, ``quat_xyzw (m, 4)``)
* :class:`GtBoxTable`  - gt_boxes.csv (rendered ground-truth boxes)
* :class:`TumTrajectory` - TUM trajectory files (``timestamp tx ty tz qx qy qz qw``)

Every reader validates what it reads and raises :class:`raptor.errors.InputError` naming the file,
the 1-based line (header = line 1) and the problem. Writers produce byte-identical files for
identical input: timestamps are written with nanosecond resolution (``%.9f`` without trailing
zeros) and other floats with ``%.10g`` (relative round-trip error below 1e-9).

Modules: :mod:`~raptor.io.columns` (column names, statuses, tolerances), :mod:`~raptor.io.tables`
(the tables), :mod:`~raptor.io.readers` and :mod:`~raptor.io.writers` (one CSV file each),
:mod:`~raptor.io.tum` (TUM trajectories), :mod:`~raptor.io.sequence` (a whole directory) and
:mod:`~raptor.io.formatting` (number and field formatting); every public name is importable from
``raptor.io``.
"""

from raptor.io.columns import (
    BOXES_COLUMNS,
    FRAMES_COLUMNS,
    GT_BOXES_COLUMNS,
    GT_COLUMNS,
    INIT_COLUMNS,
    POSE_STATUSES,
    POSE_STD_COLUMNS,
    POSES_COLUMNS,
    QUAT_NORM_TOL,
    TIMESTAMP_TOL,
    PathLike,
    PoseKind,
)
from raptor.io.formatting import format_float, format_timestamp, quote_field
from raptor.io.init_boxes import (
    INIT_BOX_COLUMNS,
    InitBox,
    box_from_corners,
    init_boxes_from_option,
    parse_init_box,
    read_init_boxes,
    resolve_init_boxes,
)
from raptor.io.readers import read_boxes, read_frames, read_gt_boxes, read_poses
from raptor.io.sequence import IMAGE_EXTENSIONS, Sequence, load_sequence, write_sequence
from raptor.io.tables import BoxTable, FrameTable, GtBoxTable, PoseTable
from raptor.io.tum import TumTrajectory, read_tum, write_tum
from raptor.io.writers import write_boxes, write_frames, write_gt_boxes, write_poses

__all__ = [
    "BOXES_COLUMNS",
    "FRAMES_COLUMNS",
    "GT_BOXES_COLUMNS",
    "GT_COLUMNS",
    "IMAGE_EXTENSIONS",
    "INIT_BOX_COLUMNS",
    "INIT_COLUMNS",
    "POSES_COLUMNS",
    "POSE_STATUSES",
    "POSE_STD_COLUMNS",
    "QUAT_NORM_TOL",
    "TIMESTAMP_TOL",
    "BoxTable",
    "FrameTable",
    "GtBoxTable",
    "InitBox",
    "PathLike",
    "PoseKind",
    "PoseTable",
    "Sequence",
    "TumTrajectory",
    "box_from_corners",
    "format_float",
    "format_timestamp",
    "init_boxes_from_option",
    "load_sequence",
    "parse_init_box",
    "quote_field",
    "read_boxes",
    "read_frames",
    "read_gt_boxes",
    "read_init_boxes",
    "read_poses",
    "read_tum",
    "resolve_init_boxes",
    "write_boxes",
    "write_frames",
    "write_gt_boxes",
    "write_poses",
    "write_sequence",
    "write_tum",
]
