"""Incremental writers of the back-end's outputs: poses.csv (row by row) and TUM trajectories.

:class:`PoseWriter` writes the header when it opens the file and flushes after every frame, so a
run that is killed half-way leaves a readable poses.csv holding every finished frame.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType
from typing import TextIO

import numpy as np

from raptor.io import (
    POSE_STD_COLUMNS,
    POSES_COLUMNS,
    PoseTable,
    format_float,
    format_timestamp,
    quote_field,
    write_tum,
)
from raptor.pipeline.backend import FrameRecord, ObjectEstimate

#: poses.csv columns written by :class:`PoseWriter` (the contract's columns, then std columns);
#: the same as :func:`raptor.io.write_poses` writes, with the same number formatting.
POSE_COLUMNS: tuple[str, ...] = POSES_COLUMNS
STD_COLUMNS: tuple[str, ...] = POSE_STD_COLUMNS


class PoseWriter:
    """Write poses.csv incrementally: header on open, rows appended, flushed per frame.

    Use as a context manager::

        with PoseWriter(out / "poses.csv") as writer:
            track_boxes(sequence, config=cfg, on_frame=writer.write_frame)

    Args:
        path: the poses.csv to create (its folder is created; an existing file is replaced).
        with_std: also write the six standard-deviation columns.
        fsync: also fsync after every frame (slower; survives a machine crash, not only a kill).
    """

    def __init__(self, path: str | Path, *, with_std: bool = True, fsync: bool = False) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.with_std = with_std
        self.fsync = fsync
        self.rows = 0
        self._fh: TextIO | None = open(self.path, "w", encoding="utf-8", newline="\n")
        columns = POSE_COLUMNS + (STD_COLUMNS if with_std else ())
        self._fh.write(",".join(columns) + "\n")
        self._flush()

    def _flush(self) -> None:
        assert self._fh is not None
        self._fh.flush()
        if self.fsync:
            os.fsync(self._fh.fileno())

    def _line(self, e: ObjectEstimate) -> str:
        lost = not np.all(np.isfinite(e.position))
        cells = [
            str(int(e.frame)), format_timestamp(float(e.timestamp)), str(int(e.object_id)),
            quote_field(e.class_name),
        ]
        cells += [""] * 7 if lost else [format_float(float(v)) for v in (*e.position, *e.quat_xyzw)]
        cells.append(e.status)
        if self.with_std:
            cells += (
                [""] * 6
                if lost
                else [format_float(float(v)) for v in (*e.position_std, *e.rotation_std)]
            )
        return ",".join(cells) + "\n"

    def write_rows(self, estimates: Iterable[ObjectEstimate]) -> None:
        """Append rows (not flushed; :meth:`write_frame` flushes)."""
        if self._fh is None:
            raise ValueError(f"{self.path} is closed")
        for e in estimates:
            self._fh.write(self._line(e))
            self.rows += 1

    def write_frame(self, record: FrameRecord) -> None:
        """Append one frame's rows and flush them to the file."""
        self.write_rows(record.estimates)
        self._flush()

    def close(self) -> None:
        if self._fh is not None:
            self._flush()
            self._fh.close()
            self._fh = None

    def __enter__(self) -> PoseWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def write_tum_files(poses: PoseTable, out_dir: str | Path) -> dict[int, Path]:
    """Write one TUM trajectory per object: ``out_dir/<object_id>.txt``.

    Each line is ``timestamp tx ty tz qx qy qz qw`` (seconds, metres, xyzw), only for rows that
    have a pose (lost rows are left out), which is what ``evo`` reads.

    Returns:
        object_id -> the file written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[int, Path] = {}
    oids = np.asarray(poses.object_id, dtype=np.int64)
    has_pose = np.all(np.isfinite(poses.position), axis=1) & np.all(
        np.isfinite(poses.quat_xyzw), axis=1
    )
    for oid in sorted(set(oids.tolist())):
        sel = (oids == oid) & has_pose
        path = out / f"{oid}.txt"
        write_tum(path, poses.timestamp[sel], poses.position[sel], poses.quat_xyzw[sel])
        written[int(oid)] = path
    return written
