"""A ground-truth ("oracle") detector for rendered sequences.

:class:`OracleDetector` reads ``SEQ/gt_boxes.csv`` (written by ``raptor simulate --render``) and,
for the current frame, returns the axis-aligned box of every object's *visible* silhouette as a
:class:`~raptor.frontend.detect.Detection` with score 1. It isolates the image loop from the
detector's quality in tests and benchmarks; it is never a substitute for a real detector in a
reported result without saying so.

A detector only sees an image, so the loop tells the oracle which frame it is looking at through
:meth:`OracleDetector.set_frame` (the loop calls ``set_frame(index, timestamp)`` on any detector
that has it, before ``detect``).

It is registered as ``"oracle"`` in the detector registry; that factory needs a sequence, so
``make_detector("oracle")`` raises a clear error and :func:`oracle_detector` is the way to build
one (``raptor track --detector oracle`` does this with the tracked sequence).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from raptor.errors import InputError
from raptor.frontend.detect import Detection, Detector, DetectorConfig, register_detector
from raptor.frontend.detect.boxops import box_iou
from raptor.io import load_sequence, read_gt_boxes
from raptor.pipeline.frames import read_image

__all__ = ["ORACLE_NAME", "DetectorProbe", "OracleDetector", "oracle_detector", "probe_detector"]

#: Registry name of the oracle detector.
ORACLE_NAME = "oracle"


class OracleDetector:
    """Detections from gt_boxes.csv (follows the :class:`~raptor.frontend.detect.Detector`
    protocol plus ``set_frame``).

    Args:
        gt_boxes_path: the sequence's gt_boxes.csv.
        min_visible: objects whose visible share of the silhouette is below this are not
            reported (a real detector misses heavily occluded objects too); 0 reports all.
        min_side_px: boxes with a side shorter than this (px) are not reported.
    """

    def __init__(
        self, gt_boxes_path: str | Path, min_visible: float = 0.5, min_side_px: float = 4.0
    ) -> None:
        if not 0.0 <= min_visible <= 1.0:
            raise InputError(f"min_visible must be in [0, 1], got {min_visible}")
        table = read_gt_boxes(gt_boxes_path)
        self.path = Path(gt_boxes_path)
        self.min_visible = float(min_visible)
        self.min_side_px = float(min_side_px)
        self._by_frame: dict[int, list[Detection]] = {}
        sides = np.minimum(table.aabb[:, 2] - table.aabb[:, 0], table.aabb[:, 3] - table.aabb[:, 1])
        keep = (table.visible >= self.min_visible) & (sides + 1.0 >= self.min_side_px)
        for i in np.flatnonzero(keep).tolist():
            det = Detection(table.aabb[i], str(table.class_name[i]), 1.0)
            self._by_frame.setdefault(int(table.frame[i]), []).append(det)
        self._frame: int | None = None

    def set_frame(self, index: int, timestamp: float = 0.0) -> None:
        """Tell the oracle which frame the next :meth:`detect` call sees."""
        self._frame = int(index)

    def detect(self, image: np.ndarray) -> list[Detection]:
        """The visible-silhouette boxes of the current frame (score 1)."""
        if self._frame is None:
            raise RuntimeError("OracleDetector.detect needs set_frame(index) first")
        return list(self._by_frame.get(self._frame, ()))


def oracle_detector(sequence_root: str | Path, min_visible: float = 0.5) -> OracleDetector:
    """The oracle detector of a rendered sequence directory (its gt_boxes.csv).

    Raises:
        InputError: the sequence has no gt_boxes.csv (it was not rendered).
    """
    path = Path(sequence_root) / "gt_boxes.csv"
    if not path.is_file():
        raise InputError(
            "the oracle detector needs the rendered sequence's gt_boxes.csv "
            "(raptor simulate --render)", path,
        )
    return OracleDetector(path, min_visible=min_visible)


@dataclass(frozen=True)
class DetectorProbe:
    """How well a detector finds a rendered sequence's objects (:func:`probe_detector`).

    Attributes:
        frames: frames probed (fully visible objects only).
        found: of those, frames where the detector returned a box of the object's class with
            IoU >= ``iou`` against the visible silhouette's box.
        recall: ``found / frames`` (NaN without frames).
        iou: the IoU threshold used.
    """

    frames: int
    found: int
    recall: float
    iou: float


def probe_detector(
    detector: Detector,
    sequence_root: str | Path,
    max_frames: int = 20,
    iou: float = 0.5,
    min_visible: float = 0.99,
) -> DetectorProbe:
    """Run ``detector`` on up to ``max_frames`` frames (evenly spread) of a rendered sequence in
    which an object is fully visible and count the frames where it finds that object (same
    class, IoU >= ``iou`` with gt_boxes.csv's box). Used to decide whether a real detector is
    good enough for a demonstration run, or the oracle must stand in (and say so).

    Raises:
        InputError: the sequence has no gt_boxes.csv or images.
    """
    root = Path(sequence_root)
    path = root / "gt_boxes.csv"
    if not path.is_file():
        raise InputError("probing a detector needs the rendered sequence's gt_boxes.csv", path)
    table = read_gt_boxes(path)
    seq = load_sequence(root, require_images=True)
    assert seq.image_paths is not None
    rows = np.flatnonzero(table.visible >= min_visible)
    if len(rows) > max_frames:
        rows = rows[np.linspace(0, len(rows) - 1, max_frames).round().astype(int)]
    frames = found = 0
    for i in rows.tolist():
        f = int(table.frame[i])
        if not 0 <= f < len(seq.image_paths):
            continue
        image, _ = read_image(seq.image_paths[f])
        if image is None:
            continue
        frames += 1
        set_frame = getattr(detector, "set_frame", None)
        if callable(set_frame):  # as the loop does (the oracle needs it)
            set_frame(f, float(seq.frames.timestamp[f]) if f < len(seq.frames.timestamp) else 0.0)
        cls = str(table.class_name[i])
        boxes = np.asarray([d.box_xyxy for d in detector.detect(image) if d.class_name == cls],
                           float)
        if boxes.size and np.any(box_iou(boxes, table.aabb[i], inclusive=True) >= iou):
            found += 1
    return DetectorProbe(frames, found, found / frames if frames else float("nan"), iou)


def _factory(config: DetectorConfig) -> OracleDetector:
    raise InputError(
        "the oracle detector reads a rendered sequence's gt_boxes.csv: build it with "
        "raptor.pipeline.oracle.oracle_detector(SEQ) (raptor track SEQ --detector oracle)"
    )


register_detector(ORACLE_NAME, _factory)
