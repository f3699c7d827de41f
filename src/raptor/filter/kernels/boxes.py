"""Compiled angled-box kernels: the minimum-area rectangle of the measurement model, the
canonical form and the representation-independent residual (numpy twins in
:mod:`raptor.geometry`).

Boxes are ``(5,) = [cx, cy, w, h, angle]`` (px, rad, angle from +u toward +v).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .core import FASTMATH as _FM

_HALF_PI = 0.5 * math.pi
_QUARTER_PI = 0.25 * math.pi


@njit(cache=True)
def rect_work_size(n: int) -> int:  # pragma: no cover
    """Columns of the scratch space ``work (2, rect_work_size(n))`` of :func:`min_area_rect_buf`
    for ``n`` points (the hull holds at most ``2n - 2`` points, stored three times)."""
    return 6 * n + 3


@njit(cache=True, fastmath=_FM)
def _point_box(uv: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """The degenerate rectangle ``out (5,)`` at the first point of ``uv (n, 2)``: w = h = 0."""
    out[0] = uv[0, 0]
    out[1] = uv[0, 1]
    out[2] = 0.0
    out[3] = 0.0
    out[4] = 0.0


@njit(cache=True, fastmath=_FM)
def min_area_rect(uv: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Minimum-area rectangle of ``uv (n, 2)`` -> ``out (5,)`` (allocating wrapper of
    :func:`min_area_rect_buf`)."""
    n = uv.shape[0]
    min_area_rect_buf(uv, out, np.arange(n), np.empty((2, rect_work_size(n))))


@njit(cache=True, fastmath=_FM)
def min_area_rect_buf(
    uv: np.ndarray, out: np.ndarray, order: np.ndarray, work: np.ndarray
) -> None:  # pragma: no cover
    """Minimum-area enclosing rectangle of points ``uv (n, 2)`` -> ``out (5,)``.

    Convex hull (Andrew's monotone chain on the points sorted by (u, v)), then rotating calipers:
    the optimum has a side collinear with a hull edge, and for successive edges the extreme points
    advance monotonically, so all edges cost O(h). ``out = [cx, cy, w, h, angle]`` in canonical
    form (angle in ``[-pi/4, pi/4)``), like :func:`raptor.geometry.min_area_rect`.
    ``order (n,)`` int must hold a permutation of ``0..n-1`` on entry and holds the points' order
    by (u, v) on exit: passing the previous call's order for a similar point set (the next sigma
    point) makes the insertion sort nearly linear; the result does not depend on it.
    ``work (2, rect_work_size(n))`` float is scratch space: rounding can put nearly collinear
    points on both chains of the hull, which then holds up to ``2n - 2`` points, stored three
    times over.
    """
    n = uv.shape[0]
    # lexicographic insertion sort of indices by (u, v), starting from the given permutation:
    # n is small (tens of points) and nearly sorted when it comes from a similar point set
    for i in range(1, n):
        t = order[i]
        tu = uv[t, 0]
        tv = uv[t, 1]
        j = i - 1
        while j >= 0 and (uv[order[j], 0] > tu or (uv[order[j], 0] == tu and uv[order[j], 1] > tv)):
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = t
    hx = work[0]
    hy = work[1]
    # Andrew's monotone chain in one pass: the lower hull over the sorted points (steps 0..n-1),
    # then the upper hull back over them (steps n..2n-2), which may not pop the lower hull
    m = 0
    floor = 2
    for step in range(2 * n - 1):
        if step == n:
            floor = m + 1
        t = step if step < n else 2 * n - 2 - step
        px = uv[order[t], 0]
        py = uv[order[t], 1]
        while (
            m >= floor
            and (hx[m - 1] - hx[m - 2]) * (py - hy[m - 2])
            - (hy[m - 1] - hy[m - 2]) * (px - hx[m - 2])
            <= 0.0
        ):
            m -= 1
        hx[m] = px
        hy[m] = py
        m += 1
    m -= 1  # the last point repeats the first
    if m < 2:
        # all points coincide (or n == 1): degenerate rectangle
        _point_box(uv, out)
        return
    # repeat the hull three times so the advancing indices (at most one lap each) need no modulo
    for k in range(2 * m + 1):
        hx[m + k] = hx[k]
        hy[m + k] = hy[k]
    top = 3 * m
    # edges are used unnormalised (no sqrt or division per edge): the projections onto e and its
    # normal are |e| times the true ones, so the area is (ds dt) / |e|^2 and the extreme-point
    # comparisons are unchanged
    best = np.inf
    be = -1
    b_s0 = b_s1 = b_t0 = b_t1 = b_l2 = 0.0
    jt = 0
    jmax = 0
    jmin = 0
    started = False
    for e in range(m):
        ex = hx[e + 1] - hx[e]
        ey = hy[e + 1] - hy[e]
        l2 = ex * ex + ey * ey
        if l2 <= 0.0:
            continue
        if not started:
            started = True
            jt = jmax = jmin = 0
            bt = -ey * hx[0] + ex * hy[0]
            bs = ex * hx[0] + ey * hy[0]
            bsm = bs
            for k in range(1, m):
                tk = -ey * hx[k] + ex * hy[k]
                sk = ex * hx[k] + ey * hy[k]
                if tk > bt:
                    bt = tk
                    jt = k
                if sk > bs:
                    bs = sk
                    jmax = k
                if sk < bsm:
                    bsm = sk
                    jmin = k
        else:
            # advance each extreme point while the next hull point is at least as extreme
            while jt < top and -ey * hx[jt + 1] + ex * hy[jt + 1] >= -ey * hx[jt] + ex * hy[jt]:
                jt += 1
            while (
                jmax < top
                and ex * hx[jmax + 1] + ey * hy[jmax + 1] >= ex * hx[jmax] + ey * hy[jmax]
            ):
                jmax += 1
            while (
                jmin < top
                and ex * hx[jmin + 1] + ey * hy[jmin + 1] <= ex * hx[jmin] + ey * hy[jmin]
            ):
                jmin += 1
        tmin = -ey * hx[e] + ex * hy[e]
        tmax = -ey * hx[jt] + ex * hy[jt]
        smax = ex * hx[jmax] + ey * hy[jmax]
        smin = ex * hx[jmin] + ey * hy[jmin]
        area_l2 = (smax - smin) * (tmax - tmin)
        if area_l2 < best * l2 * (1.0 - 1e-12):
            best = area_l2 / l2
            be = e
            b_s0, b_s1, b_t0, b_t1, b_l2 = smin, smax, tmin, tmax, l2
    if be < 0:  # every hull edge has zero length: all points coincide
        _point_box(uv, out)
        return
    ln = math.sqrt(b_l2)
    ex = (hx[be + 1] - hx[be]) / ln
    ey = (hy[be + 1] - hy[be]) / ln
    sc = 0.5 * (b_s0 + b_s1) / ln
    tc = 0.5 * (b_t0 + b_t1) / ln
    out[0] = ex * sc - ey * tc
    out[1] = ey * sc + ex * tc
    out[2] = (b_s1 - b_s0) / ln
    out[3] = (b_t1 - b_t0) / ln
    out[4] = math.atan2(ey, ex)
    canonicalize_box(out)


@njit(cache=True, fastmath=_FM)
def min_area_rects(pts: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Minimum-area rectangles of ``pts (B, n, 2)`` -> ``out (B, 5)``: :func:`min_area_rect_buf`
    on each point set (the compiled backend of :func:`raptor.geometry.min_area_rect`)."""
    n = pts.shape[1]
    order = np.arange(n)
    work = np.empty((2, rect_work_size(n)))
    for b in range(pts.shape[0]):
        min_area_rect_buf(pts[b], out[b], order, work)


@njit(cache=True, fastmath=_FM)
def canonicalize_box(box: np.ndarray) -> None:  # pragma: no cover
    """In place: the representation with angle in ``[-pi/4, pi/4)`` (as geometry.canonical_box)."""
    a = box[4]
    k = math.floor((a + _QUARTER_PI) / _HALF_PI)
    r = a - k * _HALF_PI
    if r >= _QUARTER_PI:
        k += 1.0
        r -= _HALF_PI
    elif r < -_QUARTER_PI:
        k -= 1.0
        r += _HALF_PI
    if int(k) & 1:
        w = box[2]
        box[2] = box[3]
        box[3] = w
    box[4] = r


@njit(cache=True, fastmath=_FM)
def box_residual(z: np.ndarray, z_ref: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """``z - z_ref`` after choosing the representation of ``z`` whose angle is nearest ``z_ref``'s.

    Mirrors :func:`raptor.geometry.box_residual` exactly (the tests compare them): the angle
    difference is split into ``k * pi/2 + da`` with ``da`` in ``[-pi/4, pi/4)``; an odd ``k``
    swaps w and h of ``z``.
    """
    # the quarter-turn split is written out here and in canonicalize_box: as a shared helper it
    # changes the fastmath code generated for the kernels that inline box_residual (the gate's
    # edge z-scores differ in the last bits), docs/FILTER.md "Bit-for-bit outputs"
    d = z[4] - z_ref[4]
    k = math.floor((d + _QUARTER_PI) / _HALF_PI)
    r = d - k * _HALF_PI
    if r >= _QUARTER_PI:
        k += 1.0
        r -= _HALF_PI
    elif r < -_QUARTER_PI:
        k -= 1.0
        r += _HALF_PI
    if int(k) & 1:
        out[2] = z[3] - z_ref[2]
        out[3] = z[2] - z_ref[3]
    else:
        out[2] = z[2] - z_ref[2]
        out[3] = z[3] - z_ref[3]
    out[0] = z[0] - z_ref[0]
    out[1] = z[1] - z_ref[1]
    out[4] = r
