"""Extension point for mask trackers (SiamMask and the like).

The MSL-RAPTOR paper used SiamMask: a tracker that outputs the object's mask, whose min-area
rectangle is the angled box. No such weights ship with raptor; users who have them implement
:class:`MaskPredictor` (three methods around their network) and register it::

    from raptor.frontend.track import register_tracker
    from raptor.frontend.track.mask import MaskBoxTracker

    class SiamMaskPredictor:                      # wraps the user's model
        def __init__(self, weights: str): ...
        def init(self, image, box_xywh): ...      # box_xywh: (x, y, w, h) axis-aligned
        def predict(self, image):                 # -> (mask (H, W) bool, score in [0, 1])
            ...

    register_tracker("siammask", lambda cfg: MaskBoxTracker(SiamMaskPredictor(cfg["weights"])))

after which ``raptor measure SEQ --tracker siammask`` (with the registration imported, e.g. from
a plugin module) or ``make_tracker("siammask", {"weights": ...})`` uses it. The box is the
min-area rectangle of the mask's pixel squares (the same convention as the renderer's ground
truth), the score is the predictor's, set to 0 when the mask is empty.
"""

from __future__ import annotations

from typing import Protocol

import cv2
import numpy as np

from raptor.frontend.track import TrackPrior, TrackResult, as_angled_box
from raptor.geometry import box_corners, canonical_box

__all__ = ["MaskBoxTracker", "MaskPredictor", "mask_min_area_box"]


class MaskPredictor(Protocol):
    """A tracker that predicts the object's mask."""

    def init(self, image: np.ndarray, box_xywh: tuple[int, int, int, int]) -> None: ...

    def predict(self, image: np.ndarray) -> tuple[np.ndarray, float]:
        """``(mask (H, W) bool, score in [0, 1])`` for the next frame."""
        ...


def mask_min_area_box(mask: np.ndarray) -> np.ndarray | None:
    """Canonical min-area box ``(5,)`` around the pixel squares of ``mask (H, W)``; None if
    empty."""
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64)
    off = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    corners = (pts[:, None, :] + off[None]).reshape(-1, 2).astype(np.float32)
    (cx, cy), (w, h), deg = cv2.minAreaRect(corners)
    return canonical_box(np.array([cx, cy, w, h, np.deg2rad(deg)]))


class MaskBoxTracker:
    """Adapts a :class:`MaskPredictor` to the :class:`BoxTracker` protocol."""

    def __init__(self, predictor: MaskPredictor):
        self.predictor = predictor
        self._box = np.zeros(5)

    def init(self, image: np.ndarray, box: np.ndarray) -> None:
        b = as_angled_box(box)
        c = box_corners(b)
        x0, y0 = np.floor(c.min(axis=0) + 0.5).astype(int)
        x1, y1 = np.ceil(c.max(axis=0) - 0.5).astype(int)
        self.predictor.init(image, (int(x0), int(y0), int(x1 - x0 + 1), int(y1 - y0 + 1)))
        self._box = b

    def update(self, image: np.ndarray, prior: TrackPrior | None = None) -> TrackResult:
        mask, score = self.predictor.predict(image)
        mask = np.asarray(mask, dtype=bool)
        box = mask_min_area_box(mask)
        if box is None:
            return TrackResult(self._box.copy(), 0.0, mask)
        self._box = box
        return TrackResult(box, float(np.clip(score, 0.0, 1.0)), mask)
