"""Pose-tracking evaluation: per-frame errors; metrics per object, class and overall; plots.

Matching (:mod:`raptor.eval.matching`)
    Ground-truth rows (``sequence.gt``) and estimated rows (a :class:`~raptor.io.PoseTable`, usually
    read from poses.csv) are matched by ``(frame, object_id)`` when their timestamps agree within
    :attr:`EvalConfig.timestamp_tolerance_s` (1 ms); where they do not (a frame dropped or inserted
    between the recording and the tracking run shifts the frame numbers), an estimate is matched to
    the same object's ground-truth row nearest in time, within the tolerance. An estimated row whose
    pose is not finite (status ``lost``) is not an estimate. Estimated rows without a ground-truth
    row are not scored; :attr:`Report.matching` counts them (and those matched by timestamp), and
    :func:`format_table` prints the counts, with a warning when nothing matched. Every ground-truth
    row is one evaluated frame.

Per-frame errors (for ground-truth rows that have an estimate)
    * translation: ``|p_est - p_gt|`` in metres;
    * in-plane / depth: the translation error split along the camera ray through the ground-truth
      position, ``r = p_gt / |p_gt|`` (camera frame): depth is ``(p_est - p_gt) . r`` (signed,
      positive = estimate farther than the truth; metrics use its absolute value) and in-plane is
      the norm of the component perpendicular to ``r``;
    * rotation in degrees: for a class with a symmetry axis ``a`` (object frame), the angle between
      ``R_gt a`` and ``R_est a`` (NOCS-REAL275 convention for bottle, bowl, can); otherwise the
      geodesic angle of ``R_gt^T R_est``, with ``q`` and ``-q`` the same rotation.
      :attr:`EvalConfig.symmetric_classes` overrides the class's own symmetry for evaluation only,
      e.g. ``{"quadrotor": "z"}`` (yaw-symmetric drone, as in the paper) or ``{"mug": "none"}``.

Metrics (:class:`Metrics`)
    ``frames`` counts ground-truth frames; ``coverage`` is the share of them with an estimate; the
    error statistics (mean, median, RMSE, max, population std, as evo's APE) are over frames that
    have an estimate (``None`` when there is none).
    ``within_5deg_5cm`` is the share of **ground-truth frames** that have an estimate with rotation
    error <= 5 deg and translation error <= 5 cm: a frame without an estimate counts as a miss, so a
    tracker cannot improve its score by dropping hard frames. This is the 6-PACK tracking
    convention, where the tracker reports every frame and 5deg5cm is the share of frames within
    both bounds.
    The share among frames with an estimate is also given (``within_5deg_5cm_of_estimates``).

Several sequences
    :func:`pooled_median_ci` gives the median of errors pooled over sequences with a
    seed-bootstrap interval (the sequence is the resampling unit), and :func:`median_ratio_ci`
    the ratio of two trackers' medians on the same sequences: how far a median from R
    simulated seeds can be trusted.

Protocols (:attr:`EvalConfig.protocol`)
    Per-object and per-class metrics always pool the frames of that object / class.
    ``"pooled"`` (default): the overall metrics pool all ground-truth frames.
    ``"nocs"``: the overall metrics are the average of the per-class metrics (each mean, median,
    coverage and share averaged over the classes; classes without estimates are left out of the
    error averages), as the NOCS-REAL275 / 6-PACK tables report ("per class, then over classes");
    ``frames`` is still the total.
"""


from raptor.eval.config import PROTOCOLS, TIMESTAMP_TOLERANCE_S, EvalConfig, Protocol
from raptor.eval.frames import (
    FrameErrors,
    frame_errors,
    matched_frame_errors,
    rotation_errors_deg,
    translation_errors,
)
from raptor.eval.intervals import MedianInterval, median_ratio_ci, pooled_median_ci
from raptor.eval.matching import Matching, match_estimates
from raptor.eval.metrics import (
    QUANTITIES,
    STATISTICS,
    Metrics,
    Report,
    average_metrics,
    compute_metrics,
    error_statistics,
    evaluate,
)
from raptor.eval.report import (
    CDF_CLIP_MARGIN,
    CDF_CLIP_PERCENTILE,
    ERRORS_FILE,
    METRICS_FILE,
    PLOT_INPLANE_DEPTH,
    PLOT_ROTATION,
    PLOT_TRANSLATION,
    cdf_x_limit,
    format_table,
    write_report,
)

__all__ = [
    "CDF_CLIP_MARGIN",
    "CDF_CLIP_PERCENTILE",
    "ERRORS_FILE",
    "METRICS_FILE",
    "PLOT_INPLANE_DEPTH",
    "PLOT_ROTATION",
    "PLOT_TRANSLATION",
    "PROTOCOLS",
    "QUANTITIES",
    "STATISTICS",
    "TIMESTAMP_TOLERANCE_S",
    "EvalConfig",
    "FrameErrors",
    "Matching",
    "MedianInterval",
    "Metrics",
    "Protocol",
    "Report",
    "average_metrics",
    "cdf_x_limit",
    "compute_metrics",
    "error_statistics",
    "evaluate",
    "format_table",
    "frame_errors",
    "match_estimates",
    "matched_frame_errors",
    "median_ratio_ci",
    "pooled_median_ci",
    "rotation_errors_deg",
    "translation_errors",
    "write_report",
]
