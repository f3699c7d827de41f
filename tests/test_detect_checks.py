"""Detection checks (Sec. 3.4): aspect ratio, image-edge distance, confidence; per class."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from raptor.camera import Camera
from raptor.frontend.detect import Detection
from raptor.frontend.detect.checks import (
    ClassCheck,
    DetectionCheckConfig,
    check_detection,
    check_detections,
)
from raptor.objects import builtin_classes


def _det(x0: float, y0: float, w: float, h: float, name: str = "mug", score: float = 0.9
         ) -> Detection:
    return Detection(np.array([x0, y0, x0 + w - 1, y0 + h - 1]), name, score)


@pytest.fixture(scope="module")
def classes():  # type: ignore[no-untyped-def]
    return builtin_classes()


def test_aspect_ratio_bounds_come_from_the_class(classes) -> None:  # type: ignore[no-untyped-def]
    assert classes["mug"].aspect_ratio == (0.2, 1.3)
    assert check_detection(_det(100, 100, 60, 60), (640, 480), classes) is None  # 1.0
    reason = check_detection(_det(100, 100, 140, 100), (640, 480), classes)  # 1.4
    assert reason is not None and "aspect ratio" in reason and "1.400" in reason
    # quadrotor: [1, 5]; a tall box fails, a wide one passes
    assert check_detection(_det(100, 100, 40, 80, "quadrotor"), (640, 480), classes)
    assert check_detection(_det(100, 100, 120, 40, "quadrotor"), (640, 480), classes) is None
    off = DetectionCheckConfig(use_class_aspect_ratio=False)
    assert check_detection(_det(100, 100, 140, 100), (640, 480), classes, off) is None


def test_edge_distance_uses_the_real_image_size(classes) -> None:  # type: ignore[no-untyped-def]
    cam = Camera(np.array([[900.0, 0, 639.5], [0, 900.0, 359.5], [0, 0, 1]]), np.zeros(5),
                 1280, 720)
    right = _det(1200, 300, 70, 70)  # x1 = 1269: 10 px from the right edge of 1280
    assert check_detection(right, cam, classes) is None
    # the reference's hard-coded 640 x 480 would have called this box outside the image
    assert check_detection(right, (640, 480), classes) is not None
    near = _det(1210, 300, 67, 70)  # x1 = 1276: 3 px from the right edge
    reason = check_detection(near, cam, classes)
    assert reason is not None and "right edge" in reason and "1280x720" in reason
    top = _det(100, 4, 50, 50)
    reason = check_detection(top, cam, classes)
    assert reason is not None and "top edge" in reason
    assert check_detection(_det(100, 5, 50, 50), cam, classes) is None  # exactly 5 px
    assert check_detection(top, cam, classes, DetectionCheckConfig(min_edge_px=2)) is None


def test_min_score_and_unknown_classes(classes) -> None:  # type: ignore[no-untyped-def]
    reason = check_detection(_det(100, 100, 60, 60, score=0.4), (640, 480), classes)
    assert reason is not None and "score" in reason
    assert check_detection(_det(100, 100, 60, 60, score=0.5), (640, 480), classes) is None
    reason = check_detection(_det(100, 100, 60, 60, "toaster"), (640, 480), classes)
    assert reason is not None and "not in the object library" in reason
    lenient = DetectionCheckConfig(reject_unknown_classes=False)
    assert check_detection(_det(100, 100, 60, 60, "toaster"), (640, 480), classes, lenient) is None
    # without a class library there is no class or aspect check
    assert check_detection(_det(100, 100, 140, 60, "toaster"), (640, 480)) is None


def test_per_class_overrides(classes) -> None:  # type: ignore[no-untyped-def]
    cfg = DetectionCheckConfig(per_class={
        "mug": ClassCheck(min_score=0.8, min_edge_px=0.0, aspect_ratio=(0.5, 2.0)),
    })
    assert check_detection(_det(0, 0, 140, 100), (640, 480), classes, cfg) is None
    assert "score" in str(check_detection(_det(100, 100, 60, 60, score=0.7), (640, 480),
                                          classes, cfg))
    # other classes keep the global values
    assert check_detection(_det(0, 100, 50, 100, "bottle"), (640, 480), classes, cfg)


def test_check_detections_splits_and_logs_reasons(classes, caplog) -> None:  # type: ignore[no-untyped-def]
    dets = [_det(100, 100, 60, 60), _det(100, 100, 60, 60, score=0.1), _det(0, 100, 60, 60)]
    with caplog.at_level(logging.DEBUG, logger="raptor.frontend.detect.checks"):
        res = check_detections(dets, (640, 480), classes)
    assert res.accepted == [dets[0]]
    assert [r.detection for r in res.rejected] == dets[1:]
    assert "score" in res.rejected[0].reason and "left edge" in res.rejected[1].reason
    logged = [r.getMessage() for r in caplog.records]
    assert len(logged) == 2 and all("rejected" in m for m in logged)
    assert "left edge" in logged[1]
