"""The typed tables of a sequence: frozen dataclasses of numpy columns, one entry per CSV row.

* :class:`FrameTable` - frames.csv; :class:`BoxTable` - boxes.csv; :class:`PoseTable` - gt.csv,
  init.csv and poses.csv; :class:`GtBoxTable` - gt_boxes.csv.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from collections.abc import Sequence as _Seq
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Self, cast

import numpy as np

_EMPTY_I = np.zeros(0, dtype=np.int64)
_EMPTY_F = np.zeros(0, dtype=np.float64)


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
