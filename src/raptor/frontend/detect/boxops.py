"""Box operations for detectors: IoU, NMS, letterboxing and coordinate conversions (numpy).

NMS: :func:`fast_nms` (``cv2.dnn.NMSBoxes`` / ``NMSBoxesBatched``) is what the detectors use;
:func:`nms` and :func:`batched_nms` are the numpy reference it is tested against (same kept
indices in the same order, score ties included) and its fallback where OpenCV's conventions
differ.

Two pixel conventions meet here:

* *edge* coordinates (what YOLO networks and YOLO label files use): pixel ``i`` spans
  ``[i, i+1)``; a box ``[x0, y0, x1, y1]`` has width ``x1 - x0``;
* *inclusive* coordinates (raptor's :class:`~raptor.frontend.detect.Detection`): integer
  coordinates are pixel centres, a box covering pixels ``x0..x1`` has width ``x1 - x0 + 1``.

``inclusive = edge - [0, 0, 1, 1]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

__all__ = [
    "LetterboxInfo",
    "batched_nms",
    "box_iou",
    "cxcywh_to_xyxy",
    "edges_to_inclusive",
    "fast_nms",
    "inclusive_to_edges",
    "letterbox",
    "nms",
    "unletterbox_xyxy",
]


def cxcywh_to_xyxy(boxes: np.ndarray) -> np.ndarray:
    """``(..., 4)`` ``[cx, cy, w, h]`` -> ``(..., 4)`` ``[x0, y0, x1, y1]`` (same convention)."""
    boxes = np.asarray(boxes, dtype=np.float64)
    half = boxes[..., 2:4] / 2.0
    return np.concatenate([boxes[..., 0:2] - half, boxes[..., 0:2] + half], axis=-1)


def edges_to_inclusive(boxes_edges: np.ndarray, width: int, height: int) -> np.ndarray:
    """Edge-coordinate boxes ``(n, 4)`` -> inclusive px ``(n, 4)``, clipped to the image.

    ``x1`` is kept >= ``x0`` (a box thinner than a pixel becomes one pixel wide).
    """
    b = np.asarray(boxes_edges, dtype=np.float64).copy()
    b[..., 2:4] -= 1.0
    b[..., 0::2] = np.clip(b[..., 0::2], 0.0, width - 1.0)
    b[..., 1::2] = np.clip(b[..., 1::2], 0.0, height - 1.0)
    b[..., 2] = np.maximum(b[..., 2], b[..., 0])
    b[..., 3] = np.maximum(b[..., 3], b[..., 1])
    return b


def inclusive_to_edges(boxes_incl: np.ndarray) -> np.ndarray:
    """Inclusive px boxes ``(..., 4)`` -> edge coordinates ``(..., 4)``."""
    b = np.asarray(boxes_incl, dtype=np.float64).copy()
    b[..., 2:4] += 1.0
    return b


def box_iou(a: np.ndarray, b: np.ndarray, *, inclusive: bool = False) -> np.ndarray:
    """Pairwise IoU ``(n, 4), (m, 4) -> (n, m)``.

    With ``inclusive=True`` the boxes are inclusive pixel boxes (area ``(x1-x0+1)(y1-y0+1)``),
    otherwise continuous / edge boxes (area ``(x1-x0)(y1-y0)``).
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    if inclusive:
        a = inclusive_to_edges(a)
        b = inclusive_to_edges(b)
    area_a = np.clip(a[:, 2] - a[:, 0], 0, None) * np.clip(a[:, 3] - a[:, 1], 0, None)
    area_b = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    wh = np.clip(rb - lt, 0.0, None)
    inter = wh[..., 0] * wh[..., 1]
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def nms(boxes_xyxy: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression on continuous boxes.

    Keeps the highest-scoring box, drops every remaining box whose IoU with it exceeds
    ``iou_threshold``, and repeats (each step is vectorised over the remaining boxes).
    Returns the kept indices ``(k,)`` int64 in decreasing score order (ties: lower index first).
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    order = np.argsort(-scores, kind="stable")
    x0, y0, x1, y1 = boxes.T
    areas = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    keep: list[int] = []
    while order.size:
        i = int(order[0])
        keep.append(i)
        rest = order[1:]
        if not rest.size:
            break
        iw = np.clip(np.minimum(x1[i], x1[rest]) - np.maximum(x0[i], x0[rest]), 0, None)
        ih = np.clip(np.minimum(y1[i], y1[rest]) - np.maximum(y0[i], y0[rest]), 0, None)
        inter = iw * ih
        union = areas[i] + areas[rest] - inter
        iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
        order = rest[iou <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)


def batched_nms(
    boxes_xyxy: np.ndarray, scores: np.ndarray, class_ids: np.ndarray, iou_threshold: float
) -> np.ndarray:
    """Class-aware NMS: boxes of different classes never suppress each other.

    Implemented by offsetting each class's boxes by a distinct amount larger than all
    coordinates, then one :func:`nms`. Returns kept indices in decreasing score order.
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    if boxes.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    span = float(np.abs(boxes).max()) * 2.0 + 1.0
    offset = np.asarray(class_ids, dtype=np.float64).reshape(-1, 1) * span
    return nms(boxes + offset, scores, iou_threshold)


def fast_nms(
    boxes_xyxy: np.ndarray, scores: np.ndarray, iou_threshold: float,
    class_ids: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`nms` (``class_ids`` None) or :func:`batched_nms` with OpenCV's ``cv2.dnn`` NMS.

    Same greedy rule, same result: boxes visited in decreasing score order (stable sort: ties
    keep the lower index first), a box is kept when its IoU with every kept box is
    ``<= iou_threshold``. Returns the kept indices ``(k,)`` int64 in that order.

    Where OpenCV's conventions differ from the reference, the numpy reference runs instead:
    a score ``<= 0`` (cv2 keeps only scores ``> score_threshold >= 0``), scores that float32
    does not hold exactly (cv2 sorts float32 scores), non-finite boxes, and boxes of zero or
    negative width or height (cv2 counts two empty boxes as overlapping fully). cv2 computes
    the IoU in float32 after a double division, so an IoU within float32 rounding (~1e-7) of
    the threshold could in principle be decided differently; none was found in the oracle
    test's exact-threshold and quantised cases.
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    if boxes.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    wh = boxes[:, 2:4] - boxes[:, 0:2]
    scores32 = scores.astype(np.float32)
    if (
        not np.all(np.isfinite(boxes))
        or not np.all(wh > 0.0)
        or not np.all(scores > 0.0)
        or not np.array_equal(scores32.astype(np.float64), scores)
    ):
        if class_ids is None:
            return nms(boxes, scores, iou_threshold)
        return batched_nms(boxes, scores, class_ids, iou_threshold)
    # the stubs ask for sequences; cv2 takes the arrays as Rect2d / float / int vectors
    xywh: Any = np.concatenate([boxes[:, 0:2], wh], axis=1)
    s32: Any = scores32
    thr = float(iou_threshold)
    if class_ids is None:
        idx = cv2.dnn.NMSBoxes(xywh, s32, 0.0, thr)
    else:
        ids: Any = np.asarray(class_ids).reshape(-1).astype(np.int32)
        idx = cv2.dnn.NMSBoxesBatched(xywh, s32, ids, 0.0, thr)
    return np.asarray(idx, dtype=np.int64).reshape(-1)


@dataclass(frozen=True)
class LetterboxInfo:
    """How :func:`letterbox` mapped a source image into the network input.

    ``x_input = x_source * scale_x + pad_left`` (edge coordinates), likewise for y.
    """

    scale_x: float
    scale_y: float
    pad_left: int
    pad_top: int
    src_width: int
    src_height: int
    dst_width: int
    dst_height: int


def letterbox(
    image: np.ndarray, size: tuple[int, int], pad_value: int = 114
) -> tuple[np.ndarray, LetterboxInfo]:
    """Resize ``image (H, W, C)`` keeping its aspect ratio and pad it to ``size`` = (width, height).

    Same arithmetic as Ultralytics' ``LetterBox``: ratio ``r = min(dst_w / W, dst_h / H)``,
    resized size ``round(W r) x round(H r)`` (linear interpolation), the padding split evenly
    (odd pixel to the right / bottom), pad colour ``pad_value``. The exact per-axis scale is
    ``resized / source`` (cv2.resize maps pixel edges onto pixel edges).
    """
    h, w = image.shape[:2]
    dst_w, dst_h = int(size[0]), int(size[1])
    r = min(dst_w / w, dst_h / h)
    new_w, new_h = round(w * r), round(h * r)
    new_w, new_h = max(1, min(dst_w, new_w)), max(1, min(dst_h, new_h))
    dw, dh = (dst_w - new_w) / 2.0, (dst_h - new_h) / 2.0
    left, top = round(dw - 0.1), round(dh - 0.1)
    right, bottom = dst_w - new_w - left, dst_h - new_h - top
    if (new_w, new_h) != (w, h):
        resized = cv2.resize(image, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    else:
        resized = image
    if left or right or top or bottom:
        channels = 1 if resized.ndim == 2 else resized.shape[2]
        out = cv2.copyMakeBorder(
            resized, top, bottom, left, right, cv2.BORDER_CONSTANT,
            value=(pad_value,) * channels,
        )
    else:
        out = np.ascontiguousarray(resized)
    info = LetterboxInfo(new_w / w, new_h / h, left, top, w, h, dst_w, dst_h)
    return out, info


def unletterbox_xyxy(boxes_xyxy: np.ndarray, info: LetterboxInfo) -> np.ndarray:
    """Edge-coordinate boxes ``(..., 4)`` in the network input -> edge coordinates in the source."""
    b = np.asarray(boxes_xyxy, dtype=np.float64).copy()
    b[..., 0::2] = (b[..., 0::2] - info.pad_left) / info.scale_x
    b[..., 1::2] = (b[..., 1::2] - info.pad_top) / info.scale_y
    return b
