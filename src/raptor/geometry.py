"""Rotations, rigid transforms, minimum-area rectangles and angled-box algebra.

Everything here is pure numpy over arrays with leading batch dimensions (the UKF calls these on
its sigma points), except :func:`min_area_rect`, whose default backend is a small compiled
(numba) kernel when numba is importable; its numpy backend is exact as well, only slower.

Conventions
-----------
* Quaternions are Hamilton, stored **xyzw** (scalar last), like ``scipy.spatial.transform``.
  ``q`` and ``-q`` are the same rotation. ``matrix_from_quat(q) @ v`` rotates ``v``;
  for a pose ``T_cam_obj`` the quaternion ``q_cam_obj`` maps object-frame vectors to the camera
  frame: ``x_cam = R(q_cam_obj) @ x_obj + p_cam_obj``.
* Rotation vectors ``rv (..., 3)`` are axis * angle (radians); ``quat_from_rotvec`` is the
  exponential map and ``quat_to_rotvec`` the (shortest, ``|angle| <= pi``) logarithm.
* Angled box ``(..., 5) = [cx, cy, w, h, angle]`` in pixels / radians, angle measured from +u
  toward +v (clockwise on screen, image v down). Its corners are
  ``c +- (w/2) u +- (h/2) v`` with ``u = (cos a, sin a)`` and ``v = (-sin a, cos a)``.
  ``(w, h, a)``, ``(h, w, a + pi/2)``, ``(w, h, a + pi)`` and ``(h, w, a + 3 pi/2)`` are the same
  geometric box.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from raptor._jit import numba_disabled

__all__ = [
    "box_add",
    "box_corners",
    "box_mean",
    "box_residual",
    "canonical_box",
    "matrix_from_quat",
    "min_area_rect",
    "quat_angle_between",
    "quat_average",
    "quat_conjugate",
    "quat_from_matrix",
    "quat_from_rotvec",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_to_rotvec",
    "transform_points",
    "wrap_angle",
]

FloatArray = NDArray[np.float64]
RectBackend = Literal["auto", "numba", "numpy"]

_HALF_PI = 0.5 * math.pi
_QUARTER_PI = 0.25 * math.pi
_TWO_PI = 2.0 * math.pi
# Below this angle (radians) the exp / log maps use their Taylor series.
_SMALL_ANGLE = 1e-4


def _f64(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# Angles and quaternions
# --------------------------------------------------------------------------------------------


def wrap_angle(a: ArrayLike) -> FloatArray:
    """Wrap angles (any shape, radians) to ``[-pi, pi)``."""
    a = _f64(a)
    out = a - _TWO_PI * np.floor((a + math.pi) / _TWO_PI)
    # Rounding can land exactly on +pi; fold it back so the interval is half-open.
    return np.where(out >= math.pi, out - _TWO_PI, out)


def quat_normalize(q: ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)`` xyzw; a zero quaternion is returned as identity."""
    q = _f64(q)
    n = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    ident = np.zeros_like(q)
    ident[..., 3] = 1.0
    return np.where(n > 0.0, q / np.where(n > 0.0, n, 1.0), ident)


def quat_conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate ``(..., 4)`` xyzw (the inverse rotation for unit quaternions)."""
    q = _f64(q)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_multiply(q1: ArrayLike, q2: ArrayLike) -> FloatArray:
    """Hamilton product ``q1 * q2`` of xyzw quaternions ``(..., 4)`` (broadcast).

    ``R(q1 * q2) = R(q1) @ R(q2)``: apply ``q2`` first, then ``q1``.
    """
    q1 = _f64(q1)
    q2 = _f64(q2)
    x1, y1, z1, w1 = q1[..., 0], q1[..., 1], q1[..., 2], q1[..., 3]
    x2, y2, z2, w2 = q2[..., 0], q2[..., 1], q2[..., 2], q2[..., 3]
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=-1,
    )


def quat_from_rotvec(rv: ArrayLike) -> FloatArray:
    """Exponential map: rotation vectors ``rv (..., 3)`` (axis * angle) to unit quaternions xyzw.

    Uses the Taylor series of ``sin(t/2)/t`` for tiny angles, so it is exact-to-rounding and
    differentiable at 0. Angles above pi give ``w < 0`` (the exact exponential, not re-signed).
    """
    rv = _f64(rv)
    theta2 = np.sum(rv * rv, axis=-1, keepdims=True)
    theta = np.sqrt(theta2)
    small = theta < _SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    # sin(t/2)/t = 1/2 - t^2/48 + t^4/3840 - ...
    series = 0.5 - theta2 / 48.0 + theta2 * theta2 / 3840.0
    scale = np.where(small, series, np.sin(0.5 * safe) / safe)
    return np.concatenate([rv * scale, np.cos(0.5 * theta)], axis=-1)


def quat_to_rotvec(q: ArrayLike) -> FloatArray:
    """Logarithm map: quaternions ``(..., 4)`` xyzw to rotation vectors ``(..., 3)``.

    Returns the shortest rotation vector (angle in ``[0, pi]``; ``q`` and ``-q`` give the same
    result except at exactly pi, where both ``+-axis*pi`` are valid). Inputs are normalised first.
    Safe near 0 (series) and near pi (``atan2`` form).
    """
    q = quat_normalize(q)
    sign = np.where(q[..., 3:] < 0.0, -1.0, 1.0)
    v = q[..., :3] * sign
    w = q[..., 3:] * sign
    s = np.sqrt(np.sum(v * v, axis=-1, keepdims=True))  # sin(angle/2)
    small = s < 0.5 * _SMALL_ANGLE
    safe = np.where(small, 1.0, s)
    # angle / sin(angle/2) = 2 atan2(s, w) / s;  series for small s (w ~ 1): 2/w (1 - s^2/(3 w^2)).
    w_safe = np.where(small, w, 1.0)
    scale = np.where(
        small,
        2.0 / w_safe * (1.0 - s * s / (3.0 * w_safe * w_safe)),
        2.0 * np.arctan2(s, w) / safe,
    )
    return v * scale


def matrix_from_quat(q: ArrayLike) -> FloatArray:
    """Rotation matrices ``(..., 3, 3)`` from quaternions ``(..., 4)`` xyzw (normalised first)."""
    q = quat_normalize(q)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = 1.0 - 2.0 * (yy + zz)
    out[..., 0, 1] = 2.0 * (xy - wz)
    out[..., 0, 2] = 2.0 * (xz + wy)
    out[..., 1, 0] = 2.0 * (xy + wz)
    out[..., 1, 1] = 1.0 - 2.0 * (xx + zz)
    out[..., 1, 2] = 2.0 * (yz - wx)
    out[..., 2, 0] = 2.0 * (xz - wy)
    out[..., 2, 1] = 2.0 * (yz + wx)
    out[..., 2, 2] = 1.0 - 2.0 * (xx + yy)
    return out


def quat_from_matrix(R: ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)`` xyzw from rotation matrices ``(..., 3, 3)``, with ``w >= 0``.

    Shepperd's method: each element uses whichever of the four algebraically equivalent formulas
    is best conditioned (largest of ``w, x, y, z``), so it is accurate at every angle.
    """
    R = _f64(R)
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # Four candidates (each scaled by 4 * its dominant component), as (..., 4, 4) xyzw.
    cand = np.stack(
        [
            np.stack([1.0 + m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12], axis=-1),
            np.stack([m01 + m10, 1.0 - m00 + m11 - m22, m12 + m21, m02 - m20], axis=-1),
            np.stack([m02 + m20, m12 + m21, 1.0 - m00 - m11 + m22, m10 - m01], axis=-1),
            np.stack([m21 - m12, m02 - m20, m10 - m01, 1.0 + tr], axis=-1),
        ],
        axis=-2,
    )
    diag = np.stack([m00, m11, m22, tr], axis=-1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    q = quat_normalize(q)
    return np.where(q[..., 3:] < 0.0, -q, q)


def quat_rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)`` xyzw (broadcast)."""
    q = _f64(q)
    v = _f64(v)
    u = q[..., :3]
    w = q[..., 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_angle_between(q1: ArrayLike, q2: ArrayLike) -> FloatArray:
    """Geodesic angle ``(...)`` in ``[0, pi]`` radians between rotations ``q1`` and ``q2``.

    Equals ``acos((tr(R1 R2^T) - 1) / 2)`` but uses ``atan2`` so it stays accurate near 0.
    """
    d = quat_multiply(quat_conjugate(quat_normalize(q1)), quat_normalize(q2))
    s = np.sqrt(np.sum(d[..., :3] ** 2, axis=-1))
    return 2.0 * np.arctan2(s, np.abs(d[..., 3]))


def quat_average(qs: ArrayLike, weights: ArrayLike | None = None) -> FloatArray:
    """Weighted mean rotation (Markley et al. 2007): ``qs (..., N, 4)``, ``weights (..., N)``.

    Returns the unit eigenvector ``(..., 4)`` of ``M = sum_i w_i q_i q_i^T`` with the largest
    eigenvalue, which is insensitive to the signs of the ``q_i``. The sign of the result is chosen
    so that it lies in the same hemisphere as ``qs[..., 0, :]`` (the UKF passes its central sigma
    point first). Weights default to uniform; negative weights (UKF) are allowed.
    """
    qs = quat_normalize(qs)
    n = qs.shape[-2]
    w = np.full(qs.shape[:-1], 1.0 / n) if weights is None else _f64(weights)
    M = np.einsum("...n,...ni,...nj->...ij", w, qs, qs)
    _, vecs = np.linalg.eigh(M)
    mean = vecs[..., :, -1]
    dot = np.sum(mean * qs[..., 0, :], axis=-1, keepdims=True)
    return np.where(dot < 0.0, -mean, mean)


def transform_points(
    p_cam_obj: ArrayLike, q_cam_obj: ArrayLike, points_obj: ArrayLike
) -> FloatArray:
    """Object-frame points into the camera frame under poses ``T_cam_obj``.

    Args:
        p_cam_obj: ``(..., 3)`` object origins in the camera frame.
        q_cam_obj: ``(..., 4)`` xyzw orientations (object to camera).
        points_obj: ``(n, 3)`` points in the object frame.

    Returns:
        ``points_cam (..., n, 3) = R(q) @ points_obj + p``.
    """
    R = matrix_from_quat(q_cam_obj)
    pts = _f64(points_obj)
    return np.matmul(pts, np.swapaxes(R, -1, -2)) + _f64(p_cam_obj)[..., None, :]


# --------------------------------------------------------------------------------------------
# Angled boxes
# --------------------------------------------------------------------------------------------


def box_corners(box: ArrayLike) -> FloatArray:
    """Corners ``(..., 4, 2)`` of angled boxes ``(..., 5)``.

    Order: ``c - u' - v'``, ``c + u' - v'``, ``c + u' + v'``, ``c - u' + v'`` with
    ``u' = (w/2) u``, ``v' = (h/2) v`` (a closed loop around the box).
    """
    box = _f64(box)
    if box.shape == (5,):  # one box (the trackers' hot path): plain float arithmetic
        cx, cy, w, h, a = (float(v) for v in box)
        ca1, sa1 = math.cos(a), math.sin(a)
        ux, uy = 0.5 * w * ca1, 0.5 * w * sa1
        vx, vy = -0.5 * h * sa1, 0.5 * h * ca1
        return np.array([[cx - ux - vx, cy - uy - vy], [cx + ux - vx, cy + uy - vy],
                         [cx + ux + vx, cy + uy + vy], [cx - ux + vx, cy - uy + vy]])
    c = box[..., None, 0:2]
    ca = np.cos(box[..., 4])
    sa = np.sin(box[..., 4])
    hu = (0.5 * box[..., 2])[..., None] * np.stack([ca, sa], axis=-1)
    hv = (0.5 * box[..., 3])[..., None] * np.stack([-sa, ca], axis=-1)
    su = np.array([-1.0, 1.0, 1.0, -1.0])[:, None]
    sv = np.array([-1.0, -1.0, 1.0, 1.0])[:, None]
    return c + su * hu[..., None, :] + sv * hv[..., None, :]


def _quarter_turns(d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Split angles ``d`` into ``k pi/2 + r``, integer ``k`` and ``r`` in ``[-pi/4, pi/4)``."""
    k = np.floor((d + _QUARTER_PI) / _HALF_PI)
    r = d - k * _HALF_PI
    hi = r >= _QUARTER_PI
    lo = r < -_QUARTER_PI
    k = k + hi - lo
    r = r - _HALF_PI * hi + _HALF_PI * lo
    return k, r


def _with_quarter_turns(box: FloatArray, k: FloatArray, angle: FloatArray) -> FloatArray:
    """The representation of ``box`` turned by ``k`` quarter turns, its angle replaced by ``angle``.

    An odd ``k`` swaps w and h; the caller passes the already-shifted angle.
    """
    odd = (np.asarray(k, dtype=np.int64) & 1).astype(bool)
    w = np.where(odd, box[..., 3], box[..., 2])
    h = np.where(odd, box[..., 2], box[..., 3])
    return np.stack([box[..., 0], box[..., 1], w, h, angle], axis=-1)


def canonical_box(box: ArrayLike) -> FloatArray:
    """Unique representative ``(..., 5)`` of each angled box: angle in ``[-pi/4, pi/4)``.

    Among the four equivalent representations ``(w, h, a + k pi/2)`` (w and h swapped for odd k)
    exactly one has its angle in ``[-pi/4, pi/4)``. The canonical form is discontinuous where a
    box's angle crosses ``pi/4 (mod pi/2)``; use :func:`box_residual` to compare boxes.
    """
    box = _f64(box)
    k, a = _quarter_turns(box[..., 4])
    return _with_quarter_turns(box, k, a)


def box_residual(z: ArrayLike, z_ref: ArrayLike) -> FloatArray:
    """Representation-independent difference ``z - z_ref`` of angled boxes ``(..., 5)``.

    Among the four representations of ``z`` the one whose angle is nearest (mod 2 pi) to the
    angle of ``z_ref`` is chosen, and ``[dcx, dcy, dw, dh, da]`` is returned with ``da`` in
    ``[-pi/4, pi/4)`` and ``dw, dh`` taken against ``z_ref``'s own w and h. Properties:

    * It depends only on the geometric box ``z``: all representations of ``z`` give the same
      residual, and it is zero when ``z`` and ``z_ref`` are the same box.
    * ``box_add(z_ref, box_residual(z, z_ref))`` is the same geometric box as ``z``.
    * It is continuous in ``z`` (and equal to the plain difference for a small perturbation of
      ``z_ref`` in any representation) except where the relative rotation of ``z`` with respect to
      ``z_ref`` crosses 45 degrees (mod 90): there the two nearest representations tie.
    * The angle error never exceeds 45 degrees, so near-square boxes, whose angle is ill-defined
      modulo pi/2, get a small angle error with w and h matched accordingly (the jump at the tie
      is then a swap of two nearly equal sides and a quarter turn of a nearly square box).
    * Antisymmetry: ``box_residual(z_ref, z)`` is ``-box_residual(z, z_ref)`` with its ``dw, dh``
      swapped when the chosen representation is an odd quarter turn (away from the tie).

    The genuine ambiguity: at a relative rotation of exactly 45 degrees (mod 90) the two candidate
    representations are equally near. The tie is broken toward ``da = -pi/4`` (the half-open
    interval), but in floating point either side may be picked there, and the two answers differ
    by swapping ``dw``/``dh`` roles and a quarter turn. A filter should not sit on this point: for
    a non-square box a 45 degree innovation is far outside any sensible gate.

    ``z_ref`` may be given in any representation; changing it to an odd quarter turn swaps the
    ``dw, dh`` entries of the result (they are relative to ``z_ref``'s w and h).
    """
    z = _f64(z)
    z_ref = _f64(z_ref)
    k, da = _quarter_turns(z[..., 4] - z_ref[..., 4])
    odd = (k.astype(np.int64) & 1).astype(bool)
    w = np.where(odd, z[..., 3], z[..., 2])
    h = np.where(odd, z[..., 2], z[..., 3])
    return np.stack(
        [
            z[..., 0] - z_ref[..., 0],
            z[..., 1] - z_ref[..., 1],
            w - z_ref[..., 2],
            h - z_ref[..., 3],
            da,
        ],
        axis=-1,
    )


def box_add(z_ref: ArrayLike, delta: ArrayLike) -> FloatArray:
    """Apply a residual ``delta (..., 5)`` to ``z_ref (..., 5)``: plain ``z_ref + delta``.

    Inverse of :func:`box_residual`: ``box_residual(box_add(z_ref, d), z_ref) == d`` for
    ``|d[4]| < pi/4``. The angle is not wrapped (any real angle is a valid box angle).
    """
    return _f64(z_ref) + _f64(delta)


def box_mean(boxes: ArrayLike, weights: ArrayLike) -> FloatArray:
    """Weighted mean of angled boxes ``(..., N, 5)`` with weights ``(..., N)`` -> ``(..., 5)``.

    ``z0 + sum_i w_i box_residual(z_i, z0)`` with ``z0 = boxes[..., 0, :]``: independent of the
    representation each box is given in (the UKF's measurement-mean hook). The weights should sum
    to 1 (UKF weights may be negative). The result is expressed in ``z0``'s representation.
    """
    boxes = _f64(boxes)
    w = _f64(weights)
    z0 = boxes[..., 0, :]
    r = box_residual(boxes, z0[..., None, :])
    return z0 + np.einsum("...n,...nk->...k", w, r)


# --------------------------------------------------------------------------------------------
# Minimum-area rectangle
# --------------------------------------------------------------------------------------------


def _numba_kernel() -> Callable[[FloatArray, FloatArray], None] | None:
    """The compiled rectangle kernel, the filter's own (:func:`raptor.filter.kernels.boxes.
    min_area_rects`, imported on first use so that this module needs no numba); None without
    numba or when ``RAPTOR_NO_NUMBA`` is set."""
    if numba_disabled():
        return None
    try:
        from raptor.filter.kernels.boxes import min_area_rects
    except ImportError:  # pragma: no cover - depends on the environment
        return None
    kernel: Callable[[FloatArray, FloatArray], None] = min_area_rects
    return kernel


def _min_area_rect_numpy(pts: FloatArray) -> FloatArray:
    """Vectorised exact min-area rectangles of ``pts (B, n, 2)`` -> ``(B, 5)`` (canonical).

    Tests the directions of all point pairs (a superset of the hull-edge directions, so the
    minimum is exact); every candidate's area is that of a genuine enclosing rectangle.
    """
    nb, n, _ = pts.shape
    origin = pts.mean(axis=1, keepdims=True)  # (B, 1, 2) for precision
    p = pts - origin
    if n < 2:
        out = np.zeros((nb, 5))
        out[:, :2] = pts[:, 0, :]
        return out
    i, j = np.triu_indices(n, 1)
    d = p[:, j, :] - p[:, i, :]  # (B, K, 2) candidate directions u (unnormalised)
    nk = d.shape[1]
    dv = np.stack([-d[..., 1], d[..., 0]], axis=-1)  # perpendicular v
    proj = np.matmul(p, np.concatenate([d, dv], axis=1).swapaxes(1, 2))  # (B, n, 2K)
    hi = proj.max(axis=1)
    lo = proj.min(axis=1)
    ext = hi - lo
    l2 = np.sum(d * d, axis=-1)  # (B, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        area = np.where(l2 > 0.0, ext[:, :nk] * ext[:, nk:] / l2, np.inf)
    kbest = np.argmin(area, axis=1)
    rows = np.arange(nb)
    db = d[rows, kbest]  # (B, 2)
    lb = l2[rows, kbest]
    ok = lb > 0.0
    lb = np.where(ok, lb, 1.0)
    db = np.where(ok[:, None], db, np.array([1.0, 0.0]))
    su = np.where(ok, 0.5 * (hi[rows, kbest] + lo[rows, kbest]), 0.0)
    sv = np.where(ok, 0.5 * (hi[rows, nk + kbest] + lo[rows, nk + kbest]), 0.0)
    inv = 1.0 / np.sqrt(lb)
    ux = db[:, 0] * inv
    uy = db[:, 1] * inv
    cu = su * inv
    cv = sv * inv
    box = np.stack(
        [
            origin[:, 0, 0] + cu * ux - cv * uy,
            origin[:, 0, 1] + cu * uy + cv * ux,
            np.where(ok, ext[rows, kbest] * inv, 0.0),
            np.where(ok, ext[rows, nk + kbest] * inv, 0.0),
            np.arctan2(uy, ux),
        ],
        axis=-1,
    )
    return canonical_box(box)


def min_area_rect(points_px: ArrayLike, *, backend: RectBackend = "auto") -> FloatArray:
    """Minimum-area enclosing rectangles of point sets ``(..., n, 2)`` -> boxes ``(..., 5)``.

    The geometric equivalent of ``cv2.minAreaRect`` for every point set in the batch, returned in
    :func:`canonical_box` form ``[cx, cy, w, h, angle]`` (angle in ``[-pi/4, pi/4)``, radians,
    from +u toward +v). Degenerate sets do not produce NaN: coincident points give ``w = h = 0``
    at that point, collinear points a zero-width box along their line. When several different
    rectangles have the same minimum area (an acute triangle's hull: one per side) one of them is
    returned; the numba backend's choice depends only on the point set, not on the point order.

    The compiled backend is the filter's measurement-model kernel
    (:func:`raptor.filter.kernels.min_area_rect_buf`), so the simulator's, the initialisation's
    and the filter's rectangles are one implementation (docs/FILTER.md).

    Args:
        points_px: ``(..., n, 2)`` pixel coordinates, ``n >= 1``.
        backend: ``"numba"`` (compiled: convex hull, then rotating calipers, near-ties within a
            relative 1e-12 keep the first rectangle found; the default when numba is
            importable), ``"numpy"``
            (vectorised test of all n(n-1)/2 point-pair directions; exact, for small n) or
            ``"auto"``.
    """
    pts = np.asarray(points_px, dtype=np.float64)
    shape = pts.shape
    if len(shape) < 2 or shape[-1] != 2 or shape[-2] < 1:
        raise ValueError(f"min_area_rect expects points of shape (..., n>=1, 2), got {shape}")
    kernel = _numba_kernel()
    if backend == "numpy":
        kernel = None
    elif backend == "numba" and kernel is None:
        raise RuntimeError("min_area_rect backend 'numba' requested but numba is unavailable")
    flat = pts if len(shape) == 3 else pts.reshape(-1, shape[-2], 2)
    if kernel is None:
        out = _min_area_rect_numpy(flat)
    else:
        if not flat.flags.c_contiguous:
            flat = np.ascontiguousarray(flat)
        out = np.empty((flat.shape[0], 5))
        kernel(flat, out)
    return out if len(shape) == 3 else out.reshape((*shape[:-2], 5))
