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
    diff = cv2.absdiff(cur, moved) > min_dn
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
