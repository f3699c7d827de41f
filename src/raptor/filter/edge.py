"""Boxes cut by the image border: the partial update with the sides that are in view.

A box whose object extends past the image border is the min-area rectangle of the *truncated*
outline: its sides at the border say where the border is, not where the object ends. The
sides that are in view still measure the object. Each side of a min-area rectangle is a support
line of the outline: with ``n1 = (cos a, sin a)`` along ``w`` and ``n2 = (-sin a, cos a)``
along ``h``, the four sides are the support values ``s_j = d_j . c + size_j / 2`` in the
outward directions ``d = [-n1, -n2, +n1, +n2]`` (for ``a = 0``: left, top, right, bottom). The
outline clipped to the image has the same support value as the whole outline in direction
``d_j`` whenever the side's contact point is inside the image, i.e. whenever the side does not
reach the border. So a side that stays clear of the border measures ``h_j(x) =
max_i d_j . pi(p_i(x))``, the support function of the projected class points at the *measured*
box's directions, whatever the rest of the outline does.

This module (numpy, used by both backends' :class:`~raptor.filter.PoseUKF`: the state arrays are
numpy in both) gives

* :func:`side_directions`, :func:`side_supports`: ``d (4, 2)`` and the measured ``s (4,)``;
* :func:`cut_sides`: which sides are cut: a side that lies along a border (both end points,
  two corners of the rectangle, within ``z_threshold`` standard deviations
  ``sqrt(R_cx + (R_w + R_h) / 4)`` plus the margin), or that reaches a border (one end point)
  while the prediction puts its contact point at that border or beyond;
* :func:`support_noise`: the measured sides' noise ``J R J^T`` (``J`` the sides' Jacobian in
  ``(cx, cy, w, h)`` at the measured angle; the angle is a parameter of the measurement here,
  not measured);
* :func:`sigma_supports`, :func:`support_moments`: the unscented prediction of the sides.

The update itself is :meth:`raptor.filter.PoseUKF.update` (docs/FILTER.md, "Boxes cut by the
border").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from raptor.camera import Camera
from raptor.geometry import box_corners, transform_points

from .manifold import sigma_points

__all__ = [
    "SIDES",
    "SupportPrediction",
    "cut_sides",
    "side_directions",
    "side_supports",
    "sigma_supports",
    "support_moments",
    "support_noise",
]

FloatArray = np.ndarray

#: The sides in the order of :func:`side_directions` (named for a box with angle 0).
SIDES = ("left", "top", "right", "bottom")


@dataclass(frozen=True, eq=False)
class SupportPrediction:
    """Unscented prediction of ``k`` box sides (support values).

    Attributes:
        s_hat: (k,) predicted support values (px).
        S: (k, k) their innovation covariance (sigma-point spread + noise), px^2.
        P_xs: (12, k) cross covariance of the error state and the sides.
    """

    s_hat: FloatArray
    S: FloatArray
    P_xs: FloatArray


def side_directions(box: FloatArray) -> FloatArray:
    """Outward unit normals ``(4, 2)`` ``[-n1, -n2, +n1, +n2]`` of the sides of ``box (5,)``."""
    a = float(box[4])
    n1 = np.array([math.cos(a), math.sin(a)])
    n2 = np.array([-math.sin(a), math.cos(a)])
    return np.stack([-n1, -n2, n1, n2])


def side_supports(box: FloatArray) -> FloatArray:
    """Support values ``(4,)`` of the sides of ``box (5,)``: ``d_j . c + size_j / 2``."""
    b = np.asarray(box, dtype=np.float64).reshape(5)
    half = 0.5 * np.array([b[2], b[3], b[2], b[3]])
    out: FloatArray = side_directions(b) @ b[0:2] + half
    return out


def _side_corners(box: FloatArray) -> FloatArray:
    """The two end points ``(4, 2, 2)`` of each side of ``box (5,)`` (order of
    :func:`side_directions`)."""
    c = box_corners(np.asarray(box, dtype=np.float64).reshape(5)).reshape(4, 2)
    d = side_directions(box)
    out = np.empty((4, 2, 2))
    for j in range(4):  # the two corners farthest along d_j
        proj = c @ d[j]
        out[j] = c[np.argsort(proj)[2:]]
    return out


def cut_sides(
    box: FloatArray, R: FloatArray, width: float, height: float, z_threshold: float,
    margin_px: float = 0.0, contacts: FloatArray | None = None,
) -> FloatArray:
    """Which sides ``(4,)`` bool of the measured ``box (5,)`` may be cut by the border of a
    ``width x height`` image (see the module docstring); ``R (5, 5)`` the box's measurement
    noise, the tolerance ``z_threshold sqrt(R_cx + (R_w + R_h) / 4) + margin_px``.

    A side reaches a border when one of its end points (two corners of the rectangle) comes
    within the tolerance of it. A side that lies along the border (both end points within the
    tolerance) is cut. A side that only reaches it (a corner of an angled rectangle sticks out;
    the top side of an outline cut by the right border ends there) is cut when the predicted
    contact point of the side (``contacts (N, 4, 2)``, the sigma points') comes within the
    tolerance of that border at some sigma point; without ``contacts`` it is cut. A box with
    none is fully in view. Non-finite boxes: every side cut."""
    b = np.asarray(box, dtype=np.float64).reshape(5)
    if not np.all(np.isfinite(b)):
        return np.ones(4, dtype=bool)
    tol = z_threshold * math.sqrt(float(R[0, 0] + R[1, 1]) / 2.0 + float(R[2, 2] + R[3, 3]) / 4.0)
    tol += margin_px
    near_end = _border_distance(_side_corners(b), width, height) < tol  # (4 sides, 2 ends, 4)
    along = near_end.all(axis=1)  # (4 sides, 4 borders)
    reaches = near_end.any(axis=1)
    contact_out: FloatArray = np.ones((4, 4), dtype=bool)
    if contacts is not None:
        near = _border_distance(np.asarray(contacts), width, height) < tol  # (N, 4, 4)
        contact_out = np.asarray(near.any(axis=0), dtype=bool)
    return np.asarray(np.any(along | (reaches & contact_out), axis=1), dtype=bool)


def _border_distance(pts: FloatArray, width: float, height: float) -> FloatArray:
    """Distances ``(..., 4)`` of the points ``pts (..., 2)`` inside the image to its left, top,
    right and bottom borders (negative outside)."""
    x, y = pts[..., 0], pts[..., 1]
    return np.stack([x, y, (width - 1.0) - x, (height - 1.0) - y], axis=-1)


def support_noise(box: FloatArray, R: FloatArray) -> FloatArray:
    """Measurement noise ``(4, 4)`` of the sides of ``box (5,)`` from the box noise
    ``R (5, 5)``: ``J R J^T`` with ``J`` the sides' Jacobian in ``(cx, cy, w, h)`` (the angle is
    the measurement's parameter; for ``a = 0``: ``var(left) = R_cx + R_w / 4``, and the two
    sides of one axis share the centre's noise)."""
    d = side_directions(np.asarray(box, dtype=np.float64).reshape(5))
    J = np.zeros((4, 5))
    J[:, 0:2] = d
    J[[0, 2], 2] = 0.5
    J[[1, 3], 3] = 0.5
    out: FloatArray = J @ R @ J.T
    return 0.5 * (out + out.T)


def sigma_supports(
    x: FloatArray, L: FloatArray, gamma: float, points_obj: FloatArray, camera: Camera,
    directions: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The support values ``(N, k)`` of the projected class points in ``directions (k, 2)``
    under the sigma points about ``x (13,)`` (``L L^T = P``), and their contact points
    ``(N, k, 2)`` (depths clamped as the box prediction's,
    :func:`raptor.filter.measurement.predict_boxes`)."""
    X = sigma_points(x, L, gamma)
    pts = transform_points(X[:, 0:3], X[:, 6:10], points_obj)  # (N, n, 3)
    pts[..., 2] = np.maximum(pts[..., 2], max(1e-6, 0.1 * float(x[2])))
    uv = camera.project(pts)  # (N, n, 2)
    proj = np.einsum("nik,jk->nij", uv, directions)  # (N, n, k)
    arg = proj.argmax(axis=1)  # (N, k)
    contacts = np.take_along_axis(uv, arg[:, :, None], axis=1)  # (N, k, 2)
    return np.take_along_axis(proj, arg[:, None, :], axis=1)[:, 0, :], contacts


def support_moments(
    E: FloatArray, L: FloatArray, gamma: float, wm: FloatArray, wc: FloatArray, R_s: FloatArray
) -> SupportPrediction:
    """Unscented mean and covariances of the sigma points' support values ``E (N, k)`` (the
    sigma points of ``L L^T = P`` with spread ``gamma``), noise ``R_s (k, k)``."""
    s_hat = wm @ E
    d = E - s_hat
    S = (d * wc[:, None]).T @ d + R_s
    n = L.shape[0]
    D = gamma * L.T  # deviations of X[1:n+1]; X[n+1:] are the negatives
    P_xs = (wc[1 : n + 1, None] * D).T @ (d[1 : n + 1] - d[n + 1 :])
    return SupportPrediction(s_hat=s_hat, S=0.5 * (S + S.T), P_xs=P_xs)


