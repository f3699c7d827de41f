"""2D object detectors: the :class:`Detector` protocol, :class:`Detection` and a registry.

A detector turns one BGR image into axis-aligned boxes with a raptor class name and a confidence
(Sec. 3.1 of the MSL-RAPTOR paper). Boxes are inclusive pixel coordinates ``[x0, y0, x1, y1]``
(integer coordinates are pixel centres; the image spans ``[0, W-1] x [0, H-1]``).

Detectors are made by name or by model path::

    det = make_detector("default")                      # the shipped model (data/detector.onnx)
    det = make_detector("yolov8n.onnx", DetectorConfig(conf_threshold=0.4))   # any YOLO ONNX
    det = make_detector("yolo11n.pt")                   # Ultralytics, needs the extra

Model class names are mapped to raptor class names through ``DetectorConfig.class_map``; names the
map does not contain are dropped (unless ``keep_unmapped``). The default map
(:func:`default_class_map`) is the identity on raptor's built-in class names plus
:data:`COCO_TO_RAPTOR` (COCO ``cup`` -> ``mug``, ...).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from raptor.errors import InputError

__all__ = [
    "COCO_TO_RAPTOR",
    "Detection",
    "Detector",
    "DetectorConfig",
    "default_class_map",
    "default_model_path",
    "detections_to_arrays",
    "detector_classes",
    "make_detector",
    "map_class_name",
    "register_detector",
    "registered_detectors",
]

#: COCO (80-class) names that correspond to a raptor built-in class. Deliberately *not* mapped:
#: ``airplane`` (not a quadrotor), ``wine glass`` (not a bottle), ``tv`` / ``cell phone`` (not a
#: camera or laptop). ``can`` and ``camera`` have no COCO class; ``quadrotor`` has none either.
COCO_TO_RAPTOR: Mapping[str, str] = {
    "cup": "mug",
    "bottle": "bottle",
    "bowl": "bowl",
    "laptop": "laptop",
    "person": "person",
    "car": "car",
}


@dataclass(frozen=True, eq=False)
class Detection:
    """One detected object.

    Attributes:
        box_xyxy: ``(4,)`` float64 ``[x0, y0, x1, y1]``, inclusive pixel coordinates in the input
            image (x0 <= x1, y0 <= y1, inside ``[0, W-1] x [0, H-1]``).
        class_name: raptor class name (after the class map).
        score: confidence in [0, 1].
    """

    box_xyxy: np.ndarray
    class_name: str
    score: float

    def __post_init__(self) -> None:
        box = np.asarray(self.box_xyxy, dtype=np.float64).reshape(4)
        box.setflags(write=False)
        object.__setattr__(self, "box_xyxy", box)
        object.__setattr__(self, "score", float(self.score))

    @property
    def width(self) -> float:
        """Box width in pixels, inclusive (``x1 - x0 + 1``)."""
        return float(self.box_xyxy[2] - self.box_xyxy[0] + 1.0)

    @property
    def height(self) -> float:
        """Box height in pixels, inclusive (``y1 - y0 + 1``)."""
        return float(self.box_xyxy[3] - self.box_xyxy[1] + 1.0)

    def __repr__(self) -> str:
        b = ", ".join(f"{v:.1f}" for v in self.box_xyxy)
        return f"Detection([{b}], {self.class_name!r}, {self.score:.3f})"


@runtime_checkable
class Detector(Protocol):
    """Anything that detects objects in a BGR image."""

    def detect(self, image: np.ndarray) -> list[Detection]:
        """``image (H, W, 3)`` BGR uint8 -> detections sorted by decreasing score."""
        ...


@dataclass(frozen=True)
class DetectorConfig:
    """Settings shared by the detectors.

    Attributes:
        conf_threshold: minimum class confidence kept (YOLOv5: objectness x class probability).
        iou_threshold: NMS IoU threshold.
        imgsz: network input side in pixels (square letterbox); None = the model's own (its
            static input shape, else its ``imgsz`` metadata, else 640). A model with a static
            input of another size is an error.
        threads: onnxruntime intra-op threads (None = onnxruntime's default).
        class_map: model class name -> raptor class name; None = :func:`default_class_map`.
        keep_unmapped: keep detections whose class the map lacks, under the model's name.
        names_file: class names (``.yaml`` with ``names:`` or ``.txt`` one per line) overriding
            the model's metadata.
        layout: output layout, ``"auto"`` (metadata, then shape), ``"v5"`` ``(1, N, 5+C)`` with
            objectness, or ``"v8"`` ``(1, 4+C, N)`` / ``(1, N, 4+C)`` without.
        class_agnostic_nms: one NMS over all classes instead of per class.
        max_detections: at most this many detections per image.
        providers: onnxruntime execution providers (None = CPU).
    """

    conf_threshold: float = 0.25
    iou_threshold: float = 0.45
    imgsz: int | None = None
    threads: int | None = None
    class_map: Mapping[str, str] | None = None
    keep_unmapped: bool = False
    names_file: Path | None = None
    layout: str = "auto"
    class_agnostic_nms: bool = False
    max_detections: int = 300
    providers: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.conf_threshold <= 1.0:
            raise InputError(f"confidence threshold must be in [0, 1], got {self.conf_threshold}")
        if not 0.0 < self.iou_threshold <= 1.0:
            raise InputError(f"NMS IoU threshold must be in (0, 1], got {self.iou_threshold}")
        if self.imgsz is not None and (self.imgsz < 32 or self.imgsz % 32 != 0):
            raise InputError(f"input size must be a multiple of 32 and >= 32, got {self.imgsz}")
        if self.threads is not None and self.threads < 1:
            raise InputError(f"thread count must be >= 1, got {self.threads}")
        if self.layout not in ("auto", "v5", "v8"):
            raise InputError(f"layout must be auto, v5 or v8, got {self.layout!r}")
        if self.max_detections < 1:
            raise InputError(f"max_detections must be >= 1, got {self.max_detections}")


def default_class_map(extra_names: tuple[str, ...] | list[str] = ()) -> dict[str, str]:
    """Identity on raptor's built-in names and ``extra_names``, plus :data:`COCO_TO_RAPTOR`."""
    from raptor.objects import builtin_classes

    out = {name: name for name in builtin_classes()}
    out.update({name: name for name in extra_names})
    for coco, raptor_name in COCO_TO_RAPTOR.items():
        out.setdefault(coco, raptor_name)
    return out


def map_class_name(model_name: str, config: DetectorConfig) -> str | None:
    """The raptor class name for ``model_name`` under ``config``, or None to drop it."""
    mapping = config.class_map if config.class_map is not None else _default_map()
    mapped = mapping.get(model_name)
    if mapped is None and config.keep_unmapped:
        return model_name
    return mapped


_DEFAULT_MAP: dict[str, str] | None = None


def _default_map() -> dict[str, str]:
    global _DEFAULT_MAP
    if _DEFAULT_MAP is None:
        _DEFAULT_MAP = default_class_map()
    return _DEFAULT_MAP


def detector_classes(detector: object) -> frozenset[str] | None:
    """The raptor classes ``detector`` can report, when it says: its model's class names
    (a ``names`` attribute) mapped through its ``config`` (:class:`DetectorConfig`) class map;
    None when that is unknown (no names, ``keep_unmapped``, another kind of detector)."""
    names = getattr(detector, "names", None)
    config = getattr(detector, "config", None)
    if names is None or not isinstance(config, DetectorConfig) or config.keep_unmapped:
        return None
    mapped = (map_class_name(str(n), config) for n in names)
    return frozenset(n for n in mapped if n is not None)


def detections_to_arrays(
    detections: list[Detection],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(boxes_xyxy (n, 4), scores (n,), class_names (n,) str)`` from a list of detections."""
    if not detections:
        return np.zeros((0, 4)), np.zeros(0), np.zeros(0, dtype=np.str_)
    boxes = np.stack([d.box_xyxy for d in detections])
    scores = np.array([d.score for d in detections], dtype=np.float64)
    names = np.array([d.class_name for d in detections], dtype=np.str_)
    return boxes, scores, names


# --------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------

DetectorFactory = Callable[[DetectorConfig], Detector]
_REGISTRY: dict[str, DetectorFactory] = {}


def register_detector(name: str, factory: DetectorFactory) -> None:
    """Register ``factory(config) -> Detector`` under ``name`` (replacing any earlier one)."""
    if not name or "/" in name or name.endswith((".onnx", ".pt")):
        raise ValueError(f"detector name must be a plain name, got {name!r}")
    _REGISTRY[name] = factory


def registered_detectors() -> tuple[str, ...]:
    """Names that :func:`make_detector` accepts besides model paths."""
    return tuple(sorted(_REGISTRY))


def default_model_path() -> Path:
    """Path of the shipped default model (``raptor/data/detector.onnx``); may not exist."""
    return Path(str(resources.files("raptor") / "data" / "detector.onnx"))


def make_detector(name_or_path: str | Path, config: DetectorConfig | None = None) -> Detector:
    """A detector by registered name (``"default"``, ...) or by model path.

    ``*.onnx`` -> :class:`~raptor.frontend.detect.yolo_onnx.YoloOnnxDetector`;
    ``*.pt`` -> :class:`~raptor.frontend.detect.ultralytics_adapter.UltralyticsDetector`
    (``ultralytics`` extra).

    Raises:
        InputError: unknown name, missing model file or unsupported extension.
    """
    config = config or DetectorConfig()
    key = str(name_or_path)
    if isinstance(name_or_path, str) and key in _REGISTRY:
        return _REGISTRY[key](config)
    path = Path(name_or_path)
    suffix = path.suffix.lower()
    if suffix not in (".onnx", ".pt"):
        known = ", ".join(registered_detectors())
        raise InputError(
            f"unknown detector {key!r}: give a registered name ({known}) or a .onnx / .pt model"
        )
    if not path.is_file():
        raise InputError("detector model file not found", path)
    if suffix == ".onnx":
        from raptor.frontend.detect.yolo_onnx import YoloOnnxDetector

        return YoloOnnxDetector(path, config)
    from raptor.frontend.detect.ultralytics_adapter import UltralyticsDetector

    return UltralyticsDetector(path, config)


def _make_default(config: DetectorConfig) -> Detector:
    path = default_model_path()
    if not path.is_file():
        raise InputError(
            "the default detector model is not installed; train one with "
            "scripts/train_default_detector.sh or pass --model PATH",
            path,
        )
    from raptor.frontend.detect.yolo_onnx import YoloOnnxDetector

    return YoloOnnxDetector(path, config)


register_detector("default", _make_default)
