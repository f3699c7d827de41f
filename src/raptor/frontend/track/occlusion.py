"""Partial-occlusion evidence: is the silhouette cut by an occluder's straight edge?

An object that passes behind an occluder (a pillar, a door frame, a table edge) shows only its
visible part, whose outline is cut along the occluder's edge. The silhouette box then covers the
visible part only; a box that is short on one side reads as a far object, so such a box must not
pull the depth (:mod:`raptor.pipeline.loop`).

The cue (:func:`occluding_edge`): an occluder's edge is a straight image edge that runs along the
silhouette's outline *and goes on beyond it* into the surroundings, since the occluder is larger
than the part of the object it hides. The object's own outline does not: beyond the end of a
straight part of an object's outline there is background, with no edge on that line.

Method, on the silhouette's ROI (``crop (h, w, 3)`` and its ``mask (h, w)``):

1. The convex hull of the mask's boundary pixels; its edges of at least ``min_edge_share`` of
   the hull's larger extent (and ``min_edge_px``) are candidates: a straight cut of the outline
   is always a hull edge.
2. For each candidate, both *extensions* of its line beyond its end points (from ``gap_px`` to
   ``gap_px + extension`` x the hull's larger extent, 1 px steps, inside the ROI) are sampled on
   the colour gradient of the slightly smoothed crop (Gaussian ``sigma_px``, Sobel per channel),
   as the derivative along the edge's normal ``(k, C)`` at offsets of -1 to +2 px from the line
   (the occluder's edge lies within about a pixel outside the outline).
3. For each offset the mean derivative vector ``m (C,)`` over the samples is the coherent edge
   there (a straight edge of one polarity adds up, texture cancels); the offset with the largest
   ``|m|`` is kept. ``strength = |m|`` (8-bit DN per px) relative to the ROI's median gradient
   magnitude off the mask (``texture``) and ``consistency`` = share of samples whose derivative
   points the same way with at least half of ``|m|``.
4. The silhouette is cut when a candidate has an extension of at least ``min_samples`` samples
   with ``strength >= min_strength`` DN/px, ``strength >= min_relative`` x texture and
   ``consistency >= min_consistency`` on *both* ends that lie in the ROI (``require_both``) or at
   least one.

Tuned on the rendered drone tuning seeds 0-9 (docs/TRACKER.md, "Partial occlusion").
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["OcclusionConfig", "OcclusionEvidence", "occluding_edge"]


@dataclass(frozen=True)
class OcclusionConfig:
    """Options of :func:`occluding_edge` (module docstring).

    Attributes:
        enabled: compute the evidence at all (the tracker's ``partial`` flag stays False when
            off, the default: it costs ~1.6 ms per tracker update and found ~10 % of the partly
            hidden drone boxes on the tuning seeds, docs/TRACKER.md; the loop's
            ``partial_boxes`` options need it on).
        min_edge_share: a hull edge shorter than this share of the hull's larger extent is no
            candidate.
        min_edge_px: nor one shorter than this (full-image px).
        extension: length of each extension, as a share of the hull's larger extent.
        gap_px: the extension starts this far (full-image px) beyond the hull edge's end point.
        min_samples: an extension with fewer samples inside the ROI is not used.
        sigma_px: Gaussian smoothing (ROI px) before the gradient.
        min_strength: least coherent edge strength (8-bit DN per px).
        min_relative: least strength relative to the ROI's median gradient magnitude off the mask.
        min_consistency: least share of samples along the extension that support the edge.
        require_both: both extensions in the ROI must show the edge (else one is enough).
        max_area_share: the tracker (:class:`~raptor.frontend.track.flow.FlowTracker`) flags a
            box as partial only when, besides the edge, its area is below this share of the
            object's full-size reference (a straight background edge that merely touches a
            complete outline, e.g. a stripe of a wallpaper, leaves the box at full size).
        reference_rate: that reference follows the flow's scale change every frame and moves
            toward the area of every box without edge evidence at this rate.
    """

    enabled: bool = False
    min_edge_share: float = 0.3
    min_edge_px: float = 4.0
    extension: float = 0.5
    gap_px: float = 1.5
    min_samples: int = 4
    sigma_px: float = 0.8
    min_strength: float = 6.0
    min_relative: float = 2.0
    min_consistency: float = 0.8
    require_both: bool = True
    max_area_share: float = 0.93
    reference_rate: float = 0.3

    def __post_init__(self) -> None:
        if not 0.0 < self.min_edge_share <= 1.0:
            raise ValueError("min_edge_share must be in (0, 1]")
        if not self.extension > 0:
            raise ValueError("extension must be > 0")
        if self.min_samples < 2:
            raise ValueError("min_samples must be >= 2")
        if not 0.0 <= self.min_consistency <= 1.0:
            raise ValueError("min_consistency must be in [0, 1]")


@dataclass(frozen=True)
class OcclusionEvidence:
    """Result of :func:`occluding_edge`.

    Attributes:
        partial: an occluder's edge cuts the silhouette.
        strength: the best candidate's coherent edge strength (DN/px; the weaker of its two
            extensions when both are required), 0 when there is no candidate.
        relative: that strength over the ROI's texture level.
        consistency: that extension's consistency.
        edge_roi: ``(2, 2)`` end points of the cutting hull edge (ROI px), or None.
    """

    partial: bool
    strength: float = 0.0
    relative: float = 0.0
    consistency: float = 0.0
    edge_roi: np.ndarray | None = None


_NONE = OcclusionEvidence(False)
_OFFSETS = np.arange(-1.0, 2.01, 0.5)


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples ``(..., C)`` of ``img (h, w, C)`` at ``x, y (...)`` (inside the image)."""
    h, w = img.shape[:2]
    x0 = np.clip(np.floor(x).astype(np.intp), 0, w - 2)
    y0 = np.clip(np.floor(y).astype(np.intp), 0, h - 2)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    return ((1 - fy) * ((1 - fx) * img[y0, x0] + fx * img[y0, x0 + 1])
            + fy * ((1 - fx) * img[y0 + 1, x0] + fx * img[y0 + 1, x0 + 1]))


def _extension_stats(gx: np.ndarray, gy: np.ndarray, pts: np.ndarray, n: np.ndarray
                     ) -> tuple[float, float]:
    """Coherent strength and consistency of the normal derivative along ``pts (k, 2)`` (ROI
    px) at the offsets ``_OFFSETS`` along the unit normal ``n (2,)``."""
    q = pts[None, :, :] + _OFFSETS[:, None, None] * n[None, None, :]   # (o, k, 2)
    dx = _bilinear(gx, q[..., 0], q[..., 1])                           # (o, k, C)
    dy = _bilinear(gy, q[..., 0], q[..., 1])
    g = dx * n[0] + dy * n[1]                                          # (o, k, C)
    m = g.mean(axis=1)                                                 # (o, C)
    norm = np.linalg.norm(m, axis=1)
    best = int(np.argmax(norm))
    s = float(norm[best])
    if s <= 0:
        return 0.0, 0.0
    along = g[best] @ (m[best] / s)                                    # (k,)
    return s, float(np.mean(along >= 0.5 * s))


def occluding_edge(crop: np.ndarray, mask: np.ndarray, scale: float = 1.0,
                   config: OcclusionConfig = OcclusionConfig()) -> OcclusionEvidence:
    """Whether the silhouette ``mask (h, w)`` (nonzero = object) in ``crop (h, w, 3)`` BGR or
    ``(h, w)`` grey uint8 is cut by an occluder's straight edge (module docstring).

    ``scale`` is the ROI's resampling (ROI px per full-image px), for the px options.
    """
    if not config.enabled:
        return _NONE
    m = (np.asarray(mask) > 0).astype(np.uint8)
    h, w = m.shape
    if h < 4 or w < 4 or not m.any():
        return _NONE
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float32)
    if len(pts) < 3:
        return _NONE
    hull = cv2.convexHull(pts).reshape(-1, 2).astype(np.float64)   # (v, 2), ccw in image axes
    if len(hull) < 3:
        return _NONE
    ext = float(max(np.ptp(hull[:, 0]), np.ptp(hull[:, 1]))) + 1.0
    a = hull
    b = np.roll(hull, -1, axis=0)
    d = b - a
    length = np.linalg.norm(d, axis=1)
    cand = np.flatnonzero((length >= config.min_edge_share * ext)
                          & (length >= config.min_edge_px * scale))
    if cand.size == 0:
        return _NONE
    img = np.asarray(crop, dtype=np.float32)
    if img.ndim == 2:
        img = img[..., None]
    sm = cv2.GaussianBlur(img, (0, 0), config.sigma_px)
    if sm.ndim == 2:
        sm = sm[..., None]
    gx = cv2.Sobel(sm, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(sm, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    if gx.ndim == 2:
        gx, gy = gx[..., None], gy[..., None]
    mag = np.sqrt(np.sum(gx * gx + gy * gy, axis=2))
    off = cv2.dilate(m, np.ones((5, 5), np.uint8)) == 0
    texture = float(np.median(mag[off])) if off.any() else float(np.median(mag))
    texture = max(texture, 1e-3)
    centre = hull.mean(axis=0)
    steps = np.arange(0.0, config.extension * ext + 1e-9, 1.0) + config.gap_px * scale
    best: OcclusionEvidence = _NONE
    best_key = -1.0
    for i in cand.tolist():
        t = d[i] / length[i]
        n = np.array([t[1], -t[0]])
        if float(n @ (a[i] - centre)) < 0:   # outward normal
            n = -n
        ends = []
        for p0, sgn in ((b[i], 1.0), (a[i], -1.0)):
            q = p0[None, :] + sgn * steps[:, None] * t[None, :]
            inside = ((q[:, 0] >= 1.0) & (q[:, 0] <= w - 2.0)
                      & (q[:, 1] >= 1.0) & (q[:, 1] <= h - 2.0))
            q = q[inside]
            if len(q) >= config.min_samples:
                ends.append(_extension_stats(gx, gy, q, n))
        if not ends:
            continue
        ok = [s >= config.min_strength and s >= config.min_relative * texture
              and c >= config.min_consistency for s, c in ends]
        # the weaker end (when both are required) or the stronger one
        pick = (min if config.require_both else max)(range(len(ends)), key=lambda k: ends[k][0])
        s, c = ends[pick]
        hit = all(ok) if config.require_both else any(ok)
        key = s / texture + (1e6 if hit else 0.0)
        if key > best_key:
            best_key = key
            best = OcclusionEvidence(bool(hit), s, s / texture, c,
                                     np.stack([a[i], b[i]]))
    return best
