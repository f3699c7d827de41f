"""Per-stage wall-clock timing of the loop (detect, track, filter, I/O ...).

    timer = StageTimer()
    for frame in source:
        with timer.stage("detect"):
            ...
    print(timer.format_breakdown(frames=n))
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

__all__ = ["StageStats", "StageTimer"]


@dataclass(frozen=True)
class StageStats:
    """Timing of one stage: ``count`` runs, ``total_s``, ``mean_s``, ``median_s``, ``max_s``
    seconds (NaN without runs)."""

    name: str
    count: int
    total_s: float
    mean_s: float
    median_s: float
    max_s: float


class StageTimer:
    """Accumulates the duration of named stages, in first-use order.

    Args:
        clock: seconds clock (default ``time.perf_counter``; tests pass a fake one).
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self._clock = clock
        self._durations: dict[str, list[float]] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the ``with`` block as one run of stage ``name`` (also when it raises)."""
        t0 = self._clock()
        try:
            yield
        finally:
            self.add(name, self._clock() - t0)

    def add(self, name: str, seconds: float) -> None:
        """Record one run of ``name`` that took ``seconds``."""
        self._durations.setdefault(name, []).append(float(seconds))

    def reset(self) -> None:
        self._durations.clear()

    @property
    def names(self) -> list[str]:
        return list(self._durations)

    def stats(self, name: str) -> StageStats:
        """The stats of one stage (count 0 and NaN times if it never ran)."""
        d = np.asarray(self._durations.get(name, []), dtype=np.float64)
        if d.size == 0:
            nan = float("nan")
            return StageStats(name, 0, 0.0, nan, nan, nan)
        return StageStats(
            name, int(d.size), float(d.sum()), float(d.mean()), float(np.median(d)),
            float(d.max()),
        )

    def all_stats(self) -> list[StageStats]:
        """Stats of every stage, in first-use order."""
        return [self.stats(n) for n in self._durations]

    def format_breakdown(self, frames: int | None = None, total_s: float | None = None) -> str:
        """A text table: per stage its runs, total (s), mean and median (ms), share.

        Args:
            frames: frames processed; adds ms per frame of each stage and the frame rate.
            total_s: wall time of the whole run for the share column and the rate (default:
                the sum over stages, which double counts nested stages).
        """
        rows = self.all_stats()
        total = total_s if total_s is not None else sum(r.total_s for r in rows)
        head = f"{'stage':<14} {'runs':>7} {'total s':>9} {'mean ms':>9} {'median ms':>10}"
        if frames:
            head += f" {'ms/frame':>9}"
        head += f" {'share':>7}"
        lines = [head, "-" * len(head)]
        for r in rows:
            line = (
                f"{r.name:<14} {r.count:>7d} {r.total_s:>9.3f} {1e3 * r.mean_s:>9.3f} "
                f"{1e3 * r.median_s:>10.3f}"
            )
            if frames:
                line += f" {1e3 * r.total_s / frames:>9.3f}"
            share = 100.0 * r.total_s / total if total > 0 else float("nan")
            line += f" {share:>6.1f}%"
            lines.append(line)
        if frames:
            rate = frames / total if total > 0 else float("nan")
            lines.append(f"{frames} frames in {total:.3f} s: {rate:.1f} frames/s")
        return "\n".join(lines)
