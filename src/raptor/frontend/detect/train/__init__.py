"""Training raptor's built-in detector (``train`` extra: torch).

``train_detector(TrainConfig(data, out, ...))`` trains the compact anchor-free detector of
:mod:`~raptor.frontend.detect.train.model` on a YOLO-format dataset and exports it to ONNX in
the YOLOv8 output layout, with its class names in the metadata, so that inference needs only
onnxruntime (:class:`~raptor.frontend.detect.yolo_onnx.YoloOnnxDetector`).

Importing this package requires torch; without it, :class:`~raptor.errors.MissingExtraError`
names the ``train`` extra.
"""

from __future__ import annotations

from raptor.errors import require

require("torch", "train", "training the detector")

from raptor.frontend.detect.train.trainer import (  # noqa: E402
    EpochStats,
    TrainConfig,
    TrainResult,
    evaluate_model,
    export_onnx,
    train_detector,
)

__all__ = [
    "EpochStats",
    "TrainConfig",
    "TrainResult",
    "evaluate_model",
    "export_onnx",
    "train_detector",
]
