"""YOLO detectors exported to ONNX, run with onnxruntime.

Supported output layouts (the first output of the model, batch 1):

* **v5** -- Ultralytics YOLOv5 (``yolov5/export.py``): ``(1, N, 5 + C)`` rows
  ``[cx, cy, w, h, objectness, p_1..p_C]``; score = objectness x class probability;
* **v8** -- Ultralytics YOLOv8 / YOLO11 (and raptor's own trained model): ``(1, 4 + C, N)``
  columns ``[cx, cy, w, h, p_1..p_C]``, no objectness; ``(1, N, 4 + C)`` is accepted too.

Box coordinates are network-input pixels (edge coordinates). With ``layout="auto"`` the layout
is read from the metadata (Ultralytics >= 8 writes a ``task`` key; YOLOv5 does not), then from the
output shape and the number of class names; without names the smaller axis holds the attributes,
and an attributes-first output is taken to be v8.

Pre-processing is Ultralytics' letterbox (grey 114 padding, RGB, ``/255``, NCHW float32); the
letterbox is undone on the output so that boxes are inclusive pixels of the input image.
Class names come from ``DetectorConfig.names_file``, else the ``names`` metadata entry
(a Python dict literal such as ``"{0: 'person', 1: 'bicycle'}"``, or a list literal).
"""

from __future__ import annotations

import ast
import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from raptor.errors import InputError
from raptor.frontend.detect import Detection, DetectorConfig, map_class_name
from raptor.frontend.detect.boxops import (
    LetterboxInfo,
    cxcywh_to_xyxy,
    edges_to_inclusive,
    fast_nms,
    letterbox,
    unletterbox_xyxy,
)

__all__ = [
    "OutputLayout",
    "RawDetections",
    "YoloOnnxDetector",
    "decode_predictions",
    "parse_names",
    "read_names_file",
    "resolve_layout",
]

log = logging.getLogger(__name__)

#: Candidates kept for NMS (the highest scores), as in Ultralytics' ``max_nms``.
MAX_NMS_CANDIDATES = 30000


@dataclass(frozen=True)
class OutputLayout:
    """How to read a YOLO output: ``kind`` "v5" (objectness) or "v8", and whether the attribute
    axis comes first (``(1, A, N)``, ``attributes_first=True``) or last (``(1, N, A)``)."""

    kind: str
    attributes_first: bool
    n_classes: int


@dataclass(frozen=True, eq=False)
class RawDetections:
    """Decoded detections before class mapping: ``boxes_xyxy (k, 4)`` inclusive px of the source
    image, ``scores (k,)``, ``class_ids (k,)`` int64."""

    boxes_xyxy: np.ndarray
    scores: np.ndarray
    class_ids: np.ndarray


def parse_names(text: str) -> tuple[str, ...]:
    """Class names from an Ultralytics ``names`` metadata value (dict or list literal).

    ``"{0: 'person', 1: 'bicycle'}"`` -> ``("person", "bicycle")``. Raises ValueError when the
    text is not such a literal or the ids are not 0..C-1.
    """
    value = ast.literal_eval(text.strip())
    if isinstance(value, Mapping):
        ids = sorted(int(k) for k in value)
        if ids != list(range(len(ids))):
            raise ValueError(f"class ids are not 0..{len(ids) - 1}: {ids[:10]}")
        lookup = {int(k): str(v) for k, v in value.items()}
        return tuple(lookup[i] for i in ids)
    if isinstance(value, list | tuple):
        return tuple(str(v) for v in value)
    raise ValueError(f"names must be a dict or list literal, got {type(value).__name__}")


def read_names_file(path: str | Path) -> tuple[str, ...]:
    """Class names from a ``.yaml`` / ``.yml`` file with a ``names`` key (list or ``{id: name}``,
    like a YOLO data.yaml) or a text file with one name per line (``coco.names``)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("names file not found", path)
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            line = mark.line + 1 if mark is not None else None
            raise InputError(f"malformed YAML: {exc}", path, line) from None
        names = data.get("names") if isinstance(data, dict) else None
        if isinstance(names, dict):
            try:
                return parse_names(repr(names))
            except ValueError as exc:
                raise InputError(f"bad 'names': {exc}", path) from None
        if isinstance(names, list) and names:
            return tuple(str(n) for n in names)
        raise InputError("expected a 'names' list or {id: name} mapping", path)
    names_list = [line.strip() for line in path.read_text().splitlines()]
    names_list = [n for n in names_list if n]
    if not names_list:
        raise InputError("names file is empty", path)
    return tuple(names_list)


def resolve_layout(
    output_shape: tuple[int, ...],
    n_names: int | None,
    requested: str = "auto",
    metadata: Mapping[str, str] | None = None,
) -> OutputLayout:
    """Decide how to read an output of shape ``(1, A, B)`` (or ``(A, B)``).

    Args:
        output_shape: the concrete output shape.
        n_names: number of class names known for the model, or None.
        requested: "auto", "v5" or "v8".
        metadata: the model's metadata_props (``task`` marks an Ultralytics >= 8 export).

    Raises:
        InputError: the shape cannot be a YOLO output (with that many classes).
    """
    shape = tuple(int(s) for s in output_shape)
    if len(shape) == 3 and shape[0] == 1:
        shape = shape[1:]
    if len(shape) != 2:
        raise InputError(f"YOLO output must have shape (1, A, N), got {tuple(output_shape)}")
    d1, d2 = shape
    kind: str | None = requested if requested in ("v5", "v8") else None
    if kind is None and metadata is not None and ("task" in metadata or "raptor" in metadata):
        kind = "v8"
    kinds = [kind] if kind else ["v5", "v8"]
    extra = {"v5": 5, "v8": 4}
    if n_names is not None:
        # (kind, attributes_first) in order of preference
        order = [("v5", False), ("v8", True), ("v8", False), ("v5", True)]
        for k, first in order:
            if k in kinds and (d1 if first else d2) == n_names + extra[k]:
                return OutputLayout(k, first, n_names)
        raise InputError(
            f"YOLO output shape {tuple(output_shape)} does not fit {n_names} classes "
            f"(expected (1, N, {n_names + 5}) for YOLOv5 or (1, {n_names + 4}, N) for "
            "YOLOv8/YOLO11)"
        )
    first = d1 <= d2
    a = d1 if first else d2
    k = kind or ("v8" if first else "v5")
    n_classes = a - extra[k]
    if n_classes < 1:
        raise InputError(f"YOLO output shape {tuple(output_shape)} has no class columns")
    return OutputLayout(k, first, n_classes)


def decode_predictions(
    output: np.ndarray,
    layout: OutputLayout,
    info: LetterboxInfo,
    conf_threshold: float,
    iou_threshold: float,
    *,
    class_agnostic: bool = False,
    max_detections: int = 300,
) -> RawDetections:
    """Decode a raw YOLO output into source-image detections.

    Steps: per box the best class and its score (v5: objectness x class probability), drop
    scores below ``conf_threshold``, undo the letterbox, NMS (per class unless
    ``class_agnostic``), keep at most ``max_detections``, convert to inclusive pixels clipped
    to the source image.
    """
    pred = np.asarray(output, dtype=np.float32)
    if pred.ndim == 3:
        pred = pred[0]
    if layout.attributes_first:
        pred = pred.T
    n_box = 5 if layout.kind == "v5" else 4
    cls = pred[:, n_box:]
    class_ids = np.argmax(cls, axis=1) if cls.shape[0] else np.zeros(0, np.int64)
    scores = np.take_along_axis(cls, class_ids[:, None], axis=1)[:, 0]
    if layout.kind == "v5":
        scores = scores * pred[:, 4]
    keep = scores >= conf_threshold
    pred, scores, class_ids = pred[keep], scores[keep], class_ids[keep]
    if scores.shape[0] > MAX_NMS_CANDIDATES:
        top = np.argpartition(-scores, MAX_NMS_CANDIDATES)[:MAX_NMS_CANDIDATES]
        pred, scores, class_ids = pred[top], scores[top], class_ids[top]
    boxes = unletterbox_xyxy(cxcywh_to_xyxy(pred[:, :4]), info)
    scores64 = scores.astype(np.float64)
    if class_agnostic:
        idx = fast_nms(boxes, scores64, iou_threshold)
    else:
        idx = fast_nms(boxes, scores64, iou_threshold, class_ids)
    idx = idx[:max_detections]
    boxes_incl = edges_to_inclusive(boxes[idx], info.src_width, info.src_height)
    return RawDetections(boxes_incl, scores64[idx], class_ids[idx].astype(np.int64))


def _as_bgr(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {image.dtype}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim == 3 and image.shape[2] == 3:
        return image
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    raise ValueError(f"image must be (H, W, 3) BGR, got shape {image.shape}")


def _static_dim(value: Any) -> int | None:
    return int(value) if isinstance(value, int) and value > 0 else None


class YoloOnnxDetector:
    """A YOLO ONNX model as a :class:`~raptor.frontend.detect.Detector`.

    Attributes:
        path: the model file.
        names: class names (model ids 0..C-1); None when neither metadata nor a names file
            gives them (ids are then used as names: ``"0"``, ``"1"``, ...).
        input_size: network input ``(width, height)`` in pixels.
        metadata: the model's metadata_props.
    """

    def __init__(self, path: str | Path, config: DetectorConfig | None = None):
        import onnxruntime as ort

        self.path = Path(path)
        self.config = config or DetectorConfig()
        if not self.path.is_file():
            raise InputError("detector model file not found", self.path)
        options = ort.SessionOptions()
        if self.config.threads is not None:
            options.intra_op_num_threads = self.config.threads
            options.inter_op_num_threads = 1
        options.log_severity_level = 3
        providers = list(self.config.providers or ("CPUExecutionProvider",))
        try:
            self.session = ort.InferenceSession(
                str(self.path), sess_options=options, providers=providers
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            raise InputError(f"cannot load ONNX model: {exc}", self.path) from None
        meta = self.session.get_modelmeta().custom_metadata_map
        self.metadata: dict[str, str] = dict(meta)
        self.names = self._load_names()
        inp = self.session.get_inputs()[0]
        self._input_name = inp.name
        self.input_size = self._input_size(inp.shape)
        self._layout: OutputLayout | None = None

    def _load_names(self) -> tuple[str, ...] | None:
        if self.config.names_file is not None:
            return read_names_file(self.config.names_file)
        text = self.metadata.get("names")
        if text is None:
            return None
        try:
            return parse_names(text)
        except (ValueError, SyntaxError) as exc:
            raise InputError(f"cannot read class names from model metadata: {exc}", self.path)\
                from None

    def _input_size(self, shape: list[Any]) -> tuple[int, int]:
        if len(shape) != 4:
            raise InputError(f"model input must be NCHW, got shape {shape}", self.path)
        h, w = _static_dim(shape[2]), _static_dim(shape[3])
        want = self.config.imgsz
        if h is not None and w is not None:
            if want is not None and (want, want) != (w, h):
                raise InputError(
                    f"model has a fixed {w}x{h} input; it cannot run at {want} px "
                    "(re-export it with dynamic axes or that size)",
                    self.path,
                )
            return w, h
        if want is None:
            meta = self.metadata.get("imgsz")
            if meta is not None:
                try:
                    value = ast.literal_eval(meta)
                    if isinstance(value, int):
                        return value, value
                    return int(value[1]), int(value[0])  # Ultralytics stores [h, w]
                except (ValueError, SyntaxError, TypeError, IndexError):
                    pass
            want = 640
        return want, want

    def layout_for(self, output_shape: tuple[int, ...]) -> OutputLayout:
        """The output layout for this model (cached after the first call)."""
        if self._layout is None:
            self._layout = resolve_layout(
                output_shape,
                len(self.names) if self.names is not None else None,
                self.config.layout,
                self.metadata,
            )
            log.debug("%s: output %s read as %s", self.path.name, output_shape, self._layout)
        return self._layout

    def preprocess(self, image: np.ndarray) -> tuple[np.ndarray, LetterboxInfo]:
        """``image (H, W, 3)`` BGR uint8 -> ``(1, 3, h, w)`` float32 RGB in [0, 1] and the
        letterbox info."""
        lb, info = letterbox(_as_bgr(image), self.input_size)
        blob = cv2.dnn.blobFromImage(lb, 1.0 / 255.0, swapRB=True)
        return blob, info

    def detect_raw(self, image: np.ndarray) -> RawDetections:
        """Detections with model class ids (no class mapping)."""
        blob, info = self.preprocess(image)
        output = self.session.run(None, {self._input_name: blob})[0]
        layout = self.layout_for(tuple(output.shape))
        return decode_predictions(
            output,
            layout,
            info,
            self.config.conf_threshold,
            self.config.iou_threshold,
            class_agnostic=self.config.class_agnostic_nms,
            max_detections=self.config.max_detections,
        )

    def class_name(self, class_id: int) -> str:
        """The model's name of class ``class_id``."""
        if self.names is not None and 0 <= class_id < len(self.names):
            return self.names[class_id]
        return str(class_id)

    def detect(self, image: np.ndarray) -> list[Detection]:
        """``image (H, W, 3)`` BGR uint8 -> detections (raptor class names), best first."""
        raw = self.detect_raw(image)
        out: list[Detection] = []
        for box, score, cid in zip(raw.boxes_xyxy, raw.scores, raw.class_ids, strict=True):
            name = map_class_name(self.class_name(int(cid)), self.config)
            if name is None:
                continue
            out.append(Detection(box, name, float(score)))
        return out
