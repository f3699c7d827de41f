"""Benchmark of raptor.camera: project / undistort_points against OpenCV.

Usage: ``.venv/bin/python benchmarks/bench_camera.py [--repeat N]``; prints a markdown table.

The shapes are those of the filter's measurement model (25 sigma points x 32 cylinder points) and a
larger batch (100 000 points). OpenCV's undistortPoints is run to convergence (the same accuracy).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import cv2
import numpy as np

from raptor.camera import Camera

DIST = np.array([-0.28, 0.09, 1e-3, -5e-4, -0.01])


def _best(fn: Callable[[], object], repeat: int) -> float:
    """Best wall time of ``fn`` in seconds over ``repeat`` timed loops of a few calls."""
    fn()
    best = float("inf")
    for _ in range(repeat):
        n = 0
        start = time.perf_counter()
        while True:
            fn()
            n += 1
            elapsed = time.perf_counter() - start
            if elapsed > 0.05:
                break
        best = min(best, elapsed / n)
    return best


def _measure(cam: Camera, pts: np.ndarray, repeat: int) -> tuple[float, float, float, float]:
    """(project ours, project OpenCV, undistort ours, undistort OpenCV) seconds per call."""
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    flat = pts.reshape(-1, 3)
    uv = cam.project(pts)
    uv_flat = uv.reshape(-1, 1, 2)
    zero = np.zeros(3)
    return (
        _best(lambda: cam.project(pts), repeat),
        _best(lambda: cv2.projectPoints(flat, zero, zero, cam.K, cam.dist), repeat),
        _best(lambda: cam.undistort_points(uv), repeat),
        _best(
            lambda: cv2.undistortPoints(uv_flat, cam.K, cam.dist, P=cam.K, criteria=criteria),
            repeat,
        ),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    cams = {
        "plumb_bob": Camera.from_intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480, DIST),
        "none": Camera.from_intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480),
    }
    print("| operation | points | distortion | raptor (µs) | OpenCV (µs) | OpenCV / raptor |")
    print("|---|---|---|---:|---:|---:|")
    for shape in ((25, 32), (100_000,)):
        n = int(np.prod(shape))
        z = rng.uniform(1.0, 9.0, n)
        pts = np.stack(
            [rng.uniform(-0.4, 0.4, n) * z, rng.uniform(-0.3, 0.3, n) * z, z], axis=-1
        ).reshape(*shape, 3)
        dims = " x ".join(str(s) for s in shape)
        for cam_name, cam in cams.items():
            p_ours, p_cv, u_ours, u_cv = _measure(cam, pts, args.repeat)
            for op, ours, ref in (("project", p_ours, p_cv), ("undistort_points", u_ours, u_cv)):
                print(
                    f"| {op} | {dims} | {cam_name} | {ours * 1e6:.1f} | {ref * 1e6:.1f} "
                    f"| {ref / ours:.2f} |"
                )


if __name__ == "__main__":
    main()
