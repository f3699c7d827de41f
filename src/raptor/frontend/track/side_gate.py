"""Side gate of the ``flow`` tracker (issue 19, real footage): where may the silhouette move a
side of the flow-propagated box?

The colour silhouette of a real object takes in neighbours of its colours (a hand, a mug); the
min-area box follows them and, frame after frame, ratchets onto them. The object's own motion
is known from the flow's similarity fit. :func:`moved_crop` moves the previous frame's flow
ROI by that fit; where the new frame differs from it, something moved otherwise than the
object (a side of an object turning in depth, an occluder, background under a moving camera).
:func:`side_change` measures the share of such pixels in a band around each side of the
propagated box. The tracker lets a side of the silhouette box grow beyond the propagated box
only in proportion to that share: a silhouette side that jumps out where nothing changed is the
colour model taking in a static neighbour. Design notes and measurements: docs/TRACKER.md,
"Real footage (issue 19)".
"""

from __future__ import annotations

import cv2
import numpy as np

from raptor.frontend.track.silhouette import Roi

__all__ = ["moved_crop", "side_change"]


def moved_crop(g0: np.ndarray, M: np.ndarray, roi: Roi) -> np.ndarray:
    """The previous frame's ROI crop ``g0 (h, w)`` moved by the full-image fit ``M (2, 3)``
    into the new frame's ROI coordinates (the same ROI ``roi``)."""
    s = roi.scale
    o = np.array([roi.x0, roi.y0], dtype=np.float64)
    k = 0.5 * s - 0.5
    A = M[:, :2]
    # ROI px q = s (p - o) + k; the fit p' = A p + t in ROI px: q' = A q + t_roi
    t_roi = s * (A @ (o - k / s) + M[:, 2] - o) + k
    M_roi = np.hstack([A, t_roi[:, None]])
    return cv2.warpAffine(g0, M_roi, (g0.shape[1], g0.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)


def side_change(roi: Roi, cur: np.ndarray, moved: np.ndarray, box: np.ndarray, band: float,
                min_dn: float) -> np.ndarray:
    """Share of changed pixels in a band around each side of angled ``box (5,)`` (full-image
    px): ``(4,)`` for the sides at ``-w/2, +w/2, -h/2, +h/2`` along its axes (1 for a side
    whose band has no pixel in the ROI).

    A pixel is changed where the new grey ROI crop ``cur (h, w)`` differs by more than
    ``min_dn`` from ``moved (h, w)``, the previous crop moved by the object's fit
    (:func:`moved_crop`); the band reaches ``band`` x the box's larger side inside and outside
    the side, along the side's length.
    """
    h, w = cur.shape
    c = roi.to_roi(box[:2])
    hw, hh = 0.5 * box[2] * roi.scale, 0.5 * box[3] * roi.scale
    b = max(band * max(box[2], box[3]) * roi.scale, 1.0)
    out = np.ones(4)
    # only the window around the box and its bands
    reach = float(np.hypot(hw + b, hh + b))
    x0, x1 = max(0, int(c[0] - reach)), min(w, int(np.ceil(c[0] + reach)) + 1)
    y0, y1 = max(0, int(c[1] - reach)), min(h, int(np.ceil(c[1] + reach)) + 1)
    if x1 <= x0 or y1 <= y0:
        return out
    diff = cv2.absdiff(cur[y0:y1, x0:x1], moved[y0:y1, x0:x1]) > min_dn
    xs = np.arange(x0, x1, dtype=np.float32)[None, :] - np.float32(c[0])
    ys = np.arange(y0, y1, dtype=np.float32)[:, None] - np.float32(c[1])
    a = float(box[4])
    ca, sa = np.float32(np.cos(a)), np.float32(np.sin(a))
    du = xs * ca + ys * sa
    dn = ys * ca - xs * sa
    for i, (d, half, along, span) in enumerate(((-du, hw, dn, hh), (du, hw, dn, hh),
                                                (-dn, hh, du, hw), (dn, hh, du, hw))):
        sel = (np.abs(d - half) <= b) & (np.abs(along) <= span)
        n = int(np.count_nonzero(sel))
        if n:
            out[i] = float(np.count_nonzero(diff & sel)) / n
    return out
