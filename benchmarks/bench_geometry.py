"""Benchmark: batched min_area_rect vs a Python loop of cv2.minAreaRect (the UKF's hot path).

Run: ``.venv/bin/python benchmarks/bench_geometry.py``. Prints a markdown table of median
wall-clock times per call over many repeats (time.perf_counter).
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import cv2
import numpy as np

from raptor import geometry as g


def _median_us(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up (and numba compilation)
    times = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)


def _cv2_loop(points32: np.ndarray) -> Callable[[], object]:
    def run() -> object:
        return [cv2.minAreaRect(p) for p in points32]

    return run


def _cv2_loop_to_array(points: np.ndarray) -> Callable[[], object]:
    """What a caller needs: float64 (N, n, 2) in, an (N, 5) array of boxes (radians) out."""

    def run() -> object:
        out = np.empty((points.shape[0], 5))
        for i in range(points.shape[0]):
            (cx, cy), (w, h), a = cv2.minAreaRect(points[i].astype(np.float32))
            out[i] = (cx, cy, w, h, np.deg2rad(a))
        return out

    return run


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows = []
    for n_pose, n_pts in ((25, 8), (25, 50)):
        pts = rng.normal(size=(n_pose, n_pts, 2)) * 60.0 + 320.0
        pts32 = np.ascontiguousarray(pts.astype(np.float32))
        t_loop = _median_us(_cv2_loop(pts32), args.repeats)
        t_loop_arr = _median_us(_cv2_loop_to_array(pts), args.repeats)
        t_numba = _median_us(lambda p=pts: g.min_area_rect(p, backend="numba"), args.repeats)
        t_numpy = _median_us(
            lambda p=pts: g.min_area_rect(p, backend="numpy"), max(args.repeats // 20, 50)
        )
        rows.append((n_pose, n_pts, t_loop, t_loop_arr, t_numba, t_numpy))
    print(f"min_area_rect, median of {args.repeats} calls ({platform.python_version()})\n")
    print(
        "| N poses | n points | cv2 loop (us) | cv2 loop -> (N,5) array (us) "
        "| raptor numba (us) | speed-up vs cv2 loop | raptor numpy backend (us) |"
    )
    print("|---|---|---|---|---|---|---|")
    for n_pose, n_pts, t_loop, t_arr, t_nb, t_np in rows:
        print(
            f"| {n_pose} | {n_pts} | {t_loop:.1f} | {t_arr:.1f} | {t_nb:.1f} "
            f"| {t_loop / t_nb:.1f}x ({t_arr / t_nb:.1f}x vs array loop) | {t_np:.1f} |"
        )


if __name__ == "__main__":
    main()
