"""Frames, the shared base of frame sources, and image decoding.

A leaf of the pipeline's input side: :mod:`raptor.pipeline.sources` (files, videos, cameras) and
:mod:`raptor.pipeline.rosbag` (ROS bags) both build on it and neither is imported here.

* :class:`Frame` - one image of a source (``index``, ``timestamp`` in seconds, ``image``
  (H, W, 3) BGR uint8, and the input's exact ``stamp_ns`` / ``frame_id`` where it has them);
  :class:`SkippedFrame` - a frame a source could not read;
* :class:`FrameStamp`, :func:`frame_stamp`, :func:`seconds_to_ns` - the stamp an output message
  of a frame carries (integer nanoseconds and the camera's frame id);
* :class:`FrameSource` - the protocol every source follows; :class:`SourceBase` - the shared
  implementation (camera, image-size check, skip bookkeeping, context manager);
* :func:`decode_image`, :func:`read_image`, :func:`to_bgr8` - image decoding to BGR uint8;
  :func:`check_image_size` - the calibration-size check.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError

__all__ = [
    "Frame",
    "FrameSource",
    "FrameStamp",
    "SkippedFrame",
    "SourceBase",
    "check_image_size",
    "decode_image",
    "frame_stamp",
    "read_image",
    "seconds_to_ns",
    "to_bgr8",
]

# Skipped frames are reported under the sources' logger, whichever module defines the source.
log = logging.getLogger("raptor.pipeline.sources")


# ----------------------------------------------------------------------------------- frames


@dataclass(frozen=True, eq=False)
class Frame:
    """One image of a source.

    Attributes:
        index: frame index (the sequence's frame number; 0, 1, 2, ... in source order otherwise;
            a skipped unreadable frame leaves a gap).
        timestamp: seconds (strictly increasing along a source).
        image: (H, W, 3) BGR uint8 image, H = camera.height, W = camera.width.
        stamp_ns: the input's own stamp in integer nanoseconds, exactly as it came (a ROS
            message's header stamp), or None where the input has none (sequences, videos,
            folders, cameras: :func:`frame_stamp` converts ``timestamp`` once). ``timestamp`` is
            the float used for the filtering and the CSV outputs; outputs that must match the
            input's stamps (bags) use this.
        frame_id: the input's coordinate frame of the camera (a ROS header's ``frame_id``), or
            None where the input does not name one.
    """

    index: int
    timestamp: float
    image: np.ndarray
    stamp_ns: int | None = None
    frame_id: str | None = None


@dataclass(frozen=True)
class FrameStamp:
    """The stamp of a frame's output messages: integer nanoseconds and the camera's frame id
    (None: the input named none)."""

    ns: int
    frame_id: str | None = None


def seconds_to_ns(t: float) -> int:
    """A timestamp in seconds as integer nanoseconds (rounded to the nearest)."""
    return round(float(t) * 1e9)


def frame_stamp(frame: Frame) -> FrameStamp:
    """The stamp output messages of ``frame`` carry: the input's exact ``stamp_ns`` when it has
    one, else ``timestamp`` converted to nanoseconds once; and the input's ``frame_id``."""
    ns = frame.stamp_ns if frame.stamp_ns is not None else seconds_to_ns(frame.timestamp)
    return FrameStamp(int(ns), frame.frame_id)


@dataclass(frozen=True)
class SkippedFrame:
    """A frame a source could not read: its ``index``, where it came from, and why."""

    index: int
    where: str
    reason: str


@runtime_checkable
class FrameSource(Protocol):
    """An iterable of :class:`Frame` with the camera that took them.

    ``length`` is the number of frames when known up front (before skipping unreadable ones),
    else None. ``skipped`` lists the frames skipped so far. ``close()`` releases devices/files;
    sources are also context managers. Iterating again restarts from the first frame where the
    medium allows it (not a live camera).
    """

    @property
    def camera(self) -> Camera: ...

    @property
    def length(self) -> int | None: ...

    @property
    def skipped(self) -> list[SkippedFrame]: ...

    @property
    def description(self) -> str: ...

    def __iter__(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...


class SourceBase:
    """Shared behaviour: camera, size check, skip bookkeeping, context manager."""

    def __init__(self, camera: Camera, camera_origin: str | Path, description: str) -> None:
        self._camera = camera
        self._camera_origin = camera_origin
        self._description = description
        self._skipped: list[SkippedFrame] = []

    @property
    def camera(self) -> Camera:
        return self._camera

    @property
    def length(self) -> int | None:
        return None

    @property
    def skipped(self) -> list[SkippedFrame]:
        return self._skipped

    @property
    def description(self) -> str:
        return self._description

    def __len__(self) -> int:
        n = self.length
        if n is None:
            raise TypeError(f"{self._description} has no known length")
        return n

    def __iter__(self) -> Iterator[Frame]:  # pragma: no cover - overridden
        raise NotImplementedError

    def close(self) -> None:
        """Release the source's resources (nothing for file-based sources)."""

    def __enter__(self) -> SourceBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._description!r}, camera={self._camera!r})"

    def _skip(self, index: int, where: str | Path, reason: str) -> None:
        log.warning("skipping frame %d (%s): %s", index, where, reason)
        self._skipped.append(SkippedFrame(index, str(where), reason))

    def _check(self, image: np.ndarray, where: str | Path) -> None:
        check_image_size(self._camera, image, self._camera_origin, where)


def check_image_size(
    camera: Camera, image: np.ndarray, camera_origin: str | Path, where: str | Path
) -> None:
    """Raise :class:`InputError` naming ``camera_origin`` when ``image (H, W, ...)`` is not
    ``camera.width x camera.height``."""
    h, w = int(image.shape[0]), int(image.shape[1])
    if (w, h) != (camera.width, camera.height):
        raise InputError(
            f"the calibration is for {camera.width}x{camera.height} images (expected size) but "
            f"{where} is {w}x{h} (actual size); use the calibration of this camera and resolution",
            camera_origin,
        )


# ----------------------------------------------------------------------------------- images


def to_bgr8(image: np.ndarray) -> np.ndarray:
    """Convert a decoded image to (H, W, 3) BGR uint8.

    Accepts (H, W) or (H, W, 1) grey, (H, W, 3) BGR, (H, W, 4) BGRA; uint8 as is, uint16 scaled by
    1/256, float in [0, 1] scaled by 255.
    """
    img = np.asarray(image)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype.kind == "f":
        img = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise ValueError(f"unsupported image dtype {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if img.ndim == 3 and img.shape[2] == 3:
        return np.ascontiguousarray(img)
    if img.ndim == 3 and img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    raise ValueError(f"unsupported image shape {img.shape}")


def _jpeg_truncated(buf: np.ndarray) -> bool:
    """JPEG data (SOI marker first) without an end-of-image marker in its last KiB."""
    return (
        buf.size >= 2
        and int(buf[0]) == 0xFF
        and int(buf[1]) == 0xD8
        and b"\xff\xd9" not in buf[-1024:].tobytes()
    )


def decode_image(data: bytes | np.ndarray) -> tuple[np.ndarray | None, str]:
    """Decode an encoded image (PNG, JPEG, ...) to (H, W, 3) BGR uint8.

    Returns ``(image, "")``, or ``(None, reason)`` when the data is empty, truncated or cannot be
    decoded (JPEG data without its end-of-image marker counts as truncated: libjpeg would fill the
    missing rows with grey).
    """
    buf = np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes) else np.asarray(data)
    buf = buf.reshape(-1)
    if buf.size == 0:
        return None, "empty image data"
    if _jpeg_truncated(buf):
        return None, "truncated JPEG (no end-of-image marker)"
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        return None, "cannot decode the image data (corrupt or truncated, or not an image)"
    try:
        return to_bgr8(img), ""
    except ValueError as exc:
        return None, str(exc)


def read_image(path: str | Path) -> tuple[np.ndarray | None, str]:
    """Read an image file as (H, W, 3) BGR uint8: ``(image, "")`` or ``(None, reason)``."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        return None, f"cannot read the file: {exc.strerror or exc}"
    return decode_image(data)
