"""Video writing with ``cv2.VideoWriter``: codec choice with fallbacks, lossless output.

* :class:`VideoWriter` opens the first codec of a list that this OpenCV build can write (FFmpeg
  backend), checks every frame's size and converts grey/BGRA frames to BGR.
* :data:`LOSSLESS_CODECS` are the fourccs whose decoded frames equal the written ones bit for bit
  with this build (checked by the tests): FFV1 (in .mkv or .avi) and HFYU (.avi).
* :func:`write_video` writes a list of frames in one call.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np

from raptor.errors import InputError

__all__ = ["LOSSLESS_CODECS", "VideoWriter", "default_codecs", "write_video"]

#: (fourcc, extension) pairs that round-trip frames exactly through cv2.VideoCapture.
LOSSLESS_CODECS: tuple[tuple[str, str], ...] = (
    ("FFV1", ".mkv"), ("FFV1", ".avi"), ("HFYU", ".avi"),
)


def _fourcc(code: str) -> int:
    """The integer fourcc of a 4-character code (``cv2.VideoWriter_fourcc``)."""
    b = code.encode("ascii")
    return b[0] | (b[1] << 8) | (b[2] << 16) | (b[3] << 24)


def default_codecs(path: str | Path, lossless: bool = False) -> tuple[str, ...]:
    """Fourccs to try for ``path``, best first: lossless FFV1/HFYU when ``lossless``, else
    mp4v for .mp4/.m4v/.mov, MJPG/XVID for .avi, VP80 for .webm, FFV1 for .mkv."""
    ext = Path(path).suffix.lower()
    if lossless:
        return ("FFV1", "HFYU") if ext == ".avi" else ("FFV1",)
    return {
        ".mp4": ("mp4v", "avc1"),
        ".m4v": ("mp4v", "avc1"),
        ".mov": ("mp4v", "avc1"),
        ".avi": ("MJPG", "XVID"),
        ".webm": ("VP80", "VP90"),
        ".mkv": ("FFV1", "mp4v", "MJPG"),
    }.get(ext, ("mp4v", "MJPG"))


class VideoWriter:
    """Write BGR frames of one size to a video file.

    Args:
        path: output file; its folder is created. Its extension selects the container.
        fps: frame rate (frames per second, > 0).
        size: ``(width, height)`` of every frame in pixels.
        codecs: fourccs to try in order (default :func:`default_codecs`); the first that opens
            is used (``fourcc``).
        lossless: choose lossless codecs (FFV1 / HFYU) by default.

    Raises:
        InputError: naming the file when no codec can be opened for it.
    """

    def __init__(
        self,
        path: str | Path,
        fps: float,
        size: tuple[int, int],
        *,
        codecs: Iterable[str] | None = None,
        lossless: bool = False,
    ) -> None:
        self._writer: cv2.VideoWriter | None = None
        self.path = Path(path)
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, got {fps}")
        w, h = int(size[0]), int(size[1])
        if w <= 0 or h <= 0:
            raise ValueError(f"frame size must be positive, got {size}")
        self.size = (w, h)
        self.fps = float(fps)
        tried = tuple(codecs) if codecs is not None else default_codecs(self.path, lossless)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(
                f"cannot create the video's folder: {exc.strerror or exc}", self.path
            ) from exc
        self.fourcc = ""
        for code in tried:
            if len(code) != 4:
                raise ValueError(f"a fourcc has 4 characters, got {code!r}")
            writer = cv2.VideoWriter(
                str(self.path), cv2.CAP_FFMPEG, _fourcc(code), self.fps, self.size
            )
            if writer.isOpened():
                self._writer = writer
                self.fourcc = code
                break
            writer.release()
        if self._writer is None:
            raise InputError(
                f"cannot open a video writer (tried codecs {', '.join(tried)}): check the folder "
                "is writable and the extension is a container this OpenCV build can write "
                "(.mp4, .avi, .mkv)",
                self.path,
            )
        self.frames_written = 0

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    def write(self, image: np.ndarray) -> None:
        """Append one frame: (H, W, 3) BGR uint8 (grey (H, W) and BGRA are converted)."""
        if self._writer is None:
            raise ValueError(f"video writer for {self.path} is closed")
        img = np.asarray(image)
        if img.dtype != np.uint8:
            raise ValueError(f"video frames must be uint8, got {img.dtype}")
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        elif img.ndim == 3 and img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"video frames must be (H, W, 3) BGR, got shape {img.shape}")
        if (img.shape[1], img.shape[0]) != self.size:
            raise ValueError(
                f"frame is {img.shape[1]}x{img.shape[0]} but the video {self.path} is "
                f"{self.size[0]}x{self.size[1]}"
            )
        self._writer.write(np.ascontiguousarray(img))
        self.frames_written += 1

    def close(self) -> None:
        """Finish the file (idempotent)."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        if getattr(self, "_writer", None) is not None:
            self.close()


def write_video(
    path: str | Path,
    images: Iterable[np.ndarray],
    fps: float,
    *,
    lossless: bool = True,
    codecs: Iterable[str] | None = None,
) -> str:
    """Write ``images`` (each (H, W, 3) BGR uint8, all one size) to ``path``; returns the fourcc
    used. Lossless (FFV1) by default."""
    it = iter(images)
    try:
        first = np.asarray(next(it))
    except StopIteration:
        raise ValueError("write_video needs at least one image") from None
    with VideoWriter(
        path, fps, (first.shape[1], first.shape[0]), codecs=codecs, lossless=lossless
    ) as writer:
        writer.write(first)
        for img in it:
            writer.write(img)
        return writer.fourcc
