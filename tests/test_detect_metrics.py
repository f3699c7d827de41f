"""Average precision / mAP@0.5 on hand-made cases."""

from __future__ import annotations

import numpy as np
import pytest

from raptor.frontend.detect import Detection
from raptor.frontend.detect.metrics import GroundTruth, average_precision, evaluate_detections


def _d(box: list[float], name: str, score: float) -> Detection:
    return Detection(np.array(box, float), name, score)


BOX_A = [10.0, 10.0, 49.0, 49.0]
BOX_B = [100.0, 100.0, 139.0, 159.0]


def test_perfect_detections_give_ap_one() -> None:
    gt = [GroundTruth(np.array([BOX_A, BOX_B]), np.array(["mug", "can"]))]
    preds = [[_d(BOX_A, "mug", 0.9), _d(BOX_B, "can", 0.8)]]
    m = evaluate_detections(preds, gt)
    assert m.ap == {"can": 1.0, "mug": 1.0} and m.mean_ap == 1.0


def test_hand_computed_ap_with_false_positive_in_between() -> None:
    # 2 ground-truth mugs in two images; predictions by score: TP, FP, TP
    gt = [GroundTruth(np.array([BOX_A]), np.array(["mug"])),
          GroundTruth(np.array([BOX_B]), np.array(["mug"]))]
    preds = [[_d(BOX_A, "mug", 0.9), _d([300, 300, 340, 340], "mug", 0.8)],
             [_d(BOX_B, "mug", 0.7)]]
    m = evaluate_detections(preds, gt)
    # recall 0.5, 0.5, 1.0; precision 1, 1/2, 2/3 -> AP = 0.5 * 1 + 0.5 * 2/3
    assert m.ap["mug"] == pytest.approx(0.5 + 0.5 * 2 / 3)


def test_duplicates_low_iou_wrong_class_and_missed_classes() -> None:
    gt = [GroundTruth(np.array([BOX_A, BOX_B]), np.array(["mug", "bowl"]))]
    shifted = [30.0, 10.0, 69.0, 49.0]  # IoU with BOX_A = 20*40 / (2*1600 - 800) = 1/3
    preds = [[
        _d(shifted, "mug", 0.95),         # FP: IoU < 0.5
        _d(BOX_A, "mug", 0.9),            # TP
        _d(BOX_A, "mug", 0.85),           # duplicate: FP
        _d(BOX_B, "laptop", 0.9),         # wrong class: no ground truth for laptop
    ]]
    m = evaluate_detections(preds, gt)
    # mug: FP, TP, FP -> recall 0, 1, 1; precision 0, 1/2, 1/3 -> AP 0.5
    assert m.ap["mug"] == pytest.approx(0.5)
    assert m.ap["bowl"] == 0.0                      # never predicted
    assert "laptop" not in m.ap and m.n_predictions["laptop"] == 1
    assert m.mean_ap == pytest.approx(0.25)
    # at IoU 0.3 the shifted box matches first, the exact one becomes a duplicate
    m3 = evaluate_detections(preds, gt, iou_threshold=0.3)
    assert m3.ap["mug"] == pytest.approx(1.0)


def test_average_precision_interpolates_precision_envelope() -> None:
    assert average_precision(np.array([0.5, 1.0]), np.array([0.5, 1.0])) == pytest.approx(1.0)
    assert average_precision(np.array([0.25, 0.25]), np.array([1.0, 0.5])) == pytest.approx(0.25)
    assert average_precision(np.zeros(0), np.zeros(0)) == 0.0
