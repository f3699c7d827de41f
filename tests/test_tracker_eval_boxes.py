"""Tests of raptor.eval_boxes (front-end box scoring)."""

from __future__ import annotations

import numpy as np
import pytest

from raptor.eval_boxes import BoxEvalConfig, evaluate_boxes, rotated_iou
from raptor.io import BoxTable, GtBoxTable


def test_rotated_iou_hand_cases() -> None:
    sq = np.array([0.0, 0.0, 2.0, 2.0, 0.0])
    assert rotated_iou(sq, sq) == pytest.approx(1.0)
    # shifted by half a side: intersection 2, union 6
    assert rotated_iou(sq, [1.0, 0.0, 2.0, 2.0, 0.0]) == pytest.approx(1 / 3, abs=1e-6)
    # disjoint
    assert rotated_iou(sq, [5.0, 0.0, 2.0, 2.0, 0.0]) == 0.0
    # square vs itself turned 45 deg: regular octagon of area 8 (sqrt 2 - 1) for side 2
    inter = 8 * (np.sqrt(2) - 1)
    assert rotated_iou(sq, [0, 0, 2, 2, np.pi / 4]) == pytest.approx(inter / (8 - inter), abs=1e-5)
    # equivalent representations are the same box
    r = np.array([3.0, 4.0, 10.0, 4.0, 0.3])
    assert rotated_iou(r, [3.0, 4.0, 4.0, 10.0, 0.3 + np.pi / 2]) == pytest.approx(1.0, abs=1e-5)
    assert rotated_iou(r, [3.0, 4.0, 10.0, 4.0, 0.3 + np.pi]) == pytest.approx(1.0, abs=1e-5)
    # a 4x2 box inside a 4x4 one
    assert rotated_iou([0, 0, 4, 4, 0], [0, 1, 4, 2, 0]) == pytest.approx(0.5, abs=1e-6)
    # batch, and zero area
    out = rotated_iou(np.stack([sq, sq]), np.array([sq, [0, 0, 0, 2, 0]]))
    assert out.shape == (2,) and out[0] == pytest.approx(1.0) and out[1] == 0.0


def _gt(frames: list[int], boxes: np.ndarray, visible: list[float]) -> GtBoxTable:
    m = len(frames)
    return GtBoxTable(np.array(frames), np.zeros(m, int), np.array(["mug"] * m),
                      np.array(visible), np.zeros((m, 4)), boxes, boxes.copy())


def test_evaluate_boxes_errors_and_symmetry() -> None:
    g = np.array([[100, 100, 40, 20, 0.1]] * 4, float)
    gt = _gt([0, 1, 2, 3], g, [1.0, 1.0, 1.0, 0.2])
    est = g.copy()
    est[1] = [103, 104, 20, 40, 0.1 + np.pi / 2 + np.deg2rad(2)]   # swapped w/h, 2 deg off
    est[2] = [100, 100, 40, 20, 0.1 + np.pi]                        # same box
    boxes = BoxTable(np.arange(4), np.arange(4) * 0.1, np.zeros(4, int), np.array(["mug"] * 4),
                     est, np.ones(4))
    rep = evaluate_boxes(boxes, gt, 4)
    m = rep.overall
    assert m.frames == 3             # frame 3 is only 20 % visible
    assert m.coverage == pytest.approx(1.0)
    assert m.centre_px_mean == pytest.approx(5.0 / 3)
    assert m.angle_deg_mean == pytest.approx(2.0 / 3, abs=1e-6)
    assert m.iou_median == pytest.approx(1.0, abs=1e-5)


def test_frames_until_score_drops() -> None:
    n = 12
    g = np.array([[100, 100, 40, 20, 0.0]] * 5, float)
    gt = _gt([0, 1, 2, 3, 4], g, [1.0] * 5)           # leaves the view at frame 5
    score = np.array([1, 1, 1, 1, 1, 0.9, 0.8, 0.2, 0.1, 0.1, 0.1, 0.1])
    boxes = BoxTable(np.arange(n), np.arange(n) * 0.1, np.zeros(n, int),
                     np.array(["mug"] * n), np.tile([100, 100, 40, 20, 0.0], (n, 1)), score)
    m = evaluate_boxes(boxes, gt, n, BoxEvalConfig(lost_score=0.3)).overall
    assert m.exits == 1 and m.frames_to_drop == [2]
    # missing rows after the exit count as dropped at once
    m2 = evaluate_boxes(boxes.take(np.arange(n) < 5), gt, n).overall
    assert m2.frames_to_drop == [0]
    # missing boxes while visible lower coverage and the missing-as-zero IoU
    m3 = evaluate_boxes(boxes.take(np.arange(n) < 2), gt, n).overall
    assert m3.coverage == pytest.approx(0.4)
    assert m3.iou_with_missing_median == 0.0 and m3.iou_median == pytest.approx(1.0)
