"""Pose-tracking evaluation: per-frame errors; metrics per object, class and overall; plots.

Matching
    Ground-truth rows (``sequence.gt``) and estimated rows (a :class:`~raptor.io.PoseTable`, usually
    read from poses.csv) are matched by ``(frame, object_id)``. An estimated row whose pose is not
    finite (status ``lost``) is not an estimate. Estimated rows without a ground-truth row are
    ignored (counted in :attr:`Report.unmatched_estimates`). Every ground-truth row is one evaluated
    frame.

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
    error means and medians are over frames that have an estimate (``None`` when there is none).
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

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from raptor.errors import InputError

if TYPE_CHECKING:
    from raptor.io import PoseTable, Sequence

Protocol = Literal["pooled", "nocs"]
PROTOCOLS: tuple[str, ...] = ("pooled", "nocs")

_AXES: dict[str, np.ndarray] = {
    "x": np.array([1.0, 0.0, 0.0]),
    "y": np.array([0.0, 1.0, 0.0]),
    "z": np.array([0.0, 0.0, 1.0]),
}

#: File names written by :func:`write_report`.
METRICS_FILE = "metrics.json"
ERRORS_FILE = "errors.csv"
PLOT_TRANSLATION = "cdf_translation.png"
PLOT_ROTATION = "cdf_rotation.png"
PLOT_INPLANE_DEPTH = "cdf_inplane_depth.png"


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation settings.

    Attributes:
        protocol: ``"pooled"`` (overall pools all frames) or ``"nocs"`` (overall = average of the
            per-class metrics).
        symmetric_classes: class name -> ``"x" | "y" | "z" | "none"``: the rotation error of that
            class uses this symmetry axis (or, for ``"none"``, the full geodesic angle) instead of
            the class's own ``symmetry``; for evaluation only.
        rotation_threshold_deg: the rotation bound of the ``within_5deg_5cm`` share.
        translation_threshold_m: the translation bound of the ``within_5deg_5cm`` share.
    """

    protocol: Protocol = "pooled"
    symmetric_classes: Mapping[str, str] = field(default_factory=dict)
    rotation_threshold_deg: float = 5.0
    translation_threshold_m: float = 0.05

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise InputError(
                f"unknown evaluation protocol {self.protocol!r}; use one of {PROTOCOLS}"
            )
        for name, axis in self.symmetric_classes.items():
            if axis not in (*_AXES, "none"):
                raise InputError(
                    f"symmetry axis for class {name!r} must be x, y, z or none, not {axis!r}"
                )
        if not (self.rotation_threshold_deg > 0 and self.translation_threshold_m > 0):
            raise InputError("evaluation thresholds must be positive")


@dataclass(frozen=True)
class FrameErrors:
    """Per-frame errors, one entry per ground-truth row (NaN where there is no estimate).

    Attributes:
        frame: (k,) int64 frame index.
        object_id: (k,) int64.
        class_name: (k,) str, the ground-truth class.
        has_estimate: (k,) bool.
        translation_m: (k,) ``|p_est - p_gt|``.
        rotation_deg: (k,) rotation error (symmetry-aware, see the module docstring).
        inplane_m: (k,) translation error perpendicular to the camera ray through ``p_gt``.
        depth_m: (k,) signed translation error along that ray (positive = estimate too far).
    """

    frame: np.ndarray
    object_id: np.ndarray
    class_name: np.ndarray
    has_estimate: np.ndarray
    translation_m: np.ndarray
    rotation_deg: np.ndarray
    inplane_m: np.ndarray
    depth_m: np.ndarray

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def select(self, mask: np.ndarray) -> FrameErrors:
        """The rows where the (k,) boolean ``mask`` is true."""
        return FrameErrors(
            frame=self.frame[mask],
            object_id=self.object_id[mask],
            class_name=self.class_name[mask],
            has_estimate=self.has_estimate[mask],
            translation_m=self.translation_m[mask],
            rotation_deg=self.rotation_deg[mask],
            inplane_m=self.inplane_m[mask],
            depth_m=self.depth_m[mask],
        )


@dataclass(frozen=True)
class Metrics:
    """Summary metrics of a set of ground-truth frames. Error statistics are None without estimates.

    Attributes:
        frames: number of ground-truth frames.
        estimates: how many of them have an estimate.
        coverage: ``estimates / frames``.
        translation_mean_m, translation_median_m: translation error (m).
        rotation_mean_deg, rotation_median_deg: rotation error (deg).
        inplane_mean_m, inplane_median_m: in-plane translation error (m).
        depth_mean_m, depth_median_m: absolute depth error (m).
        within_5deg_5cm: share of ground-truth frames with an estimate within both bounds.
        within_5deg_5cm_of_estimates: the same share among frames with an estimate (None if none).
    """

    frames: int
    estimates: int
    coverage: float
    translation_mean_m: float | None
    translation_median_m: float | None
    rotation_mean_deg: float | None
    rotation_median_deg: float | None
    inplane_mean_m: float | None
    inplane_median_m: float | None
    depth_mean_m: float | None
    depth_median_m: float | None
    within_5deg_5cm: float
    within_5deg_5cm_of_estimates: float | None

    def to_json_dict(self) -> dict[str, Any]:
        """The metrics.json layout of one metrics block (NaN-free; null where undefined)."""
        return {
            "frames": self.frames,
            "estimates": self.estimates,
            "coverage": self.coverage,
            "translation_m": {"mean": self.translation_mean_m, "median": self.translation_median_m},
            "rotation_deg": {"mean": self.rotation_mean_deg, "median": self.rotation_median_deg},
            "inplane_m": {"mean": self.inplane_mean_m, "median": self.inplane_median_m},
            "depth_m": {"mean": self.depth_mean_m, "median": self.depth_median_m},
            "within_5deg_5cm": self.within_5deg_5cm,
            "within_5deg_5cm_of_estimates": self.within_5deg_5cm_of_estimates,
        }


@dataclass(frozen=True)
class Report:
    """The result of :func:`evaluate`.

    Attributes:
        protocol: how :attr:`overall` was formed (``"pooled"`` or ``"nocs"``).
        overall: overall metrics.
        classes: class name -> metrics pooled over that class's frames (sorted by name).
        objects: object id -> metrics of that object (sorted by id).
        object_classes: object id -> its ground-truth class.
        errors: the per-frame errors behind the metrics.
        config: the settings used.
        unmatched_estimates: estimated rows with a pose but no ground-truth row.
    """

    protocol: str
    overall: Metrics
    classes: dict[str, Metrics]
    objects: dict[int, Metrics]
    object_classes: dict[int, str]
    errors: FrameErrors
    config: EvalConfig
    unmatched_estimates: int = 0

    def to_json_dict(self) -> dict[str, Any]:
        """``{"overall": M, "classes": {name: M}, "objects": {"<id>": M}, ...}``, NaN-free."""
        objects: dict[str, Any] = {}
        for object_id, metrics in self.objects.items():
            block = metrics.to_json_dict()
            block["class"] = self.object_classes[object_id]
            objects[str(object_id)] = block
        return {
            "overall": self.overall.to_json_dict(),
            "classes": {name: m.to_json_dict() for name, m in self.classes.items()},
            "objects": objects,
            "protocol": self.protocol,
            "thresholds": {
                "rotation_deg": self.config.rotation_threshold_deg,
                "translation_m": self.config.translation_threshold_m,
            },
            "unmatched_estimates": self.unmatched_estimates,
        }


# --------------------------------------------------------------------------------------------
# per-frame errors (vectorised)


def rotation_errors_deg(
    q_gt: np.ndarray, q_est: np.ndarray, symmetry_axis: np.ndarray | None = None
) -> np.ndarray:
    """Rotation error in degrees between (k, 4) xyzw quaternions ``q_gt`` and ``q_est``.

    ``symmetry_axis``: None for the geodesic angle (``q`` and ``-q`` equal), a (3,) unit axis in the
    object frame shared by all rows, or a (k, 3) array of per-row axes where a row of NaN (or zeros)
    means "no symmetry" for that row. With an axis ``a`` the error is the angle between ``R_gt a``
    and ``R_est a``.
    """
    from raptor.geometry import matrix_from_quat, quat_angle_between

    q_gt = np.asarray(q_gt, dtype=np.float64)
    q_est = np.asarray(q_est, dtype=np.float64)
    geodesic = np.asarray(quat_angle_between(q_gt, q_est), dtype=np.float64)
    if symmetry_axis is None:
        return np.degrees(geodesic)
    axes = np.broadcast_to(np.asarray(symmetry_axis, dtype=np.float64), (*q_gt.shape[:-1], 3))
    finite_axes = np.nan_to_num(axes)
    symmetric = np.all(np.isfinite(axes), axis=-1) & (np.linalg.norm(finite_axes, axis=-1) > 0)
    safe_axes = np.where(symmetric[..., None], finite_axes, 0.0)
    a_gt = np.einsum("...ij,...j->...i", matrix_from_quat(q_gt), safe_axes)
    a_est = np.einsum("...ij,...j->...i", matrix_from_quat(q_est), safe_axes)
    axis_angle = np.arctan2(
        np.linalg.norm(np.cross(a_gt, a_est), axis=-1), np.einsum("...i,...i->...", a_gt, a_est)
    )
    return np.degrees(np.where(symmetric, axis_angle, geodesic))


def translation_errors(
    p_gt: np.ndarray, p_est: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Translation errors of (k, 3) camera-frame positions.

    Returns ``(total_m, inplane_m, depth_m)``, each (k,): the norm of ``e = p_est - p_gt``; the norm
    of its component perpendicular to the camera ray ``r = p_gt / |p_gt|``; and the signed component
    ``e . r`` along it (positive = estimate farther away).
    """
    p_gt = np.asarray(p_gt, dtype=np.float64)
    e = np.asarray(p_est, dtype=np.float64) - p_gt
    norm_gt = np.linalg.norm(p_gt, axis=-1, keepdims=True)
    ray = p_gt / np.where(norm_gt > 0, norm_gt, 1.0)
    ray = np.where(norm_gt > 0, ray, np.array([0.0, 0.0, 1.0]))  # degenerate: use the optical axis
    depth = np.einsum("...i,...i->...", e, ray)
    inplane = np.linalg.norm(e - depth[..., None] * ray, axis=-1)
    return np.linalg.norm(e, axis=-1), inplane, depth


def _symmetry_axes(
    class_name: np.ndarray, sequence: Sequence, config: EvalConfig
) -> np.ndarray:
    """(k, 3) symmetry axis per ground-truth row (NaN rows: not symmetric)."""
    axes = np.full((class_name.shape[0], 3), np.nan)
    for name in np.unique(class_name):
        name = str(name)
        override = config.symmetric_classes.get(name)
        axis: np.ndarray | None
        if override is not None:
            axis = None if override == "none" else _AXES[override]
        else:
            cls = sequence.classes.get(name)
            if cls is None:
                raise InputError(
                    f"ground truth has class {name!r}, which objects.yaml does not define",
                    sequence.root / "gt.csv",
                )
            axis = None if cls.symmetry_axis is None else np.asarray(cls.symmetry_axis, float)
        if axis is not None:
            axes[class_name == name] = axis / np.linalg.norm(axis)
    return axes


def _match(gt: PoseTable, poses: PoseTable) -> tuple[np.ndarray, int]:
    """Index into ``poses`` of each gt row's estimate (-1 if none), and the unmatched count."""
    frame = np.concatenate([np.asarray(gt.frame, np.int64), np.asarray(poses.frame, np.int64)])
    obj = np.concatenate(
        [np.asarray(gt.object_id, np.int64), np.asarray(poses.object_id, np.int64)]
    )
    n_gt = len(gt.frame)
    if frame.size == 0:
        return np.zeros(0, np.int64), 0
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
    valid = np.all(np.isfinite(poses.position), axis=-1) & np.all(
        np.isfinite(poses.quat_xyzw), axis=-1
    )
    lookup = np.full(inverse.max() + 1, -1, dtype=np.int64)
    lookup[est_inv[valid]] = np.nonzero(valid)[0]
    match = lookup[gt_inv]
    in_gt = np.zeros(inverse.max() + 1, dtype=bool)
    in_gt[gt_inv] = True
    unmatched = int(np.count_nonzero(valid & ~in_gt[est_inv]))
    return match, unmatched


def frame_errors(
    sequence: Sequence, poses: PoseTable, config: EvalConfig = EvalConfig()
) -> tuple[FrameErrors, int]:
    """Per-frame errors of ``poses`` against ``sequence.gt``; also the unmatched estimate count."""
    gt = sequence.gt
    if gt is None:
        raise InputError(
            "the sequence has no ground truth to evaluate against", sequence.root / "gt.csv"
        )
    match, unmatched = _match(gt, poses)
    has = match >= 0
    k = match.shape[0]
    class_name = np.asarray(gt.class_name).astype(str)
    translation = np.full(k, np.nan)
    inplane = np.full(k, np.nan)
    depth = np.full(k, np.nan)
    rotation = np.full(k, np.nan)
    if np.any(has):
        idx = match[has]
        t, ip, d = translation_errors(gt.position[has], poses.position[idx])
        translation[has], inplane[has], depth[has] = t, ip, d
        axes = _symmetry_axes(class_name[has], sequence, config)
        rotation[has] = rotation_errors_deg(gt.quat_xyzw[has], poses.quat_xyzw[idx], axes)
    errors = FrameErrors(
        frame=np.asarray(gt.frame, np.int64),
        object_id=np.asarray(gt.object_id, np.int64),
        class_name=class_name,
        has_estimate=has,
        translation_m=translation,
        rotation_deg=rotation,
        inplane_m=inplane,
        depth_m=depth,
    )
    return errors, unmatched


# --------------------------------------------------------------------------------------------
# metrics


def _stat(values: np.ndarray, fn: str) -> float | None:
    if values.size == 0:
        return None
    return float(np.mean(values) if fn == "mean" else np.median(values))


def compute_metrics(errors: FrameErrors, config: EvalConfig = EvalConfig()) -> Metrics:
    """Metrics of a set of per-frame errors (all rows pooled)."""
    frames = len(errors)
    has = errors.has_estimate
    estimates = int(np.count_nonzero(has))
    t = errors.translation_m[has]
    r = errors.rotation_deg[has]
    ip = errors.inplane_m[has]
    d = np.abs(errors.depth_m[has])
    within = (r <= config.rotation_threshold_deg) & (t <= config.translation_threshold_m)
    n_within = int(np.count_nonzero(within))
    return Metrics(
        frames=frames,
        estimates=estimates,
        coverage=estimates / frames if frames else 0.0,
        translation_mean_m=_stat(t, "mean"),
        translation_median_m=_stat(t, "median"),
        rotation_mean_deg=_stat(r, "mean"),
        rotation_median_deg=_stat(r, "median"),
        inplane_mean_m=_stat(ip, "mean"),
        inplane_median_m=_stat(ip, "median"),
        depth_mean_m=_stat(d, "mean"),
        depth_median_m=_stat(d, "median"),
        within_5deg_5cm=n_within / frames if frames else 0.0,
        within_5deg_5cm_of_estimates=n_within / estimates if estimates else None,
    )


def _mean_defined(values: list[float | None]) -> float | None:
    defined = [v for v in values if v is not None]
    return float(np.mean(defined)) if defined else None


def average_metrics(per_class: Mapping[str, Metrics]) -> Metrics:
    """NOCS / 6-PACK overall: every statistic averaged over the classes (classes without estimates
    are left out of the error averages); ``frames`` and ``estimates`` are totals."""
    blocks = list(per_class.values())
    if not blocks:
        return compute_metrics(_empty_errors())

    def avg(attr: str) -> float | None:
        return _mean_defined([getattr(b, attr) for b in blocks])

    return Metrics(
        frames=sum(b.frames for b in blocks),
        estimates=sum(b.estimates for b in blocks),
        coverage=float(np.mean([b.coverage for b in blocks])),
        translation_mean_m=avg("translation_mean_m"),
        translation_median_m=avg("translation_median_m"),
        rotation_mean_deg=avg("rotation_mean_deg"),
        rotation_median_deg=avg("rotation_median_deg"),
        inplane_mean_m=avg("inplane_mean_m"),
        inplane_median_m=avg("inplane_median_m"),
        depth_mean_m=avg("depth_mean_m"),
        depth_median_m=avg("depth_median_m"),
        within_5deg_5cm=float(np.mean([b.within_5deg_5cm for b in blocks])),
        within_5deg_5cm_of_estimates=avg("within_5deg_5cm_of_estimates"),
    )


def _empty_errors() -> FrameErrors:
    z = np.zeros(0)
    return FrameErrors(
        frame=np.zeros(0, np.int64),
        object_id=np.zeros(0, np.int64),
        class_name=np.zeros(0, dtype=str),
        has_estimate=np.zeros(0, bool),
        translation_m=z,
        rotation_deg=z,
        inplane_m=z,
        depth_m=z,
    )


def evaluate(sequence: Sequence, poses: PoseTable, config: EvalConfig = EvalConfig()) -> Report:
    """Evaluate estimated poses against the sequence's ground truth (see the module docstring).

    Args:
        sequence: a loaded sequence with ``gt`` (gt.csv) and its object classes.
        poses: estimated poses (e.g. ``read_poses(poses.csv)``); rows with a NaN pose are not
            estimates.
        config: protocol, evaluation-only symmetry overrides, thresholds.

    Raises:
        InputError: the sequence has no ground truth, a ground-truth class is unknown, or a
            ``(frame, object_id)`` pair appears twice in one table.
    """
    errors, unmatched = frame_errors(sequence, poses, config)
    classes = {
        str(name): compute_metrics(errors.select(errors.class_name == name), config)
        for name in sorted(np.unique(errors.class_name).tolist())
    }
    objects: dict[int, Metrics] = {}
    object_classes: dict[int, str] = {}
    for object_id in sorted(int(i) for i in np.unique(errors.object_id)):
        sel = errors.object_id == object_id
        objects[object_id] = compute_metrics(errors.select(sel), config)
        object_classes[object_id] = str(errors.class_name[np.argmax(sel)])
    overall = (
        average_metrics(classes) if config.protocol == "nocs" else compute_metrics(errors, config)
    )
    return Report(
        protocol=config.protocol,
        overall=overall,
        classes=classes,
        objects=objects,
        object_classes=object_classes,
        errors=errors,
        config=config,
        unmatched_estimates=unmatched,
    )


# --------------------------------------------------------------------------------------------
# output


def _fmt(value: float | None, scale: float = 1.0, digits: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value * scale:.{digits}f}"


def format_table(report: Report) -> str:
    """An aligned text table: one row for overall, each class and each object."""
    header = (
        "name", "frames", "cover%", "t_mean_m", "t_med_m", "r_mean_deg", "r_med_deg",
        "inplane_med_m", "depth_med_m", "5deg5cm%",
    )

    def row(name: str, m: Metrics) -> tuple[str, ...]:
        return (
            name,
            str(m.frames),
            _fmt(m.coverage, 100.0, 1),
            _fmt(m.translation_mean_m),
            _fmt(m.translation_median_m),
            _fmt(m.rotation_mean_deg, digits=2),
            _fmt(m.rotation_median_deg, digits=2),
            _fmt(m.inplane_median_m),
            _fmt(m.depth_median_m),
            _fmt(m.within_5deg_5cm, 100.0, 1),
        )

    rows = [row(f"overall ({report.protocol})", report.overall)]
    rows += [row(f"class {name}", m) for name, m in report.classes.items()]
    rows += [
        row(f"object {oid} ({report.object_classes[oid]})", m) for oid, m in report.objects.items()
    ]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: tuple[str, ...]) -> str:
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)]
        return "  ".join([first, *rest])

    out = [line(header), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in rows]
    return "\n".join(out)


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


def _ecdf(values: np.ndarray, total: int) -> tuple[np.ndarray, np.ndarray]:
    """Step points of the empirical CDF of ``values`` as a share of ``total`` frames."""
    x = np.sort(values)
    y = np.arange(1, x.size + 1) / max(total, 1)
    return np.concatenate([[0.0], x]), np.concatenate([[0.0], y])


def write_report(report: Report, out_dir: str | Path) -> list[Path]:
    """Write metrics.json, errors.csv (per-frame errors) and the three CDF plots into ``out_dir``.

    The plots (like Fig. 4 of the MSL-RAPTOR paper) show, per class, the share of ground-truth
    frames whose error is below x: translation, rotation, and in-plane (solid) vs absolute depth
    (dashed). Frames without an estimate never count, so a curve levels off at the coverage.

    Returns:
        the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    metrics_path = out / METRICS_FILE
    metrics_path.write_text(
        json.dumps(report.to_json_dict(), indent=2, allow_nan=False) + "\n", encoding="utf-8"
    )
    written.append(metrics_path)

    errors_path = out / ERRORS_FILE
    written.append(_write_errors_csv(report.errors, errors_path))

    written += _plot_cdfs(report, out)
    return written


def _write_errors_csv(errors: FrameErrors, path: Path) -> Path:
    lines = ["frame,object_id,class,translation_m,rotation_deg,inplane_m,depth_m"]
    for i in range(len(errors)):
        vals = [
            errors.translation_m[i], errors.rotation_deg[i], errors.inplane_m[i], errors.depth_m[i]
        ]
        cells = ["" if not np.isfinite(v) else f"{v:.9g}" for v in vals]
        lines.append(
            f"{errors.frame[i]},{errors.object_id[i]},{errors.class_name[i]}," + ",".join(cells)
        )
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _plot_cdfs(report: Report, out: Path) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    errors = report.errors
    names = list(report.classes)
    colors = [f"C{i % 10}" for i in range(len(names))]
    specs = [
        (PLOT_TRANSLATION, "translation error [m]", [("translation_m", "-", "")]),
        (PLOT_ROTATION, "rotation error [deg]", [("rotation_deg", "-", "")]),
        (
            PLOT_INPLANE_DEPTH,
            "translation error [m]",
            [("inplane_m", "-", " in-plane"), ("depth_m", "--", " depth")],
        ),
    ]
    paths: list[Path] = []
    for filename, xlabel, curves in specs:
        fig = Figure(figsize=(5.0, 3.8), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        drawn: list[tuple[str, str, str, np.ndarray, int]] = []
        for name, color in zip(names, colors, strict=True):
            sel = errors.class_name == name
            total = int(np.count_nonzero(sel))
            for attr, style, suffix in curves:
                values = np.abs(getattr(errors, attr)[sel & errors.has_estimate])
                drawn.append((f"{name}{suffix}", style, color, values, total))
        finite = [v for *_, v, _ in drawn if v.size]
        x_max = max((float(np.percentile(v, 98)) for v in finite), default=0.0)
        x_right = x_max * 1.1 if x_max > 0 else 1.0
        for label, style, color, values, total in drawn:
            x, y = _ecdf(values, total)
            # continue each curve flat to the right edge: it levels off at the coverage
            x = np.append(x, max(x_right, float(x[-1])))
            y = np.append(y, y[-1])
            ax.step(x, y, where="post", linestyle=style, color=color, label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("share of frames")
        ax.set_ylim(0.0, 1.02)
        ax.set_xlim(0.0, x_right)
        ax.grid(True, alpha=0.3)
        if names:
            ax.legend(fontsize="small", loc="lower right")
        fig.tight_layout()
        path = out / filename
        fig.savefig(path)
        paths.append(path)
    return paths
