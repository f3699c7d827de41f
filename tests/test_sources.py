"""Frame sources: sequence, folder, video, camera; dispatch; robustness (corrupt frames, size
mismatch); identical frames across lossless inputs."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from raptor.camera import Camera, save_camera
from raptor.errors import InputError
from raptor.io import FrameTable, write_sequence
from raptor.objects import builtin_classes
from raptor.pipeline.sources import (
    CameraSource,
    FolderSource,
    Frame,
    FrameSource,
    SequenceSource,
    VideoSource,
    decode_image,
    open_source,
    read_image,
    to_bgr8,
)
from raptor.pipeline.video import LOSSLESS_CODECS, VideoWriter, write_video

W, H, N, FPS = 64, 48, 6, 10.0
CAMERA = Camera.from_intrinsics(60.0, 61.0, 31.5, 23.5, W, H, dist=[0.05, -0.01, 0.0, 0.0, 0.0])


def _images(n: int = N, seed: int = 0) -> list[np.ndarray]:
    """Random textured images with a moving bright square (so neighbouring frames differ)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        img[10:20, 5 + 4 * i : 15 + 4 * i] = 255
        out.append(img)
    return out


def _write_sequence(root: Path, images: list[np.ndarray], ext: str = ".png") -> Path:
    write_sequence(root, CAMERA, {"quadrotor": builtin_classes()["quadrotor"]},
                   FrameTable.uniform(len(images), FPS, t0=0.0))
    (root / "images").mkdir()
    for i, img in enumerate(images):
        assert cv2.imwrite(str(root / "images" / f"{i:06d}{ext}"), img)
    return root


def _write_folder(d: Path, images: list[np.ndarray], names: list[str] | None = None) -> Path:
    d.mkdir(parents=True)
    for i, img in enumerate(images):
        name = names[i] if names else f"frame_{i:04d}.png"
        assert cv2.imwrite(str(d / name), img)
    save_camera(CAMERA, d / "camera.yaml")
    return d


def _truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def _collect(src: FrameSource) -> list[Frame]:
    return list(src)


# ------------------------------------------------------------------ identical frames


def test_sequence_folder_and_lossless_video_give_identical_frames(tmp_path: Path) -> None:
    images = _images()
    seq = _write_sequence(tmp_path / "seq", images)
    folder = _write_folder(tmp_path / "folder", images)
    video = tmp_path / "clip.mkv"
    assert write_video(video, images, FPS) == "FFV1"
    cam_yaml = folder / "camera.yaml"

    sources: dict[str, FrameSource] = {
        "sequence": SequenceSource(seq),
        "folder": FolderSource(folder, cam_yaml, fps=FPS),
        "video": VideoSource(video, cam_yaml),
        "pattern": VideoSource(seq / "images" / "%06d.png", cam_yaml, fps=FPS),
    }
    for name, src in sources.items():
        assert isinstance(src, FrameSource), name
        assert src.camera == CAMERA, name
        frames = _collect(src)
        assert [f.index for f in frames] == list(range(N)), name
        np.testing.assert_allclose([f.timestamp for f in frames], np.arange(N) / FPS,
                                   atol=1e-6, err_msg=name)
        for f, img in zip(frames, images, strict=True):
            assert f.image.dtype == np.uint8 and f.image.shape == (H, W, 3)
            assert np.array_equal(f.image, img), f"{name}: frame {f.index} differs"
        assert src.skipped == []


def test_lossless_codecs_round_trip_exactly(tmp_path: Path) -> None:
    images = _images(3)
    for code, ext in LOSSLESS_CODECS:
        p = tmp_path / f"v_{code}{ext}"
        write_video(p, images, FPS, codecs=(code,))
        cap = cv2.VideoCapture(str(p))
        got = []
        while True:
            ok, img = cap.read()
            if not ok:
                break
            got.append(img)
        cap.release()
        assert len(got) == 3 and all(np.array_equal(a, b) for a, b in zip(got, images,
                                                                            strict=True)), code


def test_sources_can_be_iterated_twice_and_report_length(tmp_path: Path) -> None:
    images = _images(3)
    video = tmp_path / "c.mkv"
    write_video(video, images, FPS)
    seq = _write_sequence(tmp_path / "s", images)
    save_camera(CAMERA, tmp_path / "camera.yaml")
    for src in (SequenceSource(seq), VideoSource(video, tmp_path / "camera.yaml")):
        assert src.length == 3 and len(src) == 3
        a = [f.image for f in src]
        b = [f.image for f in src]
        assert len(a) == 3 and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_video_fps_override_sets_timestamps(tmp_path: Path) -> None:
    video = tmp_path / "c.mkv"
    write_video(video, _images(4), 25.0)
    save_camera(CAMERA, tmp_path / "camera.yaml")
    default = [f.timestamp for f in VideoSource(video, tmp_path / "camera.yaml")]
    np.testing.assert_allclose(default, np.arange(4) / 25.0, atol=1e-6)
    forced = [f.timestamp for f in VideoSource(video, tmp_path / "camera.yaml", fps=5.0)]
    np.testing.assert_allclose(forced, np.arange(4) / 5.0)


# ------------------------------------------------------------------ folder specifics


def test_folder_natural_order_and_timestamps_file(tmp_path: Path) -> None:
    images = _images(3)
    d = _write_folder(tmp_path / "f", images, names=["img9.png", "img10.png", "img100.png"])
    (tmp_path / "ts.txt").write_text("# seconds\n1.5\n1.75\n2.5\n")
    src = FolderSource(d, timestamps=tmp_path / "ts.txt")  # camera.yaml found in the folder
    frames = list(src)
    assert [f.timestamp for f in frames] == [1.5, 1.75, 2.5]
    for f, img in zip(frames, images, strict=True):
        assert np.array_equal(f.image, img)
    (tmp_path / "frames.csv").write_text("frame,timestamp\n0,0.0\n1,0.5\n2,0.9\n")
    assert [f.timestamp for f in FolderSource(d, timestamps=tmp_path / "frames.csv")] == [
        0.0, 0.5, 0.9]


def test_folder_default_rate_and_camera_in_parent(tmp_path: Path) -> None:
    d = tmp_path / "imgs"
    d.mkdir()
    for i, img in enumerate(_images(2)):
        cv2.imwrite(str(d / f"{i}.png"), img)
    save_camera(CAMERA, tmp_path / "camera.yaml")
    src = FolderSource(d)
    assert [f.timestamp for f in src] == [0.0, pytest.approx(1 / 30.0)]


def test_folder_errors(tmp_path: Path) -> None:
    d = _write_folder(tmp_path / "f", _images(2))
    (tmp_path / "ts.txt").write_text("0.0\n")
    with pytest.raises(InputError, match="1 timestamps for 2 images") as e:
        FolderSource(d, timestamps=tmp_path / "ts.txt")
    assert e.value.path == tmp_path / "ts.txt"
    (tmp_path / "ts.txt").write_text("0.0\n0.0\n")
    with pytest.raises(InputError, match="strictly increase") as e:
        FolderSource(d, timestamps=tmp_path / "ts.txt")
    assert e.value.line == 2
    empty = tmp_path / "empty"
    empty.mkdir()
    save_camera(CAMERA, empty / "camera.yaml")
    with pytest.raises(InputError, match="no images"):
        FolderSource(empty)
    nocam = tmp_path / "a" / "b"
    nocam.mkdir(parents=True)
    cv2.imwrite(str(nocam / "0.png"), _images(1)[0])
    with pytest.raises(InputError, match=r"no camera\.yaml"):
        FolderSource(nocam)


# ------------------------------------------------------------------ robustness


def test_corrupt_frames_are_skipped_with_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    images = _images()
    seq = _write_sequence(tmp_path / "seq", images)
    _truncate(seq / "images" / "000002.png")
    folder = _write_folder(tmp_path / "folder", images)
    (folder / "frame_0004.png").write_bytes(b"not an image at all")
    for src, bad in ((SequenceSource(seq), 2), (FolderSource(folder, fps=FPS), 4)):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="raptor.pipeline.sources"):
            frames = list(src)
        assert [f.index for f in frames] == [i for i in range(N) if i != bad]
        for f in frames:
            assert np.array_equal(f.image, images[f.index])
            assert f.timestamp == pytest.approx(f.index / FPS)
        assert [s.index for s in src.skipped] == [bad]
        warned = [r for r in caplog.records if r.levelno == logging.WARNING]
        assert len(warned) == 1 and f"skipping frame {bad}" in warned[0].getMessage()


def test_truncated_jpeg_is_detected(tmp_path: Path) -> None:
    img = _images(1)[0]
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    data = buf.tobytes()
    good, reason = decode_image(data)
    assert good is not None and reason == ""
    for cut in (len(data) - 2, len(data) // 2, 10):
        bad, reason = decode_image(data[:cut])
        assert bad is None and reason
    p = tmp_path / "x.png"
    p.write_bytes(b"")
    assert read_image(p)[0] is None
    assert read_image(tmp_path / "missing.png")[0] is None


def test_camera_size_mismatch_raises_naming_camera_yaml(tmp_path: Path) -> None:
    images = _images(2)
    seq = _write_sequence(tmp_path / "seq", images)
    big = Camera.from_intrinsics(500.0, 500.0, 319.5, 239.5, 640, 480)
    save_camera(big, seq / "camera.yaml")
    with pytest.raises(InputError) as e:
        list(SequenceSource(seq))
    msg = str(e.value)
    assert e.value.path == seq / "camera.yaml"
    assert "camera.yaml" in msg and "640x480" in msg and f"{W}x{H}" in msg
    assert "expected" in msg and "actual" in msg

    video = tmp_path / "v.mkv"
    write_video(video, images, FPS)
    with pytest.raises(InputError, match=f"640x480.*{W}x{H}") as e:
        next(iter(VideoSource(video, seq / "camera.yaml")))
    assert e.value.path == seq / "camera.yaml"

    folder = _write_folder(tmp_path / "f", images)
    with pytest.raises(InputError, match="640x480"):
        next(iter(FolderSource(folder, seq / "camera.yaml")))


# ------------------------------------------------------------------ dispatch


def test_open_source_picks_the_kind(tmp_path: Path) -> None:
    images = _images(2)
    seq = _write_sequence(tmp_path / "seq", images)
    folder = _write_folder(tmp_path / "folder", images)
    video = tmp_path / "v.avi"
    write_video(video, images, FPS, codecs=("HFYU",))
    cam = folder / "camera.yaml"
    assert isinstance(open_source(seq), SequenceSource)
    assert isinstance(open_source(str(folder)), FolderSource)
    assert isinstance(open_source(video, camera_yaml=cam), VideoSource)
    assert isinstance(open_source(str(seq / "images" / "%06d.png"), camera_yaml=cam),
                      VideoSource)
    with pytest.raises(InputError, match="cannot open camera 97"):
        open_source("97", camera_yaml=cam)
    with pytest.raises(InputError, match="not found"):
        open_source(tmp_path / "nothing.mp4", camera_yaml=cam)
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(InputError, match="cannot tell what kind"):
        open_source(tmp_path / "notes.txt")
    with pytest.raises(InputError, match="camera calibration"):
        open_source(video)
    bad_video = tmp_path / "bad.mp4"
    bad_video.write_bytes(b"\x00" * 100)
    with pytest.raises(InputError, match="cannot open the video"):
        VideoSource(bad_video, cam)


def test_sequence_without_images_is_an_error(tmp_path: Path) -> None:
    seq = _write_sequence(tmp_path / "seq", _images(2))
    shutil.rmtree(seq / "images")
    with pytest.raises(InputError, match="images"):
        SequenceSource(seq)


def test_camera_source_cannot_open_gives_clear_error(tmp_path: Path) -> None:
    save_camera(CAMERA, tmp_path / "camera.yaml")
    with pytest.raises(InputError, match="cannot open camera 98"):
        CameraSource(98, tmp_path / "camera.yaml")
    with pytest.raises(InputError, match="camera calibration"):
        CameraSource(98, None)


def test_to_bgr8_conversions() -> None:
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    out = to_bgr8(grey)
    assert out.shape == (3, 4, 3) and np.array_equal(out[:, :, 1], grey)
    bgra = np.dstack([np.full((3, 4), v, np.uint8) for v in (1, 2, 3, 4)])
    assert np.array_equal(to_bgr8(bgra)[0, 0], [1, 2, 3])
    g16 = np.full((2, 2), 0x1234, np.uint16)
    assert np.all(to_bgr8(g16) == 0x12)
    assert np.all(to_bgr8(np.full((2, 2, 3), 0.5)) == 128)
    with pytest.raises(ValueError):
        to_bgr8(np.zeros((2, 2, 2), np.uint8))


def test_video_writer_checks_frames(tmp_path: Path) -> None:
    with VideoWriter(tmp_path / "a.mkv", FPS, (W, H), lossless=True) as w:
        with pytest.raises(ValueError, match="is 32x48"):
            w.write(np.zeros((H, 32, 3), np.uint8))
        w.write(np.zeros((H, W), np.uint8))  # grey is converted
        assert w.frames_written == 1
    with pytest.raises(InputError, match="cannot"):
        (tmp_path / "file").write_text("x")
        VideoWriter(tmp_path / "file" / "a.mp4", FPS, (W, H))
