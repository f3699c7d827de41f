"""Benchmark of raptor.eval: evaluate() and write_report() on synthetic pose tables.

Usage: ``.venv/bin/python benchmarks/bench_eval.py [--repeat N]``; prints a markdown table.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from _timing import best_time
from raptor.camera import Camera
from raptor.eval import EvalConfig, evaluate, write_report
from raptor.io import FrameTable, PoseTable, Sequence
from raptor.objects import builtin_classes

CLASSES = ("quadrotor", "bottle", "bowl", "can", "laptop", "mug")


def _make(n_frames: int, n_objects: int, seed: int = 0) -> tuple[Sequence, PoseTable]:
    """A sequence with ground truth for ``n_objects`` objects over ``n_frames`` frames, and noisy
    estimates with 10 % of rows lost."""
    rng = np.random.default_rng(seed)
    frame = np.repeat(np.arange(n_frames), n_objects)
    object_id = np.tile(np.arange(n_objects), n_frames)
    m = frame.size
    class_name = np.array([CLASSES[i % len(CLASSES)] for i in range(n_objects)])[object_id]
    timestamp = frame / 30.0
    p_gt = rng.uniform([-1, -1, 1], [1, 1, 6], size=(m, 3))
    q_gt = rng.normal(size=(m, 4))
    q_gt /= np.linalg.norm(q_gt, axis=1, keepdims=True)
    p_est = p_gt + rng.normal(scale=0.05, size=(m, 3))
    q_est = q_gt + rng.normal(scale=0.03, size=(m, 4))
    q_est /= np.linalg.norm(q_est, axis=1, keepdims=True)
    lost = rng.random(m) < 0.1
    p_est[lost] = np.nan
    q_est[lost] = np.nan
    gt = PoseTable(frame, timestamp, object_id, class_name, p_gt, q_gt)
    status = np.where(lost, "lost", "tracking")
    poses = PoseTable(frame, timestamp, object_id, class_name, p_est, q_est, status)
    camera = Camera(
        np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), np.zeros(5), 640, 480
    )
    seq = Sequence(
        root=Path("."),
        camera=camera,
        classes=builtin_classes(),
        frames=FrameTable.from_timestamps(np.arange(n_frames) / 30.0),
        boxes=None,
        init=None,
        gt=gt,
        image_paths=None,
    )
    return seq, poses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:  # warm-up: matplotlib import, font cache
        seq, poses = _make(10, 1)
        write_report(evaluate(seq, poses), tmp)
    print("| gt rows | objects | evaluate (ms) | evaluate, nocs (ms) | write_report (ms) |")
    print("|---:|---:|---:|---:|---:|")
    for n_frames, n_objects in ((1000, 1), (1000, 10), (10000, 10)):
        seq, poses = _make(n_frames, n_objects)
        t_eval = best_time(lambda: evaluate(seq, poses), args.repeat)  # noqa: B023
        t_nocs = best_time(lambda: evaluate(seq, poses, EvalConfig(protocol="nocs")), args.repeat)  # noqa: B023
        report = evaluate(seq, poses)
        with tempfile.TemporaryDirectory() as tmp:
            t_write = best_time(lambda: write_report(report, tmp), 2)  # noqa: B023
        print(
            f"| {n_frames * n_objects} | {n_objects} | {t_eval * 1e3:.1f} | {t_nocs * 1e3:.1f} "
            f"| {t_write * 1e3:.0f} |"
        )


if __name__ == "__main__":
    main()
