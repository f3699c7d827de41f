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

The flow search starts where the object's own image velocity puts it (a motion prior, for an
ego camera turning at 30-45 px/frame); when the local search after a loss finds nothing of the
object's size, the whole (downscaled) image is searched for colour blobs of that size whose
colour histogram matches the object's (Bhattacharyya coefficient). A first box that shows no
distinct object (its colours go on around it, e.g. the object hidden behind a wall) scores 0.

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
from raptor.frontend.track.occlusion import OcclusionConfig, OcclusionEvidence, occluding_edge
from raptor.frontend.track.silhouette import (
    ColourModel,
    Roi,
    Silhouette,
    SilhouetteConfig,
    colour_index,
    crop_roi,
    extract_silhouette,
    ring_foreground_share,
)
from raptor.geometry import box_corners, box_residual, canonical_box

__all__ = ["FlowTracker", "FlowTrackerConfig", "flow_step", "limit_side_growth"]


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
        reject_decay: each further frame in a row without an accepted silhouette multiplies the
            colour term by this (the object is not seen: the score falls and a search starts).
        min_similarity: the colour term is multiplied by ``(BC - min_similarity) /
            similarity_span`` clipped to [0, 1], BC being the Bhattacharyya coefficient of the
            silhouette's colour histogram and the object's (a blob of the object's size but not
            its colours, e.g. a dark background patch, scores low).
        reacquire_similarity: a candidate of the whole-image search after a loss is taken only
            if its BC is at least this (far from the last box, similar-looking background is
            likelier than the object).
        similarity_span: width of that ramp.
        max_init_ring_share: when more than this share of a ring around the first box has the
            object's colours (:func:`~raptor.frontend.track.silhouette.ring_foreground_share`),
            the first box shows no distinct object (e.g. it is hidden behind a wall at init):
            the tracker follows the box but scores 0, so a detector can take over.
        global_search: when lost and the local search finds nothing of the object's size,
            search the whole image (downscaled to ``global_side``) for colour blobs of that size.
        global_side: longer side of the downscaled image of the global search (px).
        motion_prior: start the flow search at the position predicted by the object's image
            velocity (constant velocity from the last confident frames), for fast image motion.
        velocity_gain: smoothing gain of that velocity (1 = last displacement only).
        max_scale_step: the flow's scale change per frame is clipped to ``1 +- this``.
        max_turn_step: the flow's rotation per frame is clipped to ``+- this`` (rad).
        max_side_growth, max_side_growth_px: per-side growth limit (0 disables it). Each side
            of an accepted silhouette box may lie at most ``max_side_growth_px + max_side_growth
            x`` the larger side of the flow-propagated box outside that box's side; a side
            beyond it is put back at the limit (the other sides are kept). The flow's
            similarity carries real motion and scale change; a side that jumps out alone is the
            silhouette taking in background of the object's colours (a dark pillar beside a dark
            body), which a min-area rectangle follows to its outermost pixel. It bounds the jump
            per frame; a neighbour of the object's colours that stays is still taken in over a
            few frames (the limit is relative to the previous box).
        silhouette: the silhouette step's options.
        occlusion: the partial-occlusion test on accepted silhouettes
            (:func:`~raptor.frontend.track.occlusion.occluding_edge`; ``TrackResult.partial``).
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
    reject_decay: float = 0.7
    min_similarity: float = 0.0
    reacquire_similarity: float = 0.5
    similarity_span: float = 0.1
    max_init_ring_share: float = 0.2
    global_search: bool = True
    global_side: int = 320
    motion_prior: bool = True
    velocity_gain: float = 0.6
    max_scale_step: float = 0.15
    max_turn_step: float = 0.15
    max_side_growth: float = 0.04
    max_side_growth_px: float = 1.5
    silhouette: SilhouetteConfig = field(default_factory=SilhouetteConfig)
    occlusion: OcclusionConfig = field(default_factory=OcclusionConfig)

    @classmethod
    def from_mapping(cls, config: Mapping[str, Any]) -> FlowTrackerConfig:
        """Build from a mapping of option names (``silhouette`` may be a nested mapping)."""
        names = {f.name for f in fields(cls)}
        unknown = set(config) - names
        if unknown:
            raise InputError(f"unknown flow tracker options: {', '.join(sorted(unknown))}")
        kw = dict(config)
        nested: tuple[tuple[str, type[Any]], ...] = (
            ("silhouette", SilhouetteConfig), ("occlusion", OcclusionConfig))
        for key, kind in nested:
            sub = kw.get(key)
            if isinstance(sub, Mapping):
                try:
                    kw[key] = kind(**sub)
                except (TypeError, ValueError) as exc:
                    raise InputError(f"bad {key} options: {exc}") from exc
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


def _roi_pair(box: np.ndarray, shift: np.ndarray, extent: float, pad_px: float,
              shape: tuple[int, ...], max_side: int) -> Roi | None:
    """ROI covering angled ``box (5,)`` and the same box moved by ``shift (2,)`` (px), each grown
    by ``extent`` x its larger side + ``pad_px``, clipped to the image."""
    c = box_corners(box)
    c = np.concatenate([c, c + shift])
    grow = extent * max(box[2], box[3]) + pad_px
    h, w = int(shape[0]), int(shape[1])
    x0 = max(0, int(np.floor(c[:, 0].min() - grow)))
    y0 = max(0, int(np.floor(c[:, 1].min() - grow)))
    x1 = min(w, int(np.ceil(c[:, 0].max() + grow)) + 1)
    y1 = min(h, int(np.ceil(c[:, 1].max() + grow)) + 1)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    return Roi(x0, y0, x1, y1, min(1.0, max_side / max(x1 - x0, y1 - y0)))


def flow_step(prev: np.ndarray, cur: np.ndarray, box: np.ndarray, mask_roi: np.ndarray | None,
              mask_roi_geom: Any, config: FlowTrackerConfig,
              shift: np.ndarray | None = None) -> FlowStep:
    """Similarity transform of the object from frame ``prev`` to ``cur`` (full images).

    Features are taken inside ``mask_roi`` (``(h, w) uint8`` in ROI ``mask_roi_geom``) when given,
    else inside ``box``'s ROI. ``shift (2,)`` (px) is the expected image motion of the object (a
    motion prior): the flow search starts there and the ROI covers both positions.
    """
    d = np.zeros(2) if shift is None else np.asarray(shift, dtype=np.float64)
    roi = _roi_pair(box, d, config.flow_extent, 4.0, prev.shape, config.flow_side)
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
    p1_init = (p0 + (d * roi.scale).astype(np.float32)).astype(np.float32)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(g0, g1, p0, p1_init, winSize=win, maxLevel=config.levels,
                                          criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    p0b_init = (p1 - (d * roi.scale).astype(np.float32)).astype(np.float32)
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(g1, g0, p1, p0b_init, winSize=win,
                                           maxLevel=config.levels, criteria=crit,
                                           flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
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


def limit_side_growth(box: np.ndarray, ref: np.ndarray, limit_px: float) -> np.ndarray:
    """Angled ``box (5,)`` with each side that lies more than ``limit_px`` outside the
    corresponding side of ``ref (5,)`` (measured along ``ref``'s axes) moved back to that limit;
    the other sides and the angle are kept. Returned in the representation nearest ``ref``."""
    r = box_residual(np.asarray(box, dtype=np.float64), np.asarray(ref, dtype=np.float64))
    a = float(ref[4])
    c, s = np.cos(a), np.sin(a)
    du = r[0] * c + r[1] * s
    dn = -r[0] * s + r[1] * c
    # outward offsets of the sides at -w/2, +w/2, -h/2, +h/2 of ref
    off = np.array([-du + 0.5 * r[2], du + 0.5 * r[2], -dn + 0.5 * r[3], dn + 0.5 * r[3]])
    if not np.all(np.isfinite(off)) or float(off.max()) <= limit_px:
        return np.asarray(ref, dtype=np.float64) + r
    off = np.minimum(off, limit_px)
    dw, dh = off[0] + off[1], off[2] + off[3]
    du, dn = 0.5 * (off[1] - off[0]), 0.5 * (off[3] - off[2])
    out = np.asarray(ref, dtype=np.float64) + np.array(
        [du * c - dn * s, du * s + dn * c, dw, dh, r[4]])
    return out


def apply_similarity(M: np.ndarray, box: np.ndarray, max_scale_step: float = np.inf,
                     max_turn_step: float = np.inf) -> np.ndarray:
    """Move angled ``box (5,)`` by the similarity ``M (2, 3)``, its scale clipped to
    ``[1 / (1 + max_scale_step), 1 + max_scale_step]`` and its rotation to ``+- max_turn_step``."""
    c = M[:, :2] @ box[:2] + M[:, 2]
    s = float(np.sqrt(abs(np.linalg.det(M[:, :2]))))
    s = float(np.clip(s, 1.0 / (1.0 + max_scale_step), 1.0 + max_scale_step))
    rot = float(np.clip(np.arctan2(M[1, 0], M[0, 0]), -max_turn_step, max_turn_step))
    return np.array([c[0], c[1], box[2] * s, box[3] * s, box[4] + rot])


def global_candidates(image: np.ndarray, model: ColourModel, ref_area_px: float,
                      centre: np.ndarray, sigma_px: float, max_side: int = 320,
                      n_best: int = 3) -> list[np.ndarray]:
    """Re-acquisition: candidate object centres ``(2,)`` (full-image px) over the whole image,
    best first.

    The image is downscaled so its longer side is at most ``max_side``, back-projected with the
    colour model and thresholded; connected components whose area is within ``[0.3, 3]`` x
    ``ref_area_px`` are ranked by mean foreground probability x size agreement x a Gaussian of
    their distance to ``centre (2,)`` with std ``sigma_px`` (floored at 0.05 so far candidates
    remain possible).
    """
    cfg = model.config
    h, w = image.shape[0], image.shape[1]
    sc = min(1.0, max_side / max(h, w))
    small = image if sc >= 1.0 else cv2.resize(image, (round(w * sc), round(h * sc)),
                                               interpolation=cv2.INTER_AREA)
    prob = model.probability(colour_index(small, cfg.bins_log2))
    fg = cv2.morphologyEx((prob > cfg.threshold).astype(np.uint8), cv2.MORPH_CLOSE,
                          np.ones((3, 3), np.uint8))
    n, labels, stats, cents = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if n <= 1:
        return []
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64) / sc ** 2
    ratio = area / max(ref_area_px, 1.0)
    ok = (ratio > 0.3) & (ratio < 3.0)
    if not ok.any():
        return []
    idx = np.nonzero(ok)[0]
    sums = np.bincount(labels.ravel(), weights=prob.ravel(), minlength=n)[1:]
    mean_p = sums[idx] / stats[1:, cv2.CC_STAT_AREA][idx]
    c_full = (cents[1:][idx] + 0.5) / sc - 0.5
    d2 = np.sum((c_full - centre) ** 2, axis=1)
    near = np.maximum(np.exp(-0.5 * d2 / max(sigma_px, 1.0) ** 2), 0.05)
    size_q = np.minimum(ratio[idx], 1.0 / ratio[idx])
    rank = np.argsort(-(mean_p * size_q * near))[:n_best]
    return [c_full[i] for i in rank]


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
        self._ref_fg_area = 1.0
        self._lost = 0
        self._vel = np.zeros(2)
        self._distinct = True
        self._rejected = 0
        self._full_area = 1.0
        #: the partial-occlusion evidence of the last update (None: no accepted silhouette)
        self.last_occlusion: OcclusionEvidence | None = None

    def init(self, image: np.ndarray, box: np.ndarray) -> None:
        """Start from ``box`` (axis-aligned (4,) xyxy or angled (5,))."""
        b = as_angled_box(box)
        cfg = self.config.silhouette
        self._model = ColourModel.from_image(image, b, cfg)
        sil = extract_silhouette(image, b, self._model)
        if sil is not None and sil.box is not None:
            self._ref_share = max(self._fg_share(sil, sil.box), 0.05)
            self._ref_fg_area = max(sil.area_px, 1.0)
            self._sil = sil
        else:
            self._ref_share = 0.5
            self._ref_fg_area = 0.5 * float(b[2] * b[3])
            self._sil = None
        self._ref_area = float(b[2] * b[3])
        self._full_area = (float(sil.box[2] * sil.box[3]) if sil is not None
                           and sil.box is not None else self._ref_area)
        self._distinct = (ring_foreground_share(image, b, self._model)
                          <= self.config.max_init_ring_share)
        self._box = b
        self._good_box = b
        self._prev = image
        self._lost = 0
        self._rejected = 0
        self._vel = np.zeros(2)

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
        flow_area = 1.0  # area change of the flow's similarity
        if not searching:
            sil_prev = self._sil
            shift = self._vel if cfg.motion_prior else np.zeros(2)
            fs = flow_step(self._prev, image, self._box,
                           None if sil_prev is None else sil_prev.mask,
                           None if sil_prev is None else sil_prev.roi, cfg, shift)
            if fs.M is not None:
                prop = apply_similarity(fs.M, self._box, cfg.max_scale_step, cfg.max_turn_step)
                flow_area = float(prop[2] * prop[3]) / max(float(self._box[2] * self._box[3]),
                                                           1e-6)
                flow_q = min(1.0, fs.n_inliers / max(fs.n_points, 1) / 0.7)
            elif prior is not None:
                prop = prior.z_hat.copy()
            else:
                prop = self._box.copy()
                prop[:2] += shift
            sil = extract_silhouette(image, prop, model)
            if (cfg.motion_prior and fs.M is not None and float(np.hypot(*shift)) > 2.0
                    and not self._consistent(sil, prop)):
                # the flow may have followed the background: try the motion prior's position
                alt = self._box.copy()
                alt[:2] += shift
                sil_alt = extract_silhouette(image, alt, model)
                if self._consistent(sil_alt, alt):
                    prop, sil, flow_q = alt, sil_alt, 0.5
        else:
            centre_box = prior.z_hat if prior is not None else self._good_box
            grow = min(0.5 * (self._lost - cfg.lost_after + 1), 2.0)
            prop = centre_box.copy()
            sil = extract_silhouette(image, prop, model, search_margin=grow, keep="largest")
            if cfg.global_search and (sil is None or sil.box is None or not 0.3 < (
                    sil.box[2] * sil.box[3] / max(self._ref_area, 1.0)) < 3.0):
                size = max(float(centre_box[2]), float(centre_box[3]))
                cands = global_candidates(image, model, self._ref_fg_area, centre_box[:2],
                                          size * (1.0 + self._lost), cfg.global_side)
                for c in cands:
                    cb = centre_box.copy()
                    cb[:2] = c
                    s2 = extract_silhouette(image, cb, model, search_margin=0.3,
                                            keep="largest")
                    if s2 is not None and s2.box is not None and 0.3 < (
                            s2.box[2] * s2.box[3] / max(self._ref_area, 1.0)) < 3.0 and (
                            model.similarity(s2.fg_idx) >= cfg.reacquire_similarity):
                        prop, sil = cb, s2
                        break
        self._prev = image
        box = prop
        accepted = False
        if sil is not None and sil.box is not None:
            ratio = sil.area_px / max(prop[2] * prop[3], 1.0)
            centre_shift = (float(np.hypot(*(sil.box[:2] - prop[:2])))
                            / max(prop[2], prop[3], 1.0))
            size_ok = (sil.box[2] * sil.box[3]) / max(prop[2] * prop[3], 1.0)
            if searching:
                a = sil.box[2] * sil.box[3] / max(self._ref_area, 1.0)
                accepted = 0.3 < a < 3.0
            else:
                ref = sil.box[2] * sil.box[3] / max(self._ref_area, 1.0)
                accepted = bool(1.0 / cfg.max_area_ratio < size_ok < cfg.max_area_ratio
                                and ref < cfg.max_ref_ratio
                                and centre_shift < cfg.max_centre_shift and ratio > 0.02)
            if accepted:
                box = sil.box
                if not searching and cfg.max_side_growth_px + cfg.max_side_growth > 0:
                    box = limit_side_growth(
                        box, prop, cfg.max_side_growth_px
                        + cfg.max_side_growth * float(max(prop[2], prop[3])))
        box = canonical_box(box)
        if sil is not None and sil.box is not None and accepted:
            share = self._fg_share(sil, box)
            area_q = min(1.0, float(box[2] * box[3]) / (0.5 * self._ref_area))
            colour_q = min(1.0, share / self._ref_share) * area_q
        else:
            colour_q = 0.0 if sil is None else 0.5 * min(1.0, sil.fg_share / self._ref_share)
            colour_q *= cfg.reject_decay ** self._rejected
        self._rejected = 0 if accepted else self._rejected + 1
        app_q = 1.0
        if sil is not None and sil.box is not None and accepted and sil.fg_idx.size:
            bc = model.similarity(sil.fg_idx)
            lo = cfg.min_similarity
            app_q = float(np.clip((bc - lo) / max(cfg.similarity_span, 1e-6), 0.0, 1.0))
            colour_q *= app_q
        motion_q = flow_q if not searching else 0.5
        score = colour_q * (0.6 + 0.4 * motion_q) * _border_factor(box, image.shape,
                                                                    cfg.border_px)
        if not np.all(np.isfinite(box)) or box[2] < 1 or box[3] < 1:
            box, score = self._box.copy(), 0.0
        score = float(np.clip(score, 0.0, 1.0)) if self._distinct else 0.0
        prev_centre = self._box[:2].copy()
        # align the representation with the previous box (continuity for the flow step)
        self._box = self._box + box_residual(box, self._box) if np.all(
            np.isfinite(self._box)) else box
        self._box = canonical_box(self._box)
        if score >= cfg.lost_score:
            if self._lost == 0:
                g = cfg.velocity_gain
                self._vel = (1.0 - g) * self._vel + g * (self._box[:2] - prev_centre)
            else:
                self._vel = np.zeros(2)
            self._lost = 0
            self._good_box = self._box.copy()
            self._ref_area = 0.9 * self._ref_area + 0.1 * float(box[2] * box[3])
            if sil is not None and accepted:
                self._ref_fg_area = 0.9 * self._ref_fg_area + 0.1 * sil.area_px
            if sil is not None:
                self._sil = sil if sil.box is not None else self._sil
                model.update(sil.fg_idx if score > 0.8 else None, sil.bg_idx,
                             cfg.silhouette.fg_rate, cfg.silhouette.bg_rate)
        else:
            self._lost += 1
            if sil is not None and sil.box is not None and accepted:
                self._sil = sil
        partial = False
        self.last_occlusion = None
        if (accepted and sil is not None and sil.box is not None and cfg.occlusion.enabled
                and score > 0.0):
            ev = occluding_edge(crop_roi(image, sil.roi), sil.mask, sil.roi.scale,
                                cfg.occlusion)
            area = float(box[2] * box[3])
            short = area < cfg.occlusion.max_area_share * self._full_area
            self.last_occlusion = ev
            partial = ev.partial and short
            if not ev.partial:
                # the full-size reference follows the flow's scale change and the box; frozen
                # while an edge touches the outline (it may be being cut, and the flow's
                # features at the cut move with the occluder, not the object)
                r = cfg.occlusion.reference_rate
                self._full_area = (1.0 - r) * self._full_area * flow_area + r * area
        else:
            self._full_area *= flow_area
        return TrackResult(canonical_box(box), score, None, partial,
                           bool(accepted and sil is not None and sil.box is not None))

    def _consistent(self, sil: Silhouette | None, prop: np.ndarray) -> bool:
        """Whether silhouette ``sil`` passes the tracking acceptance test around ``prop (5,)``."""
        cfg = self.config
        if sil is None or sil.box is None:
            return False
        pa = max(float(prop[2] * prop[3]), 1.0)
        size_ok = float(sil.box[2] * sil.box[3]) / pa
        ref = float(sil.box[2] * sil.box[3]) / max(self._ref_area, 1.0)
        shift = float(np.hypot(*(sil.box[:2] - prop[:2]))) / max(prop[2], prop[3], 1.0)
        return bool(1.0 / cfg.max_area_ratio < size_ok < cfg.max_area_ratio
                    and ref < cfg.max_ref_ratio and shift < cfg.max_centre_shift
                    and sil.area_px / pa > 0.02)

    def _fg_share(self, sil: Silhouette, box: np.ndarray) -> float:
        """Share of the reported box's area covered by the silhouette."""
        return min(1.0, sil.area_px / max(float(box[2] * box[3]), 1.0))


def _factory(config: Mapping[str, Any]) -> FlowTracker:
    return FlowTracker(FlowTrackerConfig.from_mapping(config))


register_tracker("flow", _factory)
