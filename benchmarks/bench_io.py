"""Benchmark of raptor.io: writing and reading (with full validation) large CSV tables.

Usage: ``.venv/bin/python benchmarks/bench_io.py [--repeat N]``; prints a markdown table.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from _timing import best_time
from raptor.camera import Camera
from raptor.io import (
    BoxTable,
    FrameTable,
    PoseTable,
    load_sequence,
    read_boxes,
    read_poses,
    write_boxes,
    write_poses,
    write_sequence,
)
from raptor.objects import builtin_classes


def _tables(m: int, n_objects: int = 5, seed: int = 0) -> tuple[FrameTable, BoxTable, PoseTable]:
    rng = np.random.default_rng(seed)
    n_frames = m // n_objects
    frames = FrameTable.uniform(n_frames, 30.0, t0=1.7e9)
    frame = np.repeat(np.arange(n_frames), n_objects)
    oid = np.tile(np.arange(n_objects), n_frames)
    names = np.array(["quadrotor", "mug", "can", "bowl", "laptop"])[oid % 5]
    box = np.column_stack([
        rng.uniform(0, 640, m), rng.uniform(0, 480, m), rng.uniform(5, 200, m),
        rng.uniform(5, 200, m), rng.uniform(-np.pi, np.pi, m),
    ])
    boxes = BoxTable(frame, frames.timestamp[frame], oid, names, box, rng.uniform(0, 1, m))
    q = rng.normal(size=(m, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    status = rng.choice(np.array(["tracking", "predicted", "lost"]), size=m, p=[0.8, 0.15, 0.05])
    pos = rng.normal(size=(m, 3))
    std = np.abs(rng.normal(size=(m, 6))) * 0.01
    lost = status == "lost"
    pos[lost], q[lost], std[lost] = np.nan, np.nan, np.nan
    poses = PoseTable(frame, frames.timestamp[frame], oid, names, pos, q, status,
                      std[:, :3], std[:, 3:])
    return frames, boxes, poses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    classes = builtin_classes()
    camera = Camera(np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]]), np.zeros(5),
                    640, 480)
    print("| rows | write boxes.csv (ms) | read boxes.csv (ms) | write poses.csv (ms) "
          "| read poses.csv (ms) | load_sequence (ms) | boxes.csv size (MB) |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for m in (10_000, 100_000):
        frames, boxes, poses = _tables(m)
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            bpath, ppath = root / "b.csv", root / "poses.csv"
            t_wb = best_time(lambda: write_boxes(bpath, boxes), args.repeat)  # noqa: B023
            t_rb = best_time(
                lambda: read_boxes(bpath, frames=frames, classes=classes),  # noqa: B023
                args.repeat,
            )
            t_wp = best_time(lambda: write_poses(ppath, poses), args.repeat)  # noqa: B023
            t_rp = best_time(lambda: read_poses(ppath, frames=frames), args.repeat)  # noqa: B023
            gt = PoseTable(poses.frame, poses.timestamp, poses.object_id, poses.class_name,
                           np.nan_to_num(poses.position), np.where(
                               np.isnan(poses.quat_xyzw), [0.0, 0.0, 0.0, 1.0], poses.quat_xyzw))
            seq = root / "seq"
            write_sequence(seq, camera, {n: classes[n] for n in set(boxes.class_name.tolist())},
                           frames, boxes=boxes, gt=gt)
            t_load = best_time(lambda: load_sequence(seq), args.repeat)  # noqa: B023
            size = bpath.stat().st_size / 1e6
        print(f"| {m} | {t_wb * 1e3:.0f} | {t_rb * 1e3:.0f} | {t_wp * 1e3:.0f} | "
              f"{t_rp * 1e3:.0f} | {t_load * 1e3:.0f} | {size:.1f} |")


if __name__ == "__main__":
    main()
