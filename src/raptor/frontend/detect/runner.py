"""Running a detector over image sources, detections.csv I/O and overlays.

detections.csv columns: ``frame,class,score,x0,y0,x1,y1`` (inclusive pixel boxes).

Image sources (:func:`open_source`):

* a sequence directory (``frames.csv`` + ``images/``): frames are the sequence's frames, and its
  camera and classes come with it;
* a directory of images (``.png``, ``.jpg``, ...): frames are the images in name order, 0, 1, ...;
* a video file: frames are the video frames 0, 1, ...
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.frontend.detect import Detection
from raptor.objects import ObjectClass

__all__ = [
    "DETECTION_COLUMNS",
    "FrameDetections",
    "ImageSource",
    "draw_detections",
    "open_source",
    "read_detections_csv",
    "write_detections_csv",
]

DETECTION_COLUMNS = ("frame", "class", "score", "x0", "y0", "x1", "y1")
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class FrameDetections:
    """The detections of one frame."""

    frame: int
    detections: list[Detection]


@dataclass(frozen=True)
class ImageSource:
    """Frames to run a detector on.

    Attributes:
        path: the sequence / folder / video.
        kind: "sequence", "images" or "video".
        n_frames: number of frames (video: as reported by the container, may be approximate).
        camera: the sequence's camera (None for folders and videos).
        classes: the sequence's object classes (None for folders and videos).
        image_paths: the images of a sequence or folder (None for videos).
    """

    path: Path
    kind: str
    n_frames: int
    camera: Camera | None
    classes: dict[str, ObjectClass] | None
    image_paths: list[Path] | None

    def frames(self) -> Iterator[tuple[int, np.ndarray]]:
        """``(frame, image (H, W, 3) BGR uint8)`` in order."""
        if self.image_paths is not None:
            for i, p in enumerate(self.image_paths):
                img = cv2.imread(str(p), cv2.IMREAD_COLOR)
                if img is None:
                    raise InputError("cannot read image", p)
                yield i, img
            return
        cap = cv2.VideoCapture(str(self.path))
        try:
            i = 0
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                yield i, img
                i += 1
        finally:
            cap.release()


def open_source(path: str | Path) -> ImageSource:
    """Open a sequence directory, an image directory or a video file.

    Raises:
        InputError: the path does not exist, holds no images, or the video cannot be opened.
    """
    path = Path(path)
    if path.is_dir():
        if (path / "frames.csv").is_file():
            from raptor.io import load_sequence

            seq = load_sequence(path, require_images=True)
            paths = list(seq.image_paths or [])
            return ImageSource(path, "sequence", len(paths), seq.camera, dict(seq.classes), paths)
        images = sorted(p for p in path.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
        if not images:
            raise InputError("no images (.png, .jpg, ...) in the folder", path)
        return ImageSource(path, "images", len(images), None, None, images)
    if not path.is_file():
        raise InputError("no such sequence, image folder or video", path)
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise InputError("cannot open the video", path)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
        cap.release()
    return ImageSource(path, "video", max(n, 0), None, None, None)


def write_detections_csv(path: str | Path, frames: list[FrameDetections]) -> None:
    """Write detections.csv (``frame,class,score,x0,y0,x1,y1``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(DETECTION_COLUMNS)
        for fd in frames:
            for d in fd.detections:
                x0, y0, x1, y1 = d.box_xyxy
                w.writerow([
                    fd.frame, d.class_name, f"{d.score:.4f}",
                    f"{x0:.2f}", f"{y0:.2f}", f"{x1:.2f}", f"{y1:.2f}",
                ])


def read_detections_csv(path: str | Path) -> list[FrameDetections]:
    """Read detections.csv; frames without detections are absent.

    Raises:
        InputError: missing file, wrong columns, non-numeric or non-finite values.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("detections file not found", path)
    out: dict[int, list[Detection]] = {}
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != DETECTION_COLUMNS:
            raise InputError(f"expected the columns {','.join(DETECTION_COLUMNS)}", path, 1)
        for line, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(DETECTION_COLUMNS):
                raise InputError(f"expected {len(DETECTION_COLUMNS)} values", path, line)
            try:
                frame = int(row[0])
                values = np.array([float(v) for v in row[2:]])
            except ValueError:
                raise InputError("non-numeric value", path, line) from None
            if not np.all(np.isfinite(values)):
                raise InputError("non-finite value", path, line)
            out.setdefault(frame, []).append(Detection(values[1:], row[1], float(values[0])))
    return [FrameDetections(k, v) for k, v in sorted(out.items())]


def _colour(name: str) -> tuple[int, int, int]:
    h = sum(ord(c) * 131 ** i for i, c in enumerate(name)) % 180
    hsv = np.array([[[h, 220, 255]]], dtype=np.uint8)
    b, g, r = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


def draw_detections(
    image: np.ndarray, detections: list[Detection], rejected: list[Detection] | None = None
) -> np.ndarray:
    """A copy of ``image`` with boxes and labels drawn (rejected ones in grey, thin)."""
    out = image.copy()
    for d in rejected or []:
        x0, y0, x1, y1 = (round(v) for v in d.box_xyxy)
        cv2.rectangle(out, (x0, y0), (x1, y1), (128, 128, 128), 1)
    for d in detections:
        x0, y0, x1, y1 = (round(v) for v in d.box_xyxy)
        c = _colour(d.class_name)
        cv2.rectangle(out, (x0, y0), (x1, y1), c, 2)
        label = f"{d.class_name} {d.score:.2f}"
        cv2.putText(out, label, (x0, max(12, y0 - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, c, 1,
                    cv2.LINE_AA)
    return out
