"""Detection checks (Sec. 3.4 of the MSL-RAPTOR paper).

A detection is accepted only when

* its class is one the tracker knows (when a class library is given),
* its confidence is at least the minimum,
* the aspect ratio ``w / h`` of its axis-aligned box lies within the class's bounds
  (``ObjectClass.aspect_ratio``; no bounds, no check),
* it is at least ``min_edge_px`` pixels from every image edge, measured against the camera's
  real image size (the reference code hard-codes 640 x 480).

Each threshold can be overridden per class. Every rejection is logged at debug level with its
reason and returned with it.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field

from raptor.camera import Camera
from raptor.frontend.detect import Detection
from raptor.objects import ObjectClass

__all__ = [
    "CheckResult",
    "ClassCheck",
    "DetectionCheckConfig",
    "RejectedDetection",
    "check_detection",
    "check_detections",
]

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class ClassCheck:
    """Per-class overrides; a None field uses the class library / global value.

    ``aspect_ratio=(0.0, inf)`` disables the aspect check for the class.
    """

    min_score: float | None = None
    min_edge_px: float | None = None
    aspect_ratio: tuple[float, float] | None = None


@dataclass(frozen=True)
class DetectionCheckConfig:
    """Thresholds of the detection checks.

    Attributes:
        min_score: minimum confidence (the reference uses 0.5).
        min_edge_px: minimum distance in pixels between the box and each image edge (reference:
            5); the box must satisfy ``x0 >= m``, ``y0 >= m``, ``x1 <= W-1-m``, ``y1 <= H-1-m``.
        use_class_aspect_ratio: check ``w / h`` against ``ObjectClass.aspect_ratio``.
        reject_unknown_classes: reject classes missing from the class library (when given).
        per_class: class name -> :class:`ClassCheck` overrides.
    """

    min_score: float = 0.5
    min_edge_px: float = 5.0
    use_class_aspect_ratio: bool = True
    reject_unknown_classes: bool = True
    per_class: Mapping[str, ClassCheck] = field(default_factory=dict)


@dataclass(frozen=True)
class RejectedDetection:
    """A detection that failed a check, and why (human-readable)."""

    detection: Detection
    reason: str


@dataclass(frozen=True)
class CheckResult:
    """``accepted`` detections (input order) and ``rejected`` ones with their reasons."""

    accepted: list[Detection]
    rejected: list[RejectedDetection]


def _image_size(camera: Camera | tuple[int, int]) -> tuple[int, int]:
    if isinstance(camera, Camera):
        return int(camera.width), int(camera.height)
    width, height = camera
    return int(width), int(height)


def check_detection(
    detection: Detection,
    camera: Camera | tuple[int, int],
    classes: Mapping[str, ObjectClass] | None = None,
    config: DetectionCheckConfig | None = None,
) -> str | None:
    """The reason ``detection`` fails the checks, or None when it passes.

    ``camera`` is a :class:`~raptor.camera.Camera` or an image size ``(width, height)``.
    """
    config = config or DetectionCheckConfig()
    width, height = _image_size(camera)
    name = detection.class_name
    obj = classes.get(name) if classes is not None else None
    if classes is not None and obj is None and config.reject_unknown_classes:
        return f"class {name!r} is not in the object library"
    override = config.per_class.get(name, ClassCheck())

    min_score = override.min_score if override.min_score is not None else config.min_score
    if detection.score < min_score:
        return f"score {detection.score:.3f} < minimum {min_score:.3f}"

    bounds = override.aspect_ratio
    if bounds is None and config.use_class_aspect_ratio and obj is not None:
        bounds = obj.aspect_ratio
    if bounds is not None:
        ratio = detection.width / detection.height
        lo, hi = bounds
        if not lo <= ratio <= hi:
            return f"aspect ratio w/h {ratio:.3f} outside [{lo:g}, {hi:g}]"

    m = override.min_edge_px if override.min_edge_px is not None else config.min_edge_px
    x0, y0, x1, y1 = (float(v) for v in detection.box_xyxy)
    gaps = {"left": x0, "top": y0, "right": width - 1.0 - x1, "bottom": height - 1.0 - y1}
    edge, gap = min(gaps.items(), key=lambda kv: kv[1])
    if gap < m:
        return f"{gap:.1f} px from the {edge} edge of the {width}x{height} image (minimum {m:g})"
    return None


def check_detections(
    detections: list[Detection],
    camera: Camera | tuple[int, int],
    classes: Mapping[str, ObjectClass] | None = None,
    config: DetectionCheckConfig | None = None,
) -> CheckResult:
    """Split ``detections`` into accepted and rejected (with reasons, also logged at debug)."""
    accepted: list[Detection] = []
    rejected: list[RejectedDetection] = []
    for det in detections:
        reason = check_detection(det, camera, classes, config)
        if reason is None:
            accepted.append(det)
        else:
            log.debug("detection rejected: %r: %s", det, reason)
            rejected.append(RejectedDetection(det, reason))
    return CheckResult(accepted, rejected)
