"""Types shared by the baseline trackers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from raptor.io import PoseTable


@dataclass(frozen=True)
class BaselineResult:
    """Poses produced by a baseline over a sequence, with per-step timing.

    Attributes:
        poses: rows with status ``tracking`` (a box was used this frame) or ``predicted``, sorted
            by (frame, object_id); frames where the baseline has no estimate have no row.
        step_time_s: (k,) wall time of each per-object step (one estimate / predict + update).
        failures: steps where the baseline failed and restarted (e.g. a non-PD covariance).
    """

    poses: PoseTable
    step_time_s: np.ndarray
    failures: int = 0

    @property
    def step_median_s(self) -> float:
        return float(np.median(self.step_time_s)) if self.step_time_s.size else float("nan")

    @property
    def step_mean_s(self) -> float:
        return float(np.mean(self.step_time_s)) if self.step_time_s.size else float("nan")


def pose_table(rows: list[tuple[int, float, int, str, np.ndarray, np.ndarray, str]]) -> PoseTable:
    """A PoseTable from ``(frame, timestamp, object_id, class, p (3,), q (4,), status)`` rows."""
    m = len(rows)
    return PoseTable(
        frame=np.array([r[0] for r in rows], dtype=np.int64),
        timestamp=np.array([r[1] for r in rows], dtype=np.float64),
        object_id=np.array([r[2] for r in rows], dtype=np.int64),
        class_name=np.array([r[3] for r in rows], dtype=str),
        position=np.array([r[4] for r in rows], dtype=np.float64).reshape(m, 3),
        quat_xyzw=np.array([r[5] for r in rows], dtype=np.float64).reshape(m, 4),
        status=np.array([r[6] for r in rows], dtype=str),
    )
