"""Compiled angled-box kernels: the minimum-area rectangle of the measurement model
(:data:`rect_batch`, geometry's own kernel), the canonical form and the
representation-independent residual (numpy twins in :mod:`raptor.geometry`).

Boxes are ``(5,) = [cx, cy, w, h, angle]`` (px, rad, angle from +u toward +v).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from raptor.geometry import _rect_kernel

from .core import FASTMATH as _FM

#: Minimum-area rectangles ``pts (B, n, 2) -> out (B, 5)``: :func:`raptor.geometry.min_area_rect`'s
#: strict-IEEE kernel, compiled here for the measurement model, so the filter, the simulator and
#: the numpy path share one rectangle (and one convex hull).
rect_batch = njit(cache=True)(_rect_kernel)

_HALF_PI = 0.5 * math.pi
_QUARTER_PI = 0.25 * math.pi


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
