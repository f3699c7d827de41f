"""Tests for raptor.geometry: oracles are scipy's Rotation and cv2.minAreaRect."""

from __future__ import annotations

import math
import random

import cv2
import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from raptor import geometry as g

RNG_SEED = 1234
BACKENDS = ["numba", "numpy"]


def _same_rotation(q1: np.ndarray, q2: np.ndarray, atol: float = 1e-10) -> bool:
    dots = np.abs(np.sum(q1 * q2, axis=-1))
    return bool(np.all(np.abs(dots - 1.0) < atol))


# ------------------------------------------------------------------ quaternions


def test_rotvec_roundtrip_and_scipy_oracle() -> None:
    rng = np.random.default_rng(RNG_SEED)
    axes = rng.normal(size=(500, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [
            rng.uniform(0, math.pi, 400),
            [0.0, 1e-12, 1e-8, 1e-5, 1e-4, 2e-4],
            math.pi - np.array([0.0, 1e-12, 1e-9, 1e-6, 1e-3]),
            rng.uniform(0, 1e-3, 89),
        ]
    )
    rv = axes * angles[:, None]
    q = g.quat_from_rotvec(rv)
    np.testing.assert_allclose(q, Rotation.from_rotvec(rv).as_quat(), atol=1e-13)
    back = g.quat_to_rotvec(q)
    ok = angles < math.pi - 1e-6  # at exactly pi both +-axis*pi are the log
    np.testing.assert_allclose(back[ok], rv[ok], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(back, axis=1), angles, atol=1e-9)
    np.testing.assert_allclose(back, Rotation.from_quat(q).as_rotvec(), atol=1e-8)


def test_log_is_shortest_and_sign_invariant() -> None:
    rng = np.random.default_rng(RNG_SEED + 1)
    q = Rotation.random(300, random_state=7).as_quat()
    rv_pos = g.quat_to_rotvec(q)
    rv_neg = g.quat_to_rotvec(-q)
    np.testing.assert_allclose(rv_pos, rv_neg, atol=1e-12)
    assert np.all(np.linalg.norm(rv_pos, axis=1) <= math.pi + 1e-12)
    # exp of an angle > pi gives the same rotation as its shortest equivalent
    big = rng.normal(size=(50, 3))
    big *= (rng.uniform(math.pi, 3 * math.pi, 50) / np.linalg.norm(big, axis=1))[:, None]
    assert _same_rotation(g.quat_from_rotvec(big), Rotation.from_rotvec(big).as_quat())


def test_small_angle_series_is_accurate() -> None:
    rv = np.array([[1e-5, -2e-5, 3e-6], [9.9e-5, 0.0, 0.0], [1.01e-4, 0.0, 0.0]])
    q = g.quat_from_rotvec(rv)
    np.testing.assert_allclose(q, Rotation.from_rotvec(rv).as_quat(), rtol=1e-14, atol=1e-18)
    np.testing.assert_allclose(g.quat_to_rotvec(q), rv, rtol=1e-12, atol=1e-20)


def test_matrix_conversions_against_scipy() -> None:
    rots = Rotation.random(400, random_state=3)
    q = rots.as_quat()
    R = g.matrix_from_quat(q)
    np.testing.assert_allclose(R, rots.as_matrix(), atol=1e-14)
    q_back = g.quat_from_matrix(R)
    assert np.all(q_back[:, 3] >= 0.0)
    assert _same_rotation(q_back, q, atol=1e-12)
    # near-pi rotations (w ~ 0), where the trace formula alone is ill-conditioned
    near_pi = Rotation.from_rotvec(
        np.array([[math.pi, 0, 0], [0, math.pi - 1e-9, 0], [0, 0, -math.pi], [1, 1, 1]])
        * np.array([1, 1, 1, math.pi / math.sqrt(3)])[:, None]
    )
    assert _same_rotation(g.quat_from_matrix(near_pi.as_matrix()), near_pi.as_quat(), 1e-12)
    # batched leading dims
    assert g.matrix_from_quat(q.reshape(20, 20, 4)).shape == (20, 20, 3, 3)
    assert g.quat_from_matrix(R.reshape(4, 100, 3, 3)).shape == (4, 100, 4)


def test_multiply_rotate_conjugate_angle() -> None:
    r1 = Rotation.random(200, random_state=11)
    r2 = Rotation.random(200, random_state=12)
    q12 = g.quat_multiply(r1.as_quat(), r2.as_quat())
    assert _same_rotation(q12, (r1 * r2).as_quat(), 1e-12)
    v = np.random.default_rng(5).normal(size=(200, 3))
    np.testing.assert_allclose(g.quat_rotate(r1.as_quat(), v), r1.apply(v), atol=1e-12)
    np.testing.assert_allclose(
        g.quat_rotate(g.quat_conjugate(r1.as_quat()), v), r1.inv().apply(v), atol=1e-12
    )
    ang = g.quat_angle_between(r1.as_quat(), r2.as_quat())
    np.testing.assert_allclose(ang, (r1.inv() * r2).magnitude(), atol=1e-12)
    np.testing.assert_allclose(g.quat_angle_between(r1.as_quat(), -r1.as_quat()), 0.0, atol=1e-7)
    tiny = Rotation.from_rotvec([1e-9, 0, 0]).as_quat()
    assert abs(g.quat_angle_between(np.array([0, 0, 0, 1.0]), tiny) - 1e-9) < 1e-15


def test_normalize_handles_zero() -> None:
    out = g.quat_normalize(np.array([[0.0, 0, 0, 0], [0, 0, 0, 2.0], [1, 1, 1, 1]]))
    np.testing.assert_allclose(out, [[0, 0, 0, 1], [0, 0, 0, 1], [0.5, 0.5, 0.5, 0.5]])


def test_quat_average_matches_scipy_mean_and_is_sign_invariant() -> None:
    rng = np.random.default_rng(RNG_SEED + 2)
    centre = Rotation.random(random_state=4)
    perturb = Rotation.from_rotvec(rng.normal(scale=0.3, size=(30, 3)))
    rots = centre * perturb
    w = rng.uniform(0.1, 1.0, 30)
    w /= w.sum()
    qs = rots.as_quat()
    flips = np.where(rng.uniform(size=30) < 0.5, -1.0, 1.0)[:, None]
    mean = g.quat_average(qs * flips, w)
    assert _same_rotation(mean, rots.mean(weights=w).as_quat(), 1e-10)
    assert np.dot(mean, qs[0] * flips[0]) >= 0.0  # hemisphere of the first
    # identical quaternions average to themselves; batched form
    same = np.repeat(qs[:1], 5, axis=0)
    assert _same_rotation(g.quat_average(same), qs[0], 1e-12)
    batched = g.quat_average(np.stack([qs, qs[::-1]]), np.stack([w, w[::-1]]))
    assert batched.shape == (2, 4)
    assert _same_rotation(batched[0], batched[1], 1e-10)


def test_transform_points_matches_scipy() -> None:
    rng = np.random.default_rng(RNG_SEED + 3)
    rots = Rotation.random(25, random_state=9)
    p = rng.normal(size=(25, 3))
    pts = rng.normal(size=(8, 3))
    out = g.transform_points(p, rots.as_quat(), pts)
    assert out.shape == (25, 8, 3)
    ref = np.stack([rots[i].apply(pts) + p[i] for i in range(25)])
    np.testing.assert_allclose(out, ref, atol=1e-12)
    single = g.transform_points(p[0], rots[0].as_quat(), pts)
    np.testing.assert_allclose(single, ref[0], atol=1e-12)


# ------------------------------------------------------------------ angles and boxes


def test_wrap_angle_range() -> None:
    a = np.array([-math.pi, math.pi, 3 * math.pi, -3 * math.pi, 0.1, 7.0, -7.0, 1e6])
    w = g.wrap_angle(a)
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-9)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-9)
    assert g.wrap_angle(math.pi) == -math.pi


def _equivalents(box: np.ndarray) -> list[np.ndarray]:
    cx, cy, w, h, a = box
    return [
        np.array([cx, cy, w, h, a]),
        np.array([cx, cy, h, w, a + math.pi / 2]),
        np.array([cx, cy, w, h, a + math.pi]),
        np.array([cx, cy, h, w, a + 3 * math.pi / 2]),
        np.array([cx, cy, h, w, a - math.pi / 2]),
        np.array([cx, cy, w, h, a - 4 * math.pi]),
    ]


def _corner_set_distance(c1: np.ndarray, c2: np.ndarray) -> float:
    d = np.linalg.norm(c1[:, None, :] - c2[None, :, :], axis=-1)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def test_box_corners_definition() -> None:
    box = np.array([10.0, 20.0, 4.0, 2.0, 0.3])
    c = g.box_corners(box)
    u = np.array([math.cos(0.3), math.sin(0.3)])
    v = np.array([-math.sin(0.3), math.cos(0.3)])
    expect = np.array(
        [[10, 20] - 2 * u - v, [10, 20] + 2 * u - v, [10, 20] + 2 * u + v, [10, 20] - 2 * u + v]
    )
    np.testing.assert_allclose(c, expect, atol=1e-12)
    # matches OpenCV's RotatedRect corners (angle in degrees)
    cvc = cv2.boxPoints(((10.0, 20.0), (4.0, 2.0), math.degrees(0.3)))
    assert _corner_set_distance(c, cvc.astype(np.float64)) < 1e-5
    for eq in _equivalents(box):
        assert _corner_set_distance(g.box_corners(eq), c) < 1e-9


def test_canonical_box_unique() -> None:
    rng = np.random.default_rng(RNG_SEED + 4)
    boxes = np.column_stack(
        [rng.normal(size=(200, 2)) * 100, rng.uniform(1, 50, (200, 2)), rng.uniform(-10, 10, 200)]
    )
    canon = g.canonical_box(boxes)
    assert np.all(canon[:, 4] >= -math.pi / 4) and np.all(canon[:, 4] < math.pi / 4)
    for i in range(200):
        for eq in _equivalents(boxes[i]):
            np.testing.assert_allclose(g.canonical_box(eq), canon[i], atol=1e-9)
        assert _corner_set_distance(g.box_corners(canon[i]), g.box_corners(boxes[i])) < 1e-9


box_strategy = st.tuples(
    st.floats(-1000, 1000),
    st.floats(-1000, 1000),
    st.floats(1.0, 300.0),
    st.floats(1.0, 300.0),
    st.floats(-20.0, 20.0),
).map(np.array)


@settings(max_examples=200, deadline=None)
@given(box_strategy, st.integers(0, 5))
def test_residual_zero_between_equivalent_reps(box: np.ndarray, k: int) -> None:
    eq = _equivalents(box)[k]
    r = g.box_residual(eq, box)
    np.testing.assert_allclose(r, 0.0, atol=1e-9)
    np.testing.assert_allclose(g.box_residual(box, eq)[[0, 1, 4]], 0.0, atol=1e-9)


@settings(max_examples=300, deadline=None)
@given(
    box_strategy,
    st.integers(0, 5),
    st.integers(0, 5),
    arrays(np.float64, 4, elements=st.floats(-5.0, 5.0)),
    st.floats(-0.7, 0.7),
)
def test_residual_of_perturbation_is_the_perturbation(
    ref: np.ndarray, k_z: int, k_ref: int, dpos: np.ndarray, da: float
) -> None:
    """A small perturbation, whatever representation z and z_ref are given in, gives back the
    perturbation (w/h in z_ref's own representation), for any rotation below 45 deg."""
    ref_rep = _equivalents(ref)[k_ref]
    assume(min(ref[2], ref[3]) + dpos[2:].min() > 0.5)
    z = ref + np.array([dpos[0], dpos[1], dpos[2], dpos[3], da])
    z_rep = _equivalents(z)[k_z]
    r = g.box_residual(z_rep, ref_rep)
    expect = g.box_residual(z, ref)
    np.testing.assert_allclose(expect, [*dpos, da], atol=1e-8)
    if k_ref in (1, 3, 4):  # odd quarter turn: dw and dh are relative to swapped sides
        expect = expect[[0, 1, 3, 2, 4]]
    np.testing.assert_allclose(r, expect, atol=1e-8)
    # box_add inverts it geometrically
    back = g.box_add(ref_rep, r)
    assert _corner_set_distance(g.box_corners(back), g.box_corners(z)) < 1e-7


@settings(max_examples=300, deadline=None)
@given(box_strategy, box_strategy)
def test_residual_properties_general(z: np.ndarray, ref: np.ndarray) -> None:
    r = g.box_residual(z, ref)
    rel = g.wrap_angle(z[4] - ref[4])
    frac = abs(((rel / (math.pi / 2)) % 1.0) - 0.5)
    assume(frac > 1e-6)  # away from the genuine 45-degree tie
    assert -math.pi / 4 <= r[4] < math.pi / 4
    # same geometric box after adding back
    back = g.box_add(ref, r)
    assert _corner_set_distance(g.box_corners(back), g.box_corners(z)) < 1e-6
    # antisymmetry: negated, with dw/dh exchanged for odd quarter turns
    r2 = g.box_residual(ref, z)
    k = round((z[4] - ref[4] - r[4]) / (math.pi / 2))
    swapped = r[[0, 1, 3, 2, 4]] if k % 2 else r
    np.testing.assert_allclose(r2, -swapped, atol=1e-7)
    # continuity: a tiny change of z (any representation) moves the residual a little
    eps = np.array([1e-4, -1e-4, 1e-4, 1e-4, 1e-7])
    for eq in _equivalents(z + eps)[:4]:
        assume(frac > 1e-5)
        np.testing.assert_allclose(g.box_residual(eq, ref), r, atol=1e-3)


def test_residual_near_square_and_tie() -> None:
    ref = np.array([0.0, 0.0, 10.0, 10.2, 0.0])
    # a near-square box rotated by 40 deg or by -50 deg: angle error stays within 45 deg
    for a in np.deg2rad([40.0, -50.0, 130.0, 44.0, -44.0]):
        r = g.box_residual(np.array([0.0, 0.0, 10.0, 10.2, a]), ref)
        assert abs(r[4]) <= math.pi / 4
        assert abs(r[2]) <= 0.2 + 1e-12 and abs(r[3]) <= 0.2 + 1e-12
    # across the 45-degree tie the residual of a square box jumps only in angle representation
    lo = g.box_residual(np.array([0.0, 0.0, 10.0, 10.0, math.pi / 4 - 1e-6]), ref)
    hi = g.box_residual(np.array([0.0, 0.0, 10.0, 10.0, math.pi / 4 + 1e-6]), ref)
    np.testing.assert_allclose(lo[:4], hi[:4], atol=1e-12)
    assert lo[4] == pytest.approx(math.pi / 4, abs=1e-5)
    assert hi[4] == pytest.approx(-math.pi / 4, abs=1e-5)


def test_box_mean_is_representation_independent() -> None:
    rng = np.random.default_rng(RNG_SEED + 5)
    base = np.array([320.0, 240.0, 80.0, 40.0, 0.7])
    noise = np.column_stack([rng.normal(0, 2, (11, 4)), rng.normal(0, 0.05, 11)])
    boxes = base + noise
    w = np.full(11, 0.3 / 10)
    w[0] = 0.7
    w = w / w.sum()
    m = g.box_mean(boxes, w)
    shuffled = np.stack(
        [_equivalents(b)[k] for b, k in zip(boxes, rng.integers(0, 6, 11), strict=True)]
    )
    shuffled[0] = boxes[0]
    np.testing.assert_allclose(g.box_mean(shuffled, w), m, atol=1e-9)
    np.testing.assert_allclose(m, np.sum(w[:, None] * boxes, axis=0), atol=1e-9)
    # UKF-style negative central weight still gives the plain affine mean here
    w2 = np.full(11, 0.15)
    w2[0] = -0.5  # sums to 1
    np.testing.assert_allclose(g.box_mean(shuffled, w2), np.sum(w2[:, None] * boxes, 0), atol=1e-9)
    assert g.box_mean(np.stack([boxes, boxes]), np.stack([w, w])).shape == (2, 5)


# ------------------------------------------------------------------ min-area rectangle


def _cv_corners(points: np.ndarray) -> tuple[np.ndarray, float]:
    rect = cv2.minAreaRect(points.astype(np.float32))
    return cv2.boxPoints(rect).astype(np.float64), float(rect[1][0] * rect[1][1])


def _min_is_unique(points: np.ndarray) -> bool:
    """Whether one rectangle is the clear minimum among those aligned with the hull edges.

    Independent oracle via cv2's hull: every hull-edge rectangle within 0.1 % of the best area
    must have the same direction modulo 90 degrees (parallel / perpendicular edges give one box).
    """
    hull = cv2.convexHull(points.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    e = np.roll(hull, -1, axis=0) - hull
    e = e[np.linalg.norm(e, axis=1) > 0]
    if len(e) == 0:
        return True
    u = e / np.linalg.norm(e, axis=1, keepdims=True)
    s = hull @ u.T
    t = hull @ np.column_stack([-u[:, 1], u[:, 0]]).T
    area = np.ptp(s, axis=0) * np.ptp(t, axis=0)
    near = area <= area.min() * (1 + 1e-3) + 1e-12
    ang = np.arctan2(u[near, 1], u[near, 0]) % (np.pi / 2)
    spread = np.abs(((ang - ang[0]) + np.pi / 4) % (np.pi / 2) - np.pi / 4)
    return bool(np.all(spread < 1e-6))


def _random_point_sets(rng: np.random.Generator, count: int, n: int) -> np.ndarray:
    kind = rng.integers(0, 3, count)
    pts = rng.normal(size=(count, n, 2)) * rng.uniform(5, 100, (count, 1, 2))
    disc = rng.uniform(0, 2 * np.pi, (count, n))
    radius = np.sqrt(rng.uniform(0, 1, (count, n))) * rng.uniform(5, 100, (count, 1))
    ring = np.stack([np.cos(disc), np.sin(disc)], -1) * radius[..., None] * [1.0, 0.4]
    pts = np.where((kind == 1)[:, None, None], ring, pts)
    pts = np.where((kind == 2)[:, None, None], rng.uniform(-50, 50, (count, n, 2)), pts)
    pts = pts + rng.uniform(0, 640, (count, 1, 2))
    return pts.astype(np.float32).astype(np.float64)  # exactly what cv2 sees


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n", [3, 4, 8, 20, 50])
def test_min_area_rect_equals_cv2(backend: str, n: int) -> None:
    rng = np.random.default_rng(RNG_SEED + n)
    pts = _random_point_sets(rng, 150, n)
    boxes = g.min_area_rect(pts, backend=backend)  # type: ignore[arg-type]
    assert boxes.shape == (150, 5)
    compared = 0
    for i in range(150):
        cvc, cv_area = _cv_corners(pts[i])
        area = boxes[i, 2] * boxes[i, 3]
        scale = float(np.ptp(pts[i], axis=0).max())
        assert area == pytest.approx(cv_area, rel=1e-4, abs=1e-6 * scale**2)
        if _min_is_unique(pts[i]):
            # unique minimum (up to parallel edges): the rectangles must coincide
            assert _corner_set_distance(g.box_corners(boxes[i]), cvc) < 1e-4 * scale
            compared += 1
    assert compared > 100 if n >= 4 else compared > 10


@pytest.mark.parametrize("backend", BACKENDS)
def test_min_area_rect_degenerate(backend: str) -> None:
    same = np.full((6, 2), 3.5)
    line = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 4.0], [0.5, 1.0]])
    pair = np.array([[1.0, 1.0], [1.0, 1.0], [4.0, 5.0]])
    one = np.array([[7.0, -2.0]])
    kw = {"backend": backend}
    np.testing.assert_allclose(g.min_area_rect(same, **kw), [3.5, 3.5, 0, 0, 0])  # type: ignore[arg-type]
    np.testing.assert_allclose(g.min_area_rect(one, **kw), [7, -2, 0, 0, 0])  # type: ignore[arg-type]
    for pts in (line, pair):
        box = g.min_area_rect(pts, **kw)  # type: ignore[arg-type]
        assert np.all(np.isfinite(box))
        assert min(box[2], box[3]) == pytest.approx(0.0, abs=1e-12)
        length = np.ptp(pts, axis=0)
        assert max(box[2], box[3]) == pytest.approx(float(np.hypot(*length)), rel=1e-12)
        np.testing.assert_allclose(box[:2], (pts.min(0) + pts.max(0)) / 2, atol=1e-12)
    big = np.concatenate([np.full((1, 20, 2), 5.0), np.tile(line[None, :1], (1, 20, 1))])
    assert np.all(np.isfinite(g.min_area_rect(big, **kw)))  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        g.min_area_rect(np.zeros((3, 3)))


def test_min_area_rect_batch_shapes_and_backends_agree() -> None:
    rng = np.random.default_rng(RNG_SEED + 99)
    pts = rng.uniform(0, 500, size=(3, 4, 9, 2))
    a = g.min_area_rect(pts)
    assert a.shape == (3, 4, 5)
    b = g.min_area_rect(pts, backend="numpy")
    np.testing.assert_allclose(a[..., 2] * a[..., 3], b[..., 2] * b[..., 3], rtol=1e-10)
    np.testing.assert_allclose(a[1, 2], g.min_area_rect(pts[1, 2]), atol=1e-12)
    # float32 and non-contiguous input
    sliced = np.asfortranarray(pts.reshape(12, 9, 2))
    np.testing.assert_allclose(g.min_area_rect(sliced), a.reshape(12, 5), atol=1e-12)


def test_min_area_rect_of_projected_box() -> None:
    """The measurement model: a rotated rectangle's own corners give that rectangle back."""
    box = np.array([300.0, 200.0, 120.0, 45.0, 0.4])
    inner = g.box_corners(box)
    rng = np.random.default_rng(3)
    # points inside the box, plus its corners
    uv = rng.uniform(-0.5, 0.5, (30, 2)) * box[2:4]
    ca, sa = math.cos(0.4), math.sin(0.4)
    pts = np.concatenate([inner, box[:2] + uv[:, :1] * [ca, sa] + uv[:, 1:] * [-sa, ca]])
    np.testing.assert_allclose(g.box_residual(g.min_area_rect(pts), box), 0.0, atol=1e-9)


point_sets = arrays(
    np.float64,
    st.tuples(st.integers(1, 30), st.just(2)),
    # no subnormals: at ~1e-45 a tie between equal-area rectangles is broken by rounding of
    # the points' coordinates relative to the first point, which depends on their order
    elements=st.floats(-1000.0, 1000.0, allow_nan=False, allow_subnormal=False, width=32),
)


@settings(max_examples=300, deadline=None)
@given(point_sets, st.randoms(use_true_random=False))
# a right triangle: two rectangles of area 2 tie, and -2e-16 against 0 moves the hull's start
@example(np.array([[2.0, 0.0], [-2.220446049250313e-16, 0.0], [0.0, -1.0]]), random.Random(0))
@example(np.array([[2.0, 0.0], [-2.220446049250313e-16, 0.0], [0.0, -1.0]]), random.Random(5))
def test_min_area_rect_properties(points: np.ndarray, rnd: object) -> None:
    box = g.min_area_rect(points)
    assert np.all(np.isfinite(box))
    scale = max(float(np.ptp(points, axis=0).max()), 1.0)
    tol = 1e-9 * scale
    # contains every point
    a = box[4]
    rel = points - box[:2]
    s = rel @ np.array([math.cos(a), math.sin(a)])
    t = rel @ np.array([-math.sin(a), math.cos(a)])
    assert np.all(np.abs(s) <= box[2] / 2 + tol) and np.all(np.abs(t) <= box[3] / 2 + tol)
    # no larger than the axis-aligned box
    ext = np.ptp(points, axis=0)
    assert box[2] * box[3] <= ext[0] * ext[1] + tol * scale
    # permutation invariant
    perm = np.array(rnd.sample(range(len(points)), len(points)))  # type: ignore[attr-defined]
    pbox = g.min_area_rect(points[perm])
    assert pbox[2] * pbox[3] == pytest.approx(box[2] * box[3], rel=1e-9, abs=1e-9 * scale**2)
    # a permutation may pick another rectangle only where several tie for the minimum (a right
    # triangle, a regular polygon): equal area (above), and it too contains every point
    prel = points - pbox[:2]
    pa = pbox[4]
    ps = prel @ np.array([math.cos(pa), math.sin(pa)])
    pt = prel @ np.array([-math.sin(pa), math.cos(pa)])
    assert np.all(np.abs(ps) <= pbox[2] / 2 + tol) and np.all(np.abs(pt) <= pbox[3] / 2 + tol)
    # equals cv2 in area; the numpy backend too
    _, cv_area = _cv_corners(points)
    assert box[2] * box[3] == pytest.approx(cv_area, rel=1e-4, abs=1e-6 * scale**2)
    nbox = g.min_area_rect(points, backend="numpy")
    assert nbox[2] * nbox[3] == pytest.approx(box[2] * box[3], rel=1e-9, abs=1e-9 * scale**2)
