"""The shared angle / silhouette step: colour-model segmentation and the min-area rectangle.

Every tracker in this package ends with this step, so each reports the minimum-area rectangle of
the object's *silhouette* as seen (the box the measurement model predicts), not a rotated copy of
its first box.

Method (all on a small region of interest, downscaled so its longer side is at most
``SilhouetteConfig.max_side`` px):

1. Colour model: two histograms over BGR quantised to ``2**bins_log2`` levels per channel, the
   object's (foreground) and its surroundings' (background, a ring around the box). The
   foreground probability of a colour is ``f / (f + b)`` (equal priors). It is built at
   :meth:`ColourModel.from_image` from the first box and updated after confident frames
   (background fast, foreground slowly).
2. Back-projection inside the search region (the expected box dilated by ``search_margin``),
   threshold at ``threshold``, a 3x3 closing, connected components.
3. The silhouette is the union of the components whose centroid lies inside the expected box and
   whose area is at least ``min_component`` of it (a quadrotor's propellers and body are separate
   blobs), and the box is ``cv2.minAreaRect`` of their boundary pixel centres grown by half a
   pixel on each side (the continuous outline), in full-image pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from raptor.geometry import box_corners, canonical_box

__all__ = [
    "ColourModel",
    "Roi",
    "Silhouette",
    "SilhouetteConfig",
    "colour_index",
    "crop_roi",
    "extract_silhouette",
    "make_roi",
    "ring_foreground_share",
]


@dataclass(frozen=True)
class SilhouetteConfig:
    """Options of the silhouette step.

    Attributes:
        bins_log2: histogram levels per colour channel as a power of two (4 -> 16^3 bins).
        ring: background ring width as a share of the box's larger side.
        search_margin: the silhouette may extend this share of the box's size beyond the
            expected box (plus ``search_pad_px``).
        search_pad_px: fixed extra search margin in full-image pixels.
        threshold: foreground probability threshold.
        min_component: smallest component kept, as a share of the expected box's area.
        max_side: the ROI is downscaled so that its longer side is at most this (px).
        fg_rate: foreground histogram learning rate per confident frame.
        bg_rate: background histogram learning rate per frame.
        bg_prior: background mass spread uniformly over all bins (as a multiple of one bin's
            share, ``1 / B``): colours seen in neither histogram count as background (the
            surroundings are larger and more varied than the object), and rare object colours
            need stronger evidence.
        init_bg_subtract: at init the box's colour counts, less this share of the box's area
            distributed like the background ring, make the object histogram (a box around a
            sparse object such as a quadrotor is half background).
    """

    bins_log2: int = 4
    ring: float = 0.5
    search_margin: float = 0.08
    search_pad_px: float = 3.0
    threshold: float = 0.6
    min_component: float = 0.03
    max_side: int = 128
    fg_rate: float = 0.02
    bg_rate: float = 0.3
    bg_prior: float = 1.0
    init_bg_subtract: float = 0.0

    def __post_init__(self) -> None:
        if not 2 <= self.bins_log2 <= 6:
            raise ValueError("bins_log2 must be in 2..6")
        if self.max_side < 16:
            raise ValueError("max_side must be >= 16")


@dataclass(frozen=True)
class Roi:
    """A crop ``[x0, x1) x [y0, y1)`` of the full image, resampled by ``scale`` (<= 1).

    ROI pixel ``(i, j)`` (column, row) has its centre at full-image
    ``u = x0 + (i + 0.5) / scale - 0.5``, ``v = y0 + (j + 0.5) / scale - 0.5``.
    """

    x0: int
    y0: int
    x1: int
    y1: int
    scale: float

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the resampled crop."""
        return (max(1, round((self.x1 - self.x0) * self.scale)),
                max(1, round((self.y1 - self.y0) * self.scale)))

    def to_full(self, pts_roi: np.ndarray) -> np.ndarray:
        """``(..., 2)`` ROI pixel coordinates -> full-image pixels."""
        p = np.asarray(pts_roi, dtype=np.float64)
        off = np.array([self.x0, self.y0], dtype=np.float64)
        return off + (p + 0.5) / self.scale - 0.5

    def to_roi(self, pts_full: np.ndarray) -> np.ndarray:
        """``(..., 2)`` full-image pixels -> ROI pixel coordinates."""
        p = np.asarray(pts_full, dtype=np.float64)
        off = np.array([self.x0, self.y0], dtype=np.float64)
        return (p - off + 0.5) * self.scale - 0.5


def make_roi(box: np.ndarray, extent: float, pad_px: float, shape: tuple[int, ...],
             max_side: int) -> Roi | None:
    """ROI around angled ``box (5,)``: its axis-aligned bounds grown by ``extent`` x its larger
    side + ``pad_px`` on every side, clipped to the image ``shape``; None if nothing is left."""
    c = box_corners(box)
    grow = extent * max(box[2], box[3]) + pad_px
    h, w = int(shape[0]), int(shape[1])
    x0 = max(0, int(np.floor(c[:, 0].min() - grow)))
    y0 = max(0, int(np.floor(c[:, 1].min() - grow)))
    x1 = min(w, int(np.ceil(c[:, 0].max() + grow)) + 1)
    y1 = min(h, int(np.ceil(c[:, 1].max() + grow)) + 1)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    scale = min(1.0, max_side / max(x1 - x0, y1 - y0))
    return Roi(x0, y0, x1, y1, scale)


def crop_roi(image: np.ndarray, roi: Roi) -> np.ndarray:
    """The ROI's pixels of ``image``, resampled to ``roi.size`` (area averaging)."""
    crop = image[roi.y0:roi.y1, roi.x0:roi.x1]
    if roi.scale >= 1.0:
        return np.ascontiguousarray(crop)
    return cv2.resize(crop, roi.size, interpolation=cv2.INTER_AREA)


def colour_index(pixels: np.ndarray, bins_log2: int) -> np.ndarray:
    """Histogram bin of every pixel: ``(..., 3) uint8`` BGR -> ``(...) intp``; grey ``(...)``
    images use one channel."""
    shift = 8 - bins_log2
    q = np.right_shift(pixels, shift).astype(np.intp)
    if q.ndim >= 1 and pixels.ndim == 3:
        return (q[..., 0] << (2 * bins_log2)) | (q[..., 1] << bins_log2) | q[..., 2]
    return q


def _box_mask(box_roi: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``(h, w) uint8`` mask (1 inside) of an angled box given in ROI coordinates."""
    m = np.zeros((size[1], size[0]), np.uint8)
    pts = np.round(box_corners(box_roi) * 16).astype(np.int32)
    cv2.fillConvexPoly(m, pts, 1, lineType=cv2.LINE_8, shift=4)
    return m


def _scale_box(box: np.ndarray, roi: Roi) -> np.ndarray:
    """Full-image angled box -> ROI coordinates."""
    c = roi.to_roi(box[:2])
    return np.array([c[0], c[1], box[2] * roi.scale, box[3] * roi.scale, box[4]])


def _grow(box: np.ndarray, share: float, pad_px: float) -> np.ndarray:
    g = share * max(box[2], box[3]) + pad_px
    return np.array([box[0], box[1], box[2] + 2 * g, box[3] + 2 * g, box[4]])


class ColourModel:
    """Foreground / background colour histograms (mutable; one per tracked object).

    Attributes:
        fg, bg: ``(B,)`` normalised histograms, ``B = 2 ** (3 * bins_log2)`` (colour) or
            ``2 ** bins_log2`` (grey).
    """

    def __init__(self, fg: np.ndarray, bg: np.ndarray, config: SilhouetteConfig):
        self.config = config
        self.fg = fg
        self.bg = bg
        self._lut = self._make_lut()

    @classmethod
    def from_image(cls, image: np.ndarray, box: np.ndarray,
                   config: SilhouetteConfig = SilhouetteConfig()) -> ColourModel:
        """Foreground = pixels inside angled ``box (5,)``, background = a ring around it."""
        roi = make_roi(box, config.ring, config.search_pad_px, image.shape, 4 * config.max_side)
        nbins = 2 ** ((3 if image.ndim == 3 else 1) * config.bins_log2)
        if roi is None:
            return cls(np.full(nbins, 1.0 / nbins), np.full(nbins, 1.0 / nbins), config)
        crop = crop_roi(image, roi)
        idx = colour_index(crop, config.bins_log2)
        b = _scale_box(box, roi)
        inner = _box_mask(b, roi.size).astype(bool)
        outer = _box_mask(_grow(b, config.search_margin, config.search_pad_px * roi.scale),
                          roi.size).astype(bool)
        fg = np.bincount(idx[inner], minlength=nbins).astype(np.float64)
        bg = np.bincount(idx[~outer], minlength=nbins).astype(np.float64)
        if config.init_bg_subtract > 0 and bg.sum() > 0:
            sub = np.maximum(fg - config.init_bg_subtract * fg.sum() * bg / bg.sum(), 0.0)
            if sub.sum() > 0.05 * fg.sum():
                fg = sub
        return cls(fg / max(fg.sum(), 1.0), bg / max(bg.sum(), 1.0), config)

    def _make_lut(self) -> np.ndarray:
        eps = 1e-6
        u = self.config.bg_prior / self.fg.shape[0]
        return ((self.fg + eps) / (self.fg + self.bg + u + 2 * eps)).astype(np.float32)

    def probability(self, idx: np.ndarray) -> np.ndarray:
        """Foreground probability of histogram bins ``idx (...)`` -> ``(...) float32``."""
        return self._lut[idx]

    def similarity(self, idx: np.ndarray) -> float:
        """Bhattacharyya coefficient in [0, 1] of the histogram of the bins ``idx (n,)`` (e.g. a
        silhouette's pixels) and the object histogram."""
        if idx.size == 0:
            return 0.0
        h = np.bincount(idx, minlength=self.fg.shape[0]).astype(np.float64)
        return float(np.sum(np.sqrt(h / h.sum() * self.fg)))

    def update(self, fg_idx: np.ndarray | None, bg_idx: np.ndarray | None,
               fg_rate: float, bg_rate: float) -> None:
        """Blend in the histograms of the pixels ``fg_idx`` / ``bg_idx`` (1-D bins)."""
        n = self.fg.shape[0]
        if fg_idx is not None and fg_idx.size > 0 and fg_rate > 0:
            h = np.bincount(fg_idx, minlength=n).astype(np.float64)
            self.fg = (1 - fg_rate) * self.fg + fg_rate * h / h.sum()
        if bg_idx is not None and bg_idx.size > 0 and bg_rate > 0:
            h = np.bincount(bg_idx, minlength=n).astype(np.float64)
            self.bg = (1 - bg_rate) * self.bg + bg_rate * h / h.sum()
        self._lut = self._make_lut()


@dataclass(frozen=True, eq=False)
class Silhouette:
    """Result of :func:`extract_silhouette`.

    Attributes:
        box: ``(5,)`` canonical min-area box of the silhouette (full-image px), or None when no
            foreground component was found.
        fg_share: share of the expected box's pixels that are foreground.
        area_px: silhouette area in full-image pixels (0 when none).
        roi: the region worked on.
        mask: ``(h, w) uint8`` silhouette (1) in ROI coordinates.
        fg_idx, bg_idx: colour bins of the silhouette pixels and of the background ring, for
            :meth:`ColourModel.update`.
    """

    box: np.ndarray | None
    fg_share: float
    area_px: float
    roi: Roi
    mask: np.ndarray
    fg_idx: np.ndarray
    bg_idx: np.ndarray


def ring_foreground_share(image: np.ndarray, box: np.ndarray, model: ColourModel,
                          inner: float = 0.15, outer: float = 0.45) -> float:
    """Share of foreground-coloured pixels in the ring between angled ``box (5,)`` grown by
    ``inner`` and by ``outer`` x its larger side (full-image px).

    A distinct object has almost none (< 0.15 on the rendered sequences); a box over part of a
    larger surface (e.g. an object hidden behind a wall at init) has many, since its colours go on
    around the box.
    """
    cfg = model.config
    roi = make_roi(box, outer, cfg.search_pad_px, image.shape, 2 * cfg.max_side)
    if roi is None:
        return 1.0
    prob = model.probability(colour_index(crop_roi(image, roi), cfg.bins_log2))
    b = _scale_box(box, roi)
    pad = cfg.search_pad_px * roi.scale
    ring = (_box_mask(_grow(b, outer, pad), roi.size).astype(bool)
            & ~_box_mask(_grow(b, inner, pad), roi.size).astype(bool))
    if not ring.any():
        return 1.0
    return float(np.mean(prob[ring] > cfg.threshold))


_KERNEL3 = np.ones((3, 3), np.uint8)


def extract_silhouette(image: np.ndarray, box: np.ndarray, model: ColourModel,
                       search_margin: float | None = None,
                       keep: str = "inside") -> Silhouette | None:
    """Segment the object near the expected angled ``box (5,)`` (full-image px).

    Args:
        image: the frame, ``(H, W, 3)`` BGR or ``(H, W)`` grey uint8.
        box: where the object is expected.
        model: the object's colour model.
        search_margin: overrides ``model.config.search_margin``.
        keep: ``"inside"`` keeps every component whose centroid is inside the grown box;
            ``"largest"`` keeps the largest component only (re-acquisition after a loss).

    Returns:
        The silhouette, or None when the ROI falls outside the image.
    """
    cfg = model.config
    margin = cfg.search_margin if search_margin is None else search_margin
    roi = make_roi(box, max(margin, cfg.ring), cfg.search_pad_px, image.shape, cfg.max_side)
    if roi is None:
        return None
    crop = crop_roi(image, roi)
    idx = colour_index(crop, cfg.bins_log2)
    prob = model.probability(idx)
    b = _scale_box(box, roi)
    size = roi.size
    inner = _box_mask(b, size)
    search = _box_mask(_grow(b, margin, cfg.search_pad_px * roi.scale), size)
    fg = ((prob > cfg.threshold) & search.astype(bool)).astype(np.uint8)
    fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, _KERNEL3)
    n_inner = max(int(inner.sum()), 1)
    fg_share = float(np.count_nonzero(fg & inner)) / n_inner
    n, labels, stats, cents = cv2.connectedComponentsWithStats(fg, connectivity=8)
    bg_idx = idx[search == 0]
    empty = np.zeros((0,), np.intp)
    if n <= 1:
        return Silhouette(None, fg_share, 0.0, roi, np.zeros_like(fg), empty, bg_idx)
    areas = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    if keep == "largest":
        sel = np.zeros(n - 1, bool)
        sel[int(np.argmax(areas))] = True
    else:
        # centroid inside the box grown by half the search margin, in box coordinates
        g = _grow(b, 0.5 * margin, 1.0)
        ca, sa = np.cos(g[4]), np.sin(g[4])
        d = cents[1:] - g[:2]
        du = d[:, 0] * ca + d[:, 1] * sa
        dv = -d[:, 0] * sa + d[:, 1] * ca
        sel = (np.abs(du) <= 0.5 * g[2]) & (np.abs(dv) <= 0.5 * g[3])
        sel &= areas >= cfg.min_component * n_inner
    if not sel.any():
        return Silhouette(None, fg_share, 0.0, roi, np.zeros_like(fg), empty, bg_idx)
    lut = np.concatenate([[0], sel.astype(np.uint8)])
    mask = lut[labels].astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64)
    # The mask samples the object at pixel centres, so the continuous outline lies about half a
    # (ROI) pixel beyond the boundary pixels' centres: the min-area box of those centres, each
    # side moved out by half a pixel (the rule gt_boxes.csv uses, raptor.sim.render).
    full = roi.to_full(pts)
    (cx, cy), (w, h), deg = cv2.minAreaRect(full.astype(np.float32))
    pad = 1.0 / roi.scale
    out = canonical_box(np.array([cx, cy, w + pad, h + pad, np.deg2rad(deg)]))
    area = float(areas[sel].sum()) / roi.scale ** 2
    return Silhouette(out, fg_share, area, roi, mask, idx[mask.astype(bool)], bg_idx)
