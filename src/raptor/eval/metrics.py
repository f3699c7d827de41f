"""Summary metrics (:class:`Metrics`), the :class:`Report` and :func:`evaluate`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from raptor.eval.config import DEFAULT_CONFIG, EvalConfig
from raptor.eval.frames import FrameErrors, empty_errors, matched_frame_errors
from raptor.eval.matching import Matching

if TYPE_CHECKING:
    from raptor.io import PoseTable, Sequence

#: The error quantities of a metrics block and their units: ``(name, unit)``; the Metrics field
#: of statistic ``s`` is ``f"{name}_{s}_{unit}"`` and its metrics.json key ``f"{name}_{unit}"``.
QUANTITIES: tuple[tuple[str, str], ...] = (
    ("translation", "m"), ("rotation", "deg"), ("inplane", "m"), ("depth", "m")
)
#: The statistics of each quantity, in metrics.json order (``mean``, ``median`` first as before).
STATISTICS: tuple[str, ...] = ("mean", "median", "rmse", "max", "std")


@dataclass(frozen=True)
class Metrics:
    """Summary metrics of a set of ground-truth frames. Error statistics are None without estimates.

    Every error statistic is over the frames with an estimate: ``mean``, ``median``, ``rmse`` =
    ``sqrt(mean(e^2))``, ``max`` and ``std`` (population standard deviation, ``ddof=0``), as
    evo's APE reports them.

    Attributes:
        frames: number of ground-truth frames.
        estimates: how many of them have an estimate.
        coverage: ``estimates / frames``.
        translation_{mean,median,rmse,max,std}_m: translation error (m).
        rotation_{mean,median,rmse,max,std}_deg: rotation error (deg).
        inplane_{mean,median,rmse,max,std}_m: in-plane translation error (m).
        depth_{mean,median,rmse,max,std}_m: absolute depth error (m).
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
    translation_rmse_m: float | None = None
    translation_max_m: float | None = None
    translation_std_m: float | None = None
    rotation_rmse_deg: float | None = None
    rotation_max_deg: float | None = None
    rotation_std_deg: float | None = None
    inplane_rmse_m: float | None = None
    inplane_max_m: float | None = None
    inplane_std_m: float | None = None
    depth_rmse_m: float | None = None
    depth_max_m: float | None = None
    depth_std_m: float | None = None

    def to_json_dict(self) -> dict[str, Any]:
        """The metrics.json layout of one metrics block (NaN-free; null where undefined)."""
        block: dict[str, Any] = {
            "frames": self.frames, "estimates": self.estimates, "coverage": self.coverage
        }
        for name, unit in QUANTITIES:
            block[f"{name}_{unit}"] = {
                stat: getattr(self, f"{name}_{stat}_{unit}") for stat in STATISTICS
            }
        block["within_5deg_5cm"] = self.within_5deg_5cm
        block["within_5deg_5cm_of_estimates"] = self.within_5deg_5cm_of_estimates
        return block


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
        matching: how estimated rows were matched to ground-truth rows (None: not recorded).
    """

    protocol: str
    overall: Metrics
    classes: dict[str, Metrics]
    objects: dict[int, Metrics]
    object_classes: dict[int, str]
    errors: FrameErrors
    config: EvalConfig
    unmatched_estimates: int = 0
    matching: Matching | None = None

    def to_json_dict(self) -> dict[str, Any]:
        """``{"overall": M, "classes": {name: M}, "objects": {"<id>": M}, ...}``, NaN-free."""
        objects: dict[str, Any] = {}
        for object_id, metrics in self.objects.items():
            block = metrics.to_json_dict()
            block["class"] = self.object_classes[object_id]
            objects[str(object_id)] = block
        data: dict[str, Any] = {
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
        if self.matching is not None:
            data["matching"] = self.matching.to_json_dict()
        return data


# --------------------------------------------------------------------------------------------
# metrics


def error_statistics(values: np.ndarray) -> dict[str, float | None]:
    """``{"mean", "median", "rmse", "max", "std"}`` of the (k,) errors ``values`` (all None when
    k = 0); ``rmse = sqrt(mean(e^2))`` and ``std`` the population std, as evo's APE."""
    if values.size == 0:
        return dict.fromkeys(STATISTICS)
    return {
        "mean": float(np.mean(values)),
        "median": float(np.median(values)),
        "rmse": float(np.sqrt(np.mean(np.square(values)))),
        "max": float(np.max(values)),
        "std": float(np.std(values)),
    }


def compute_metrics(errors: FrameErrors, config: EvalConfig = DEFAULT_CONFIG) -> Metrics:
    """Metrics of a set of per-frame errors (all rows pooled)."""
    frames = len(errors)
    has = errors.has_estimate
    estimates = int(np.count_nonzero(has))
    t = errors.translation_m[has]
    r = errors.rotation_deg[has]
    values = {"translation": t, "rotation": r, "inplane": errors.inplane_m[has],
              "depth": np.abs(errors.depth_m[has])}
    stats: dict[str, float | None] = {}
    for name, unit in QUANTITIES:
        for stat, value in error_statistics(values[name]).items():
            stats[f"{name}_{stat}_{unit}"] = value
    within = (r <= config.rotation_threshold_deg) & (t <= config.translation_threshold_m)
    n_within = int(np.count_nonzero(within))
    return Metrics(
        frames=frames,
        estimates=estimates,
        coverage=estimates / frames if frames else 0.0,
        within_5deg_5cm=n_within / frames if frames else 0.0,
        within_5deg_5cm_of_estimates=n_within / estimates if estimates else None,
        **stats,
    )


def _mean_defined(values: list[float | None]) -> float | None:
    defined = [v for v in values if v is not None]
    return float(np.mean(defined)) if defined else None


def average_metrics(per_class: Mapping[str, Metrics]) -> Metrics:
    """NOCS / 6-PACK overall: every statistic (rmse, max and std too) averaged over the classes
    (classes without estimates are left out of the error averages); ``frames`` and
    ``estimates`` are totals."""
    blocks = list(per_class.values())
    if not blocks:
        return compute_metrics(empty_errors())
    fields = [f"{name}_{stat}_{unit}" for name, unit in QUANTITIES for stat in STATISTICS]
    stats = {f: _mean_defined([getattr(b, f) for b in blocks]) for f in fields}
    return Metrics(
        frames=sum(b.frames for b in blocks),
        estimates=sum(b.estimates for b in blocks),
        coverage=float(np.mean([b.coverage for b in blocks])),
        within_5deg_5cm=float(np.mean([b.within_5deg_5cm for b in blocks])),
        within_5deg_5cm_of_estimates=_mean_defined(
            [b.within_5deg_5cm_of_estimates for b in blocks]
        ),
        **stats,
    )


def evaluate(sequence: Sequence, poses: PoseTable, config: EvalConfig = DEFAULT_CONFIG) -> Report:
    """Evaluate estimated poses against the sequence's ground truth (see :mod:`raptor.eval`).

    Args:
        sequence: a loaded sequence with ``gt`` (gt.csv) and its object classes.
        poses: estimated poses (e.g. ``read_poses(poses.csv)``); rows with a NaN pose are not
            estimates.
        config: protocol, evaluation-only symmetry overrides, thresholds, timestamp tolerance.

    Returns:
        The report; :attr:`Report.matching` says how many estimates matched by frame, by
        timestamp, or not at all (``matching.nothing_matched`` when there are estimates and none
        matched: every frame then counts as missed).

    Raises:
        InputError: the sequence has no ground truth, a ground-truth class is unknown, or a
            ``(frame, object_id)`` pair appears twice in one table.
    """
    errors, matching = matched_frame_errors(sequence, poses, config)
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
        unmatched_estimates=matching.unmatched,
        matching=matching,
    )
