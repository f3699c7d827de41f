"""Matching estimated rows (poses.csv) to ground-truth rows (gt.csv).

Rule (:func:`match_estimates`), for each estimated row that has a pose:

1. **by frame**: the ground-truth row with the same ``(frame, object_id)``, when the two
   timestamps agree within the tolerance (or either is unknown, NaN);
2. **by timestamp**: otherwise (no such row, or its timestamp disagrees: a frame was dropped or
   inserted between the recording and the tracking run, so the frame numbers have shifted) the
   same object's ground-truth row nearest in time, when it is within the tolerance and not
   already matched by frame (of two estimates that want one row, the nearer in time wins);
3. otherwise the estimate is **unmatched**: counted, never scored.

On a sequence whose frames and timestamps agree, step 1 matches exactly the ``(frame,
object_id)`` pairs, as evaluation always did.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from raptor.errors import InputError
from raptor.eval.config import TIMESTAMP_TOLERANCE_S

if TYPE_CHECKING:
    from raptor.io import PoseTable


@dataclass(frozen=True)
class Matching:
    """How estimated rows were matched to ground-truth rows.

    Attributes:
        estimate_index: (n,) int64, per ground-truth row the index of its estimated row, -1 if
            none.
        gt_index: (m,) int64, per estimated row the index of its ground-truth row, -1 if none
            (also for rows without a pose).
        tolerance_s: the timestamp tolerance used.
        estimates: estimated rows with a pose.
        by_frame: of those, matched by ``(frame, object_id)`` with agreeing timestamps.
        by_timestamp: matched by timestamp to a row of another frame number.
        unmatched: estimates with no ground-truth row (``estimates - by_frame - by_timestamp``).
        timestamp_mismatches: estimates whose ``(frame, object_id)`` has a ground-truth row whose
            timestamp differs by more than the tolerance.
        median_offset_s: the median ``t_est - t_gt`` over those mismatches (None if none).
    """

    estimate_index: np.ndarray
    gt_index: np.ndarray
    tolerance_s: float
    estimates: int
    by_frame: int
    by_timestamp: int
    unmatched: int
    timestamp_mismatches: int
    median_offset_s: float | None

    @property
    def matched(self) -> int:
        """Estimates matched to a ground-truth row."""
        return self.by_frame + self.by_timestamp

    @property
    def gt_without_estimate(self) -> int:
        """Ground-truth rows that no estimate was matched to."""
        return int(np.count_nonzero(self.estimate_index < 0))

    @property
    def nothing_matched(self) -> bool:
        """There are estimates, and none of them matched a ground-truth row."""
        return self.estimates > 0 and self.matched == 0

    def summary(self) -> str:
        """One line: how many estimates matched how, and how many did not."""
        tol = f"{self.tolerance_s * 1e3:g} ms"
        text = (
            f"matched {self.matched} of {self.estimates} estimated rows to gt.csv "
            f"({self.by_frame} by frame and timestamp, {self.by_timestamp} by timestamp only; "
            f"tolerance {tol}); {self.unmatched} unmatched"
        )
        if self.nothing_matched:
            text += f"\nwarning: {self.problem()}"
        elif self.by_timestamp:
            text += (
                f"\nwarning: {self.by_timestamp} estimated rows have frame numbers that disagree "
                "with gt.csv's timestamps (a dropped or extra frame?); they were matched by "
                "timestamp"
            )
        return text

    def problem(self) -> str:
        """Why nothing matched, as far as the counts tell (for an error or warning message)."""
        why = "no ground-truth row has the same object_id and frame or timestamp"
        if self.timestamp_mismatches and self.median_offset_s is not None:
            why = (
                f"at equal (frame, object_id) the timestamps differ by {self.median_offset_s:.6g} "
                "s (median): another clock, or another recording?"
            )
        return (
            f"none of the {self.estimates} estimated poses matches a ground-truth row within "
            f"{self.tolerance_s * 1e3:g} ms: {why}"
        )

    def to_json_dict(self) -> dict[str, Any]:
        """The ``matching`` block of metrics.json."""
        return {
            "timestamp_tolerance_s": self.tolerance_s,
            "estimates": self.estimates,
            "matched_by_frame": self.by_frame,
            "matched_by_timestamp": self.by_timestamp,
            "unmatched_estimates": self.unmatched,
            "gt_without_estimate": self.gt_without_estimate,
        }


def _key_match(gt: PoseTable, poses: PoseTable) -> np.ndarray:
    """(m,) index of the ground-truth row with each estimated row's ``(frame, object_id)``, -1
    if none. Raises InputError when a pair appears twice in one table."""
    frame = np.concatenate([np.asarray(gt.frame, np.int64), np.asarray(poses.frame, np.int64)])
    obj = np.concatenate(
        [np.asarray(gt.object_id, np.int64), np.asarray(poses.object_id, np.int64)]
    )
    n_gt = len(gt.frame)
    if frame.size == 0:
        return np.zeros(0, np.int64)
    # one int64 key per (frame, object_id): 1-D unique is much faster than unique(axis=0)
    obj_values, obj_code = np.unique(obj, return_inverse=True)
    keys = (frame - frame.min()) * obj_values.size + obj_code.reshape(-1)
    _, inverse = np.unique(keys, return_inverse=True)
    inverse = inverse.reshape(-1)
    gt_inv, est_inv = inverse[:n_gt], inverse[n_gt:]
    for inv, what in ((gt_inv, "ground truth"), (est_inv, "poses")):
        uniq, counts = np.unique(inv, return_counts=True)
        if np.any(counts > 1):
            row = np.nonzero(inverse == uniq[np.argmax(counts > 1)])[0][0]
            raise InputError(
                f"{what} has more than one row for frame {frame[row]}, object {obj[row]}"
            )
    gt_row_of_key = np.full(inverse.max() + 1, -1, dtype=np.int64)
    gt_row_of_key[gt_inv] = np.arange(n_gt)
    return gt_row_of_key[est_inv]


def _nearest_in_time(
    gt: PoseTable, poses: PoseTable, rows: np.ndarray, tolerance_s: float
) -> np.ndarray:
    """(r,) per estimated row in ``rows`` (r,) the same object's ground-truth row nearest in time
    when within ``tolerance_s`` (an earlier one on a tie), else -1."""
    out = np.full(rows.shape[0], -1, dtype=np.int64)
    gt_obj = np.asarray(gt.object_id, np.int64)
    gt_t = np.asarray(gt.timestamp, np.float64)
    est_obj = np.asarray(poses.object_id, np.int64)[rows]
    est_t = np.asarray(poses.timestamp, np.float64)[rows]
    for obj in np.unique(est_obj):
        candidates = np.nonzero((gt_obj == obj) & np.isfinite(gt_t))[0]
        if candidates.size == 0:
            continue
        order = candidates[np.argsort(gt_t[candidates], kind="stable")]
        times = gt_t[order]
        sel = np.nonzero(est_obj == obj)[0]
        pos = np.searchsorted(times, est_t[sel])
        lo = np.clip(pos - 1, 0, times.size - 1)
        hi = np.clip(pos, 0, times.size - 1)
        pick = np.where(np.abs(times[hi] - est_t[sel]) < np.abs(times[lo] - est_t[sel]), hi, lo)
        close = np.abs(times[pick] - est_t[sel]) <= tolerance_s
        out[sel] = np.where(close, order[pick], -1)
    return out


def match_estimates(
    gt: PoseTable, poses: PoseTable, tolerance_s: float = TIMESTAMP_TOLERANCE_S
) -> Matching:
    """Match the (m,) estimated rows ``poses`` to the (n,) ground-truth rows ``gt`` (see the
    module docstring for the rule).

    Raises:
        InputError: a ``(frame, object_id)`` pair appears twice in one table.
    """
    key_gt = _key_match(gt, poses)
    valid = np.asarray(poses.has_pose, dtype=bool)
    has_key = key_gt >= 0
    dt = np.full(key_gt.shape[0], np.nan)
    dt[has_key] = (
        np.asarray(poses.timestamp, np.float64)[has_key]
        - np.asarray(gt.timestamp, np.float64)[key_gt[has_key]]
    )
    agree = has_key & (~np.isfinite(dt) | (np.abs(dt) <= tolerance_s))
    by_frame = valid & agree
    gt_index = np.where(by_frame, key_gt, -1)
    taken = np.zeros(len(gt.frame), dtype=bool)
    taken[gt_index[by_frame]] = True

    rest = np.nonzero(valid & ~agree & np.isfinite(np.asarray(poses.timestamp, np.float64)))[0]
    nearest = _nearest_in_time(gt, poses, rest, tolerance_s)
    ok = nearest >= 0
    ok[ok] = ~taken[nearest[ok]]
    rest, nearest = rest[ok], nearest[ok]
    if rest.size:
        # two estimates for one ground-truth row: the nearer in time wins (then the earlier row)
        gap = np.abs(np.asarray(poses.timestamp, np.float64)[rest] - gt.timestamp[nearest])
        order = np.lexsort((rest, gap, nearest))
        _, first = np.unique(nearest[order], return_index=True)
        keep = order[first]
        gt_index[rest[keep]] = nearest[keep]

    matched = gt_index >= 0
    estimate_index = np.full(len(gt.frame), -1, dtype=np.int64)
    estimate_index[gt_index[matched]] = np.nonzero(matched)[0]
    mismatch = valid & has_key & ~agree
    estimates = int(np.count_nonzero(valid))
    n_frame = int(np.count_nonzero(by_frame))
    n_time = int(np.count_nonzero(matched)) - n_frame
    return Matching(
        estimate_index=estimate_index,
        gt_index=gt_index,
        tolerance_s=float(tolerance_s),
        estimates=estimates,
        by_frame=n_frame,
        by_timestamp=n_time,
        unmatched=estimates - n_frame - n_time,
        timestamp_mismatches=int(np.count_nonzero(mismatch)),
        median_offset_s=float(np.median(dt[mismatch])) if np.any(mismatch) else None,
    )
