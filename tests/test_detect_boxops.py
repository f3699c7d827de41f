"""Letterboxing, IoU, NMS and coordinate conventions of the detector front-end."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from raptor.frontend.detect.boxops import (
    batched_nms,
    box_iou,
    cxcywh_to_xyxy,
    edges_to_inclusive,
    fast_nms,
    inclusive_to_edges,
    letterbox,
    nms,
    unletterbox_xyxy,
)


def test_letterbox_640x480_to_320_hand_values() -> None:
    img = np.full((480, 640, 3), 200, np.uint8)
    out, info = letterbox(img, (320, 320))
    assert out.shape == (320, 320, 3)
    # r = 0.5 -> 320 x 240, 40 px grey bands top and bottom
    assert (info.scale_x, info.scale_y, info.pad_left, info.pad_top) == (0.5, 0.5, 0, 40)
    assert np.all(out[:40] == 114) and np.all(out[280:] == 114)
    assert np.all(out[40:280] == 200)


def test_letterbox_odd_padding_hand_values() -> None:
    # 100 x 51 into 64: r = 0.64, resized 64 x round(32.64) = 33, dh = 15.5 -> top 15, bottom 16
    img = np.zeros((51, 100, 3), np.uint8)
    out, info = letterbox(img, (64, 64))
    assert out.shape == (64, 64, 3)
    assert info.pad_top == 15 and info.pad_left == 0
    assert info.scale_x == pytest.approx(0.64) and info.scale_y == pytest.approx(33 / 51)
    assert np.all(out[:15] == 114) and np.all(out[48:] == 114) and np.all(out[15:48] == 0)


def test_letterbox_portrait_pads_left_right() -> None:
    img = np.zeros((400, 200, 3), np.uint8)
    out, info = letterbox(img, (320, 320))
    # r = 0.8 -> 160 x 320, 80 px either side
    assert (info.pad_left, info.pad_top) == (80, 0)
    assert np.all(out[:, :80] == 114) and np.all(out[:, 240:] == 114)


def test_unletterbox_hand_computed() -> None:
    _, info = letterbox(np.zeros((480, 640, 3), np.uint8), (320, 320))
    # box in the network input [10, 50, 110, 150] -> source [(10-0)/0.5, (50-40)/0.5, ...]
    got = unletterbox_xyxy(np.array([[10.0, 50.0, 110.0, 150.0]]), info)
    np.testing.assert_allclose(got, [[20.0, 20.0, 220.0, 220.0]])


def test_letterbox_maps_a_drawn_box_back_to_itself() -> None:
    # a white rectangle covering pixels 100..299 x 50..149 (inclusive) in a 640 x 360 image
    img = np.zeros((360, 640, 3), np.uint8)
    img[50:150, 100:300] = 255
    out, info = letterbox(img, (256, 256))
    ys, xs = np.nonzero(out[..., 0] > 127)
    edges = np.array([[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]], float)
    back = edges_to_inclusive(unletterbox_xyxy(edges, info), 640, 360)
    np.testing.assert_allclose(back, [[100, 50, 299, 149]], atol=2.6)


def test_inclusive_edge_round_trip_and_clipping() -> None:
    b = np.array([[10.0, 20.0, 30.0, 40.0]])
    np.testing.assert_allclose(inclusive_to_edges(b), [[10, 20, 31, 41]])
    np.testing.assert_allclose(edges_to_inclusive(inclusive_to_edges(b), 100, 100), b)
    clipped = edges_to_inclusive(np.array([[-5.0, -3.0, 700.0, 500.0]]), 640, 480)
    np.testing.assert_allclose(clipped, [[0, 0, 639, 479]])
    np.testing.assert_allclose(cxcywh_to_xyxy(np.array([5.0, 6.0, 4.0, 2.0])), [3, 5, 7, 7])


def test_box_iou_hand_values() -> None:
    a = np.array([[0.0, 0.0, 10.0, 10.0]])
    b = np.array([[5.0, 0.0, 15.0, 10.0], [20.0, 20.0, 30.0, 30.0], [0.0, 0.0, 10.0, 10.0]])
    np.testing.assert_allclose(box_iou(a, b), [[50 / 150, 0.0, 1.0]])
    # inclusive pixels: [0..9] and [5..14] -> 10 x 10 boxes overlapping 5 columns
    ai = np.array([[0.0, 0.0, 9.0, 9.0]])
    bi = np.array([[5.0, 0.0, 14.0, 9.0]])
    np.testing.assert_allclose(box_iou(ai, bi, inclusive=True), [[50 / 150]])


def _scalar_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Continuous-coordinate IoU of two boxes written with scalar max/min (the image loop's
    drift and overlap tests): ``max(0, ...)`` overlap and areas, 0 when the union is 0."""
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = max(0.0, a[2] - a[0]) * max(0.0, a[3] - a[1]) + max(0.0, b[2] - b[0]) * max(
        0.0, b[3] - b[1]
    ) - inter
    return float(inter / union) if union > 0 else 0.0


def test_box_iou_of_two_boxes_is_the_scalar_iou_to_the_bit() -> None:
    """``float(box_iou(a, b)[0, 0])`` of two (4,) boxes equals the scalar formula bit for bit:
    random boxes, touching, disjoint, contained, zero-area and inverted ones."""
    rng = np.random.default_rng(7)
    pairs = []
    for _ in range(20000):
        a = rng.uniform(-50, 700, 4)
        a[2:] = a[:2] + rng.uniform(-5, 300, 2)
        b = a + rng.normal(0.0, 30.0, 4) if rng.random() < 0.7 else rng.uniform(-50, 700, 4)
        pairs.append((a, b))
    sq = np.array([0.0, 0.0, 10.0, 10.0])
    pairs += [
        (sq, np.array([10.0, 0.0, 20.0, 10.0])),  # touching
        (sq, np.array([30.0, 30.0, 40.0, 40.0])),  # disjoint
        (sq, np.array([2.0, 2.0, 3.0, 3.0])),  # contained
        (sq, sq.copy()),
        (np.array([5.0, 5.0, 5.0, 5.0]), np.array([5.0, 5.0, 5.0, 5.0])),  # zero union
        (np.array([5.0, 5.0, 5.0, 9.0]), sq),  # zero area
        (np.array([9.0, 9.0, 1.0, 1.0]), sq),  # inverted
    ]
    for a, b in pairs:
        got = float(box_iou(a, b)[0, 0])
        want = _scalar_iou(a, b)
        assert np.float64(got).tobytes() == np.float64(want).tobytes() or got == want == 0.0, (
            a, b, got, want,
        )


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_nms_matches_opencv(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 200
    xy = rng.uniform(0, 300, (n, 2))
    wh = rng.uniform(10, 80, (n, 2))
    boxes = np.concatenate([xy, xy + wh], axis=1)
    scores = rng.permutation(n) / n + 0.001  # distinct
    for thr in (0.3, 0.5, 0.7):
        keep = nms(boxes, scores, thr)
        ref = cv2.dnn.NMSBoxes(
            np.concatenate([xy, wh], axis=1).tolist(),
            scores.tolist(), 0.0, thr,
        )
        ref = np.asarray(ref).reshape(-1)
        assert sorted(keep.tolist()) == sorted(ref.tolist())
        # decreasing score order, and no two kept boxes overlap beyond the threshold
        assert np.all(np.diff(scores[keep]) < 0)
        iou = box_iou(boxes[keep], boxes[keep])
        np.fill_diagonal(iou, 0)
        assert iou.max() <= thr


def test_nms_hand_case() -> None:
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30], [0, 0, 10, 10.5]], float)
    scores = np.array([0.9, 0.8, 0.7, 0.95])
    assert nms(boxes, scores, 0.5).tolist() == [3, 2]


def test_batched_nms_keeps_overlapping_boxes_of_other_classes() -> None:
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [1, 0, 10, 10], [100, 100, 110, 110]], float)
    scores = np.array([0.9, 0.8, 0.7, 0.6])
    classes = np.array([0, 1, 0, 0])
    assert batched_nms(boxes, scores, classes, 0.5).tolist() == [0, 1, 3]
    assert nms(boxes, scores, 0.5).tolist() == [0, 3]
    assert batched_nms(np.zeros((0, 4)), np.zeros(0), np.zeros(0), 0.5).shape == (0,)


def _random_detections(rng: np.random.Generator, n: int, quant: float | None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random boxes, float32 scores and 4 classes; ``quant`` rounds coordinates to a grid and
    scores to 0.05 steps (exact score ties, repeated boxes and IoUs exactly at a threshold)."""
    xy = rng.uniform(0, 400, (n, 2))
    wh = rng.uniform(4, 120, (n, 2))
    boxes = np.concatenate([xy, xy + wh], axis=1)
    scores = rng.uniform(0.01, 1.0, n).astype(np.float32).astype(np.float64)
    if quant is not None:
        boxes = np.round(boxes / quant) * quant
        scores = np.maximum(np.round(scores * 20) / 20, 0.05)
    if n > 4:  # duplicated boxes with equal scores
        boxes[-2:] = boxes[:2]
        scores[-2:] = scores[:2]
    return boxes, scores, rng.integers(0, 4, n)


@pytest.mark.parametrize("quant", [None, 1.0, 0.5])
def test_fast_nms_equals_the_numpy_reference(quant: float | None) -> None:
    """cv2.dnn NMS (what the detector runs) keeps exactly the reference's indices, in the same
    order: score ties (lower index first), class-aware, thresholds hit exactly."""
    rng = np.random.default_rng(7)
    for trial in range(150):
        n = int(rng.integers(1, 250))
        boxes, scores, classes = _random_detections(rng, n, quant)
        for thr in (0.3, 0.45, 0.5, 0.7):
            want = nms(boxes, scores, thr)
            got = fast_nms(boxes, scores, thr)
            assert got.dtype == np.int64 and got.tolist() == want.tolist(), (trial, thr)
            want_b = batched_nms(boxes, scores, classes, thr)
            got_b = fast_nms(boxes, scores, thr, classes)
            assert got_b.tolist() == want_b.tolist(), (trial, thr)


def test_fast_nms_threshold_is_inclusive_and_ties_keep_the_lower_index() -> None:
    # IoU exactly 0.5 (inter 2, union 4) and exactly 0.45 (9 / 20): kept, as iou <= threshold
    half = np.array([[0, 0, 4, 1], [0, 0, 2, 1]], float)
    p45 = np.array([[0, 0, 20, 1], [0, 0, 9, 1]], float)
    for boxes, thr in ((half, 0.5), (p45, 0.45)):
        s = np.array([0.9, 0.8])
        assert fast_nms(boxes, s, thr).tolist() == nms(boxes, s, thr).tolist() == [0, 1]
        below = np.nextafter(thr, 0.0)
        assert fast_nms(boxes, s, below).tolist() == nms(boxes, s, below).tolist() == [0]
    same = np.array([[0, 0, 10, 10]] * 3 + [[50, 50, 60, 60]], float)
    s = np.array([0.5, 0.7, 0.7, 0.7])
    assert fast_nms(same, s, 0.5).tolist() == nms(same, s, 0.5).tolist() == [1, 3]


def test_fast_nms_falls_back_where_opencv_differs() -> None:
    # two empty boxes far apart: cv2 counts them as overlapping fully; the reference keeps both
    empty = np.array([[0, 0, 0, 0], [50, 50, 50, 50], [5, 5, 9, 9]], float)
    s = np.array([0.9, 0.8, 0.7])
    assert fast_nms(empty, s, 0.5).tolist() == nms(empty, s, 0.5).tolist() == [0, 1, 2]
    # a zero score (cv2 drops scores <= its score threshold, which must be >= 0)
    boxes = np.array([[0, 0, 10, 10], [20, 20, 30, 30]], float)
    z = np.array([0.5, 0.0])
    assert fast_nms(boxes, z, 0.5).tolist() == [0, 1]
    # scores float32 cannot tell apart: sorted as float64 like the reference
    close = np.array([0.5, 0.5 + 1e-12])
    assert fast_nms(boxes, close, 0.5).tolist() == nms(boxes, close, 0.5).tolist() == [1, 0]
    assert fast_nms(np.zeros((0, 4)), np.zeros(0), 0.5).shape == (0,)
    assert fast_nms(np.zeros((0, 4)), np.zeros(0), 0.5, np.zeros(0)).shape == (0,)
