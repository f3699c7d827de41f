"""``flow``: the built-in weight-free angled-box tracker (the default).

Each frame:

1. **Propagate.** Corners (``cv2.goodFeaturesToTrack``) on the previous frame's silhouette, inside
   a small downscaled ROI, are followed into the new frame by pyramidal Lucas-Kanade
   (``cv2.calcOpticalFlowPyrLK``) forward and backward; points whose forward-backward error exceeds
   ``fb_max_px`` are dropped, and a similarity transform (``cv2.estimateAffinePartial2D``, RANSAC)
   of the rest moves, turns and scales the previous box.
2. **Silhouette.** The shared step (:mod:`raptor.frontend.track.silhouette`) segments the object
   near the propagated box with its colour model and takes the min-area rectangle of the
   silhouette, so the box follows the outline as seen.
3. **Fuse and score.** The silhouette box is reported when it is consistent with the propagated
   one (area ratio and centre offset); otherwise the propagated box is, with a lower score. The
   score combines the colour agreement (foreground share of the box against its reference), the
   flow inlier ratio and a penalty for a box touching the image border. After ``lost_after``
   frames with a score below ``lost_score`` the tracker searches a growing region around the last
   confident box (or the back-end's prior) for the largest foreground blob of about the object's
   size.

With a :class:`~raptor.frontend.track.TrackPrior`, the search ROI also covers the predicted box
when the flow fails; the reported box is always the silhouette (or flow) seen in the image.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import cv2
import numpy as np

from raptor.errors import InputError
from raptor.frontend.track import (
    TrackPrior,
    TrackResult,
    as_angled_box,
    register_tracker,
)
from raptor.frontend.track.silhouette import (
    ColourModel,
    Silhouette,
    SilhouetteConfig,
    crop_roi,
    extract_silhouette,
    make_roi,
)
from raptor.geometry import box_residual, canonical_box

__all__ = ["FlowTracker", "FlowTrackerConfig", "flow_step"]


@dataclass(frozen=True)
class FlowTrackerConfig:
    """Options of :class:`FlowTracker`.

    Attributes:
        max_features: corners tracked per frame.
        flow_side: the flow ROI is downscaled so its longer side is at most this (px).
        flow_extent: the flow ROI extends this share of the box's larger side around it.
        win: Lucas-Kanade window (px, in the ROI).
        levels: pyramid levels beyond the base.
        fb_max_px: forward-backward error bound (ROI px).
        ransac_px: RANSAC reprojection threshold (full-image px).
        min_points: fewer inliers than this and the flow step fails.
        max_area_ratio: silhouette area / propagated box area outside
            ``[1 / max_area_ratio, max_area_ratio]`` rejects the silhouette box.
        max_ref_ratio: a silhouette box larger than this times the object's slowly updated
            reference area is rejected (drift into the background).
        max_centre_shift: silhouette centre farther than this share of the box's larger side from
            the propagated centre rejects it.
        lost_score: below this score the frame counts as lost.
        lost_after: frames lost in a row before searching.
        border_px: a box corner within this of the image border halves the border factor.
        silhouette: the silhouette step's options.
    """

    max_features: int = 40
    flow_side: int = 128
    flow_extent: float = 1.0
    win: int = 15
    levels: int = 3
    fb_max_px: float = 1.0
    ransac_px: float = 2.0
    min_points: int = 4
    max_area_ratio: float = 1.4
    max_ref_ratio: float = 1.6
    max_centre_shift: float = 0.35
    lost_score: float = 0.3
    lost_after: int = 2
    border_px: float = 2.0
    silhouette: SilhouetteConfig = field(default_factory=SilhouetteConfig)

    @classmethod
    def from_mapping(cls, config: Mapping[str, Any]) -> FlowTrackerConfig:
        """Build from a mapping of option names (``silhouette`` may be a nested mapping)."""
        names = {f.name for f in fields(cls)}
        unknown = set(config) - names
        if unknown:
            raise InputError(f"unknown flow tracker options: {', '.join(sorted(unknown))}")
        kw = dict(config)
        sil = kw.get("silhouette")
        if isinstance(sil, Mapping):
            try:
                kw["silhouette"] = SilhouetteConfig(**sil)
            except (TypeError, ValueError) as exc:
                raise InputError(f"bad silhouette options: {exc}") from exc
        try:
            return cls(**kw)
        except (TypeError, ValueError) as exc:
            raise InputError(f"bad flow tracker options: {exc}") from exc


@dataclass(frozen=True, eq=False)
class FlowStep:
    """Result of :func:`flow_step`: the similarity ``M (2, 3)`` (full-image px) or None, the
    number of tracked points and of RANSAC inliers."""

    M: np.ndarray | None
    n_points: int
    n_inliers: int


def _grey(img: np.ndarray) -> np.ndarray:
    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def flow_step(prev: np.ndarray, cur: np.ndarray, box: np.ndarray, mask_roi: np.ndarray | None,
              mask_roi_geom: Any, config: FlowTrackerConfig) -> FlowStep:
    """Similarity transform of the object from frame ``prev`` to ``cur`` (full images).

    Features are taken inside ``mask_roi`` (``(h, w) uint8`` in ROI ``mask_roi_geom``) when given,
    else inside ``box``'s ROI.
    """
    roi = make_roi(box, config.flow_extent, 4.0, prev.shape, config.flow_side)
    if roi is None:
        return FlowStep(None, 0, 0)
    g0 = _grey(crop_roi(prev, roi))
    g1 = _grey(crop_roi(cur, roi))
    fmask = None
    if mask_roi is not None and mask_roi_geom is not None:
        # silhouette mask lives in its own ROI: map it into the flow ROI
        src = mask_roi_geom
        sx = src.scale / roi.scale
        M = np.array([[sx, 0.0, 0.0], [0.0, sx, 0.0]])
        M[:, 2] = roi.to_roi(src.to_full(np.zeros(2)))
        fmask = cv2.warpAffine(mask_roi * 255, M, (g0.shape[1], g0.shape[0]),
                               flags=cv2.INTER_NEAREST)
        fmask = cv2.dilate(fmask, np.ones((3, 3), np.uint8))
        if np.count_nonzero(fmask) < 16:
            fmask = None
    p0 = cv2.goodFeaturesToTrack(g0, config.max_features, 0.01, 3, mask=fmask, blockSize=3)
    if p0 is None or len(p0) < config.min_points:
        return FlowStep(None, 0 if p0 is None else len(p0), 0)
    win = (config.win, config.win)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 0.03)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(g0, g1, p0, None, winSize=win,
                                          maxLevel=config.levels, criteria=crit)
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(g1, g0, p1, None, winSize=win,
                                           maxLevel=config.levels, criteria=crit)
    fb = np.linalg.norm((p0 - p0b).reshape(-1, 2), axis=1)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < config.fb_max_px)
    n_pts = len(p0)
    if int(ok.sum()) < config.min_points:
        return FlowStep(None, n_pts, int(ok.sum()))
    a = roi.to_full(p0.reshape(-1, 2)[ok])
    b = roi.to_full(p1.reshape(-1, 2)[ok])
    M, inl = cv2.estimateAffinePartial2D(a, b, method=cv2.RANSAC,
                                         ransacReprojThreshold=config.ransac_px,
                                         maxIters=200, confidence=0.99)
    if M is None or inl is None:
        return FlowStep(None, n_pts, 0)
    n_in = int(inl.sum())
    if n_in < config.min_points:
        return FlowStep(None, n_pts, n_in)
    return FlowStep(M, n_pts, n_in)


def apply_similarity(M: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Move angled ``box (5,)`` by the similarity ``M (2, 3)``."""
    c = M[:, :2] @ box[:2] + M[:, 2]
    s = float(np.sqrt(abs(np.linalg.det(M[:, :2]))))
    rot = float(np.arctan2(M[1, 0], M[0, 0]))
    return np.array([c[0], c[1], box[2] * s, box[3] * s, box[4] + rot])


def _border_factor(box: np.ndarray, shape: tuple[int, ...], border_px: float) -> float:
    from raptor.geometry import box_corners

    c = box_corners(box)
    h, w = shape[0], shape[1]
    near = ((c[:, 0] < border_px) | (c[:, 1] < border_px)
            | (c[:, 0] > w - 1 - border_px) | (c[:, 1] > h - 1 - border_px))
    return 0.5 if near.any() else 1.0


class FlowTracker:
    """The built-in tracker: optical flow + similarity fit, then the silhouette step.

    Follows the :class:`~raptor.frontend.track.BoxTracker` protocol.
    """

    def __init__(self, config: FlowTrackerConfig = FlowTrackerConfig()):
        self.config = config
        self._model: ColourModel | None = None
        self._prev: np.ndarray | None = None
        self._box = np.zeros(5)
        self._good_box = np.zeros(5)
        self._sil: Silhouette | None = None
        self._ref_share = 1.0
        self._ref_area = 1.0
        self._lost = 0

    def init(self, image: np.ndarray, box: np.ndarray) -> None:
        """Start from ``box`` (axis-aligned (4,) xyxy or angled (5,))."""
        b = as_angled_box(box)
        cfg = self.config.silhouette
        self._model = ColourModel.from_image(image, b, cfg)
        sil = extract_silhouette(image, b, self._model)
        if sil is not None and sil.box is not None:
            self._ref_share = max(self._fg_share(sil, sil.box), 0.05)
            self._sil = sil
        else:
            self._ref_share = 0.5
            self._sil = None
        self._ref_area = float(b[2] * b[3])
        self._box = b
        self._good_box = b
        self._prev = image
        self._lost = 0

    @property
    def box(self) -> np.ndarray:
        """The current angled box (5,)."""
        return self._box.copy()

    def update(self, image: np.ndarray, prior: TrackPrior | None = None) -> TrackResult:
        if self._model is None or self._prev is None:
            raise RuntimeError("FlowTracker.update called before init")
        cfg = self.config
        model = self._model
        searching = self._lost >= cfg.lost_after
        flow_q = 0.0
        if not searching:
            sil_prev = self._sil
            fs = flow_step(self._prev, image, self._box,
                           None if sil_prev is None else sil_prev.mask,
                           None if sil_prev is None else sil_prev.roi, cfg)
            if fs.M is not None:
                prop = apply_similarity(fs.M, self._box)
                flow_q = min(1.0, fs.n_inliers / max(fs.n_points, 1) / 0.7)
            elif prior is not None:
                prop = prior.z_hat.copy()
            else:
                prop = self._box.copy()
            sil = extract_silhouette(image, prop, model)
        else:
            centre_box = prior.z_hat if prior is not None else self._good_box
            grow = min(0.5 * (self._lost - cfg.lost_after + 1), 2.0)
            prop = centre_box.copy()
            sil = extract_silhouette(image, prop, model, search_margin=grow, keep="largest")
        self._prev = image
        box = prop
        accepted = False
        if sil is not None and sil.box is not None:
            ratio = sil.area_px / max(prop[2] * prop[3], 1.0)
            shift = float(np.hypot(*(sil.box[:2] - prop[:2]))) / max(prop[2], prop[3], 1.0)
            size_ok = (sil.box[2] * sil.box[3]) / max(prop[2] * prop[3], 1.0)
            if searching:
                a = sil.box[2] * sil.box[3] / max(self._ref_area, 1.0)
                accepted = 0.3 < a < 3.0
            else:
                ref = sil.box[2] * sil.box[3] / max(self._ref_area, 1.0)
                accepted = (1.0 / cfg.max_area_ratio < size_ok < cfg.max_area_ratio
                            and ref < cfg.max_ref_ratio
                            and shift < cfg.max_centre_shift and ratio > 0.02)
            if accepted:
                box = sil.box
        box = canonical_box(box)
        if sil is not None and sil.box is not None and accepted:
            share = self._fg_share(sil, box)
            area_q = min(1.0, float(box[2] * box[3]) / (0.5 * self._ref_area))
            colour_q = min(1.0, share / self._ref_share) * area_q
        else:
            colour_q = 0.0 if sil is None else 0.5 * min(1.0, sil.fg_share / self._ref_share)
        motion_q = flow_q if not searching else 0.5
        score = colour_q * (0.6 + 0.4 * motion_q) * _border_factor(box, image.shape,
                                                                    cfg.border_px)
        if not np.all(np.isfinite(box)) or box[2] < 1 or box[3] < 1:
            box, score = self._box.copy(), 0.0
        score = float(np.clip(score, 0.0, 1.0))
        # align the representation with the previous box (continuity for the flow step)
        self._box = self._box + box_residual(box, self._box) if np.all(
            np.isfinite(self._box)) else box
        self._box = canonical_box(self._box)
        if score >= cfg.lost_score:
            self._lost = 0
            self._good_box = self._box.copy()
            self._ref_area = 0.9 * self._ref_area + 0.1 * float(box[2] * box[3])
            if sil is not None:
                self._sil = sil if sil.box is not None else self._sil
                model.update(sil.fg_idx if score > 0.8 else None, sil.bg_idx,
                             cfg.silhouette.fg_rate, cfg.silhouette.bg_rate)
        else:
            self._lost += 1
            if sil is not None and sil.box is not None and accepted:
                self._sil = sil
        return TrackResult(canonical_box(box), score, None)

    def _fg_share(self, sil: Silhouette, box: np.ndarray) -> float:
        """Share of the reported box's area covered by the silhouette."""
        return min(1.0, sil.area_px / max(float(box[2] * box[3]), 1.0))


def _factory(config: Mapping[str, Any]) -> FlowTracker:
    return FlowTracker(FlowTrackerConfig.from_mapping(config))


register_tracker("flow", _factory)
