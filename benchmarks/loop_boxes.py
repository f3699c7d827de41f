"""Where the whole loop's error comes from: the back-end (``track_boxes``) run on the same
rendered seeds with (a) the exact ground-truth boxes of the fully visible frames, (b) those
boxes plus the simulator's noise (1.5 px centre, 2 px sides, 1.5 deg), (c) the boxes the loop
measured (those that updated its filter), (d) those boxes on fully visible frames only, beside
(e) the loop itself. Medians over the seeds of the per-seed medians (translation m / rotation
deg).

    .venv/bin/python benchmarks/loop_boxes.py --scenario drone --detector oracle --seeds 0:10
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_loop

UPDATED = ("accepted", "initialised", "reinitialised", "near_edge", "softened", "centre_only")


def _table(seq: Any, frames: np.ndarray, oids: np.ndarray, classes: np.ndarray,
           boxes: np.ndarray) -> Any:
    from raptor.io import BoxTable

    idx = np.searchsorted(seq.frames.frame, frames)
    return BoxTable(frame=np.asarray(frames, np.int64), timestamp=seq.frames.timestamp[idx],
                    object_id=np.asarray(oids, np.int64), class_name=np.asarray(classes),
                    box=np.asarray(boxes, float), score=np.ones(len(frames)))


def run_seed(root: Path, scenario: str, detector: str, seed: int) -> dict[str, tuple[float, float]]:
    from raptor.eval import evaluate
    from raptor.io import read_gt_boxes
    from raptor.pipeline import track_boxes
    from raptor.pipeline.loop import ImageLoop
    from raptor.pipeline.sources import SequenceSource

    g = read_gt_boxes(root / "gt_boxes.csv")
    src = SequenceSource(root)
    seq = src.sequence
    cfg = bench_loop._config(root, scenario)
    bcfg = dataclasses.replace(cfg.backend, ego_poses=root / "camera_poses.txt")
    full = (g.visible >= 0.99) & np.all(np.isfinite(g.points_box), axis=1)
    rng = np.random.default_rng(seed)
    noise = rng.normal(size=(int(full.sum()), 5)) * np.array([1.5, 1.5, 2.0, 2.0,
                                                              np.radians(1.5)])
    det, _ = bench_loop._detector(root, detector)
    res = ImageLoop(seq.camera, seq.classes, cfg, det).run(src)
    lb = res.boxes
    used = np.isin(res.box_outcome, UPDATED)
    vis = {(int(f), int(o)): float(v) for f, o, v in zip(g.frame, g.object_id, g.visible,
                                                         strict=True)}
    used_full = used & np.array([vis.get((int(f), int(o)), 0.0) >= 0.99
                                 for f, o in zip(lb.frame, lb.object_id, strict=True)], bool)
    inputs = {
        "exact gt boxes": _table(seq, g.frame[full], g.object_id[full], g.class_name[full],
                                 g.points_box[full]),
        "gt boxes + sim noise": _table(seq, g.frame[full], g.object_id[full],
                                       g.class_name[full], g.points_box[full] + noise),
        "loop's boxes": _table(seq, lb.frame[used], lb.object_id[used], lb.class_name[used],
                               lb.box[used]),
        "loop's boxes, fully visible": _table(seq, lb.frame[used_full], lb.object_id[used_full],
                                              lb.class_name[used_full], lb.box[used_full]),
    }
    out: dict[str, tuple[float, float]] = {}
    for name, boxes in inputs.items():
        rep = evaluate(seq, track_boxes(seq, boxes, bcfg).poses).overall
        out[name] = (float(rep.translation_median_m or np.nan),
                     float(rep.rotation_median_deg or np.nan))
    rep = evaluate(seq, res.poses).overall
    out["the loop"] = (float(rep.translation_median_m or np.nan),
                       float(rep.rotation_median_deg or np.nan))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    bench_loop.add_tuning_args(ap)
    a = ap.parse_args()
    lo, hi = (int(x) for x in a.seeds.split(":"))
    per_seed = []
    for seed in range(lo, hi):
        root = bench_loop._render(a.cache, a.scenario, seed, a.frames)
        r = run_seed(root, a.scenario, a.detector, seed)
        per_seed.append(r)
        print(f"seed {seed}: " + "; ".join(f"{k} {t:.3f} m / {d:.2f} deg"
                                           for k, (t, d) in r.items()), flush=True)
    print("\n| back-end input | t median (m) | r median (deg) |\n|---|---|---|")
    for k in per_seed[0]:
        t = np.nanmedian([r[k][0] for r in per_seed])
        d = np.nanmedian([r[k][1] for r in per_seed])
        print(f"| {k} | {t:.3f} | {d:.2f} |")


if __name__ == "__main__":
    main()
