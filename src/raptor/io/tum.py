"""TUM trajectory files: ``timestamp tx ty tz qx qy qz qw`` per line (what ``evo`` reads)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from raptor.errors import InputError
from raptor.io._checks import first_true
from raptor.io.columns import QUAT_NORM_TOL, QUAT_RENORM_EPS, PathLike
from raptor.io.formatting import float_cells, format_timestamp


@dataclass(frozen=True, eq=False)
class TumTrajectory:
    """A TUM trajectory: ``timestamp (m,)`` s, ``position (m, 3)``, ``quat_xyzw (m, 4)``."""

    timestamp: np.ndarray
    position: np.ndarray
    quat_xyzw: np.ndarray

    def __len__(self) -> int:
        return int(self.timestamp.shape[0])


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
    i = first_true(~(np.abs(norm - 1.0) <= QUAT_NORM_TOL))
    if i is not None:
        raise InputError(
            f"quaternion has norm {norm[i]:.6g}; it must be 1 within {QUAT_NORM_TOL:g}", p, lines[i]
        )
    fix = np.abs(norm - 1.0) > QUAT_RENORM_EPS
    quat = quat.copy()
    quat[fix] /= norm[fix, None]
    return TumTrajectory(arr[:, 0].copy(), arr[:, 1:4].copy(), quat)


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
    cols = [float_cells(ts[keep], format_timestamp)]
    cols += [float_cells(pos[keep, k]) for k in range(3)]
    cols += [float_cells(q[keep, k]) for k in range(4)]
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    parts = ["# timestamp tx ty tz qx qy qz qw"]
    parts.extend(" ".join(r) for r in zip(*cols, strict=True))
    p.write_text("\n".join(parts) + "\n", encoding="utf-8", newline="")
    return int(keep.sum())
