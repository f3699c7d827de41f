"""Rendering speed: frames per second of the rendered simulator (render extra).

Run: ``.venv/bin/python benchmarks/bench_render.py [--frames N] [--width W --height H]``.
Prints a markdown table: per scenario, the time per frame of the renderer alone (colour pass,
segmentation passes, visibility, gain) and of the whole sequence writer (plus PNG encoding and
gt_boxes.csv), after one warm-up frame, best of ``--repeat`` runs.

``--realistic``: instead, the whole sequence writer (``render_sequence``, scene building
included) with the default options (PNG and JPEG) and with ``RenderConfig.realistic()``
(``raptor simulate --render --realistic``), per scenario, best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from raptor.sim import SimConfig, make_scenario
from raptor.sim.meshes import class_mesh
from raptor.sim.render import FrameRenderer, RenderConfig, _pose_matrix, render_sequence
from raptor.sim.scene import build_scene


def _renderer_only(scenario: object, frames: int, antialias: bool) -> float:
    sc = scenario
    static = build_scene(sc, seed=sc.seed)  # type: ignore[attr-defined]
    meshes = [class_mesh(sc.classes[o.class_name]) for o in sc.objects]  # type: ignore[attr-defined]
    T_wc = _pose_matrix(sc.p_world_cam, sc.q_world_cam)  # type: ignore[attr-defined]
    T_wo = np.stack([_pose_matrix(o.p_world_obj, o.q_world_obj)
                     for o in sc.objects], 1)  # type: ignore[attr-defined]
    with FrameRenderer(sc.camera, meshes, static,  # type: ignore[attr-defined]
                       antialias=antialias) as r:
        r.render(T_wc[0], T_wo[0])
        t0 = time.perf_counter()
        for f in range(frames):
            r.render(T_wc[f], T_wo[f], gain=static.gains[f])
        return (time.perf_counter() - t0) / frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--realistic", action="store_true",
                    help="compare the default options with the --realistic preset")
    args = ap.parse_args()
    if args.realistic:
        _compare_realistic(args)
        return
    rows = []
    for name, n_obj, aa in (("drone", 1, True), ("drone", 1, False), ("tabletop", 1, True),
                            ("tabletop", 3, True)):
        cfg = SimConfig(scenario=name, seed=1, frames=args.frames, width=args.width,
                        height=args.height, n_objects=n_obj)
        sc = make_scenario(cfg)
        best = min(_renderer_only(sc, args.frames, aa) for _ in range(args.repeat))
        writer = {}
        for fmt in ("png", "jpg"):
            with tempfile.TemporaryDirectory() as tmp:
                seq_best = float("inf")
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    render_sequence(sc, Path(tmp) / "seq",
                                    RenderConfig(antialias=aa, image_format=fmt))
                    seq_best = min(seq_best, (time.perf_counter() - t0) / args.frames)
            writer[fmt] = seq_best
        label = f"{name}, {n_obj} object(s), antialias {'on' if aa else 'off'}"
        rows.append((label, best, writer["png"], writer["jpg"]))
    print(f"| scene ({args.width}x{args.height}, {args.frames} frames) | renderer ms/frame "
          "| renderer frames/s | writer, png: ms/frame (frames/s) | writer, jpg: ms/frame "
          "(frames/s) |")
    print("|---|---|---|---|---|")
    for label, r, sp, sj in rows:
        print(f"| {label} | {1e3 * r:.1f} | {1 / r:.1f} | {1e3 * sp:.1f} ({1 / sp:.1f}) "
              f"| {1e3 * sj:.1f} ({1 / sj:.1f}) |")


def _compare_realistic(args: argparse.Namespace) -> None:
    configs = {"default, png": RenderConfig(), "default, jpg": RenderConfig(image_format="jpg"),
               "--realistic": RenderConfig.realistic()}
    print(f"| scene ({args.width}x{args.height}, {args.frames} frames) | "
          + " | ".join(f"{k}: ms/frame (frames/s)" for k in configs) + " |")
    print("|---|" + "---|" * len(configs))
    for name, n_obj in (("drone", 1), ("tabletop", 1), ("tabletop", 3)):
        sc = make_scenario(SimConfig(scenario=name, seed=1, frames=args.frames,
                                     width=args.width, height=args.height, n_objects=n_obj))
        cells = []
        for cfg in configs.values():
            best = float("inf")
            with tempfile.TemporaryDirectory() as tmp:
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    render_sequence(sc, Path(tmp) / "seq", cfg)
                    best = min(best, (time.perf_counter() - t0) / args.frames)
            cells.append(f"{1e3 * best:.1f} ({1 / best:.1f})")
        print(f"| {name}, {n_obj} object(s) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
