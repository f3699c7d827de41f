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
   threshold at ``threshold``, a 3x3 closing, then hysteresis: a foreground pixel below
   ``core_threshold`` is kept only if it lies within ``core_reach_px`` (8-connected steps through
   foreground pixels) of one at or above it; then connected components. Colours the object
   shares with the background (a thin dark part's blend with the wall, the same as a darker
   patch of the wall) have intermediate probabilities; the hysteresis keeps such a patch from
   joining the silhouette through a thin part of the object (the next expected box, and search
   region, would include it and the box would run away into it by the search margin each
   frame). The object's blended outline lies within the blur width (1-2 px) of its confident
   colours, so it is kept.
   For an object with a surface texture (a first box at least ``texture_min_side`` px with a
   median local gradient of at least ``texture_min``, :attr:`ColourModel.textured`; the real
   cubes, not the rendered objects) a pixel can be foreground only where its local texture is
   at least ``texture`` x the object's (default 0: off for colour objects) or, for a grey
   first box, ``texture_grey`` x (default 1.0; texture alone, no colour test): a smooth hand,
   mug or table beside the object is left out.
3. The silhouette is the union of the components whose centroid lies inside the expected box and
   whose area is at least ``min_component`` of it (a quadrotor's propellers and body are separate
   blobs).
4. Outline (``edge_refine``, on by default): the outline is placed where the object covers half a
   pixel, which is where the renderer's and the measurement model's outline lies. A camera's
   optics, demosaicing, resampling and compression (and a renderer's antialiasing) spread every
   edge over 1-3 px: the pixels just outside the outline carry a blend of object and background
   colours, and such blends are in the object's colour histogram (the first box holds the
   object's own blurred edges), so the classified mask is about one pixel too large all round.
   Each pixel of the band around the mask's boundary gets a coverage estimate
   ``alpha = (c - B) . (F - B) / |F - B|^2`` (linear mixing of the local object colour ``F``,
   the mean of the mask's interior pixels nearby, and the local background colour ``B``, the
   mean of the pixels well outside it; Gaussian-weighted, ``edge_sigma``); pixels of the band
   with ``alpha < 0.5`` leave the mask, those with ``alpha >= 0.5`` join it. The outline is then
   the 0.5 level of the coverage (linear interpolation between 4-neighbours across it), and the
   box is ``cv2.minAreaRect`` of those sub-pixel crossing points, in full-image pixels. Where
   the object and background colours are too close to tell (``|F - B| < edge_min_contrast``)
   the classified mask is kept. Without refinement, the box is the min-area rectangle of the
   boundary pixel centres grown by half a pixel on each side.

Design notes and measurements: docs/TRACKER.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from raptor._jit import compiled
from raptor.geometry import box_corners, canonical_box

__all__ = [
    "ColourModel",
    "Roi",
    "Silhouette",
    "SilhouetteConfig",
    "colour_index",
    "coverage_alpha",
    "crop_roi",
    "extract_silhouette",
    "half_coverage_outline",
    "make_roi",
    "ring_foreground_share",
    "texture_map",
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
        edge_refine: place the outline at half coverage (step 4 of the module docstring)
            instead of at the classified mask's pixel boundary.
        edge_sigma: std (ROI px) of the Gaussian weights of the local object / background
            colours of the coverage estimate.
        edge_min_contrast: local object and background colours closer than this (8-bit DN,
            Euclidean over the channels) leave the classified mask unchanged there.
        core_threshold: hysteresis (step 2 of the module docstring): a foreground pixel whose
            probability is below this is kept only within ``core_reach_px`` (through foreground
            pixels) of one at or above it. ``<= threshold`` turns the hysteresis off.
        core_reach_px: that reach in full-image px (at least one ROI px).
        texture, texture_grey: texture gate for an object with a surface texture
            (:attr:`ColourModel.textured`): a pixel is foreground only where its local texture
            (:func:`texture_map`) is at least this share of the object's texture reference
            (the median over the central :data:`TEXTURE_CORE` of the first box), ``texture``
            together with the colour test, ``texture_grey`` alone for a grey first box (no
            colour to tell object from background). 0 turns it off.
        texture_win: window (ROI px) of the local texture mean.
        texture_min, texture_min_side: the gate is used only when the texture reference is
            at least ``texture_min`` and the first box's shorter side at least
            ``texture_min_side`` px (a small object's texture is its outline; the rendered
            objects' references are 14-44, or the objects are smaller; the real cubes' 85-90).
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
    edge_refine: bool = True
    edge_sigma: float = 2.0
    edge_min_contrast: float = 12.0
    core_threshold: float = 0.9
    core_reach_px: float = 2.0
    texture: float = 0.0
    texture_grey: float = 1.0
    texture_win: int = 5
    texture_min: float = 60.0
    texture_min_side: float = 40.0

    def __post_init__(self) -> None:
        if self.texture < 0 or self.texture_grey < 0 or self.texture_min < 0:
            raise ValueError("texture, texture_grey and texture_min must be >= 0")
        if self.texture_win < 1:
            raise ValueError("texture_win must be >= 1")
        if not 2 <= self.bins_log2 <= 6:
            raise ValueError("bins_log2 must be in 2..6")
        if self.max_side < 16:
            raise ValueError("max_side must be >= 16")
        if not self.edge_sigma > 0:
            raise ValueError("edge_sigma must be > 0")
        if self.edge_min_contrast < 0:
            raise ValueError("edge_min_contrast must be >= 0")
        if self.core_reach_px < 0:
            raise ValueError("core_reach_px must be >= 0")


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
             max_side: int, shift: np.ndarray | None = None, min_side_px: int = 2) -> Roi | None:
    """ROI around angled ``box (5,)`` (and, given ``shift (2,)`` px, the same box moved by it):
    the axis-aligned bounds grown by ``extent`` x the box's larger side + ``pad_px`` on every
    side, clipped to the image ``shape`` and resampled so its longer side is at most
    ``max_side``; None when fewer than ``min_side_px`` columns or rows are left."""
    c = box_corners(box)
    if shift is not None:
        c = np.concatenate([c, c + shift])
    grow = extent * max(box[2], box[3]) + pad_px
    h, w = int(shape[0]), int(shape[1])
    x0 = max(0, int(np.floor(c[:, 0].min() - grow)))
    y0 = max(0, int(np.floor(c[:, 1].min() - grow)))
    x1 = min(w, int(np.ceil(c[:, 0].max() + grow)) + 1)
    y1 = min(h, int(np.ceil(c[:, 1].max() + grow)) + 1)
    if x1 - x0 < min_side_px or y1 - y0 < min_side_px:
        return None
    scale = min(1.0, max_side / max(x1 - x0, y1 - y0))
    return Roi(x0, y0, x1, y1, scale)


def crop_roi(image: np.ndarray, roi: Roi) -> np.ndarray:
    """The ROI's pixels of ``image``, resampled to ``roi.size`` (area averaging)."""
    crop = image[roi.y0:roi.y1, roi.x0:roi.x1]
    if roi.scale >= 1.0:
        return np.ascontiguousarray(crop)
    return area_resize(crop, roi.size)


def area_resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Downscale ``image`` to ``size`` (width, height): block means by the largest integer
    factor (``INTER_AREA``'s fast path), then bilinear for the remaining factor below 2 (close
    to one ``INTER_AREA`` call, and much faster at a non-integer factor)."""
    h, w = image.shape[:2]
    k = int(min(w / max(size[0], 1), h / max(size[1], 1)))
    if k >= 2:
        image = cv2.resize(image, (w // k, h // k), interpolation=cv2.INTER_AREA)
    return cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)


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


#: The texture reference is the median local texture in the first box's central part of this
#: side share (the object's surface, not its outline).
TEXTURE_CORE = 0.6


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
        self.texture_ref = 0.0    # median local gradient inside the first box (texture gate)
        self.grey = False         # the first box's pixels are grey: texture alone decides

    @classmethod
    def from_image(cls, image: np.ndarray, box: np.ndarray,
                   config: SilhouetteConfig = SilhouetteConfig(),
                   texture: bool = False) -> ColourModel:
        """Foreground = pixels inside angled ``box (5,)``, background = a ring around it. With
        ``texture`` (the ``flow`` tracker) the texture gate's reference is measured too (the
        gate is then used when the object has a surface texture, :attr:`textured`)."""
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
        model = cls(fg / max(fg.sum(), 1.0), bg / max(bg.sum(), 1.0), config)
        large = min(box[2], box[3]) >= config.texture_min_side
        if texture and large:
            sroi = make_roi(box, config.ring, config.search_pad_px, image.shape, config.max_side)
            if sroi is not None:
                scrop = crop_roi(image, sroi)
                b = _scale_box(box, sroi)
                m = _box_mask(b, sroi.size).astype(bool)
                core = _box_mask(np.array([b[0], b[1], TEXTURE_CORE * b[2], TEXTURE_CORE * b[3],
                                           b[4]]), sroi.size).astype(bool)
                if core.any():
                    model.texture_ref = float(np.median(
                        texture_map(scrop, config.texture_win)[core]))
                px = scrop[m]
                model.grey = scrop.ndim == 2 or bool(
                    np.max(np.abs(px.astype(np.int16) - px[:, :1].astype(np.int16))) <= 2)
        return model

    @property
    def textured(self) -> bool:
        """Whether the object has a surface texture the silhouette step uses: the first box's
        texture reference is at least ``config.texture_min`` (it is 0 for a first box whose
        shorter side is below ``config.texture_min_side``). The side gate is then used, and
        the texture gate where its share (``texture`` / ``texture_grey``) is > 0."""
        return self.texture_ref >= max(self.config.texture_min, 1e-6)

    def pixel_probability(self, crop: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Foreground probability ``(h, w) float32`` of the ROI ``crop``'s pixels (colour
        bins ``idx``): the colour model's, zero where the local texture (:func:`texture_map`)
        is below ``config.texture`` x the first box's median (a smooth hand or mug beside a
        textured object), the texture test alone for a grey object."""
        prob = self.probability(idx)
        cfg = self.config
        share = cfg.texture_grey if self.grey else cfg.texture
        if not self.textured or share <= 0:
            return prob
        textured = texture_map(crop, cfg.texture_win) >= share * self.texture_ref
        if self.grey:
            return textured.astype(np.float32)
        return np.where(textured, prob, np.float32(0.0)).astype(np.float32)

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

    A distinct object has almost none; a box over part of a larger surface (e.g. an object hidden
    behind a wall at init) has many, since its colours go on around the box.
    """
    cfg = model.config
    roi = make_roi(box, outer, cfg.search_pad_px, image.shape, 2 * cfg.max_side)
    if roi is None:
        return 1.0
    crop = crop_roi(image, roi)
    prob = model.pixel_probability(crop, colour_index(crop, cfg.bins_log2))
    b = _scale_box(box, roi)
    pad = cfg.search_pad_px * roi.scale
    ring = (_box_mask(_grow(b, outer, pad), roi.size).astype(bool)
            & ~_box_mask(_grow(b, inner, pad), roi.size).astype(bool))
    if not ring.any():
        return 1.0
    return float(np.mean(prob[ring] > cfg.threshold))


_KERNEL3 = np.ones((3, 3), np.uint8)
_KERNEL5 = np.ones((5, 5), np.uint8)


def texture_map(crop: np.ndarray, win: int) -> np.ndarray:
    """Local texture ``(h, w) float32``: the mean over ``win x win`` pixels of the grey
    gradient magnitude (Sobel) of ``crop`` (BGR or grey)."""
    g = crop if crop.ndim == 2 else cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
    g = g.astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1)
    return cv2.blur(cv2.magnitude(gx, gy), (win, win))


def coverage_alpha(crop: np.ndarray, mask: np.ndarray, sigma: float = 2.0,
                   min_contrast: float = 12.0, reach: int = 2,
                   min_cos: float = 0.7) -> np.ndarray:
    """Per-pixel object coverage ``(h, w) float32`` in [0, 1] around a classified ``mask (h, w)``
    of ``crop (h, w, 3)`` BGR (or ``(h, w)`` grey) uint8.

    Pixels of ``mask`` eroded by 5x5 (its interior) are 1, pixels outside ``mask`` dilated by 5x5
    are 0. In the band between, a pixel of colour ``c`` is modelled as the blend
    ``alpha F + (1 - alpha) B`` (linear mixing, what optics, resampling and antialiasing do at an
    outline) of the local background colour ``B`` and the local object colour ``F``:

    * ``B``: Gaussian-weighted mean (std ``sigma`` px) of the outside pixels;
    * ``F``: the object's local colour direction ``u`` is the Gaussian-weighted mean of the
      interior pixels (of the ``mask`` pixels where no interior pixel is near) less ``B``; of the
      ``mask`` pixels within ``reach`` px whose colour lies in that direction from ``B`` (cosine
      at least ``min_cos``), ``F`` is the one farthest along it, i.e. the least blended (thin
      parts such as a quadrotor's legs have no unblended interior, and a mean over blended pixels
      would overstate the coverage of the pixels beside them). Pixels on the far side of ``B``
      (a sharpening or compression halo) get no coverage.

    ``alpha = clip((c - B) . (F - B) / |F - B|^2, 0, 1)``; where ``|F - B| < min_contrast``
    (8-bit DN) the pixel keeps ``mask``'s value.
    """
    m_full = (np.asarray(mask) > 0).astype(np.uint8)
    core_full = cv2.erode(m_full, _KERNEL5, borderType=cv2.BORDER_REPLICATE)
    outside_full = 1 - cv2.dilate(m_full, _KERNEL5, borderType=cv2.BORDER_REPLICATE)
    alpha_full = core_full.astype(np.float32)
    band_full = (core_full == 0) & (outside_full == 0)
    if not band_full.any() or not m_full.any() or not outside_full.any():
        return np.where(band_full, m_full.astype(np.float32), alpha_full)
    # work on the band's bounding window grown by the Gaussian's support and the reach (the
    # values at the band's pixels are the same as on the whole crop, up to the blur's border)
    y0, y1, x0, x1 = _band_window(band_full, int(np.ceil(4.0 * sigma)) + reach + 1)
    m = m_full[y0:y1, x0:x1]
    core = core_full[y0:y1, x0:x1]
    outside = outside_full[y0:y1, x0:x1]
    band = band_full[y0:y1, x0:x1]
    alpha = alpha_full[y0:y1, x0:x1]  # a view: written through to alpha_full
    img = np.asarray(crop, dtype=np.float32)[y0:y1, x0:x1]
    if img.ndim == 2:
        img = img[..., None]
    if not outside.any():  # the band fills the window: nothing to blend against
        return np.where(band_full, m_full.astype(np.float32), alpha_full)
    by, bx = np.nonzero(band)
    B, u = _local_colours(img, m, core, outside, by, bx, sigma)
    kernel = _alpha_kernel_compiled()
    if kernel is not None:
        a_out = np.empty(len(by), np.float32)
        kernel(np.ascontiguousarray(img), np.ascontiguousarray(m), by.astype(np.int64),
               bx.astype(np.int64), np.ascontiguousarray(B, dtype=np.float32),
               np.ascontiguousarray(u, dtype=np.float32), int(reach), float(min_cos),
               float(min_contrast), a_out)
        alpha[by, bx] = a_out
    else:
        alpha[by, bx] = _band_alpha(img, m, by, bx, B, u, reach, min_cos, min_contrast)
    return alpha_full


def _band_window(band: np.ndarray, pad: int) -> tuple[int, int, int, int]:
    """``(y0, y1, x0, x1)``: the bounding window of the nonzero pixels of ``band (h, w)`` grown
    by ``pad`` px on every side, clipped to the array."""
    ys, xs = np.nonzero(band)
    H, W = band.shape
    y0, y1 = max(0, int(ys.min()) - pad), min(H, int(ys.max()) + pad + 1)
    x0, x1 = max(0, int(xs.min()) - pad), min(W, int(xs.max()) + pad + 1)
    return y0, y1, x0, x1


def _local_mean(img: np.ndarray, weights: np.ndarray, by: np.ndarray, bx: np.ndarray,
                sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian-weighted (std ``sigma``) mean colour ``(n, C)`` of ``img (h, w, C)`` over the
    pixels of ``weights (h, w)``, at the band pixels ``(by, bx) (n,)``, and ``(n,) bool``: whether
    enough weight is near for it to mean anything."""
    wf = weights.astype(np.float32)
    num = cv2.GaussianBlur(img * wf[..., None], (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    den = cv2.GaussianBlur(wf, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    if num.ndim == 2:
        num = num[..., None]
    d = den[by, bx]
    mean = num[by, bx] / np.maximum(d, 1e-6)[:, None]
    return mean, d >= 1e-3


def _local_colours(img: np.ndarray, m: np.ndarray, core: np.ndarray, outside: np.ndarray,
                   by: np.ndarray, bx: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Local background colour ``B (n, C)`` and object direction ``u = F_mean - B (n, C)`` at the
    band pixels ``(by, bx)`` of :func:`coverage_alpha` (``m``, ``core``, ``outside``: the mask,
    its interior and the pixels well outside it, ``(h, w)``)."""
    B, b_ok = _local_mean(img, outside, by, bx, sigma)
    if not b_ok.all():
        B[~b_ok] = img[outside > 0].mean(axis=0)
    if core.any():
        Fm, f_ok = _local_mean(img, core, by, bx, sigma)
    else:
        Fm, f_ok = np.zeros_like(B), np.zeros(len(by), bool)
    if not f_ok.all():
        Fm2, f2_ok = _local_mean(img, m, by, bx, sigma)
        Fm[~f_ok] = Fm2[~f_ok]
        glob = img[m > 0].mean(axis=0)
        Fm[~f_ok & ~f2_ok] = glob
    return B, Fm - B


def _band_alpha(img: np.ndarray, m: np.ndarray, by: np.ndarray, bx: np.ndarray, B: np.ndarray,
                u: np.ndarray, reach: int, min_cos: float, min_contrast: float) -> np.ndarray:
    """Coverage ``(n,)`` of the band pixels ``(by, bx)``: the numpy reference of
    :func:`_alpha_kernel` (same arguments, ``u`` its ``U``)."""
    h, w = m.shape
    uu = np.sum(u * u, axis=1)
    # the least blended mask pixel along u within reach
    off = np.arange(-reach, reach + 1)
    oy, ox = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
    ny = np.clip(by[:, None] + oy[None], 0, h - 1)
    nx = np.clip(bx[:, None] + ox[None], 0, w - 1)
    cand = img[ny, nx] - B[:, None, :]                            # (n, k, C)
    along = np.einsum("nkc,nc->nk", cand, u)                      # |u| x projection
    n2 = np.sum(cand * cand, axis=2)
    ok = (m[ny, nx] > 0) & (along > 0) & (along * along >= min_cos ** 2 * n2 * uu[:, None])
    score = np.where(ok, along, -np.inf)
    best = np.argmax(score, axis=1)
    rows = np.arange(len(by))
    d = np.where(ok[rows, best][:, None], cand[rows, best], u)    # F - B
    dd = np.sum(d * d, axis=1)
    cb = img[by, bx] - B
    a = np.clip(np.sum(cb * d, axis=1) / np.maximum(dd, 1e-6), 0.0, 1.0)
    out: np.ndarray = np.where(dd >= min_contrast ** 2, a, m[by, bx].astype(np.float32))
    return out


def _alpha_kernel(img: np.ndarray, m: np.ndarray, by: np.ndarray, bx: np.ndarray,
                  B: np.ndarray, U: np.ndarray, reach: int, min_cos: float,
                  min_contrast: float, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """The per-pixel part of :func:`coverage_alpha` (the numpy code after it is the reference):
    for band pixel ``i`` at ``(by[i], bx[i])`` with local background ``B[i]`` and object
    direction ``U[i]``, the least blended mask pixel along ``U[i]`` within ``reach`` gives
    ``F - B`` and ``out[i]`` the coverage. Written for numba's nopython mode."""
    h, w, C = img.shape
    mc2 = min_cos * min_cos
    for i in range(by.shape[0]):
        y, x = by[i], bx[i]
        uu = 0.0
        for c in range(C):
            uu += U[i, c] * U[i, c]
        best = -np.inf
        by_best, bx_best = -1, -1
        for dy in range(-reach, reach + 1):
            yy = min(max(y + dy, 0), h - 1)
            for dx in range(-reach, reach + 1):
                xx = min(max(x + dx, 0), w - 1)
                if m[yy, xx] == 0:
                    continue
                along = 0.0
                n2 = 0.0
                for c in range(C):
                    d = img[yy, xx, c] - B[i, c]
                    along += d * U[i, c]
                    n2 += d * d
                if along <= 0.0 or along * along < mc2 * n2 * uu:
                    continue
                if along > best:
                    best = along
                    by_best, bx_best = yy, xx
        dd = 0.0
        cbd = 0.0
        for c in range(C):
            if by_best >= 0:
                d = img[by_best, bx_best, c] - B[i, c]
            else:
                d = U[i, c]
            dd += d * d
            cbd += (img[y, x, c] - B[i, c]) * d
        if dd >= min_contrast * min_contrast:
            out[i] = min(max(cbd / max(dd, 1e-6), 0.0), 1.0)
        else:
            out[i] = 1.0 if m[y, x] > 0 else 0.0


def _alpha_kernel_compiled() -> Any:
    """The compiled :func:`_alpha_kernel`; None without numba or with ``RAPTOR_NO_NUMBA``."""
    return compiled(_alpha_kernel)


def half_coverage_outline(alpha: np.ndarray) -> np.ndarray:
    """Sub-pixel points ``(k, 2)`` (ROI pixel coordinates: x = column, y = row, pixel centres at
    integers) where the coverage ``alpha (h, w)`` crosses 0.5 between 4-neighbours (linear
    interpolation), plus the crossings from the image's edge pixels to outside (coverage 0)."""
    a = np.pad(np.asarray(alpha, dtype=np.float64), 1)
    pts = []
    for axis in (1, 0):
        lo = a[:, :-1] if axis == 1 else a[:-1, :]
        hi = a[:, 1:] if axis == 1 else a[1:, :]
        cross = (lo >= 0.5) != (hi >= 0.5)
        r, col = np.nonzero(cross)
        t = (lo[r, col] - 0.5) / (lo[r, col] - hi[r, col])
        if axis == 1:
            pts.append(np.stack([col + t - 1.0, r - 1.0], axis=1))
        else:
            pts.append(np.stack([col - 1.0, r + t - 1.0], axis=1))
    return np.concatenate(pts)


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
    prob = model.pixel_probability(crop, idx)
    b = _scale_box(box, roi)
    size = roi.size
    inner = _box_mask(b, size)
    search = _box_mask(_grow(b, margin, cfg.search_pad_px * roi.scale), size)
    fg = ((prob > cfg.threshold) & search.astype(bool)).astype(np.uint8)
    fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, _KERNEL3)
    if cfg.core_threshold > cfg.threshold:
        fg = _core_reach(fg, prob, cfg.core_threshold,
                         max(1, round(cfg.core_reach_px * roi.scale)))
    n_inner = max(int(inner.sum()), 1)
    fg_share = float(np.count_nonzero(fg & inner)) / n_inner
    n, labels, stats, cents = cv2.connectedComponentsWithStats(fg, connectivity=8)
    bg_idx = idx[search == 0]
    empty = np.zeros((0,), np.intp)
    if n <= 1:
        return Silhouette(None, fg_share, 0.0, roi, np.zeros_like(fg), empty, bg_idx)
    areas = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    sel = _select_components(areas, cents[1:], b, margin, keep, cfg.min_component * n_inner)
    if not sel.any():
        return Silhouette(None, fg_share, 0.0, roi, np.zeros_like(fg), empty, bg_idx)
    lut = np.concatenate([[0], sel.astype(np.uint8)])
    mask = lut[labels].astype(np.uint8)
    if cfg.edge_refine:
        refined = _refine_outline(crop, mask, roi, cfg)
        if refined is not None:
            box, mask = refined
            area = float(np.count_nonzero(mask)) / roi.scale ** 2
            return Silhouette(box, fg_share, area, roi, mask, idx[mask.astype(bool)], bg_idx)
    out = _pixel_outline_box(mask, roi)
    area = float(areas[sel].sum()) / roi.scale ** 2
    return Silhouette(out, fg_share, area, roi, mask, idx[mask.astype(bool)], bg_idx)


def _select_components(areas: np.ndarray, centroids: np.ndarray, box_roi: np.ndarray,
                       margin: float, keep: str, min_area: float) -> np.ndarray:
    """``(k,) bool``: the connected components (``areas (k,)``, ``centroids (k, 2)``, ROI px)
    that make the silhouette around the expected ``box_roi (5,)`` (ROI px): the largest one
    (``keep="largest"``), or those whose centroid lies inside the box grown by half the search
    ``margin`` and whose area is at least ``min_area``."""
    if keep == "largest":
        sel = np.zeros(len(areas), bool)
        sel[int(np.argmax(areas))] = True
        return sel
    # centroid inside the box grown by half the search margin, in box coordinates
    g = _grow(box_roi, 0.5 * margin, 1.0)
    ca, sa = np.cos(g[4]), np.sin(g[4])
    d = centroids - g[:2]
    du = d[:, 0] * ca + d[:, 1] * sa
    dv = -d[:, 0] * sa + d[:, 1] * ca
    sel = (np.abs(du) <= 0.5 * g[2]) & (np.abs(dv) <= 0.5 * g[3])
    sel &= areas >= min_area
    return sel


def _pixel_outline_box(mask: np.ndarray, roi: Roi) -> np.ndarray:
    """Canonical box ``(5,)`` (full-image px) of the pixel boundary of ``mask (h, w) uint8``.

    The mask samples the object at pixel centres, so the continuous outline lies about half a
    (ROI) pixel beyond the boundary pixels' centres: the min-area box of those centres, each
    side moved out by half a pixel (the rule gt_boxes.csv uses, raptor.sim.render).
    """
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64)
    full = roi.to_full(pts)
    (cx, cy), (w, h), deg = cv2.minAreaRect(full.astype(np.float32))
    pad = 1.0 / roi.scale
    return canonical_box(np.array([cx, cy, w + pad, h + pad, np.deg2rad(deg)]))


def _core_reach(fg: np.ndarray, prob: np.ndarray, core_threshold: float,
                reach: int) -> np.ndarray:
    """The pixels of ``fg (h, w) uint8`` within ``reach`` steps (8-connected, through ``fg``)
    of a pixel of ``fg`` whose probability ``prob (h, w)`` is at least ``core_threshold``."""
    out = (fg.astype(bool) & (prob >= core_threshold)).astype(np.uint8)
    for _ in range(reach):
        out = cv2.dilate(out, _KERNEL3, borderType=cv2.BORDER_CONSTANT) & fg
    return out.astype(np.uint8)


def _refine_outline(crop: np.ndarray, mask: np.ndarray, roi: Roi,
                    cfg: SilhouetteConfig) -> tuple[np.ndarray, np.ndarray] | None:
    """Half-coverage outline of the selected ``mask (h, w) uint8`` (module docstring, step 4):
    ``(box (5,) full-image px, refined mask (h, w) uint8)``, or None when nothing is left."""
    alpha = coverage_alpha(crop, mask, cfg.edge_sigma, cfg.edge_min_contrast)
    # only the selected silhouette: the band around it, not other foreground blobs
    near = cv2.dilate(mask, _KERNEL5, borderType=cv2.BORDER_CONSTANT) > 0
    alpha = np.where(near, alpha, 0.0).astype(np.float32)
    refined = (alpha >= 0.5).astype(np.uint8)
    # pixels that join the mask only extend it: a blob of them alone (a dark speck of the
    # background beside the object) is not the object
    n, labels_cv = cv2.connectedComponents(refined, connectivity=8)
    if n <= 1:
        return None
    labels: npt.NDArray[np.int32] = np.asarray(labels_cv)
    touch = np.bincount(labels[mask > 0], minlength=n) > 0
    touch[0] = False
    if not touch[1:].all():
        drop = ~touch[labels] & (refined > 0)
        alpha = np.where(drop, 0.0, alpha).astype(np.float32)
        refined = (touch[labels] & (refined > 0)).astype(np.uint8)
    if not refined.any():
        return None
    pts = half_coverage_outline(alpha)
    if len(pts) < 3:
        return None
    full = roi.to_full(pts)
    (cx, cy), (w, h), deg = cv2.minAreaRect(full.astype(np.float32))
    if not (w > 0 and h > 0):
        return None
    return canonical_box(np.array([cx, cy, w, h, np.deg2rad(deg)])), refined
