"""Frame-source read rates and overlay cost at 640x480.

Writes the same synthetic frames (a smooth textured background with a moving box, so PNG/JPEG
sizes are realistic rather than noise) as a sequence directory (PNG and JPEG), an FFV1 .mkv, an
mp4v .mp4, ROS 1 bags (raw Image, PNG CompressedImage) and a ROS 2 bag (raw), then times iterating
each through its source; also draw_overlay per frame and OverlayVideoWriter per frame.

    .venv/bin/python benchmarks/bench_sources.py [--frames 120]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from raptor.camera import Camera, save_camera
from raptor.geometry import quat_from_rotvec
from raptor.io import FrameTable, write_sequence
from raptor.objects import builtin_classes
from raptor.pipeline.overlay import OverlayItem, OverlayVideoWriter, draw_overlay
from raptor.pipeline.rosbag import BagSource, write_image_bag
from raptor.pipeline.sources import Frame, FrameSource, SequenceSource, VideoSource
from raptor.pipeline.video import write_video

W, H, FPS = 640, 480, 30.0
CAMERA = Camera.from_intrinsics(500.0, 500.0, 319.5, 239.5, W, H)


def _frames(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    base = cv2.GaussianBlur(rng.integers(0, 256, (H, W, 3), dtype=np.uint8), (0, 0), 4)
    out = []
    for i in range(n):
        img = base.copy()
        x = 40 + (4 * i) % (W - 120)
        cv2.rectangle(img, (x, 200), (x + 80, 260), (40, 40, 220), -1)
        out.append(img)
    return out


def _time(src: FrameSource) -> tuple[float, int]:
    t0 = time.perf_counter()
    n = sum(1 for _ in src)
    return time.perf_counter() - t0, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=120)
    args = ap.parse_args()
    images = _frames(args.frames)
    rows: list[tuple[str, float, int]] = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cam_yaml = d / "camera.yaml"
        save_camera(CAMERA, cam_yaml)
        frames = [Frame(i, 1.0 + i / FPS, img) for i, img in enumerate(images)]
        makers: list[tuple[str, Callable[[], FrameSource]]] = []
        for ext in (".png", ".jpg"):
            root = d / f"seq{ext[1:]}"
            write_sequence(root, CAMERA, {"quadrotor": builtin_classes()["quadrotor"]},
                           FrameTable.uniform(len(images), FPS))
            (root / "images").mkdir()
            for i, img in enumerate(images):
                cv2.imwrite(str(root / "images" / f"{i:06d}{ext}"), img)
            makers.append((f"sequence ({ext[1:]})", lambda r=root: SequenceSource(r)))
        write_video(d / "v.mkv", images, FPS)
        makers.append(("video FFV1 .mkv", lambda: VideoSource(d / "v.mkv", cam_yaml)))
        mp4 = write_video(d / "v.mp4", images, FPS, lossless=False)  # H.264 (avc1) with PyAV
        makers.append((f"video {'H.264' if mp4 == 'avc1' else mp4} .mp4",
                       lambda: VideoSource(d / "v.mp4", cam_yaml)))
        write_image_bag(d / "raw.bag", frames, CAMERA)
        makers.append(("ROS 1 bag, Image bgr8", lambda: BagSource(d / "raw.bag")))
        write_image_bag(d / "png.bag", frames, CAMERA, compressed=True)
        makers.append(("ROS 1 bag, CompressedImage png", lambda: BagSource(d / "png.bag")))
        write_image_bag(d / "raw2", frames, CAMERA, version=2)
        makers.append(("ROS 2 bag (sqlite3), Image bgr8", lambda: BagSource(d / "raw2")))
        for name, make in makers:
            dt, n = _time(make())
            rows.append((name, dt, n))

        quad = builtin_classes()["quadrotor"]
        items = [OverlayItem.for_class(
            quad, 0, p_cam_obj=np.array([0.1, 0.0, 3.0]),
            q_cam_obj=quat_from_rotvec(np.array([0.1, 0.2, 0.3])),
            box=np.array([330.0, 240.0, 80.0, 40.0, 0.1]), position_cov=np.eye(3) * 1e-3,
            predicted_box=np.array([332.0, 241.0, 78.0, 41.0, 0.1]),
            box_cov=np.diag([9.0, 9.0, 4.0, 4.0, 0.01]))]
        t0 = time.perf_counter()
        drawn = [draw_overlay(img, CAMERA, items, text=f"frame {i}") for i, img in
                 enumerate(images)]
        rows.append(("draw_overlay (1 object)", time.perf_counter() - t0, len(images)))
        t0 = time.perf_counter()
        with OverlayVideoWriter(d / "overlay.mp4", FPS, (W, H)) as w:
            for img in drawn:
                w.write(img)
        rows.append((f"OverlayVideoWriter.write ({w.codec})", time.perf_counter() - t0,
                     len(images)))

    print(f"Frame sources and overlay, {W}x{H}, {args.frames} frames\n")
    print("| stage | frames | ms/frame | frames/s |")
    print("|---|---:|---:|---:|")
    for name, dt, n in rows:
        print(f"| {name} | {n} | {1e3 * dt / n:.2f} | {n / dt:.0f} |")


if __name__ == "__main__":
    main()
