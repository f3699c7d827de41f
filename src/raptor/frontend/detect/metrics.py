"""Detection accuracy: average precision per class and mAP at an IoU threshold (numpy).

Conventions (PASCAL VOC 2010+ / Ultralytics ``ap_per_class`` style):

* per class, predictions over all images are sorted by decreasing score; each is a true
  positive when its best-IoU ground-truth box of the same class in the same image has
  IoU >= threshold and was not matched before, otherwise a false positive;
* AP is the area under the precision-recall curve after making precision monotonically
  non-increasing (all-point interpolation);
* classes with ground truth but no predictions get AP 0; classes without ground truth are left
  out of the mean.

Boxes are inclusive pixel boxes ``[x0, y0, x1, y1]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from raptor.frontend.detect import Detection, detections_to_arrays
from raptor.frontend.detect.boxops import box_iou

__all__ = ["DetectionMetrics", "GroundTruth", "average_precision", "evaluate_detections"]


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """Ground-truth boxes of one image: ``boxes_xyxy (m, 4)`` inclusive px, ``class_names (m,)``."""

    boxes_xyxy: np.ndarray
    class_names: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "boxes_xyxy", np.asarray(self.boxes_xyxy, dtype=np.float64).reshape(-1, 4)
        )
        object.__setattr__(self, "class_names", np.asarray(self.class_names, dtype=np.str_))
        if self.class_names.shape != (self.boxes_xyxy.shape[0],):
            raise ValueError("one class name per ground-truth box")


@dataclass(frozen=True)
class DetectionMetrics:
    """AP per class at ``iou_threshold``, with counts.

    Attributes:
        ap: class -> AP, for classes with ground truth.
        n_ground_truth: class -> number of ground-truth boxes.
        n_predictions: class -> number of predictions (all classes predicted).
        mean_ap: mean of ``ap`` over its classes (NaN when there are none).
    """

    iou_threshold: float
    ap: dict[str, float]
    n_ground_truth: dict[str, int]
    n_predictions: dict[str, int]

    @property
    def mean_ap(self) -> float:
        return float(np.mean(list(self.ap.values()))) if self.ap else float("nan")


def average_precision(recall: np.ndarray, precision: np.ndarray) -> float:
    """All-point interpolated AP from a PR curve (``recall`` non-decreasing, same length)."""
    r = np.concatenate([[0.0], np.asarray(recall, dtype=np.float64), [1.0]])
    p = np.concatenate([[1.0], np.asarray(precision, dtype=np.float64), [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    steps = np.nonzero(r[1:] != r[:-1])[0]
    return float(np.sum((r[steps + 1] - r[steps]) * p[steps + 1]))


def evaluate_detections(
    predictions: Sequence[list[Detection]],
    ground_truth: Sequence[GroundTruth],
    iou_threshold: float = 0.5,
) -> DetectionMetrics:
    """AP per class over a set of images (``predictions[i]`` and ``ground_truth[i]`` are the
    same image)."""
    if len(predictions) != len(ground_truth):
        raise ValueError("one prediction list per ground-truth image")
    n_gt: dict[str, int] = {}
    for gt in ground_truth:
        for name in gt.class_names:
            n_gt[str(name)] = n_gt.get(str(name), 0) + 1
    # flatten predictions: image index, box, score, class
    img_ids: list[np.ndarray] = []
    boxes_l: list[np.ndarray] = []
    scores_l: list[np.ndarray] = []
    names_l: list[np.ndarray] = []
    for i, dets in enumerate(predictions):
        b, s, n = detections_to_arrays(dets)
        img_ids.append(np.full(len(dets), i, dtype=np.int64))
        boxes_l.append(b)
        scores_l.append(s)
        names_l.append(n)
    img_id = np.concatenate(img_ids) if img_ids else np.zeros(0, np.int64)
    boxes = np.concatenate(boxes_l) if boxes_l else np.zeros((0, 4))
    scores = np.concatenate(scores_l) if scores_l else np.zeros(0)
    names = np.concatenate(names_l) if names_l else np.zeros(0, np.str_)
    n_pred = {str(c): int(np.sum(names == c)) for c in np.unique(names)}

    ap: dict[str, float] = {}
    for cls_name, total in sorted(n_gt.items()):
        sel = np.nonzero(names == cls_name)[0]
        if sel.size == 0:
            ap[cls_name] = 0.0
            continue
        sel = sel[np.argsort(-scores[sel], kind="stable")]
        tp = np.zeros(sel.size, dtype=bool)
        gt_boxes = [gt.boxes_xyxy[gt.class_names == cls_name] for gt in ground_truth]
        matched = [np.zeros(g.shape[0], dtype=bool) for g in gt_boxes]
        for k, j in enumerate(sel):
            g = gt_boxes[img_id[j]]
            if g.shape[0] == 0:
                continue
            iou = box_iou(boxes[j], g, inclusive=True)[0]
            best = int(np.argmax(iou))
            if iou[best] >= iou_threshold and not matched[img_id[j]][best]:
                matched[img_id[j]][best] = True
                tp[k] = True
        ctp = np.cumsum(tp)
        recall = ctp / total
        precision = ctp / np.arange(1, sel.size + 1)
        ap[cls_name] = average_precision(recall, precision)
    return DetectionMetrics(iou_threshold, ap, n_gt, n_pred)
