"""Medians pooled over several sequences, with seed-bootstrap intervals."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MedianInterval:
    """A median of errors pooled over several sequences, with a seed-bootstrap interval.

    Attributes:
        value: the statistic on all sequences (a pooled median, or a ratio of two).
        low, high: the percentile bootstrap interval at ``level``.
        level: its confidence level, e.g. 0.95.
        sequences: how many sequences (with at least one error) were resampled.
    """

    value: float
    low: float
    high: float
    level: float
    sequences: int


def _check_level(level: float, n_boot: int) -> None:
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if n_boot < 1:
        raise ValueError(f"n_boot must be at least 1, got {n_boot}")


def _seed_bootstrap(
    stat: Callable[[list[int]], float], n: int, level: float, n_boot: int, seed: int
) -> tuple[float, float]:
    """Percentile interval of ``stat(pick)`` over ``n_boot`` draws of ``n`` sequence indices
    with replacement (``pick`` lists the drawn indices into the caller's sequences)."""
    rng = np.random.default_rng(seed)
    vals = np.empty(n_boot)
    for b in range(n_boot):
        vals[b] = stat(rng.integers(0, n, size=n).tolist())
    tail = 50.0 * (1.0 - level)
    lo, hi = np.percentile(vals, [tail, 100.0 - tail])
    return float(lo), float(hi)


def pooled_median_ci(
    per_sequence: list[np.ndarray], level: float = 0.95, n_boot: int = 2000, seed: int = 0
) -> MedianInterval:
    """Median of per-frame errors pooled over sequences, with a bootstrap interval.

    The **sequences**, not the frames, are resampled with replacement: the frames of one
    sequence are strongly correlated (a filter that lags in one stretch lags for many frames,
    a far-away draw is hard for all its frames), so resampling frames would claim far more
    certainty than R sequences hold. The interval is how much the pooled median moves from one
    draw of R sequences of the same kind to the next.

    Args:
        per_sequence: one ``(k_i,)`` array of errors per sequence (e.g. ``translation_m`` of the
            frames with an estimate); empty arrays are left out.
        level: confidence level of the percentile interval.
        n_boot: bootstrap resamples.
        seed: seed of the resampling generator (the result is reproducible).

    Returns:
        The pooled median with its interval; ``low`` and ``high`` are NaN with fewer than two
        sequences, everything is NaN with none.
    """
    _check_level(level, n_boot)
    arrays = [np.asarray(a, dtype=np.float64).ravel() for a in per_sequence]
    arrays = [a for a in arrays if a.size]
    nan = float("nan")
    if not arrays:
        return MedianInterval(nan, nan, nan, level, 0)
    value = float(np.median(np.concatenate(arrays)))
    if len(arrays) < 2:
        return MedianInterval(value, nan, nan, level, 1)
    lo, hi = _seed_bootstrap(
        lambda pick: float(np.median(np.concatenate([arrays[i] for i in pick]))),
        len(arrays), level, n_boot, seed,
    )
    return MedianInterval(value, lo, hi, level, len(arrays))


def median_ratio_ci(
    numerator: list[np.ndarray], denominator: list[np.ndarray], level: float = 0.95,
    n_boot: int = 2000, seed: int = 0,
) -> MedianInterval:
    """``median(numerator) / median(denominator)`` of pooled errors with a bootstrap interval.

    ``numerator[i]`` and ``denominator[i]`` are two trackers' errors on sequence ``i``; each
    resample draws the same sequences for both, so the interval reflects the comparison on
    equal footing (a hard draw is hard for both).

    Raises:
        ValueError: the two lists differ in length, or a sequence has errors in one list only.
    """
    _check_level(level, n_boot)
    if len(numerator) != len(denominator):
        raise ValueError(
            f"numerator has {len(numerator)} sequences, denominator {len(denominator)}"
        )
    num = [np.asarray(a, dtype=np.float64).ravel() for a in numerator]
    den = [np.asarray(a, dtype=np.float64).ravel() for a in denominator]
    keep = [i for i in range(len(num)) if num[i].size or den[i].size]
    for i in keep:
        if not (num[i].size and den[i].size):
            raise ValueError(f"sequence {i} has errors for only one of the two trackers")
    nan = float("nan")
    if not keep:
        return MedianInterval(nan, nan, nan, level, 0)

    def ratio(idx: list[int]) -> float:
        return float(
            np.median(np.concatenate([num[i] for i in idx]))
            / np.median(np.concatenate([den[i] for i in idx]))
        )

    value = ratio(keep)
    if len(keep) < 2:
        return MedianInterval(value, nan, nan, level, 1)
    lo, hi = _seed_bootstrap(
        lambda pick: ratio([keep[i] for i in pick]), len(keep), level, n_boot, seed
    )
    return MedianInterval(value, lo, hi, level, len(keep))

