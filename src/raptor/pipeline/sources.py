"""Frame sources: where the image loop gets its frames and the camera that took them.

Every source is an iterable of :class:`Frame` (``index``, ``timestamp`` in seconds,
``image (H, W, 3) BGR uint8``) with a :class:`~raptor.camera.Camera` and, when it is known up
front, a length. Only bags carry an exact ``stamp_ns`` and a ``frame_id`` (their header's); the
sources here leave them None, and outputs that need a stamp convert ``timestamp`` once
(:func:`~raptor.pipeline.frames.frame_stamp`). The kinds:

* :class:`SequenceSource` - the contract's sequence directory (``images/000000.png``,
  timestamps from frames.csv);
* :class:`FolderSource` - a folder of images sorted by name, plus camera.yaml, timestamps from a
  frame rate or a timestamps file;
* :class:`VideoSource` - a video file (or an image-sequence pattern such as ``dir/%06d.png``) read
  with ``cv2.VideoCapture``;
* :class:`CameraSource` - a live camera index;
* :class:`raptor.pipeline.rosbag.BagSource` - a ROS 1 or ROS 2 bag (``ros`` extra).

:func:`open_source` picks the kind from a path or string. :class:`Frame`, :class:`FrameSource`,
:class:`SkippedFrame` and the image helpers (:func:`decode_image`, :func:`read_image`,
:func:`to_bgr8`, :func:`check_image_size`) live in :mod:`raptor.pipeline.frames` and are
re-exported here.

Robustness: a frame whose image cannot be read or decoded (a truncated PNG, a corrupt message) is
skipped with a logged warning and recorded in ``source.skipped``; iteration goes on. An image whose
size differs from the camera's ``width x height`` raises :class:`~raptor.errors.InputError` naming
the calibration file (camera.yaml, or the bag's CameraInfo topic), the expected and the actual size.
"""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from raptor.camera import Camera, camera_file, load_camera
from raptor.errors import InputError
from raptor.io import Sequence, load_sequence, read_frames
from raptor.pipeline.frames import (
    Frame,
    FrameSource,
    SkippedFrame,
    SourceBase,
    check_image_size,
    decode_image,
    read_image,
    to_bgr8,
)

__all__ = [
    "DEFAULT_FPS",
    "FOLDER_IMAGE_EXTENSIONS",
    "VIDEO_EXTENSIONS",
    "CameraSource",
    "FolderSource",
    "Frame",
    "FrameSource",
    "SequenceSource",
    "SkippedFrame",
    "VideoSource",
    "check_image_size",
    "decode_image",
    "open_source",
    "read_image",
    "to_bgr8",
]

log = logging.getLogger(__name__)

#: Frame rate assumed when a folder or video gives no timing (frames per second).
DEFAULT_FPS = 30.0
#: Image file extensions of a folder source (lower case).
FOLDER_IMAGE_EXTENSIONS: tuple[str, ...] = (
    ".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm",
)
#: Video file extensions recognised by :func:`open_source` (lower case).
VIDEO_EXTENSIONS: tuple[str, ...] = (
    ".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv", ".flv", ".ts",
    ".mjpeg", ".mjpg", ".gif",
)
#: ROS bag file extensions recognised by :func:`open_source`.
BAG_EXTENSIONS: tuple[str, ...] = (".bag", ".db3", ".mcap")


# ----------------------------------------------------------------------------------- sequence


class SequenceSource(SourceBase):
    """The images of a sequence directory (``SEQ/images/000000.png|jpg``).

    Timestamps and frame indices come from frames.csv, the camera from camera.yaml (all through
    :func:`raptor.io.load_sequence`, which validates the directory). ``sequence`` is the loaded
    :class:`~raptor.io.Sequence` (classes, init.csv, ...).
    """

    def __init__(self, root: str | Path) -> None:
        seq = load_sequence(root, require_images=True)
        super().__init__(seq.camera, seq.root / "camera.yaml", f"sequence {seq.root}")
        self.sequence: Sequence = seq
        assert seq.image_paths is not None
        self._paths = list(seq.image_paths)

    @property
    def length(self) -> int:
        return len(self._paths)

    def __iter__(self) -> Iterator[Frame]:
        frames = self.sequence.frames
        for i, path in enumerate(self._paths):
            image, reason = read_image(path)
            if image is None:
                self._skip(int(frames.frame[i]), path, reason)
                continue
            self._check(image, path)
            yield Frame(int(frames.frame[i]), float(frames.timestamp[i]), image)


# ----------------------------------------------------------------------------------- folder


def _natural_key(name: str) -> tuple[tuple[int, int | str], ...]:
    parts = re.split(r"(\d+)", name)
    return tuple((0, int(p)) if p.isdigit() else (1, p.lower()) for p in parts if p)


def _find_camera_yaml(image_dir: Path) -> Path:
    for cand in (image_dir / "camera.yaml", image_dir.parent / "camera.yaml"):
        if cand.is_file():
            return cand
    raise InputError(
        "no camera.yaml for this image folder: give one (--camera FILE), or put camera.yaml in "
        "the folder or its parent",
        image_dir,
    )


def _read_timestamps(path: Path) -> np.ndarray:
    """A timestamps file: a frames.csv (``frame,timestamp`` header) or one number per line."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read timestamps: {exc.strerror or exc}", path) from exc
    first = text.lstrip().split("\n", 1)[0]
    if "timestamp" in first:
        return read_frames(path).timestamp
    values: list[float] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        try:
            t = float(s.split(",")[-1] if "," in s else s.split()[-1])
        except ValueError:
            raise InputError(f"expected a timestamp in seconds, got {s!r}", path, lineno) from None
        if not math.isfinite(t):
            raise InputError(f"timestamp {s!r} is not finite", path, lineno)
        if values and t <= values[-1]:
            raise InputError(
                f"timestamps must strictly increase: {t!r} follows {values[-1]!r}", path, lineno
            )
        values.append(t)
    return np.asarray(values, dtype=np.float64)


class FolderSource(SourceBase):
    """A folder of images, sorted by name (natural order: ``img2`` before ``img10``).

    Args:
        image_dir: the folder; images with an extension in :data:`FOLDER_IMAGE_EXTENSIONS`.
        camera_yaml: calibration; None looks for camera.yaml in the folder, then its parent.
        fps: frame rate; frame ``i`` is at ``i / fps`` seconds.
        timestamps: a file with one timestamp (s) per image, in name order: a frames.csv
            (``frame,timestamp``) or one number per line. Overrides ``fps``. With neither,
            :data:`DEFAULT_FPS` is assumed.
    """

    def __init__(
        self,
        image_dir: str | Path,
        camera_yaml: str | Path | None = None,
        *,
        fps: float | None = None,
        timestamps: str | Path | None = None,
    ) -> None:
        d = Path(image_dir)
        if not d.is_dir():
            raise InputError("image folder not found" if not d.exists() else "not a folder", d)
        cam_path = Path(camera_yaml) if camera_yaml is not None else _find_camera_yaml(d)
        if not camera_file(cam_path).is_file():
            raise InputError("camera file not found", cam_path)
        camera = load_camera(cam_path)
        super().__init__(camera, cam_path, f"image folder {d}")
        self._paths = sorted(
            (p for p in d.iterdir() if p.is_file() and p.suffix.lower() in FOLDER_IMAGE_EXTENSIONS),
            key=lambda p: _natural_key(p.name),
        )
        if not self._paths:
            raise InputError(
                f"no images in the folder (extensions {', '.join(FOLDER_IMAGE_EXTENSIONS)})", d
            )
        if timestamps is not None:
            ts_path = Path(timestamps)
            ts = _read_timestamps(ts_path)
            if ts.shape[0] != len(self._paths):
                raise InputError(
                    f"{ts.shape[0]} timestamps for {len(self._paths)} images in {d}", ts_path
                )
        else:
            if fps is not None and not (math.isfinite(fps) and fps > 0):
                raise InputError(f"frame rate must be positive, got {fps}")
            rate = DEFAULT_FPS if fps is None else float(fps)
            ts = np.arange(len(self._paths), dtype=np.float64) / rate
        self._timestamps = ts

    @property
    def length(self) -> int:
        return len(self._paths)

    @property
    def paths(self) -> list[Path]:
        """The image files in frame order."""
        return list(self._paths)

    def __iter__(self) -> Iterator[Frame]:
        for i, path in enumerate(self._paths):
            image, reason = read_image(path)
            if image is None:
                self._skip(i, path, reason)
                continue
            self._check(image, path)
            yield Frame(i, float(self._timestamps[i]), image)


# ----------------------------------------------------------------------------------- video


def _load_camera_file(camera_yaml: str | Path | None, what: str) -> tuple[Camera, Path]:
    if camera_yaml is None:
        raise InputError(f"{what} needs a camera calibration: give camera.yaml (--camera FILE)")
    p = Path(camera_yaml)
    if not camera_file(p).is_file():
        raise InputError("camera file not found", p)
    return load_camera(p), p


class _CaptureSource(SourceBase):
    """Shared reading loop of video files and live cameras."""

    #: Consecutive failed reads after which a capture is taken to have ended.
    max_failed_reads = 25

    def __init__(self, camera: Camera, origin: Path, description: str) -> None:
        super().__init__(camera, origin, description)
        self._cap: cv2.VideoCapture | None = None

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class VideoSource(_CaptureSource):
    """A video file read with ``cv2.VideoCapture`` (FFmpeg), or an image-sequence pattern such as
    ``frames/%06d.png``.

    Timestamps: with ``fps`` given, frame ``i`` is at ``i / fps``; otherwise the container's
    ``CAP_PROP_POS_MSEC`` of each frame, falling back to ``i / CAP_PROP_FPS`` (or
    :data:`DEFAULT_FPS`) where the container has no increasing timestamps. A frame the decoder
    fails on, followed by a good one, is recorded as skipped; failures at the end end the video.

    Args:
        path: the video file or pattern.
        camera_yaml: calibration of the camera that recorded it (required).
        fps: override of the frame rate.
    """

    def __init__(
        self, path: str | Path, camera_yaml: str | Path | None, *, fps: float | None = None
    ) -> None:
        self.path = Path(path)
        if "%" not in str(path) and not self.path.is_file():
            raise InputError("video file not found", self.path)
        if fps is not None and not (math.isfinite(fps) and fps > 0):
            raise InputError(f"frame rate must be positive, got {fps}")
        camera, origin = _load_camera_file(camera_yaml, f"video {self.path}")
        super().__init__(camera, origin, f"video {self.path}")
        self._fps_override = fps
        cap = self._open()
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self._length = n if n > 0 else None
        native = float(cap.get(cv2.CAP_PROP_FPS))
        self._native_fps = native if math.isfinite(native) and native > 0 else None
        cap.release()

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            cap.release()
            raise InputError(
                "cannot open the video (unknown format or codec, or not a video)", self.path
            )
        return cap

    @property
    def length(self) -> int | None:
        return self._length

    @property
    def fps(self) -> float:
        """The frame rate used for index-based timestamps."""
        if self._fps_override is not None:
            return self._fps_override
        return self._native_fps if self._native_fps is not None else DEFAULT_FPS

    def __iter__(self) -> Iterator[Frame]:
        self.close()
        cap = self._cap = self._open()
        rate = self.fps
        use_pos = self._fps_override is None
        last_t = -math.inf
        index = 0
        failed: list[int] = []
        try:
            while True:
                ok, image = cap.read()
                if not ok or image is None:
                    failed.append(index)
                    index += 1
                    if len(failed) >= self.max_failed_reads or (
                        self._length is not None and index >= self._length
                    ):
                        return
                    continue
                for f in failed:
                    self._skip(f, self.path, "the decoder could not read this frame")
                failed.clear()
                img = to_bgr8(image)
                self._check(img, f"frame {index} of {self.path}")
                t = index / rate
                if use_pos:
                    pos = float(cap.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0
                    if math.isfinite(pos) and pos > last_t and (index == 0 or pos > 0.0):
                        t = pos
                    else:
                        use_pos = False  # no usable container timestamps: index / fps from now
                        t = max(index / rate, last_t + 1.0 / rate)
                elif t <= last_t:
                    t = last_t + 1.0 / rate
                last_t = t
                yield Frame(index, t, img)
                index += 1
        finally:
            self.close()


class CameraSource(_CaptureSource):
    """A live camera (``cv2.VideoCapture(index)``).

    The capture is asked for the calibration's resolution (and ``fps`` when given) before the
    first frame; timestamps are seconds since the first frame (monotonic clock). Runs until the
    camera stops delivering frames or the caller stops iterating.
    """

    def __init__(
        self, index: int, camera_yaml: str | Path | None, *, fps: float | None = None
    ) -> None:
        camera, origin = _load_camera_file(camera_yaml, f"camera {index}")
        super().__init__(camera, origin, f"camera {index}")
        self.index = int(index)
        self._fps = fps
        cap = cv2.VideoCapture(self.index)
        if not cap.isOpened():
            cap.release()
            raise InputError(
                f"cannot open camera {self.index}: no such device, it is busy, or access is "
                "denied (list devices with `v4l2-ctl --list-devices` on Linux)"
            )
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, camera.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, camera.height)
        if fps is not None:
            cap.set(cv2.CAP_PROP_FPS, float(fps))
        self._cap = cap

    def __iter__(self) -> Iterator[Frame]:
        if self._cap is None:
            raise InputError(f"camera {self.index} was closed")
        cap = self._cap
        t0: float | None = None
        index = 0
        failed = 0
        while True:
            ok, image = cap.read()
            now = time.monotonic()
            if not ok or image is None:
                failed += 1
                if failed >= self.max_failed_reads:
                    log.warning("camera %d stopped delivering frames", self.index)
                    return
                continue
            failed = 0
            img = to_bgr8(image)
            self._check(img, f"camera {self.index}'s image")
            if t0 is None:
                t0 = now
            yield Frame(index, now - t0, img)
            index += 1


# ----------------------------------------------------------------------------------- dispatch


def _is_ros2_dir(d: Path) -> bool:
    return (d / "metadata.yaml").is_file() or any(
        p.suffix in (".db3", ".mcap") for p in d.iterdir() if p.is_file()
    )


def open_source(
    spec: str | Path,
    *,
    camera_yaml: str | Path | None = None,
    image_topic: str | None = None,
    camera_info_topic: str | None = None,
    fps: float | None = None,
    timestamps: str | Path | None = None,
) -> FrameSource:
    """Open the frame source that ``spec`` names.

    * an integer string (``"0"``) -> :class:`CameraSource`;
    * a directory with frames.csv -> :class:`SequenceSource` (its own camera.yaml);
    * a ROS 2 bag directory (metadata.yaml, .db3 or .mcap inside), or a .bag / .db3 / .mcap file
      -> :class:`~raptor.pipeline.rosbag.BagSource`;
    * another directory -> :class:`FolderSource`;
    * a video extension (:data:`VIDEO_EXTENSIONS`) or a ``%``-pattern -> :class:`VideoSource`.

    ``camera_yaml`` is the calibration for folders, videos, cameras and bags without a
    CameraInfo topic; ``fps`` / ``timestamps`` time folders and videos.
    """
    s = str(spec)
    if s.strip().isdigit() and not Path(s).exists():
        return CameraSource(int(s), camera_yaml, fps=fps)
    p = Path(spec)
    if p.is_dir():
        if (p / "frames.csv").is_file():
            return SequenceSource(p)
        if _is_ros2_dir(p):
            from raptor.pipeline.rosbag import BagSource

            return BagSource(p, image_topic, camera_info_topic, camera_yaml)
        return FolderSource(p, camera_yaml, fps=fps, timestamps=timestamps)
    suffix = p.suffix.lower()
    if suffix in BAG_EXTENSIONS:
        if not p.is_file():
            raise InputError("bag file not found", p)
        from raptor.pipeline.rosbag import BagSource

        return BagSource(p, image_topic, camera_info_topic, camera_yaml)
    if suffix in VIDEO_EXTENSIONS or "%" in p.name:
        return VideoSource(p, camera_yaml, fps=fps)
    if not p.exists():
        raise InputError("input not found (expected a sequence, image folder, video or bag)", p)
    raise InputError(
        "cannot tell what kind of input this is: expected a sequence directory, a folder of "
        f"images, a video ({', '.join(VIDEO_EXTENSIONS)}), a bag (.bag, .db3, .mcap or a ROS 2 "
        "bag directory) or a camera index",
        p,
    )
