"""``flow``: the built-in weight-free angled-box tracker (the default).

Each :meth:`FlowTracker.update` runs these steps, each a method of its own:

1. **Propagate** (:meth:`FlowTracker._propagate`, while tracking). Corners
   (``cv2.goodFeaturesToTrack``) on the previous frame's silhouette, inside a small downscaled
   ROI, are followed into the new frame by pyramidal Lucas-Kanade (``cv2.calcOpticalFlowPyrLK``)
   forward and backward, starting where the object's own image velocity puts it (the motion
   prior); points whose forward-backward error exceeds ``flow.fb_max_px`` are dropped, and a
   similarity transform (``cv2.estimateAffinePartial2D``, RANSAC) of the rest moves, turns and
   scales the previous box (:func:`flow_step`, :func:`apply_similarity`). Without a flow
   estimate the back-end's prior box (a :class:`~raptor.frontend.track.TrackPrior`) or the
   motion prior's box is used. The shared silhouette step
   (:mod:`raptor.frontend.track.silhouette`) then segments the object near that box with its
   colour model; when that silhouette fails the acceptance test but the one at the motion
   prior's box passes, the flow followed the background and the latter is taken.
2. **Search** (:meth:`FlowTracker._search`, after ``search.lost_after`` frames in a row scoring
   below ``search.lost_score``). The largest foreground blob in a window growing with the frames
   lost around the last confident box (or the prior); when it is not of about the object's size,
   the whole (downscaled) image is searched for colour blobs of that size
   (:func:`global_candidates`) and the first whose silhouette has the object's size and colours
   (Bhattacharyya coefficient) is taken.
3. **Accept** (:func:`accepts`, one predicate for both cases). While tracking, the silhouette box
   is taken when it agrees with the propagated box (area ratio, centre offset, enough
   foreground) and with the object's slowly updated reference area; while searching, when its
   area is within [:data:`REACQUIRE_MIN_AREA`, :data:`REACQUIRE_MAX_AREA`] x that reference. An
   accepted silhouette box is reported (each side limited to a small growth beyond the
   propagated box while tracking, :func:`limit_side_growth`; for an object with a surface
   texture that limit is scaled per side by how much of the side's band changed otherwise than
   the flow's fit, :mod:`~raptor.frontend.track.side_gate`, so a silhouette cannot grow onto a
   static neighbour of the object's colours); otherwise the propagated box is.
4. **Score** (:meth:`FlowTracker._score`): a colour term (the silhouette's fill of the box against
   its reference, an area term, the colour histogram's agreement; a rejected silhouette gives
   a decaying lower term) x a motion term (the flow's inlier ratio) x a factor for a box touching
   the image border. A first box that shows no distinct object (its colours go on around it,
   e.g. the object hidden behind a wall) scores 0 throughout.
5. **Learn** (:meth:`FlowTracker._learn`): after a confident frame, the colour model, the
   reference areas and the image velocity of the motion prior are updated.

The reported box is always the silhouette (or propagated box) seen in the image, never the
prior. Options: :class:`FlowTrackerConfig`; design notes and measurements: docs/TRACKER.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from raptor.frontend.track import (
    TrackPrior,
    TrackResult,
    as_angled_box,
    register_tracker,
)
from raptor.frontend.track.flow_config import (
    AcceptConfig,
    FlowConfig,
    FlowTrackerConfig,
    LimitsConfig,
    ScoreConfig,
    SearchConfig,
)
from raptor.frontend.track.side_gate import moved_crop, side_change
from raptor.frontend.track.silhouette import (
    ColourModel,
    Roi,
    Silhouette,
    colour_index,
    crop_roi,
    extract_silhouette,
    make_roi,
    ring_foreground_share,
)
from raptor.geometry import box_corners, box_residual, canonical_box

__all__ = [
    "AcceptConfig",
    "FlowConfig",
    "FlowStep",
    "FlowTracker",
    "FlowTrackerConfig",
    "LimitsConfig",
    "Proposal",
    "ScoreConfig",
    "SearchConfig",
    "accepts",
    "apply_similarity",
    "flow_step",
    "global_candidates",
    "limit_side_growth",
]

# ---------------------------------------------------------------------------------- constants

#: Re-acquisition (searching) accepts a silhouette box whose area is in this open range times
#: the object's reference box area; the whole-image search keeps blobs whose area is in it
#: times the reference silhouette area.
REACQUIRE_MIN_AREA = 0.3
REACQUIRE_MAX_AREA = 3.0
#: Tracking accepts a silhouette only if its area is more than this share of the propagated
#: box's.
MIN_FILL = 0.02
#: A flow inlier share (inliers / tracked points) of at least this gives the full motion term.
FULL_INLIER_SHARE = 0.7
#: Motion quality of a box found at the motion prior's position (the flow followed the
#: background) and of a box found by the search.
FALLBACK_MOTION_Q = 0.5
SEARCH_MOTION_Q = 0.5
#: The motion-prior fallback is tried only when the prior moves the box by more than this (px).
MIN_PRIOR_SHIFT_PX = 2.0
#: The search window's margin (share of the box size) grows by this per frame searched, up to
#: the maximum.
SEARCH_MARGIN_STEP = 0.5
MAX_SEARCH_MARGIN = 2.0
#: Search margin around a whole-image candidate.
CANDIDATE_SEARCH_MARGIN = 0.3
#: Whole-image candidates tried per frame, best first, and the floor of their distance weight
#: (so that far candidates remain possible).
N_CANDIDATES = 3
MIN_NEAR_WEIGHT = 0.05
#: Weight of the motion quality in the score: ``(1 - w) + w x motion_q``.
MOTION_WEIGHT = 0.4
#: A box of at least this share of the reference area gets the full area term.
FULL_AREA_SHARE = 0.5
#: Colour term of a rejected silhouette, relative to its foreground share.
REJECTED_COLOUR_WEIGHT = 0.5
#: Score factor of a box with a corner within ``score.border_px`` of the image border.
BORDER_FACTOR = 0.5
#: The object's colour histogram learns only from frames scoring above this.
CONFIDENT_SCORE = 0.8
#: Rate at which the reference areas follow the reported boxes of confident frames.
REFERENCE_RATE = 0.1
#: Floor of the reference fill (silhouette area / box area) and the fill assumed when the
#: first box has no silhouette.
MIN_REF_FILL = 0.05
FALLBACK_FILL = 0.5

_EPS = 1e-6
#: The flow ROI's fixed padding (px) and its least side (px; smaller: no flow).
_FLOW_PAD_PX = 4.0
_MIN_FLOW_ROI_PX = 8
#: A feature mask with fewer pixels than this is not used (features from the whole ROI).
_MIN_MASK_PX = 16
#: ``goodFeaturesToTrack``: quality level, minimum distance (ROI px), block size.
_CORNER_QUALITY = 0.01
_CORNER_DISTANCE_PX = 3
_CORNER_BLOCK = 3
_LK_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 0.03)
_RANSAC_ITERS = 200
_RANSAC_CONFIDENCE = 0.99
_KERNEL3 = np.ones((3, 3), np.uint8)

# --------------------------------------------------------------------------------- flow step


@dataclass(frozen=True, eq=False)
class FlowStep:
    """Result of :func:`flow_step`: the similarity ``M (2, 3)`` (full-image px) or None, the
    number of tracked points and of RANSAC inliers; with a fit also the flow ROI and its grey
    crops of the previous and the new frame (for the side gate)."""

    M: np.ndarray | None
    n_points: int
    n_inliers: int
    roi: Roi | None = None
    prev: np.ndarray | None = None
    cur: np.ndarray | None = None


def _grey(img: np.ndarray) -> np.ndarray:
    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def _feature_mask(mask: np.ndarray, mask_roi: Roi, roi: Roi, size: tuple[int, int]
                  ) -> np.ndarray | None:
    """The silhouette ``mask (h, w) uint8`` (1 = object, in ROI ``mask_roi``) mapped into the
    flow ROI ``roi`` of ``size`` (width, height) and dilated by 3x3: ``(h', w') uint8`` (255 =
    object), or None when it has fewer than :data:`_MIN_MASK_PX` pixels."""
    sx = mask_roi.scale / roi.scale
    M = np.array([[sx, 0.0, 0.0], [0.0, sx, 0.0]])
    M[:, 2] = roi.to_roi(mask_roi.to_full(np.zeros(2)))
    fmask = cv2.warpAffine(mask * 255, M, size, flags=cv2.INTER_NEAREST)
    fmask = cv2.dilate(fmask, _KERNEL3)
    if np.count_nonzero(fmask) < _MIN_MASK_PX:
        return None
    return fmask


def flow_step(prev: np.ndarray, cur: np.ndarray, box: np.ndarray, mask: np.ndarray | None,
              mask_roi: Roi | None, config: FlowConfig,
              shift: np.ndarray | None = None) -> FlowStep:
    """Similarity transform of the object from frame ``prev`` to ``cur`` (full images).

    Features are taken inside ``mask`` (``(h, w) uint8`` in ROI ``mask_roi``) when given, else
    inside angled ``box (5,)``'s ROI. ``shift (2,)`` (px) is the expected image motion of the
    object (a motion prior): the flow search starts there and the ROI covers both positions.
    """
    d = np.zeros(2) if shift is None else np.asarray(shift, dtype=np.float64)
    roi = make_roi(box, config.extent, _FLOW_PAD_PX, prev.shape, config.side, shift=d,
                   min_side_px=_MIN_FLOW_ROI_PX)
    if roi is None:
        return FlowStep(None, 0, 0)
    g0 = _grey(crop_roi(prev, roi))
    g1 = _grey(crop_roi(cur, roi))
    fmask = None
    if mask is not None and mask_roi is not None:
        fmask = _feature_mask(mask, mask_roi, roi, (g0.shape[1], g0.shape[0]))
    p0 = cv2.goodFeaturesToTrack(g0, config.max_features, _CORNER_QUALITY, _CORNER_DISTANCE_PX,
                                 mask=fmask, blockSize=_CORNER_BLOCK)
    if p0 is None or len(p0) < config.min_points:
        return FlowStep(None, 0 if p0 is None else len(p0), 0)
    win = (config.win, config.win)
    d_roi = (d * roi.scale).astype(np.float32)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(g0, g1, p0, (p0 + d_roi).astype(np.float32),
                                          winSize=win, maxLevel=config.levels,
                                          criteria=_LK_CRITERIA,
                                          flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(g1, g0, p1, (p1 - d_roi).astype(np.float32),
                                           winSize=win, maxLevel=config.levels,
                                           criteria=_LK_CRITERIA,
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
                                         maxIters=_RANSAC_ITERS, confidence=_RANSAC_CONFIDENCE)
    if M is None or inl is None:
        return FlowStep(None, n_pts, 0)
    n_in = int(inl.sum())
    if n_in < config.min_points:
        return FlowStep(None, n_pts, n_in)
    return FlowStep(M, n_pts, n_in, roi, g0, g1)


# ------------------------------------------------------------------------------ box geometry


def limit_side_growth(box: np.ndarray, ref: np.ndarray, limit_px: float | np.ndarray
                      ) -> np.ndarray:
    """Angled ``box (5,)`` with each side that lies more than ``limit_px`` (a number, or ``(4,)``
    per side of ``ref`` at ``-w/2, +w/2, -h/2, +h/2``) outside the corresponding side of ``ref
    (5,)`` (measured along ``ref``'s axes) moved back to that limit; the other sides and the
    angle are kept. Returned in the representation nearest ``ref``."""
    r = box_residual(np.asarray(box, dtype=np.float64), np.asarray(ref, dtype=np.float64))
    a = float(ref[4])
    c, s = np.cos(a), np.sin(a)
    du = r[0] * c + r[1] * s
    dn = -r[0] * s + r[1] * c
    # outward offsets of the sides at -w/2, +w/2, -h/2, +h/2 of ref
    off = np.array([-du + 0.5 * r[2], du + 0.5 * r[2], -dn + 0.5 * r[3], dn + 0.5 * r[3]])
    if not np.all(np.isfinite(off)) or bool(np.all(off <= limit_px)):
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


def _border_factor(box: np.ndarray, shape: tuple[int, ...], border_px: float) -> float:
    """:data:`BORDER_FACTOR` when a corner of angled ``box (5,)`` lies within ``border_px`` of
    the border of an image of ``shape``, else 1."""
    c = box_corners(box)
    h, w = shape[0], shape[1]
    near = ((c[:, 0] < border_px) | (c[:, 1] < border_px)
            | (c[:, 0] > w - 1 - border_px) | (c[:, 1] > h - 1 - border_px))
    return BORDER_FACTOR if near.any() else 1.0


def _fill(area_px: float, box: np.ndarray) -> float:
    """Share of angled ``box (5,)``'s area covered by a silhouette of ``area_px``."""
    return min(1.0, area_px / max(float(box[2] * box[3]), 1.0))


# ------------------------------------------------------------------------ search and accept


def global_candidates(image: np.ndarray, model: ColourModel, ref_area_px: float,
                      centre: np.ndarray, sigma_px: float, max_side: int = 320,
                      n_best: int = N_CANDIDATES) -> list[np.ndarray]:
    """Re-acquisition: candidate object centres ``(2,)`` (full-image px) over the whole image,
    best first.

    The image is downscaled so its longer side is at most ``max_side``, back-projected with the
    colour model and thresholded; connected components whose area is within
    ``[REACQUIRE_MIN_AREA, REACQUIRE_MAX_AREA]`` x ``ref_area_px`` are ranked by mean foreground
    probability x size agreement x a Gaussian of their distance to ``centre (2,)`` with std
    ``sigma_px`` (floored at :data:`MIN_NEAR_WEIGHT` so far candidates remain possible).
    """
    cfg = model.config
    h, w = image.shape[0], image.shape[1]
    sc = min(1.0, max_side / max(h, w))
    small = image if sc >= 1.0 else cv2.resize(image, (round(w * sc), round(h * sc)),
                                               interpolation=cv2.INTER_AREA)
    prob = model.probability(colour_index(small, cfg.bins_log2))
    fg = cv2.morphologyEx((prob > cfg.threshold).astype(np.uint8), cv2.MORPH_CLOSE, _KERNEL3)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if n <= 1:
        return []
    area = stats[1:, cv2.CC_STAT_AREA].astype(np.float64) / sc ** 2
    ratio = area / max(ref_area_px, 1.0)
    ok = (ratio > REACQUIRE_MIN_AREA) & (ratio < REACQUIRE_MAX_AREA)
    if not ok.any():
        return []
    idx = np.nonzero(ok)[0]
    sums = np.bincount(labels.ravel(), weights=prob.ravel(), minlength=n)[1:]
    mean_p = sums[idx] / stats[1:, cv2.CC_STAT_AREA][idx]
    c_full = (cents[1:][idx] + 0.5) / sc - 0.5
    d2 = np.sum((c_full - centre) ** 2, axis=1)
    near = np.maximum(np.exp(-0.5 * d2 / max(sigma_px, 1.0) ** 2), MIN_NEAR_WEIGHT)
    size_q = np.minimum(ratio[idx], 1.0 / ratio[idx])
    rank = np.argsort(-(mean_p * size_q * near))[:n_best]
    return [c_full[i] for i in rank]


def accepts(sil: Silhouette | None, expected: np.ndarray, ref_area: float,
            limits: AcceptConfig, searching: bool) -> bool:
    """Whether the silhouette ``sil``'s box is taken as the object's box.

    Searching (re-acquisition), its area must lie within ``(REACQUIRE_MIN_AREA,
    REACQUIRE_MAX_AREA)`` x ``ref_area``, the object's reference box area. Tracking, it must
    agree with the ``expected (5,)`` (propagated) box: area ratio within ``(1 / max_area_ratio,
    max_area_ratio)``, at most ``max_ref_ratio`` x ``ref_area``, centre offset below
    ``max_centre_shift`` x the expected box's larger side, and a silhouette area above
    :data:`MIN_FILL` of the expected box's.
    """
    if sil is None or sil.box is None:
        return False
    area = float(sil.box[2] * sil.box[3])
    ref = area / max(ref_area, 1.0)
    if searching:
        return REACQUIRE_MIN_AREA < ref < REACQUIRE_MAX_AREA
    pa = max(float(expected[2] * expected[3]), 1.0)
    size = area / pa
    shift = float(np.hypot(*(sil.box[:2] - expected[:2]))) / max(expected[2], expected[3], 1.0)
    return bool(1.0 / limits.max_area_ratio < size < limits.max_area_ratio
                and ref < limits.max_ref_ratio and shift < limits.max_centre_shift
                and sil.area_px / pa > MIN_FILL)


# ---------------------------------------------------------------------------------- tracker


@dataclass(frozen=True, eq=False)
class Proposal:
    """Where this frame's silhouette was looked for and what was found there.

    Attributes:
        box: ``(5,)`` the expected box (propagated by the flow, the prior or the motion prior;
            the search centre or a whole-image candidate when searching).
        sil: the silhouette found around it, or None when its ROI left the image.
        motion_q: quality of the motion estimate in [0, 1] (the flow's inlier share over
            :data:`FULL_INLIER_SHARE`; 0 without a flow estimate; :data:`FALLBACK_MOTION_Q`
            / :data:`SEARCH_MOTION_Q` at the motion prior's position and when searching).
    """

    box: np.ndarray
    sil: Silhouette | None
    motion_q: float
    gate: np.ndarray | None = None


class FlowTracker:
    """The built-in tracker: optical flow + similarity fit, then the silhouette step.

    Follows the :class:`~raptor.frontend.track.BoxTracker` protocol.
    """

    def __init__(self, config: FlowTrackerConfig | None = None):
        self.config = FlowTrackerConfig() if config is None else config
        self._model: ColourModel | None = None
        self._prev: np.ndarray | None = None   # the previous frame
        self._box = np.zeros(5)                # the last reported box (5,)
        self._good_box = np.zeros(5)           # the last confident box (5,)
        self._sil: Silhouette | None = None    # the last accepted silhouette (flow features)
        self._ref_share = 1.0                  # reference fill: silhouette area / box area
        self._ref_area = 1.0                   # reference box area (px^2)
        self._ref_fg_area = 1.0                # reference silhouette area (px^2)
        self._lost = 0                         # frames in a row below search.lost_score
        self._vel = np.zeros(2)                # image velocity (px / frame) of the motion prior
        self._distinct = True                  # the first box showed a distinct object
        self._rejected = 0                     # frames in a row without an accepted silhouette

    def init(self, image: np.ndarray, box: np.ndarray) -> None:
        """Start from ``box`` (axis-aligned (4,) xyxy or angled (5,))."""
        b = as_angled_box(box)
        self._model = ColourModel.from_image(image, b, self.config.silhouette, texture=True)
        sil = extract_silhouette(image, b, self._model)
        if sil is not None and sil.box is not None:
            self._ref_share = max(_fill(sil.area_px, sil.box), MIN_REF_FILL)
            self._ref_fg_area = max(sil.area_px, 1.0)
            self._sil = sil
        else:
            self._ref_share = FALLBACK_FILL
            self._ref_fg_area = FALLBACK_FILL * float(b[2] * b[3])
            self._sil = None
        self._ref_area = float(b[2] * b[3])
        self._distinct = (ring_foreground_share(image, b, self._model)
                          <= self.config.score.max_init_ring_share)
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
        """Follow the object into ``image``: propagate (or search), accept, score, learn."""
        if self._model is None or self._prev is None:
            raise RuntimeError("FlowTracker.update called before init")
        searching = self._lost >= self.config.search.lost_after
        found = self._search(image, prior) if searching else self._propagate(image, prior)
        self._prev = image
        accepted = self._accepts(found.sil, found.box, searching)
        box = canonical_box(self._reported_box(found, accepted, searching))
        score = self._score(image, box, found, accepted)
        if not np.all(np.isfinite(box)) or box[2] < 1 or box[3] < 1:
            box, score = self._box.copy(), 0.0
        score = float(np.clip(score, 0.0, 1.0)) if self._distinct else 0.0
        self._learn(box, score, found.sil, accepted)
        return TrackResult(canonical_box(box), score, None)

    def _accepts(self, sil: Silhouette | None, expected: np.ndarray, searching: bool) -> bool:
        return accepts(sil, expected, self._ref_area, self.config.accept, searching)

    def _propagate(self, image: np.ndarray, prior: TrackPrior | None) -> Proposal:
        """Tracking: the previous box moved by the flow (else the prior's box, else the motion
        prior's), and the silhouette around it; the motion prior's box when only its silhouette
        passes the acceptance test."""
        assert self._model is not None and self._prev is not None
        cfg, model = self.config, self._model
        sil_prev = self._sil
        shift = self._vel if cfg.flow.motion_prior else np.zeros(2)
        fs = flow_step(self._prev, image, self._box,
                       None if sil_prev is None else sil_prev.mask,
                       None if sil_prev is None else sil_prev.roi, cfg.flow, shift)
        motion_q = 0.0
        gate = None
        if fs.M is not None:
            prop = apply_similarity(fs.M, self._box, cfg.limits.max_scale_step,
                                    cfg.limits.max_turn_step)
            motion_q = min(1.0, fs.n_inliers / max(fs.n_points, 1) / FULL_INLIER_SHARE)
            gate = self._side_gate(fs, prop)
        elif prior is not None:
            prop = prior.z_hat.copy()
        else:
            prop = self._box.copy()
            prop[:2] += shift
        sil = extract_silhouette(image, prop, model)
        if (cfg.flow.motion_prior and fs.M is not None
                and float(np.hypot(*shift)) > MIN_PRIOR_SHIFT_PX
                and not self._accepts(sil, prop, searching=False)):
            # the flow may have followed the background: try the motion prior's position
            alt = self._box.copy()
            alt[:2] += shift
            sil_alt = extract_silhouette(image, alt, model)
            if self._accepts(sil_alt, alt, searching=False):
                return Proposal(alt, sil_alt, FALLBACK_MOTION_Q)
        return Proposal(prop, sil, motion_q, gate)

    def _side_gate(self, fs: FlowStep, prop: np.ndarray) -> np.ndarray | None:
        """Per side of the propagated box ``prop (5,)``, the share in [0, 1] of its growth limit
        a silhouette side may use (:mod:`~raptor.frontend.track.side_gate`): the changed share
        of its band over ``flow.change_full``; None (no gate) when ``flow.side_gate`` is off,
        the object has no surface texture (:attr:`ColourModel.textured`) or the flow gave no
        crops."""
        assert self._model is not None
        cfg = self.config.flow
        if (not cfg.side_gate or not self._model.textured or fs.M is None or fs.roi is None
                or fs.prev is None or fs.cur is None):
            return None
        share = side_change(fs.roi, fs.cur, moved_crop(fs.prev, fs.M, fs.roi), prop,
                            cfg.change_band, cfg.change_dn)
        return np.clip(share / cfg.change_full, 0.0, 1.0)

    def _search(self, image: np.ndarray, prior: TrackPrior | None) -> Proposal:
        """Searching: the largest blob in a window around the last confident box (or the
        prior's) that grows with the frames lost; a whole-image candidate when that blob is not
        of the object's size."""
        assert self._model is not None
        cfg = self.config.search
        centre_box = prior.z_hat if prior is not None else self._good_box
        grow = min(SEARCH_MARGIN_STEP * (self._lost - cfg.lost_after + 1), MAX_SEARCH_MARGIN)
        prop = centre_box.copy()
        sil = extract_silhouette(image, prop, self._model, search_margin=grow, keep="largest")
        if cfg.global_search and not self._accepts(sil, prop, searching=True):
            found = self._global_search(image, centre_box)
            if found is not None:
                return found
        return Proposal(prop, sil, SEARCH_MOTION_Q)

    def _global_search(self, image: np.ndarray, centre_box: np.ndarray) -> Proposal | None:
        """The first whole-image candidate (:func:`global_candidates`, the search widening with
        the frames lost) whose silhouette passes the re-acquisition test and has the object's
        colours; None when none does."""
        assert self._model is not None
        model, cfg = self._model, self.config.search
        size = max(float(centre_box[2]), float(centre_box[3]))
        cands = global_candidates(image, model, self._ref_fg_area, centre_box[:2],
                                  size * (1.0 + self._lost), cfg.global_side)
        for c in cands:
            cb = centre_box.copy()
            cb[:2] = c
            s2 = extract_silhouette(image, cb, model, search_margin=CANDIDATE_SEARCH_MARGIN,
                                    keep="largest")
            if self._accepts(s2, cb, searching=True) and (
                    s2 is not None and model.similarity(s2.fg_idx) >= cfg.reacquire_similarity):
                return Proposal(cb, s2, SEARCH_MOTION_Q)
        return None

    def _reported_box(self, found: Proposal, accepted: bool, searching: bool) -> np.ndarray:
        """The accepted silhouette's box (its sides limited to the growth limit around the
        propagated box while tracking), else the expected box."""
        if not accepted:
            return found.box
        assert found.sil is not None and found.sil.box is not None
        lim, prop = self.config.limits, found.box
        box = found.sil.box
        if not searching and lim.max_side_growth_px + lim.max_side_growth > 0:
            limit = lim.max_side_growth_px + lim.max_side_growth * float(max(prop[2], prop[3]))
            box = limit_side_growth(box, prop, limit if found.gate is None
                                    else found.gate * limit)
        return box

    def _score(self, image: np.ndarray, box: np.ndarray, found: Proposal, accepted: bool
               ) -> float:
        """Unclipped score of the reported ``box (5,)``: colour term x motion term x border
        factor."""
        assert self._model is not None
        cfg, sil = self.config.score, found.sil
        if accepted:
            assert sil is not None
            area_q = min(1.0, float(box[2] * box[3]) / (FULL_AREA_SHARE * self._ref_area))
            colour_q = min(1.0, _fill(sil.area_px, box) / self._ref_share) * area_q
            if sil.fg_idx.size:
                bc = self._model.similarity(sil.fg_idx)
                colour_q *= float(np.clip((bc - cfg.min_similarity)
                                          / max(cfg.similarity_span, _EPS), 0.0, 1.0))
        else:
            colour_q = 0.0 if sil is None else REJECTED_COLOUR_WEIGHT * min(
                1.0, sil.fg_share / self._ref_share)
            colour_q *= cfg.reject_decay ** self._rejected
        motion = (1.0 - MOTION_WEIGHT) + MOTION_WEIGHT * found.motion_q
        return colour_q * motion * _border_factor(box, image.shape, cfg.border_px)

    def _learn(self, box: np.ndarray, score: float, sil: Silhouette | None,
               accepted: bool) -> None:
        """Take in the frame's reported ``box (5,)`` with ``score``: the box (in the
        representation nearest the previous one, for the flow step's continuity) and the loss
        count; after a confident frame also :meth:`_learn_confident`."""
        self._rejected = 0 if accepted else self._rejected + 1
        prev_centre = self._box[:2].copy()
        self._box = self._box + box_residual(box, self._box) if np.all(
            np.isfinite(self._box)) else box
        self._box = canonical_box(self._box)
        if score >= self.config.search.lost_score:
            self._learn_confident(box, score, sil, accepted, prev_centre)
        else:
            self._lost += 1
            if accepted:
                self._sil = sil

    def _learn_confident(self, box: np.ndarray, score: float, sil: Silhouette | None,
                         accepted: bool, prev_centre: np.ndarray) -> None:
        """A confident frame: the motion prior's velocity (from the previous centre
        ``prev_centre (2,)``), the last confident box, the reference areas, the silhouette whose
        features the flow follows and the colour model."""
        assert self._model is not None
        cfg = self.config
        if self._lost == 0:
            g = cfg.flow.velocity_gain
            self._vel = (1.0 - g) * self._vel + g * (self._box[:2] - prev_centre)
        else:
            self._vel = np.zeros(2)
        self._lost = 0
        self._good_box = self._box.copy()
        keep = 1.0 - REFERENCE_RATE
        self._ref_area = keep * self._ref_area + REFERENCE_RATE * float(box[2] * box[3])
        if sil is None:
            return
        if accepted:
            self._ref_fg_area = keep * self._ref_fg_area + REFERENCE_RATE * sil.area_px
        if sil.box is not None:
            self._sil = sil
        self._model.update(sil.fg_idx if score > CONFIDENT_SCORE else None, sil.bg_idx,
                           cfg.silhouette.fg_rate, cfg.silhouette.bg_rate)


def _factory(config: Mapping[str, Any]) -> FlowTracker:
    return FlowTracker(FlowTrackerConfig.from_mapping(config))


register_tracker("flow", _factory)
