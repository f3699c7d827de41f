"""Adapters for OpenCV's trackers, each followed by the shared silhouette step.

Classical (no weights): ``csrt``, ``kcf``, ``mil`` (``cv2.TrackerCSRT/KCF/MIL.create()``) and
``medianflow``, ``mosse`` (``cv2.legacy``, opencv-contrib). Learned, with user-supplied ONNX
files: ``nano`` (``backbone``, ``neckhead``), ``vit`` (``net``), ``dasiamrpn`` (``model``,
``kernel_cls1``, ``kernel_r1``); a missing file raises :class:`~raptor.errors.InputError`
naming it.

OpenCV trackers report an axis-aligned box. The adapter runs the silhouette step
(:func:`~raptor.frontend.track.silhouette.extract_silhouette`) on that box and reports the
min-area rectangle of the silhouette when it is consistent with the tracker's box (else the
axis-aligned box, angle 0, with a lower score). Score: the tracker's own confidence where it
gives one (Nano, Vit, DaSiamRPN via ``getTrackingScore``; 1 or 0 from ``update``'s flag for
the classical ones) times the colour agreement of the silhouette.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from raptor.errors import InputError
from raptor.frontend.track import (
    TrackPrior,
    TrackResult,
    as_angled_box,
    options_from_mapping,
    register_tracker,
)
from raptor.frontend.track.silhouette import ColourModel, SilhouetteConfig, extract_silhouette
from raptor.geometry import box_corners, canonical_box

__all__ = ["CLASSICAL", "LEARNED", "OpenCVTracker", "OpenCVTrackerConfig", "create_cv_tracker"]

#: Classical trackers: name -> constructor.
CLASSICAL: dict[str, Callable[[], Any]] = {}
if hasattr(cv2, "TrackerCSRT"):
    CLASSICAL["csrt"] = cv2.TrackerCSRT.create
if hasattr(cv2, "TrackerKCF"):
    CLASSICAL["kcf"] = cv2.TrackerKCF.create
if hasattr(cv2, "TrackerMIL"):
    CLASSICAL["mil"] = cv2.TrackerMIL.create
if hasattr(cv2, "legacy"):
    if hasattr(cv2.legacy, "TrackerMedianFlow_create"):
        CLASSICAL["medianflow"] = cv2.legacy.TrackerMedianFlow_create
    if hasattr(cv2.legacy, "TrackerMOSSE_create"):
        CLASSICAL["mosse"] = cv2.legacy.TrackerMOSSE_create

#: Learned trackers: name -> the model-file parameters they need.
LEARNED: dict[str, tuple[str, ...]] = {
    "nano": ("backbone", "neckhead"),
    "vit": ("net",),
    "dasiamrpn": ("model", "kernel_cls1", "kernel_r1"),
}


@dataclass(frozen=True)
class OpenCVTrackerConfig:
    """Options of :class:`OpenCVTracker`.

    Attributes:
        name: one of :data:`CLASSICAL` or :data:`LEARNED`.
        models: model file paths for a learned tracker (parameter name -> path).
        max_area_ratio: silhouette box area / tracker box area bound for accepting it.
        max_centre_shift: silhouette centre offset bound (share of the box's larger side).
        silhouette: silhouette step options.
    """

    name: str
    models: Mapping[str, str] = field(default_factory=dict)
    max_area_ratio: float = 2.0
    max_centre_shift: float = 0.35
    silhouette: SilhouetteConfig = field(default_factory=SilhouetteConfig)


def create_cv_tracker(name: str, models: Mapping[str, str] | None = None) -> Any:
    """The OpenCV tracker object for ``name``.

    Raises:
        InputError: unknown name, a required model path not given or its file missing.
    """
    models = dict(models or {})
    if name in CLASSICAL:
        return CLASSICAL[name]()
    if name not in LEARNED:
        raise InputError(f"unknown OpenCV tracker {name!r}")
    needed = LEARNED[name]
    for key in needed:
        if key not in models:
            raise InputError(f"tracker {name!r} needs the ONNX model path {key!r} "
                             f"(give {', '.join(needed)})")
        if not Path(models[key]).is_file():
            raise InputError(f"tracker {name!r}: model file not found ({key})", models[key])
    extra = set(models) - set(needed)
    if extra:
        raise InputError(f"tracker {name!r} takes no model {', '.join(sorted(extra))}")
    if name == "nano":
        p = cv2.TrackerNano_Params()  # type: ignore[attr-defined]
        p.backbone, p.neckhead = str(models["backbone"]), str(models["neckhead"])
        return cv2.TrackerNano.create(p)
    if name == "vit":
        p = cv2.TrackerVit_Params()  # type: ignore[attr-defined]
        p.net = str(models["net"])
        return cv2.TrackerVit.create(p)
    p = cv2.TrackerDaSiamRPN_Params()  # type: ignore[attr-defined]
    p.model = str(models["model"])
    p.kernel_cls1, p.kernel_r1 = str(models["kernel_cls1"]), str(models["kernel_r1"])
    return cv2.TrackerDaSiamRPN.create(p)


def _xywh(box: np.ndarray, shape: tuple[int, ...]) -> tuple[int, int, int, int]:
    c = box_corners(box)
    x0 = int(np.clip(np.floor(c[:, 0].min() + 0.5), 0, shape[1] - 2))
    y0 = int(np.clip(np.floor(c[:, 1].min() + 0.5), 0, shape[0] - 2))
    x1 = int(np.clip(np.ceil(c[:, 0].max() - 0.5), x0 + 1, shape[1] - 1))
    y1 = int(np.clip(np.ceil(c[:, 1].max() - 0.5), y0 + 1, shape[0] - 1))
    return x0, y0, x1 - x0 + 1, y1 - y0 + 1


class OpenCVTracker:
    """An OpenCV tracker plus the silhouette step (the :class:`BoxTracker` protocol).

    The prior is not used (OpenCV's trackers search around their own last box).
    """

    def __init__(self, config: OpenCVTrackerConfig):
        self.config = config
        self._tracker = create_cv_tracker(config.name, config.models)
        self._model: ColourModel | None = None
        self._ref_fill = 0.5
        self._box = np.zeros(5)

    def init(self, image: np.ndarray, box: np.ndarray) -> None:
        b = as_angled_box(box)
        self._tracker = create_cv_tracker(self.config.name, self.config.models)
        self._tracker.init(image, _xywh(b, image.shape))
        self._model = ColourModel.from_image(image, b, self.config.silhouette)
        sil = extract_silhouette(image, b, self._model)
        if sil is not None and sil.box is not None:
            self._ref_fill = max(sil.area_px / max(sil.box[2] * sil.box[3], 1.0), 0.05)
        self._box = b

    def _tracker_score(self, ok: bool) -> float:
        if not ok:
            return 0.0
        # only the learned trackers implement a score; the classical ones report 0 from the
        # base class, so their update() flag is all there is
        get = getattr(self._tracker, "getTrackingScore", None)
        if get is None or self.config.name not in LEARNED:
            return 1.0
        try:
            s = float(get())
        except cv2.error:
            return 1.0
        return float(np.clip(s, 0.0, 1.0)) if np.isfinite(s) else 1.0

    def update(self, image: np.ndarray, prior: TrackPrior | None = None) -> TrackResult:
        if self._model is None:
            raise RuntimeError("OpenCVTracker.update called before init")
        ok, rect = self._tracker.update(image)
        t_score = self._tracker_score(bool(ok))
        if ok:
            x, y, w, h = (float(v) for v in rect)
            aabb = np.array([x + 0.5 * (w - 1), y + 0.5 * (h - 1), max(w, 1.0), max(h, 1.0), 0.0])
        else:
            aabb = self._box.copy()
        sil = extract_silhouette(image, aabb, self._model)
        box = aabb
        colour_q = 0.0
        if sil is not None and sil.box is not None:
            ratio = sil.box[2] * sil.box[3] / max(aabb[2] * aabb[3], 1.0)
            shift = float(np.hypot(*(sil.box[:2] - aabb[:2]))) / max(aabb[2], aabb[3], 1.0)
            if 1 / self.config.max_area_ratio < ratio < self.config.max_area_ratio and \
                    shift < self.config.max_centre_shift:
                box = sil.box
                fill = sil.area_px / max(box[2] * box[3], 1.0)
                colour_q = min(1.0, fill / self._ref_fill)
                self._model.update(None, sil.bg_idx, 0.0, self.config.silhouette.bg_rate)
            else:
                colour_q = 0.3 * min(1.0, sil.fg_share / self._ref_fill)
        score = float(np.clip(t_score * colour_q, 0.0, 1.0))
        self._box = canonical_box(box)
        return TrackResult(self._box.copy(), score, None)


def _factory(name: str) -> Callable[[Mapping[str, Any]], OpenCVTracker]:
    def make(config: Mapping[str, Any]) -> OpenCVTracker:
        kw = dict(config)
        models = kw.pop("models", {})
        if name in LEARNED and not models:
            models = {k: kw.pop(k) for k in LEARNED[name] if k in kw}
        if "name" in kw:
            raise InputError(f"unknown {name} tracker options: name")
        cfg = options_from_mapping(OpenCVTrackerConfig,
                                   {"name": name, "models": dict(models), **kw},
                                   f"{name} tracker")
        return OpenCVTracker(cfg)
    return make


for _name in (*CLASSICAL, *LEARNED):
    register_tracker(_name, _factory(_name))
