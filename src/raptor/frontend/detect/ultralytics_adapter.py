"""Ultralytics models (``.pt``) as raptor detectors, behind the ``ultralytics`` extra.

``pip install 'raptor-tracker[ultralytics]'`` (raptor does not install ultralytics itself).
Ultralytics does its own letterboxing and NMS; this adapter passes raptor's thresholds through,
converts the edge-coordinate boxes to inclusive pixels and maps class names.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from raptor.errors import require
from raptor.frontend.detect import Detection, DetectorConfig, map_class_name
from raptor.frontend.detect.boxops import edges_to_inclusive

__all__ = ["UltralyticsDetector"]


class UltralyticsDetector:
    """A ``.pt`` model run through ``ultralytics.YOLO``.

    Raises:
        MissingExtraError: ultralytics is not installed (the message names the extra).
    """

    def __init__(self, path: str | Path, config: DetectorConfig | None = None):
        ultralytics: Any = require("ultralytics", "ultralytics", "running .pt detector models")
        self.path = Path(path)
        self.config = config or DetectorConfig()
        self.model = ultralytics.YOLO(str(self.path))
        names = self.model.names
        if isinstance(names, dict):
            self.names: tuple[str, ...] = tuple(str(names[i]) for i in sorted(names))
        else:
            self.names = tuple(str(n) for n in names)

    def detect(self, image: np.ndarray) -> list[Detection]:
        """``image (H, W, 3)`` BGR uint8 -> detections (raptor class names), best first."""
        kwargs: dict[str, Any] = {
            "conf": self.config.conf_threshold,
            "iou": self.config.iou_threshold,
            "agnostic_nms": self.config.class_agnostic_nms,
            "max_det": self.config.max_detections,
            "verbose": False,
        }
        if self.config.imgsz is not None:
            kwargs["imgsz"] = self.config.imgsz
        result = self.model.predict(image, **kwargs)[0]
        boxes = result.boxes
        xyxy = np.asarray(boxes.xyxy.cpu().numpy(), dtype=np.float64).reshape(-1, 4)
        conf = np.asarray(boxes.conf.cpu().numpy(), dtype=np.float64).reshape(-1)
        cls = np.asarray(boxes.cls.cpu().numpy()).astype(np.int64).reshape(-1)
        h, w = image.shape[:2]
        incl = edges_to_inclusive(xyxy, w, h)
        order = np.argsort(-conf, kind="stable")
        out: list[Detection] = []
        for i in order:
            cid = int(cls[i])
            model_name = self.names[cid] if 0 <= cid < len(self.names) else str(cid)
            name = map_class_name(model_name, self.config)
            if name is not None:
                out.append(Detection(incl[i], name, float(conf[i])))
        return out
