"""Object motion from features on the object's own surface (issue 19, real footage).

:func:`object_flow` is the ``flow`` tracker's propagation step with the features taken inside
the object's current box (shrunk by ``FlowConfig.box_share`` so that few lie on the
background) instead of on its colour silhouette (which on real footage leaks onto a hand or a
mug of the object's colours), and with an affine or similarity fit (RANSAC) of their motion:
features that move otherwise (the hand letting go, background seen through the box's corners)
are outliers. :func:`apply_affine` moves a box by the fit.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from raptor.frontend.track.flow_config import FlowConfig
from raptor.frontend.track.silhouette import Roi, crop_roi, make_roi
from raptor.geometry import box_corners

__all__ = ["ObjectFlow", "apply_affine", "moved_crop", "object_flow", "side_change"]

_PAD_PX = 4.0
_MIN_ROI_PX = 8
_CORNER_QUALITY = 0.01
_CORNER_DISTANCE_PX = 3
_CORNER_BLOCK = 3
_LK_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 0.03)
_RANSAC_ITERS = 200
_RANSAC_CONFIDENCE = 0.99


class ObjectFlow:
    """Result of :func:`object_flow`: the fit ``M (2, 3)`` (full-image px) or None, the number
    of tracked points and of inliers, and (with a fit) the flow ROI, its new grey crop and the
    previous one moved by the fit (for :func:`side_change`)."""

    def __init__(self, M: np.ndarray | None, n_points: int, n_inliers: int,
                 roi: Roi | None = None, cur: np.ndarray | None = None,
                 moved: np.ndarray | None = None):
        self.M = M
        self.n_points = n_points
        self.n_inliers = n_inliers
        self.roi = roi
        self.cur = cur
        self.moved = moved


def moved_crop(g0: np.ndarray, M: np.ndarray, roi: Roi) -> np.ndarray:
    """The previous ROI crop ``g0`` moved by the full-image fit ``M (2, 3)`` into the new
    frame's ROI coordinates."""
    # ROI coords: p_roi = s * (p - o) + k with k = 0.5 s - 0.5; M_roi = S M S^-1
    s = roi.scale
    o = np.array([roi.x0, roi.y0], dtype=np.float64)
    k = 0.5 * s - 0.5
    A = M[:, :2]
    t = M[:, 2]
    # p = (q - k) / s + o; M p = A p + t; q' = s (M p - o) + k
    t_roi = s * (A @ (o - k / s) + t - o) + k
    M_roi = np.hstack([A, t_roi[:, None]])
    return cv2.warpAffine(g0, M_roi, (g0.shape[1], g0.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)


def side_change(flow: ObjectFlow | Any, box: np.ndarray, band: float, min_dn: float) -> np.ndarray:
    """Share of pixels in a band around each side of ``box (5,)`` (the sides at ``-w/2, +w/2,
    -h/2, +h/2`` along its axes; the band reaches ``band`` x the box's larger side inside and
    outside the side) where the new frame differs by more than ``min_dn`` from the previous one
    moved by the object's fit: ``(4,)``, 1 where there is no ROI. Only there did something
    move otherwise than the object (a side of a turning object, an occluder, the background
    under a moving camera); a side of the silhouette that moves where nothing changed is the
    colour model taking in a static neighbour."""
    if flow.roi is None or flow.cur is None or flow.moved is None:
        return np.ones(4)
    roi = flow.roi
    diff = cv2.absdiff(flow.cur, flow.moved) > min_dn
    h, w = diff.shape
    ys, xs = np.mgrid[0:h, 0:w]
    c = roi.to_roi(box[:2])
    a = float(box[4])
    ca, sa = np.cos(a), np.sin(a)
    du = (xs - c[0]) * ca + (ys - c[1]) * sa
    dn = -(xs - c[0]) * sa + (ys - c[1]) * ca
    hw, hh = 0.5 * box[2] * roi.scale, 0.5 * box[3] * roi.scale
    b = max(band * max(box[2], box[3]) * roi.scale, 1.0)
    out = np.ones(4)
    for i, (d, half, along, span) in enumerate(((-du, hw, dn, hh), (du, hw, dn, hh),
                                                (-dn, hh, du, hw), (dn, hh, du, hw))):
        sel = (np.abs(d - half) <= b) & (np.abs(along) <= span)
        n = int(np.count_nonzero(sel))
        if n:
            out[i] = float(np.count_nonzero(diff & sel)) / n
    return out


def _grey(img: np.ndarray) -> np.ndarray:
    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def _box_region(box: np.ndarray, share: float, roi: Roi, size: tuple[int, int]) -> np.ndarray:
    """``(h, w) uint8`` mask (255 inside) of ``box (5,)`` shrunk to ``share`` of its sides, in
    the ROI."""
    b = np.array([box[0], box[1], box[2] * share, box[3] * share, box[4]])
    pts = roi.to_roi(box_corners(b))
    m = np.zeros((size[1], size[0]), np.uint8)
    cv2.fillConvexPoly(m, np.round(pts * 16).astype(np.int32), 255, lineType=cv2.LINE_8, shift=4)
    return m


def object_flow(prev: np.ndarray, cur: np.ndarray, box: np.ndarray, config: FlowConfig,
                shift: np.ndarray | None = None) -> ObjectFlow:
    """Motion of the object from frame ``prev`` to ``cur`` (full images): corners inside angled
    ``box (5,)`` shrunk to ``config.box_share``, pyramidal Lucas-Kanade forward and backward
    (from ``shift (2,)`` px, the motion prior), and a RANSAC fit (``config.model``: affine or
    similarity) of the points whose forward-backward error is below ``config.fb_max_px``."""
    d = np.zeros(2) if shift is None else np.asarray(shift, dtype=np.float64)
    roi = make_roi(box, config.extent, _PAD_PX, prev.shape, config.side, shift=d,
                   min_side_px=_MIN_ROI_PX)
    if roi is None:
        return ObjectFlow(None, 0, 0)
    g0 = _grey(crop_roi(prev, roi))
    g1 = _grey(crop_roi(cur, roi))
    fmask = _box_region(box, config.box_share, roi, (g0.shape[1], g0.shape[0]))
    p0 = cv2.goodFeaturesToTrack(g0, config.max_features, _CORNER_QUALITY, _CORNER_DISTANCE_PX,
                                 mask=fmask, blockSize=_CORNER_BLOCK)
    if p0 is None or len(p0) < config.min_points:
        return ObjectFlow(None, 0 if p0 is None else len(p0), 0)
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
        return ObjectFlow(None, n_pts, int(ok.sum()))
    a = roi.to_full(p0.reshape(-1, 2)[ok])
    b = roi.to_full(p1.reshape(-1, 2)[ok])
    fit = cv2.estimateAffine2D if config.model == "affine" else cv2.estimateAffinePartial2D
    M, inl = fit(a, b, method=cv2.RANSAC, ransacReprojThreshold=config.ransac_px,
                 maxIters=_RANSAC_ITERS, confidence=_RANSAC_CONFIDENCE)
    if M is None or inl is None:
        return ObjectFlow(None, n_pts, 0)
    n_in = int(inl.sum())
    if n_in < config.min_points:
        return ObjectFlow(None, n_pts, n_in)
    return ObjectFlow(M, n_pts, n_in, roi, g1, moved_crop(g0, M, roi))


def apply_affine(M: np.ndarray, box: np.ndarray, max_scale_step: float = np.inf,
                 max_turn_step: float = np.inf) -> np.ndarray:
    """Move angled ``box (5,)`` by the affine map ``M (2, 3)``: its centre mapped, each side
    scaled by the stretch of its axis (clipped to ``[1 / (1 + max_scale_step), 1 +
    max_scale_step]``) and the angle turned with the first axis (clipped to ``+-
    max_turn_step``)."""
    A = M[:, :2]
    c = A @ box[:2] + M[:, 2]
    a = float(box[4])
    u = A @ np.array([np.cos(a), np.sin(a)])
    n = A @ np.array([-np.sin(a), np.cos(a)])
    lo, hi = 1.0 / (1.0 + max_scale_step), 1.0 + max_scale_step
    su = float(np.clip(np.hypot(*u), lo, hi))
    sn = float(np.clip(np.hypot(*n), lo, hi))
    turn = float(np.arctan2(u[1], u[0])) - a
    turn = float(np.clip((turn + np.pi) % (2 * np.pi) - np.pi, -max_turn_step, max_turn_step))
    return np.array([c[0], c[1], box[2] * su, box[3] * sn, a + turn])
