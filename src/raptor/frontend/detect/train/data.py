"""YOLO-format datasets for training (numpy + OpenCV; no torch here).

Layout (as written by ``raptor simulate --render --dataset yolo`` and by Ultralytics tools)::

    DATA/
      data.yaml            names: [a, b, ...] or {0: a, ...}; train: images/train; val: images/val
      images/train/*.png   (or .jpg)
      images/val/*.png
      labels/train/*.txt   one row per object: class cx cy w h  (normalised to [0, 1])
      labels/val/*.txt

An image without a label file has no objects. The label of ``images/x/name.png`` is
``labels/x/name.txt`` (``images`` replaced by ``labels`` in the path).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from raptor.errors import InputError
from raptor.frontend.detect.boxops import LetterboxInfo, letterbox

__all__ = [
    "IMAGE_SUFFIXES",
    "LetterboxedSet",
    "YoloDataset",
    "YoloSplit",
    "augment",
    "load_letterboxed",
    "load_yolo_dataset",
]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


@dataclass(frozen=True, eq=False)
class YoloSplit:
    """One split: ``image_paths``, and per image ``labels[i] (m, 5)`` rows
    ``[class, cx, cy, w, h]`` normalised to the image size."""

    image_paths: list[Path]
    labels: list[np.ndarray]


@dataclass(frozen=True, eq=False)
class YoloDataset:
    """A YOLO dataset: class ``names`` and the ``train`` / ``val`` splits."""

    root: Path
    names: tuple[str, ...]
    train: YoloSplit
    val: YoloSplit


def _names(value: object, path: Path) -> tuple[str, ...]:
    if isinstance(value, dict):
        try:
            ids = sorted(int(k) for k in value)
        except (TypeError, ValueError):
            raise InputError("'names' keys must be class ids", path) from None
        if ids != list(range(len(ids))):
            raise InputError("'names' ids must be 0..C-1", path)
        lookup = {int(k): str(v) for k, v in value.items()}
        return tuple(lookup[i] for i in ids)
    if isinstance(value, list) and value:
        return tuple(str(v) for v in value)
    raise InputError("data.yaml needs 'names' (a list or {id: name})", path)


def _read_labels(path: Path, n_classes: int) -> np.ndarray:
    if not path.is_file():
        return np.zeros((0, 5))
    rows: list[list[float]] = []
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) < 5:
            raise InputError(f"expected 'class cx cy w h', got {line!r}", path, i)
        try:
            values = [float(v) for v in parts[:5]]
        except ValueError:
            raise InputError(f"non-numeric label {line!r}", path, i) from None
        cls = values[0]
        if cls != int(cls) or not 0 <= cls < n_classes:
            raise InputError(f"class id {parts[0]} not in 0..{n_classes - 1}", path, i)
        if not all(np.isfinite(values)) or values[3] <= 0 or values[4] <= 0:
            raise InputError(f"bad box {line!r} (w and h must be > 0)", path, i)
        rows.append(values)
    return np.array(rows, dtype=np.float64).reshape(-1, 5)


def _split(root: Path, entry: object, n_classes: int, yaml_path: Path, key: str) -> YoloSplit:
    if not isinstance(entry, str):
        raise InputError(f"data.yaml needs '{key}' (an image folder)", yaml_path)
    folder = (root / entry).resolve()
    if not folder.is_dir():
        raise InputError(f"'{key}' image folder not found: {folder}", yaml_path)
    images = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not images:
        raise InputError(f"no images in the '{key}' folder {folder}", yaml_path)
    labels = []
    for img in images:
        parts = list(img.parts)
        idx = len(parts) - 1 - parts[::-1].index("images") if "images" in parts else None
        if idx is None:
            label_path = img.with_suffix(".txt")
        else:
            parts[idx] = "labels"
            label_path = Path(*parts).with_suffix(".txt")
        labels.append(_read_labels(label_path, n_classes))
    return YoloSplit(images, labels)


def load_yolo_dataset(data: str | Path) -> YoloDataset:
    """Read a dataset from its directory (containing data.yaml) or its data.yaml.

    Raises:
        InputError: missing data.yaml / folders, malformed YAML or label rows.
    """
    data = Path(data)
    yaml_path = data / "data.yaml" if data.is_dir() else data
    if not yaml_path.is_file():
        raise InputError("dataset description data.yaml not found", yaml_path)
    try:
        spec = yaml.safe_load(yaml_path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise InputError(f"malformed YAML: {exc}", yaml_path, mark.line + 1 if mark else None)\
            from None
    if not isinstance(spec, dict):
        raise InputError("data.yaml must be a mapping", yaml_path)
    root = yaml_path.parent
    if isinstance(spec.get("path"), str):
        p = Path(spec["path"])
        root = p if p.is_absolute() else (yaml_path.parent / p)
        if not root.is_dir():
            root = yaml_path.parent
    names = _names(spec.get("names"), yaml_path)
    train = _split(root, spec.get("train"), len(names), yaml_path, "train")
    val = _split(root, spec.get("val"), len(names), yaml_path, "val")
    return YoloDataset(root, names, train, val)


@dataclass(frozen=True, eq=False)
class LetterboxedSet:
    """Images letterboxed to the training size, cached in memory.

    ``images (n, S, S, 3)`` BGR uint8; ``boxes[i] (m, 4)`` edge-coordinate xyxy in the
    letterboxed image; ``classes[i] (m,)`` int64; ``infos[i]`` the letterbox of image i.
    """

    images: np.ndarray
    boxes: list[np.ndarray]
    classes: list[np.ndarray]
    infos: list[LetterboxInfo]


def load_letterboxed(split: YoloSplit, imgsz: int) -> LetterboxedSet:
    """Read and letterbox every image of ``split``; convert its labels to letterboxed pixels."""
    n = len(split.image_paths)
    images = np.empty((n, imgsz, imgsz, 3), dtype=np.uint8)
    boxes: list[np.ndarray] = []
    classes: list[np.ndarray] = []
    infos: list[LetterboxInfo] = []
    for i, (path, lab) in enumerate(zip(split.image_paths, split.labels, strict=True)):
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError("cannot read image", path)
        lb, info = letterbox(img, (imgsz, imgsz))
        images[i] = lb
        w, h = info.src_width, info.src_height
        cx, cy, bw, bh = lab[:, 1] * w, lab[:, 2] * h, lab[:, 3] * w, lab[:, 4] * h
        xyxy = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
        xyxy[:, 0::2] = xyxy[:, 0::2] * info.scale_x + info.pad_left
        xyxy[:, 1::2] = xyxy[:, 1::2] * info.scale_y + info.pad_top
        boxes.append(xyxy.reshape(-1, 4))
        classes.append(lab[:, 0].astype(np.int64))
        infos.append(info)
    return LetterboxedSet(images, boxes, classes, infos)


def augment(
    image: np.ndarray,
    boxes_xyxy: np.ndarray,
    classes: np.ndarray,
    rng: np.random.Generator,
    *,
    scale_range: tuple[float, float] = (0.6, 1.5),
    translate: float = 0.2,
    flip: bool = True,
    colour: float = 0.3,
    min_keep: float = 0.4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random zoom + shift (axis-aligned affine, grey fill), horizontal flip and colour jitter.

    ``image (S, S, 3)`` uint8 and its ``boxes_xyxy (m, 4)`` edge px -> the augmented image and
    boxes (clipped; boxes keeping less than ``min_keep`` of their area or under 2 px dropped).
    """
    size = image.shape[1], image.shape[0]
    s = float(np.exp(rng.uniform(np.log(scale_range[0]), np.log(scale_range[1]))))
    tx = rng.uniform(-translate, translate) * size[0] + (1 - s) * size[0] / 2
    ty = rng.uniform(-translate, translate) * size[1] + (1 - s) * size[1] / 2
    sx = -s if flip and rng.random() < 0.5 else s
    if sx < 0:
        tx = size[0] - tx
    M = np.array([[sx, 0.0, tx], [0.0, s, ty]])
    out = cv2.warpAffine(image, M, size, flags=cv2.INTER_LINEAR, borderValue=(114, 114, 114))
    # M acts on pixel centres; on edge coordinates (centre + 0.5) the offset changes
    tx_edge, ty_edge = tx + 0.5 * (1.0 - sx), ty + 0.5 * (1.0 - s)
    b = boxes_xyxy.copy()
    if b.shape[0]:
        x = b[:, 0::2] * sx + tx_edge
        b[:, 0], b[:, 2] = x.min(axis=1), x.max(axis=1)
        b[:, 1::2] = b[:, 1::2] * s + ty_edge
        area0 = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
        b[:, 0::2] = np.clip(b[:, 0::2], 0, size[0])
        b[:, 1::2] = np.clip(b[:, 1::2], 0, size[1])
        w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
        keep = (w >= 2) & (h >= 2) & (w * h >= min_keep * np.maximum(area0, 1e-9))
        b, classes = b[keep], classes[keep]
    if colour > 0:
        gain = 1.0 + rng.uniform(-colour, colour, size=3)
        bias = rng.uniform(-colour, colour) * 40.0
        out = np.clip(out.astype(np.float32) * gain.astype(np.float32) + bias, 0, 255)
        out = out.astype(np.uint8)
    return out, b, classes
