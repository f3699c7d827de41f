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
"""

from __future__ import annotations

import csv
import dataclasses
import io as _stdio
import itertools
import math
import os
import warnings
from collections.abc import Callable, Collection, Iterable, Mapping
from collections.abc import Sequence as _Seq
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Literal, Self, TypeVar, cast

import numpy as np

from raptor.camera import Camera, load_camera, save_camera
from raptor.errors import InputError
from raptor.objects import ObjectClass, load_objects, save_objects

PathLike = str | os.PathLike[str]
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
_QUAT_RENORM_EPS = 1e-9  # below this the quaternion is left as read (keeps write/read idempotent)

_POS = ("tx", "ty", "tz")
_QUAT = ("qx", "qy", "qz", "qw")
_EMPTY_I = np.zeros(0, dtype=np.int64)
_EMPTY_F = np.zeros(0, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------

def _col(x: Any, dtype: Any, name: str, shape_tail: tuple[int, ...] = ()) -> np.ndarray:
    arr = np.asarray(x, dtype=dtype)
    if arr.ndim == 1 and arr.shape[0] == 0 and shape_tail:
        arr = arr.reshape((0, *shape_tail))
    if arr.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape (m, {', '.join(map(str, shape_tail))})"
                         if shape_tail else f"{name} must be one-dimensional")
    return arr


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


T = TypeVar("T", bound="_RowTable")


class _RowTable:
    """Shared behaviour of the per-row tables (all array fields are row-aligned)."""

    frame: np.ndarray
    object_id: np.ndarray

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def _check_lengths(self) -> None:
        m = len(self)
        for f in dataclasses.fields(cast(Any, self)):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray) and v.shape[0] != m:
                raise ValueError(f"column {f.name} has {v.shape[0]} rows, expected {m}")

    def take(self, index: np.ndarray | slice) -> Self:
        """The rows selected by ``index`` (boolean mask, integer indices or slice)."""
        kw: dict[str, Any] = {}
        for f in dataclasses.fields(cast(Any, self)):
            v = getattr(self, f.name)
            kw[f.name] = v[index] if isinstance(v, np.ndarray) else v
        return cast(Self, dataclasses.replace(cast(Any, self), **kw))

    @cached_property
    def _frame_order(self) -> tuple[np.ndarray, np.ndarray]:
        order = np.argsort(self.frame, kind="stable")
        return order, self.frame[order]

    def rows_at(self, frame: int) -> Self:
        """The rows of frame ``frame``, in file order (O(log m) after the first call)."""
        order, sorted_frames = self._frame_order
        lo = int(np.searchsorted(sorted_frames, frame, side="left"))
        hi = int(np.searchsorted(sorted_frames, frame, side="right"))
        return self.take(np.sort(order[lo:hi]))

    def for_object(self, object_id: int) -> Self:
        """The rows of one object, in file order."""
        return self.take(self.object_id == object_id)

    def object_ids(self) -> np.ndarray:
        """Sorted distinct object ids, ``(k,) int64``."""
        return np.unique(self.object_id)

    def frames_present(self) -> np.ndarray:
        """Sorted distinct frame indices that have at least one row, ``(k,) int64``."""
        return np.unique(self.frame)

    @classmethod
    def concat(cls, tables: _Seq[Self]) -> Self:
        """Rows of ``tables`` one after the other. Optional columns (None) must be None in all
        tables or in none."""
        if not tables:
            raise ValueError("concat needs at least one table")
        kw: dict[str, Any] = {}
        for f in dataclasses.fields(cast(Any, tables[0])):
            vals = [getattr(t, f.name) for t in tables]
            if all(v is None for v in vals):
                kw[f.name] = None
            elif any(v is None for v in vals):
                raise ValueError(f"cannot concat tables where only some have {f.name}")
            else:
                kw[f.name] = np.concatenate(vals, axis=0)
        return cls(**kw)


@dataclass(frozen=True, eq=False)
class FrameTable:
    """frames.csv: ``frame (m,) int64`` = 0, 1, 2, ... and ``timestamp (m,) float64`` seconds,
    strictly increasing."""

    frame: np.ndarray
    timestamp: np.ndarray

    def __post_init__(self) -> None:
        _set(self, "frame", _col(self.frame, np.int64, "frame"))
        _set(self, "timestamp", _col(self.timestamp, np.float64, "timestamp"))
        if self.frame.shape != self.timestamp.shape:
            raise ValueError("frame and timestamp must have the same length")

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    @classmethod
    def from_timestamps(cls, timestamp: np.ndarray | _Seq[float]) -> FrameTable:
        """Frames 0, 1, ..., m-1 at the given ``timestamp (m,)`` seconds."""
        ts = np.asarray(timestamp, dtype=np.float64)
        return cls(np.arange(ts.shape[0], dtype=np.int64), ts)

    @classmethod
    def uniform(cls, n_frames: int, fps: float, t0: float = 0.0) -> FrameTable:
        """``n_frames`` frames at a constant rate ``fps`` starting at ``t0`` seconds."""
        return cls.from_timestamps(t0 + np.arange(n_frames, dtype=np.float64) / fps)

    def timestamp_of(self, frame: np.ndarray | int) -> np.ndarray:
        """Timestamps of frame indices ``frame (...)`` (which must exist)."""
        f = np.asarray(frame, dtype=np.int64)
        if f.size and (f.min() < 0 or f.max() >= len(self)):
            raise IndexError("frame index not in the frame table")
        return self.timestamp[f]


@dataclass(frozen=True, eq=False)
class BoxTable(_RowTable):
    """boxes.csv: angled-box measurements, one row per (frame, object_id).

    Columns: ``frame (m,) int64``, ``timestamp (m,) float64`` s, ``object_id (m,) int64``,
    ``class_name (m,) str``, ``box (m, 5)`` = [cx, cy, w, h, angle] (px, px, px, px, rad; angle
    from +u toward +v), ``score (m,)`` in [0, 1].
    """

    frame: np.ndarray
    timestamp: np.ndarray
    object_id: np.ndarray
    class_name: np.ndarray
    box: np.ndarray
    score: np.ndarray

    def __post_init__(self) -> None:
        _set(self, "frame", _col(self.frame, np.int64, "frame"))
        _set(self, "timestamp", _col(self.timestamp, np.float64, "timestamp"))
        _set(self, "object_id", _col(self.object_id, np.int64, "object_id"))
        _set(self, "class_name", _col(self.class_name, np.str_, "class_name"))
        _set(self, "box", _col(self.box, np.float64, "box", (5,)))
        _set(self, "score", _col(self.score, np.float64, "score"))
        self._check_lengths()

    @classmethod
    def empty(cls) -> BoxTable:
        return cls(_EMPTY_I, _EMPTY_F, _EMPTY_I, np.zeros(0, np.str_), np.zeros((0, 5)), _EMPTY_F)

    @classmethod
    def from_rows(cls, rows: Iterable[_Seq[Any]]) -> BoxTable:
        """From rows laid out like boxes.csv:
        ``(frame, timestamp, object_id, class, cx, cy, w, h, angle, score)``."""
        rows = list(rows)
        if not rows:
            return cls.empty()
        if any(len(r) != 10 for r in rows):
            raise ValueError("a box row has 10 values: frame,timestamp,object_id,class,cx..score")
        c = list(zip(*rows, strict=True))
        return cls(
            np.array(c[0], dtype=np.int64), np.array(c[1], dtype=np.float64),
            np.array(c[2], dtype=np.int64), np.array(c[3], dtype=np.str_),
            np.array(c[4:9], dtype=np.float64).T, np.array(c[9], dtype=np.float64),
        )


@dataclass(frozen=True, eq=False)
class PoseTable(_RowTable):
    """gt.csv, init.csv or poses.csv: poses T_cam_obj, one row per (frame, object_id).

    Columns: ``frame``, ``timestamp`` (s; NaN for init.csv read without a frame table),
    ``object_id``, ``class_name``, ``position (m, 3)`` = p_cam_obj metres, ``quat_xyzw (m, 4)``
    = q_cam_obj (unit, scalar last), ``status (m,) str`` (poses.csv only, else None; one of
    :data:`POSE_STATUSES`), ``position_std (m, 3)`` / ``rotation_std (m, 3)`` (optional 1-sigma,
    m and rad: poses.csv's estimate uncertainty, init.csv's stated uncertainty of the initial
    pose). Rows with status ``lost`` have NaN position, quaternion and std.
    """

    frame: np.ndarray
    timestamp: np.ndarray
    object_id: np.ndarray
    class_name: np.ndarray
    position: np.ndarray
    quat_xyzw: np.ndarray
    status: np.ndarray | None = None
    position_std: np.ndarray | None = None
    rotation_std: np.ndarray | None = None

    def __post_init__(self) -> None:
        _set(self, "frame", _col(self.frame, np.int64, "frame"))
        _set(self, "timestamp", _col(self.timestamp, np.float64, "timestamp"))
        _set(self, "object_id", _col(self.object_id, np.int64, "object_id"))
        _set(self, "class_name", _col(self.class_name, np.str_, "class_name"))
        _set(self, "position", _col(self.position, np.float64, "position", (3,)))
        _set(self, "quat_xyzw", _col(self.quat_xyzw, np.float64, "quat_xyzw", (4,)))
        if self.status is not None:
            _set(self, "status", _col(self.status, np.str_, "status"))
        if (self.position_std is None) != (self.rotation_std is None):
            raise ValueError("give both position_std and rotation_std, or neither")
        if self.position_std is not None:
            _set(self, "position_std", _col(self.position_std, np.float64, "position_std", (3,)))
            _set(self, "rotation_std", _col(self.rotation_std, np.float64, "rotation_std", (3,)))
        self._check_lengths()

    @property
    def has_pose(self) -> np.ndarray:
        """``(m,) bool``: rows that carry an estimate (finite position and quaternion)."""
        return cast(
            np.ndarray,
            np.isfinite(self.position).all(axis=1) & np.isfinite(self.quat_xyzw).all(axis=1),
        )

    @classmethod
    def empty(cls, *, with_status: bool = False, with_std: bool = False) -> PoseTable:
        s = np.zeros(0, np.str_) if with_status else None
        std = np.zeros((0, 3)) if with_std else None
        return cls(_EMPTY_I, _EMPTY_F, _EMPTY_I, np.zeros(0, np.str_), np.zeros((0, 3)),
                   np.zeros((0, 4)), s, std, None if std is None else std.copy())

    @classmethod
    def from_rows(cls, rows: Iterable[_Seq[Any]]) -> PoseTable:
        """From rows laid out like the CSV files:

        * 11 values ``(frame, timestamp, object_id, class, tx, ty, tz, qx, qy, qz, qw)`` (gt);
        * 12 values: the same plus ``status`` (poses.csv);
        * 18 values: plus status and ``std_tx, std_ty, std_tz, std_rx, std_ry, std_rz``.

        All rows must have the same length. Use NaN pose values on ``lost`` rows.
        """
        rows = list(rows)
        if not rows:
            return cls.empty()
        n = len(rows[0])
        if n not in (11, 12, 18) or any(len(r) != n for r in rows):
            raise ValueError("pose rows must all have 11, 12 or 18 values")
        c = list(zip(*rows, strict=True))
        status = np.array(c[11], dtype=np.str_) if n >= 12 else None
        pstd = np.array(c[12:15], dtype=np.float64).T if n == 18 else None
        rstd = np.array(c[15:18], dtype=np.float64).T if n == 18 else None
        return cls(
            np.array(c[0], dtype=np.int64), np.array(c[1], dtype=np.float64),
            np.array(c[2], dtype=np.int64), np.array(c[3], dtype=np.str_),
            np.array(c[4:7], dtype=np.float64).T, np.array(c[7:11], dtype=np.float64).T,
            status, pstd, rstd,
        )


@dataclass(frozen=True, eq=False)
class GtBoxTable(_RowTable):
    """gt_boxes.csv (written by the renderer): per (frame, object_id) where the object is at
    least partly visible.

    Columns: ``frame``, ``object_id``, ``class_name``, ``visible (m,)`` unoccluded in-image share
    of the silhouette in [0, 1], ``aabb (m, 4)`` = [x0, y0, x1, y1] inclusive px of the visible
    silhouette, ``box (m, 5)`` min-area angled box of the visible silhouette, ``points_box (m, 5)``
    min-area angled box of the class's projected 3D points (columns pcx..pangle; NaN where the
    file leaves them empty because a point is behind the camera).
    """

    frame: np.ndarray
    object_id: np.ndarray
    class_name: np.ndarray
    visible: np.ndarray
    aabb: np.ndarray
    box: np.ndarray
    points_box: np.ndarray

    def __post_init__(self) -> None:
        _set(self, "frame", _col(self.frame, np.int64, "frame"))
        _set(self, "object_id", _col(self.object_id, np.int64, "object_id"))
        _set(self, "class_name", _col(self.class_name, np.str_, "class_name"))
        _set(self, "visible", _col(self.visible, np.float64, "visible"))
        _set(self, "aabb", _col(self.aabb, np.float64, "aabb", (4,)))
        _set(self, "box", _col(self.box, np.float64, "box", (5,)))
        _set(self, "points_box", _col(self.points_box, np.float64, "points_box", (5,)))
        self._check_lengths()

    @classmethod
    def empty(cls) -> GtBoxTable:
        return cls(_EMPTY_I, _EMPTY_I, np.zeros(0, np.str_), _EMPTY_F, np.zeros((0, 4)),
                   np.zeros((0, 5)), np.zeros((0, 5)))

    @classmethod
    def from_rows(cls, rows: Iterable[_Seq[Any]]) -> GtBoxTable:
        """From rows laid out like gt_boxes.csv (18 values:
        ``frame, object_id, class, visible, x0, y0, x1, y1, cx, cy, w, h, angle, pcx, pcy, pw,
        ph, pangle``)."""
        rows = list(rows)
        if not rows:
            return cls.empty()
        if any(len(r) != 18 for r in rows):
            raise ValueError("a gt_boxes row has 18 values")
        c = list(zip(*rows, strict=True))
        return cls(
            np.array(c[0], dtype=np.int64), np.array(c[1], dtype=np.int64),
            np.array(c[2], dtype=np.str_), np.array(c[3], dtype=np.float64),
            np.array(c[4:8], dtype=np.float64).T, np.array(c[8:13], dtype=np.float64).T,
            np.array(c[13:18], dtype=np.float64).T,
        )


@dataclass(frozen=True, eq=False)
class TumTrajectory:
    """A TUM trajectory: ``timestamp (m,)`` s, ``position (m, 3)``, ``quat_xyzw (m, 4)``."""

    timestamp: np.ndarray
    position: np.ndarray
    quat_xyzw: np.ndarray

    def __len__(self) -> int:
        return int(self.timestamp.shape[0])


@dataclass(frozen=True, eq=False)
class Sequence:
    """A loaded, validated sequence directory.

    ``image_paths[frame]`` is the image of each frame when the sequence has ``images/``, else None.
    """

    root: Path
    camera: Camera
    classes: dict[str, ObjectClass]
    frames: FrameTable
    boxes: BoxTable | None
    init: PoseTable | None
    gt: PoseTable | None
    image_paths: list[Path] | None
    gt_boxes: GtBoxTable | None = None

    @property
    def n_frames(self) -> int:
        return len(self.frames)


# --------------------------------------------------------------------------------------------
# CSV reading core
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _Csv:
    """A parsed CSV file: header, string columns and the 1-based line of each data row."""

    path: Path
    what: str
    header: list[str]
    header_line: int
    index: dict[str, int]
    columns: list[list[str]]
    lines: np.ndarray

    @property
    def n(self) -> int:
        return int(self.lines.shape[0])

    def fail(self, problem: str, row: int | None = None) -> InputError:
        line = int(self.lines[row]) if row is not None else None
        return InputError(problem, self.path, line)

    def has(self, name: str) -> bool:
        return name in self.index

    def strings(self, name: str) -> list[str]:
        return self.columns[self.index[name]] if self.n else []

    def text(self, name: str) -> np.ndarray:
        """A non-empty text column (e.g. class), stripped."""
        vals = [s.strip() for s in self.strings(name)]
        for i, s in enumerate(vals):
            if not s:
                raise self.fail(f"empty value in column '{name}'", i)
        return np.array(vals, dtype=np.str_) if vals else np.zeros(0, np.str_)

    def ints(self, name: str) -> np.ndarray:
        strs = self.strings(name)
        try:
            return np.array(strs, dtype=np.int64) if strs else _EMPTY_I.copy()
        except (ValueError, OverflowError):
            for i, s in enumerate(strs):
                try:
                    v = int(s)
                    if abs(v) >= 2**63:
                        raise OverflowError
                except (ValueError, OverflowError):
                    raise self.fail(f"column '{name}' must be an integer, got {s!r}", i) from None
            raise AssertionError("unreachable") from None

    def floats(self, name: str, allow_empty: np.ndarray | None = None) -> np.ndarray:
        """A finite float column. Where ``allow_empty`` (m,) bool is True an empty field or
        ``nan`` is accepted and read as NaN."""
        strs = self.strings(name)
        if allow_empty is not None and allow_empty.any():
            edited = list(strs)
            for i in np.flatnonzero(allow_empty).tolist():
                if not edited[i].strip():
                    edited[i] = "nan"
            strs = edited
        try:
            arr = np.array(strs, dtype=np.float64) if strs else _EMPTY_F.copy()
        except ValueError:
            for i, s in enumerate(strs):
                try:
                    float(s)
                except ValueError:
                    if not s.strip():
                        raise self.fail(f"empty value in column '{name}'", i) from None
                    raise self.fail(f"column '{name}' must be a number, got {s!r}", i) from None
            raise AssertionError("unreachable") from None
        bad = ~np.isfinite(arr)
        if allow_empty is not None:
            bad &= ~(allow_empty & np.isnan(arr))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise self.fail(f"non-finite value {strs[i].strip()!r} in column '{name}'", i)
        return arr

    def float_block(self, names: _Seq[str], allow_empty: np.ndarray | None = None) -> np.ndarray:
        if not self.n:
            return np.zeros((0, len(names)))
        return np.stack([self.floats(n, allow_empty) for n in names], axis=1)


def _quote(s: str) -> str:
    if any(c in s for c in ',"\n\r') or s != s.strip():
        return '"' + s.replace('"', '""') + '"'
    return s


def _read_csv(path: PathLike, required: _Seq[str], what: str) -> _Csv:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} not found" if not p.exists() else f"{what} is not a file", p)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text ({exc.reason})", p) from exc
    except OSError as exc:
        raise InputError(f"cannot read {what}: {exc.strerror or exc}", p) from exc
    rows: list[list[str]]
    lines: list[int]
    if '"' not in text and "\r" not in text:
        # fast path: one record per physical line, fields split on commas
        all_rows = [ln.split(",") for ln in text.split("\n")]
        keep = [i for i, r in enumerate(all_rows) if len(r) > 1 or r[0].strip()]
        rows = [all_rows[i] for i in keep]
        lines = [i + 1 for i in keep]
    else:
        reader = csv.reader(_stdio.StringIO(text, newline=""), strict=True)
        rows, lines = [], []
        try:
            for row in reader:
                if not row or (len(row) == 1 and not row[0].strip()):
                    continue  # blank line
                rows.append(row)
                lines.append(reader.line_num)
        except csv.Error as exc:
            raise InputError(f"malformed CSV ({exc})", p, reader.line_num) from exc
    if not rows:
        raise InputError(
            f"file is empty; expected a header line: {','.join(required)}", p, 1
        )
    header = [h.strip() for h in rows[0]]
    hline = lines[0]
    index: dict[str, int] = {}
    for j, name in enumerate(header):
        if name in index:
            raise InputError(f"duplicate column '{name}' in header", p, hline)
        index[name] = j
    _require_columns(p, what, header, hline, required)
    data = rows[1:]
    data_lines = np.array(lines[1:], dtype=np.int64)
    width = len(header)
    lengths = np.fromiter((len(r) for r in data), dtype=np.int64, count=len(data))
    bad = np.flatnonzero(lengths != width)
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"row has {lengths[i]} fields but the header has {width}", p, int(data_lines[i])
        )
    flat = list(itertools.chain.from_iterable(data))
    columns = [flat[j::width] for j in range(width)] if data else []
    return _Csv(p, what, header, hline, index, columns, data_lines)


def _require_columns(
    path: Path, what: str, header: _Seq[str], line: int, required: _Seq[str]
) -> None:
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(
            f"missing column(s) {', '.join(missing)}; expected header: "
            f"{','.join(required)} (more columns may follow); got: {','.join(header)}",
            path,
            line,
        )


# --------------------------------------------------------------------------------------------
# Validation helpers (vectorised over rows)
# --------------------------------------------------------------------------------------------

def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def _check_nonneg_frame(c: _Csv, frame: np.ndarray) -> None:
    i = _first(frame < 0)
    if i is not None:
        raise c.fail(f"frame must be >= 0, got {frame[i]}", i)


def _check_frames(c: _Csv, frame: np.ndarray, frames: FrameTable | None) -> None:
    _check_nonneg_frame(c, frame)
    if frames is not None:
        i = _first(frame >= len(frames))
        if i is not None:
            raise c.fail(
                f"frame {frame[i]} is not in frames.csv (frames 0..{len(frames) - 1})", i
            )


def _check_timestamps(
    c: _Csv, frame: np.ndarray, timestamp: np.ndarray, frames: FrameTable | None
) -> np.ndarray:
    """Check ``timestamp`` against frames.csv; return the frame table's timestamps."""
    if frames is None:
        return timestamp
    ref = frames.timestamp[frame]
    i = _first(np.abs(timestamp - ref) > TIMESTAMP_TOL)
    if i is not None:
        raise c.fail(
            f"timestamp {timestamp[i]!r} of frame {frame[i]} does not match frames.csv "
            f"({ref[i]!r})",
            i,
        )
    return cast(np.ndarray, ref)


def _check_unique(c: _Csv, keys: _Seq[np.ndarray], names: str) -> None:
    if c.n < 2:
        return
    order = np.lexsort(tuple(reversed(keys)))  # stable: equal keys keep file order
    same = np.ones(c.n - 1, dtype=bool)
    for k in keys:
        ks = k[order]
        same &= ks[1:] == ks[:-1]
    j = _first(same)
    if j is not None:
        first, second = int(order[j]), int(order[j + 1])
        vals = ", ".join(f"{k[second]}" for k in keys)
        raise c.fail(
            f"duplicate row for ({names}) = ({vals}); first given on line {c.lines[first]}",
            second,
        )


def _check_class_consistent(c: _Csv, object_id: np.ndarray, class_name: np.ndarray) -> None:
    if c.n < 2:
        return
    order = np.argsort(object_id, kind="stable")
    ids, names = object_id[order], class_name[order]
    j = _first((ids[1:] == ids[:-1]) & (names[1:] != names[:-1]))
    if j is not None:
        prev, cur = int(order[j]), int(order[j + 1])
        raise c.fail(
            f"object_id {object_id[cur]} has class '{class_name[cur]}' here but "
            f"'{class_name[prev]}' on line {c.lines[prev]}",
            cur,
        )


def _check_classes(c: _Csv, class_name: np.ndarray, classes: Collection[str] | None) -> None:
    if classes is None or not c.n:
        return
    known = sorted(classes)
    i = _first(~np.isin(class_name, np.array(known, dtype=np.str_)))
    if i is not None:
        raise c.fail(
            f"unknown class '{class_name[i]}' (objects.yaml defines: {', '.join(known) or 'none'})",
            i,
        )


def _check_quats(c: _Csv, quat: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Reject quaternions whose norm is off by more than QUAT_NORM_TOL; renormalise the rest."""
    norm = np.linalg.norm(quat, axis=1)
    ok = np.ones(c.n, dtype=bool) if valid is None else valid
    i = _first(ok & ~(np.abs(norm - 1.0) <= QUAT_NORM_TOL))
    if i is not None:
        raise c.fail(
            f"quaternion (qx,qy,qz,qw) has norm {norm[i]:.6g}; it must be 1 within "
            f"{QUAT_NORM_TOL:g}",
            i,
        )
    fix = ok & (np.abs(norm - 1.0) > _QUAT_RENORM_EPS)
    if fix.any():
        quat = quat.copy()
        quat[fix] /= norm[fix, None]
    return quat


def _class_names(classes: Mapping[str, Any] | Collection[str] | None) -> Collection[str] | None:
    if classes is None:
        return None
    return list(classes.keys()) if isinstance(classes, Mapping) else list(classes)


# --------------------------------------------------------------------------------------------
# Readers
# --------------------------------------------------------------------------------------------

def read_frames(path: PathLike) -> FrameTable:
    """Read frames.csv (``frame,timestamp``): frames must be 0, 1, 2, ... in order and
    timestamps finite and strictly increasing."""
    return _read_frames(path)[0]


def _read_frames(path: PathLike) -> tuple[FrameTable, np.ndarray]:
    c = _read_csv(path, FRAMES_COLUMNS, "frames.csv")
    if c.n == 0:
        raise InputError("no frames (the file has only a header)", c.path, c.header_line)
    frame = c.ints("frame")
    ts = c.floats("timestamp")
    i = _first(frame != np.arange(c.n))
    if i is not None:
        raise c.fail(
            f"frame indices must be 0, 1, 2, ... in order: expected {i}, got {frame[i]}", i
        )
    d = np.diff(ts)
    j = _first(~(d > 0))
    if j is not None:
        raise c.fail(
            f"timestamps must strictly increase: {ts[j + 1]!r} after {ts[j]!r} "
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
    c = _read_csv(path, BOXES_COLUMNS, Path(path).name)
    frame = c.ints("frame")
    object_id = c.ints("object_id")
    class_name = c.text("class")
    ts = c.floats("timestamp")
    box = c.float_block(("cx", "cy", "w", "h", "angle"))
    score = c.floats("score")
    _check_frames(c, frame, frames)
    for k, name in ((2, "w"), (3, "h")):
        i = _first(box[:, k] <= 0)
        if i is not None:
            raise c.fail(f"box {name} must be > 0, got {box[i, k]!r}", i)
    i = _first((score < 0) | (score > 1))
    if i is not None:
        raise c.fail(f"score must be in [0, 1], got {score[i]!r}", i)
    _check_classes(c, class_name, _class_names(classes))
    _check_unique(c, (frame, object_id), "frame, object_id")
    _check_class_consistent(c, object_id, class_name)
    ts = _check_timestamps(c, frame, ts, frames)
    return BoxTable(frame, ts, object_id, class_name, box, score)


def _pose_kind(c: _Csv) -> PoseKind:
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
    return _read_poses(path, kind, frames, classes)[0]


def _read_poses(
    path: PathLike,
    kind: PoseKind | None,
    frames: FrameTable | None,
    classes: Mapping[str, Any] | Collection[str] | None,
) -> tuple[PoseTable, np.ndarray]:
    p = Path(path)
    c = _read_csv(p, (), p.name)
    if kind is None:
        kind = _pose_kind(c)
    required = {"gt": GT_COLUMNS, "init": INIT_COLUMNS, "poses": POSES_COLUMNS}[kind]
    _require_columns(p, p.name, c.header, c.header_line, required)
    frame = c.ints("frame")
    object_id = c.ints("object_id")
    class_name = c.text("class")
    status: np.ndarray | None = None
    lost: np.ndarray | None = None
    if kind == "poses":
        status = c.text("status")
        i = _first(~np.isin(status, np.array(POSE_STATUSES)))
        if i is not None:
            raise c.fail(
                f"status must be one of {', '.join(POSE_STATUSES)}, got '{status[i]}'", i
            )
        lost = status == "lost"
    ts = c.floats("timestamp") if kind != "init" else np.full(c.n, np.nan)
    names = (*_POS, *_QUAT)
    if lost is not None and lost.any():
        cols = [c.strings(n) for n in names]
        for i in np.flatnonzero(lost).tolist():
            if any(col[i].strip().lower() not in ("", "nan") for col in cols):
                raise c.fail("a 'lost' row must have empty pose columns (tx..qw)", i)
    pose = c.float_block(names, allow_empty=lost)
    position, quat = pose[:, :3], pose[:, 3:]
    quat = _check_quats(c, quat, None if lost is None else ~lost)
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
        i = _first(np.any(std < 0, axis=1))
        if i is not None:
            raise c.fail("std columns must be >= 0", i)
        position_std, rotation_std = std[:, :3], std[:, 3:]
    _check_frames(c, frame, frames)
    _check_classes(c, class_name, _class_names(classes))
    if kind == "init":
        _check_unique(c, (object_id,), "object_id")
        if frames is not None:
            ts = frames.timestamp[frame]
    else:
        _check_unique(c, (frame, object_id), "frame, object_id")
        ts = _check_timestamps(c, frame, ts, frames)
    _check_class_consistent(c, object_id, class_name)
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
    c = _read_csv(path, GT_BOXES_COLUMNS, Path(path).name)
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
    _check_frames(c, frame, frames)
    i = _first((visible < 0) | (visible > 1))
    if i is not None:
        raise c.fail(f"visible must be in [0, 1], got {visible[i]!r}", i)
    i = _first((aabb[:, 2] < aabb[:, 0]) | (aabb[:, 3] < aabb[:, 1]))
    if i is not None:
        raise c.fail("axis-aligned box needs x0 <= x1 and y0 <= y1", i)
    for arr, cols in ((box, ("w", "h")), (pbox, ("pw", "ph"))):
        for k, name in zip((2, 3), cols, strict=True):
            i = _first(arr[:, k] < 0)
            if i is not None:
                raise c.fail(f"{name} must be >= 0, got {arr[i, k]!r}", i)
    _check_classes(c, class_name, _class_names(classes))
    _check_unique(c, (frame, object_id), "frame, object_id")
    _check_class_consistent(c, object_id, class_name)
    return GtBoxTable(frame, object_id, class_name, visible, aabb, box, pbox)


def read_tum(path: PathLike) -> TumTrajectory:
    """Read a TUM trajectory file: ``timestamp tx ty tz qx qy qz qw`` per line, separated by
    spaces (or tabs/commas); lines starting with ``#`` and blank lines are ignored."""
    p = Path(path)
    if not p.is_file():
        raise InputError("TUM trajectory file not found", p)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read TUM trajectory file: {exc}", p) from exc
    vals: list[list[float]] = []
    lines: list[int] = []
    for ln, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        fields = s.replace(",", " ").split()
        if len(fields) != 8:
            raise InputError(
                f"TUM line has {len(fields)} fields; expected 8: timestamp tx ty tz qx qy qz qw",
                p, ln,
            )
        try:
            row = [float(f) for f in fields]
        except ValueError:
            raise InputError(f"TUM line has a value that is not a number: {s!r}", p, ln) from None
        if not all(math.isfinite(v) for v in row):
            raise InputError("TUM line has a non-finite value", p, ln)
        vals.append(row)
        lines.append(ln)
    arr = np.array(vals, dtype=np.float64).reshape(-1, 8)
    quat = arr[:, 4:8]
    norm = np.linalg.norm(quat, axis=1)
    i = _first(~(np.abs(norm - 1.0) <= QUAT_NORM_TOL))
    if i is not None:
        raise InputError(
            f"quaternion has norm {norm[i]:.6g}; it must be 1 within {QUAT_NORM_TOL:g}", p, lines[i]
        )
    fix = np.abs(norm - 1.0) > _QUAT_RENORM_EPS
    quat = quat.copy()
    quat[fix] /= norm[fix, None]
    return TumTrajectory(arr[:, 0].copy(), arr[:, 1:4].copy(), quat)


# --------------------------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------------------------

def format_float(x: float) -> str:
    """Float formatting used by all writers: ``%.10g`` (relative round-trip error < 1e-9)."""
    return f"{x:.10g}"


def format_timestamp(t: float) -> str:
    """Timestamp formatting: seconds with nanosecond resolution, trailing zeros dropped."""
    s = f"{t:.9f}"
    s = s.rstrip("0").rstrip(".")
    return "0" if s in ("", "-0") else s


def _fcol(arr: np.ndarray, fmt: Callable[[float], str] = format_float,
          empty: np.ndarray | None = None) -> list[str]:
    out = [fmt(x) for x in arr.tolist()]
    if empty is not None:
        for i in np.flatnonzero(empty).tolist():
            out[i] = ""
    return out


def _icol(arr: np.ndarray) -> list[str]:
    return [str(x) for x in arr.tolist()]


def _scol(arr: np.ndarray) -> list[str]:
    return [_quote(str(x)) for x in arr.tolist()]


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
               [_icol(frames.frame), _fcol(frames.timestamp, format_timestamp)])


def write_boxes(path: PathLike, boxes: BoxTable) -> None:
    """Write boxes.csv (rows in table order)."""
    _require_finite("box", boxes.box)
    _require_finite("score", boxes.score)
    _require_finite("timestamp", boxes.timestamp)
    cols = [_icol(boxes.frame), _fcol(boxes.timestamp, format_timestamp),
            _icol(boxes.object_id), _scol(boxes.class_name)]
    cols += [_fcol(boxes.box[:, k]) for k in range(5)]
    cols.append(_fcol(boxes.score))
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
            raise ValueError(f"unknown status {poses.status[np.flatnonzero(bad)[0]]!r}")
        lost = poses.status == "lost"
    valid = None if lost is None else ~lost
    _require_finite("position", poses.position, valid)
    _require_finite("quat_xyzw", poses.quat_xyzw, valid)
    pose_cols = [_fcol(poses.position[:, k], empty=lost) for k in range(3)]
    pose_cols += [_fcol(poses.quat_xyzw[:, k], empty=lost) for k in range(4)]
    head = [_icol(poses.frame), _fcol(poses.timestamp, format_timestamp),
            _icol(poses.object_id), _scol(poses.class_name)]
    std_cols: list[list[str]] = []
    if kind != "gt" and poses.position_std is not None and poses.rotation_std is not None:
        std = np.concatenate([poses.position_std, poses.rotation_std], axis=1)
        _require_finite("std", std, valid)
        std_cols = [_fcol(std[:, k], empty=lost) for k in range(6)]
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
    cols = [*head, *pose_cols, _scol(poses.status), *std_cols]
    _write_csv(path, (*POSES_COLUMNS, *std_header), cols)


def write_gt_boxes(path: PathLike, gt_boxes: GtBoxTable) -> None:
    """Write gt_boxes.csv."""
    for name in ("visible", "aabb", "box"):
        _require_finite(name, getattr(gt_boxes, name))
    pempty = np.isnan(gt_boxes.points_box).all(axis=1)
    _require_finite("points_box", gt_boxes.points_box, ~pempty)
    cols = [_icol(gt_boxes.frame), _icol(gt_boxes.object_id), _scol(gt_boxes.class_name),
            _fcol(gt_boxes.visible)]
    cols += [_fcol(gt_boxes.aabb[:, k]) for k in range(4)]
    cols += [_fcol(gt_boxes.box[:, k]) for k in range(5)]
    cols += [_fcol(gt_boxes.points_box[:, k], empty=pempty) for k in range(5)]
    _write_csv(path, GT_BOXES_COLUMNS, cols)


def write_tum(
    path: PathLike, timestamps: np.ndarray, position: np.ndarray, quat_xyzw: np.ndarray
) -> int:
    """Write a TUM trajectory (``timestamp tx ty tz qx qy qz qw``, space separated, with a ``#``
    header comment). Rows with a non-finite pose (lost) are skipped, as TUM cannot mark them.

    Args:
        timestamps: ``(m,)`` seconds.
        position: ``(m, 3)`` p_cam_obj metres.
        quat_xyzw: ``(m, 4)`` q_cam_obj.

    Returns:
        The number of rows written.
    """
    ts = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    pos = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    q = np.asarray(quat_xyzw, dtype=np.float64).reshape(-1, 4)
    if not (ts.shape[0] == pos.shape[0] == q.shape[0]):
        raise ValueError("timestamps, position and quat_xyzw must have the same length")
    keep = np.isfinite(ts) & np.isfinite(pos).all(axis=1) & np.isfinite(q).all(axis=1)
    cols = [_fcol(ts[keep], format_timestamp)]
    cols += [_fcol(pos[keep, k]) for k in range(3)]
    cols += [_fcol(q[keep, k]) for k in range(4)]
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    parts = ["# timestamp tx ty tz qx qy qz qw"]
    parts.extend(" ".join(r) for r in zip(*cols, strict=True))
    p.write_text("\n".join(parts) + "\n", encoding="utf-8", newline="")
    return int(keep.sum())


def write_sequence(
    root: PathLike,
    camera: Camera,
    classes: Mapping[str, ObjectClass],
    frames: FrameTable,
    *,
    boxes: BoxTable | None = None,
    init: PoseTable | None = None,
    gt: PoseTable | None = None,
    gt_boxes: GtBoxTable | None = None,
) -> Path:
    """Write a sequence directory (camera.yaml, objects.yaml, frames.csv and the optional
    tables given). Files of tables not given are left untouched. Returns the root path."""
    r = Path(root)
    r.mkdir(parents=True, exist_ok=True)
    save_camera(camera, r / "camera.yaml")
    save_objects(dict(classes), r / "objects.yaml")
    write_frames(r / "frames.csv", frames)
    if boxes is not None:
        write_boxes(r / "boxes.csv", boxes)
    if init is not None:
        write_poses(r / "init.csv", init, kind="init")
    if gt is not None:
        write_poses(r / "gt.csv", gt, kind="gt")
    if gt_boxes is not None:
        write_gt_boxes(r / "gt_boxes.csv", gt_boxes)
    return r


# --------------------------------------------------------------------------------------------
# Sequence loading
# --------------------------------------------------------------------------------------------

_R = TypeVar("_R")
IMAGE_EXTENSIONS: tuple[str, ...] = (".png", ".jpg")


def _load_yaml_file(loader: Callable[[Path], _R], path: Path, what: str) -> _R:
    if not path.is_file():
        raise InputError(f"required file {path.name} ({what}) is missing", path)
    try:
        return loader(path)
    except InputError:
        raise
    except Exception as exc:  # the loaders should raise InputError; never show a traceback
        raise InputError(f"cannot read {what}: {type(exc).__name__}: {exc}", path) from exc


def _image_paths(
    root: Path, frames: FrameTable, frames_path: Path, frame_lines: np.ndarray
) -> list[Path]:
    img_dir = root / "images"
    try:
        names = {e.name for e in os.scandir(img_dir) if e.is_file()}
    except OSError as exc:
        raise InputError(f"cannot list images: {exc.strerror or exc}", img_dir) from exc
    paths: list[Path] = []
    for f in frames.frame.tolist():
        stem = f"{f:06d}"
        for ext in IMAGE_EXTENSIONS:
            if stem + ext in names:
                paths.append(img_dir / (stem + ext))
                break
        else:
            raise InputError(
                f"frame {f} has no image: expected images/{stem}.png or images/{stem}.jpg",
                frames_path,
                int(frame_lines[f]),
            )
    m = len(frames)
    extra = sorted(
        n for n in names
        if len(n) == 10 and n[:6].isdigit() and n[6:] in IMAGE_EXTENSIONS and int(n[:6]) >= m
    )
    if extra:
        warnings.warn(
            f"{img_dir}: {len(extra)} image(s) have no frame in frames.csv "
            f"(frames 0..{m - 1}), e.g. {extra[0]}",
            stacklevel=3,
        )
    return paths


def _check_init_matches_gt(
    init: PoseTable, gt: PoseTable, init_path: Path, init_lines: np.ndarray
) -> None:
    gt_class = dict(zip(gt.object_id.tolist(), gt.class_name.tolist(), strict=True))
    for i, (oid, cname) in enumerate(zip(init.object_id.tolist(), init.class_name.tolist(),
                                         strict=True)):
        if oid in gt_class and gt_class[oid] != cname:
            raise InputError(
                f"object_id {oid} has class '{cname}' but '{gt_class[oid]}' in gt.csv",
                init_path,
                int(init_lines[i]),
            )


def load_sequence(root: PathLike, *, require_images: bool = False) -> Sequence:
    """Load and validate a sequence directory.

    Reads camera.yaml, objects.yaml and frames.csv (required), and boxes.csv, init.csv, gt.csv,
    gt_boxes.csv and images/ when present, checking each file and the references between them
    (frames, classes, timestamps). With ``require_images`` a missing images/ is an error. An
    image in images/ whose frame is not in frames.csv gives a warning.

    Raises:
        InputError: naming the file, the line (1-based, header = 1) and the problem.
    """
    r = Path(root)
    if not r.is_dir():
        raise InputError(
            "sequence directory not found" if not r.exists() else "not a directory", r
        )
    camera = _load_yaml_file(load_camera, r / "camera.yaml", "camera intrinsics")
    classes = _load_yaml_file(load_objects, r / "objects.yaml", "object classes")
    frames_path = r / "frames.csv"
    if not frames_path.is_file():
        raise InputError("required file frames.csv (frame timestamps) is missing", frames_path)
    frames, frame_lines = _read_frames(frames_path)
    names = list(classes)

    def opt(name: str) -> Path | None:
        p = r / name
        return p if p.exists() else None

    p = opt("boxes.csv")
    boxes = read_boxes(p, frames=frames, classes=names) if p else None
    p = opt("gt.csv")
    gt = read_poses(p, kind="gt", frames=frames, classes=names) if p else None
    p = opt("init.csv")
    init: PoseTable | None = None
    if p is not None:
        init, init_lines = _read_poses(p, "init", frames, names)
        if gt is not None:
            _check_init_matches_gt(init, gt, p, init_lines)
    p = opt("gt_boxes.csv")
    gt_boxes = read_gt_boxes(p, frames=frames, classes=names) if p else None
    images: list[Path] | None = None
    if (r / "images").is_dir():
        images = _image_paths(r, frames, frames_path, frame_lines)
    elif require_images:
        raise InputError("images/ directory is missing (images are required)", r / "images")
    return Sequence(r, camera, dict(classes), frames, boxes, init, gt, images, gt_boxes)


__all__ = [
    "BOXES_COLUMNS",
    "FRAMES_COLUMNS",
    "GT_BOXES_COLUMNS",
    "GT_COLUMNS",
    "INIT_COLUMNS",
    "POSES_COLUMNS",
    "POSE_STATUSES",
    "POSE_STD_COLUMNS",
    "BoxTable",
    "FrameTable",
    "GtBoxTable",
    "PoseTable",
    "Sequence",
    "TumTrajectory",
    "format_float",
    "format_timestamp",
    "load_sequence",
    "read_boxes",
    "read_frames",
    "read_gt_boxes",
    "read_poses",
    "read_tum",
    "write_boxes",
    "write_frames",
    "write_gt_boxes",
    "write_poses",
    "write_sequence",
    "write_tum",
]
