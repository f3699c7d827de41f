"""Video writing: H.264 with PyAV for .mp4, ``cv2.VideoWriter`` codecs with fallbacks, lossless
output.

* :class:`VideoWriter` writes .mp4 / .m4v / .mov as H.264 (yuv420p) with PyAV's bundled FFmpeg
  (:func:`h264_encoder`: libx264 in PyAV's wheels), the format browsers and players play; when
  PyAV or an H.264 encoder is missing it falls back, with a warning, to the first codec of a
  list that this OpenCV build can write (FFmpeg backend; mp4v is MPEG-4 Part 2, which browsers
  do not play). ``codec`` says which was used. It checks every frame's size and converts
  grey/BGRA frames to BGR.
* :data:`LOSSLESS_CODECS` are the fourccs whose decoded frames equal the written ones bit for bit
  with this build (checked by the tests): FFV1 (in .mkv or .avi) and HFYU (.avi).
* :func:`write_video` writes a list of frames in one call.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path
from typing import Any, cast

import cv2
import numpy as np

from raptor.errors import InputError

__all__ = [
    "H264_ENCODERS",
    "H264_EXTENSIONS",
    "LOSSLESS_CODECS",
    "VideoWriter",
    "default_codecs",
    "h264_encoder",
    "write_video",
]

log = logging.getLogger(__name__)

#: FFmpeg H.264 encoders tried with PyAV, best first (PyAV's wheels bundle libx264).
H264_ENCODERS: tuple[str, ...] = ("libx264", "libopenh264", "h264")
#: Extensions written as H.264 by default.
H264_EXTENSIONS: tuple[str, ...] = (".mp4", ".m4v", ".mov")
#: libx264 settings: visually lossless for overlays, a few ms per 640 x 480 frame.
_X264_OPTIONS = {"crf": "20", "preset": "veryfast"}

#: Names of the OpenCV fourccs, for :attr:`VideoWriter.codec`.
_FOURCC_NAMES = {
    "mp4v": "MPEG-4 Part 2", "avc1": "H.264", "MJPG": "Motion JPEG", "XVID": "MPEG-4 Part 2",
    "FFV1": "FFV1 (lossless)", "HFYU": "HuffYUV (lossless)", "VP80": "VP8", "VP90": "VP9",
}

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


@functools.cache
def h264_encoder() -> str | None:
    """The first of :data:`H264_ENCODERS` that PyAV can open for writing, or None (PyAV not
    installed, or its FFmpeg has no H.264 encoder)."""
    try:
        import av
    except ImportError:
        return None
    for name in H264_ENCODERS:
        try:
            return str(av.codec.Codec(name, "w").name)  # "h264": FFmpeg's default encoder
        except Exception:  # PyAV raises several kinds for an unknown codec
            continue
    return None


class _H264Output:
    """An H.264 (yuv420p) video written with PyAV; odd frame sizes are padded to even by
    repeating the last row / column (yuv420p needs even sizes)."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int], encoder: str) -> None:
        import av

        self._av = av
        self.container: Any = av.open(str(path), mode="w",
                                      container_options={"movflags": "+faststart"})
        try:
            options = _X264_OPTIONS if encoder == "libx264" else {}
            self.stream: Any = cast(Any, self.container.add_stream(
                encoder, rate=Fraction(fps).limit_denominator(1001000), options=options))
            self.pad = (size[0] % 2, size[1] % 2)
            self.stream.width = size[0] + self.pad[0]
            self.stream.height = size[1] + self.pad[1]
            self.stream.pix_fmt = "yuv420p"
        except BaseException:
            self.container.close()
            raise

    def write(self, bgr: np.ndarray) -> None:
        if self.pad != (0, 0):
            bgr = cv2.copyMakeBorder(bgr, 0, self.pad[1], 0, self.pad[0], cv2.BORDER_REPLICATE)
        frame = self._av.VideoFrame.from_ndarray(bgr, format="bgr24")
        for packet in self.stream.encode(frame):
            self.container.mux(packet)

    def close(self) -> None:
        """Flush the encoder (PyAV's ``container.close()`` alone drops the frames it still
        holds) and finish the file."""
        try:
            for packet in self.stream.encode(None):
                self.container.mux(packet)
        finally:
            self.container.close()


class VideoWriter:
    """Write BGR frames of one size to a video file.

    Args:
        path: output file; its folder is created. Its extension selects the container.
        fps: frame rate (frames per second, > 0).
        size: ``(width, height)`` of every frame in pixels.
        codecs: OpenCV fourccs to try in order (default :func:`default_codecs`); the first that
            opens is used (``fourcc``). Given, no H.264 is tried.
        lossless: choose lossless codecs (FFV1 / HFYU) by default.
        h264: write H.264 with PyAV (default: for :data:`H264_EXTENSIONS` when ``codecs`` is not
            given and not ``lossless``); falls back to the OpenCV codecs, with a warning, when
            PyAV has no H.264 encoder or cannot open the file.

    Attributes:
        codec: what the file is encoded with, e.g. ``"H.264, libx264"`` or ``"MPEG-4 Part 2,
            OpenCV mp4v"``.
        fourcc: ``"avc1"`` for H.264 written with PyAV, else the OpenCV fourcc.

    The file is complete once :meth:`close` ran (the sinks call it in ``finally``, so an
    interrupted run still leaves a playable video of the frames written).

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
        h264: bool | None = None,
    ) -> None:
        self._writer: cv2.VideoWriter | _H264Output | None = None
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
        self.codec = ""
        if h264 is None:
            h264 = codecs is None and not lossless and self.path.suffix.lower() in H264_EXTENSIONS
        if h264:
            self._writer = self._open_h264()
        if self._writer is None:
            self._open_opencv(tried)
        self.frames_written = 0

    def _open_h264(self) -> _H264Output | None:
        """The PyAV H.264 output, or None (logged) when it cannot be opened."""
        encoder = h264_encoder()
        if encoder is None:
            log.warning("no H.264 encoder (PyAV with libx264: pip install av); %s is written "
                        "with OpenCV's codecs, which browsers may not play", self.path)
            return None
        try:
            out = _H264Output(self.path, self.fps, self.size, encoder)
        except Exception as exc:  # any PyAV / FFmpeg error: use OpenCV
            log.warning("cannot write %s as H.264 with %s (%s); trying OpenCV's codecs",
                        self.path, encoder, exc)
            return None
        self.fourcc = "avc1"
        self.codec = f"H.264, {encoder}"
        return out

    def _open_opencv(self, tried: tuple[str, ...]) -> None:
        for code in tried:
            if len(code) != 4:
                raise ValueError(f"a fourcc has 4 characters, got {code!r}")
            writer = cv2.VideoWriter(
                str(self.path), cv2.CAP_FFMPEG, _fourcc(code), self.fps, self.size
            )
            if writer.isOpened():
                self._writer = writer
                self.fourcc = code
                self.codec = f"{_FOURCC_NAMES.get(code, code)}, OpenCV {code}"
                return
            writer.release()
        raise InputError(
            f"cannot open a video writer (tried codecs {', '.join(tried)}): check the folder "
            "is writable and the extension is a container this OpenCV build can write "
            "(.mp4, .avi, .mkv)",
            self.path,
        )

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
        """Finish the file: flush the encoder and write the index (idempotent)."""
        writer, self._writer = self._writer, None
        if isinstance(writer, _H264Output):
            writer.close()
        elif writer is not None:
            writer.release()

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
