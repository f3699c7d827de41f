"""Validation helpers of the readers, vectorised over rows: each raises
:class:`~raptor.errors.InputError` at the first offending row."""

from __future__ import annotations

from collections.abc import Collection, Mapping
from collections.abc import Sequence as _Seq
from typing import Any, cast

import numpy as np

from raptor.errors import num
from raptor.io._csv import CsvFile
from raptor.io.columns import QUAT_NORM_TOL, QUAT_RENORM_EPS, TIMESTAMP_TOL
from raptor.io.tables import FrameTable


def first_true(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def check_nonneg_frame(c: CsvFile, frame: np.ndarray) -> None:
    i = first_true(frame < 0)
    if i is not None:
        raise c.fail(f"frame must be >= 0, got {frame[i]}", i)


def check_frames(c: CsvFile, frame: np.ndarray, frames: FrameTable | None) -> None:
    check_nonneg_frame(c, frame)
    if frames is not None:
        i = first_true(frame >= len(frames))
        if i is not None:
            raise c.fail(
                f"frame {frame[i]} is not in frames.csv (frames 0..{len(frames) - 1})", i
            )


def check_timestamps(
    c: CsvFile, frame: np.ndarray, timestamp: np.ndarray, frames: FrameTable | None
) -> np.ndarray:
    """Check ``timestamp`` against frames.csv; return the frame table's timestamps."""
    if frames is None:
        return timestamp
    ref = frames.timestamp[frame]
    i = first_true(np.abs(timestamp - ref) > TIMESTAMP_TOL)
    if i is not None:
        raise c.fail(
            f"timestamp {num(timestamp[i])} of frame {num(frame[i])} does not match frames.csv "
            f"({num(ref[i])})",
            i,
        )
    return cast(np.ndarray, ref)


def check_unique(c: CsvFile, keys: _Seq[np.ndarray], names: str) -> None:
    if c.n < 2:
        return
    order = np.lexsort(tuple(reversed(keys)))  # stable: equal keys keep file order
    same = np.ones(c.n - 1, dtype=bool)
    for k in keys:
        ks = k[order]
        same &= ks[1:] == ks[:-1]
    j = first_true(same)
    if j is not None:
        first, second = int(order[j]), int(order[j + 1])
        vals = ", ".join(f"{k[second]}" for k in keys)
        raise c.fail(
            f"duplicate row for ({names}) = ({vals}); first given on line {c.lines[first]}",
            second,
        )


def check_class_consistent(c: CsvFile, object_id: np.ndarray, class_name: np.ndarray) -> None:
    if c.n < 2:
        return
    order = np.argsort(object_id, kind="stable")
    ids, names = object_id[order], class_name[order]
    j = first_true((ids[1:] == ids[:-1]) & (names[1:] != names[:-1]))
    if j is not None:
        prev, cur = int(order[j]), int(order[j + 1])
        raise c.fail(
            f"object_id {object_id[cur]} has class '{class_name[cur]}' here but "
            f"'{class_name[prev]}' on line {c.lines[prev]}",
            cur,
        )


def check_classes(c: CsvFile, class_name: np.ndarray, classes: Collection[str] | None) -> None:
    if classes is None or not c.n:
        return
    known = sorted(classes)
    i = first_true(~np.isin(class_name, np.array(known, dtype=np.str_)))
    if i is not None:
        raise c.fail(
            f"unknown class '{class_name[i]}' (objects.yaml defines: {', '.join(known) or 'none'})",
            i,
        )


def check_quats(c: CsvFile, quat: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Reject quaternions whose norm is off by more than QUAT_NORM_TOL; renormalise the rest."""
    norm = np.linalg.norm(quat, axis=1)
    ok = np.ones(c.n, dtype=bool) if valid is None else valid
    i = first_true(ok & ~(np.abs(norm - 1.0) <= QUAT_NORM_TOL))
    if i is not None:
        raise c.fail(
            f"quaternion (qx,qy,qz,qw) has norm {norm[i]:.6g}; it must be 1 within "
            f"{QUAT_NORM_TOL:g}",
            i,
        )
    fix = ok & (np.abs(norm - 1.0) > QUAT_RENORM_EPS)
    if fix.any():
        quat = quat.copy()
        quat[fix] /= norm[fix, None]
    return quat


def class_names(classes: Mapping[str, Any] | Collection[str] | None) -> Collection[str] | None:
    if classes is None:
        return None
    return list(classes.keys()) if isinstance(classes, Mapping) else list(classes)
