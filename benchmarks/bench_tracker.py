"""Front-end tracker benchmark: accuracy on rendered sequences and speed at 640x480, one core.

Usage::

    .venv/bin/python benchmarks/bench_tracker.py --data DIR [--trackers flow,csrt,...]

DIR holds rendered sequences named ``<scenario>_<seed>`` (written by
``raptor simulate --scenario S --render --seed N --frames F --out DIR/S_N``; the script renders
missing ones for ``--seeds``). Each tracker starts from init.csv's projected box with the 5 %
NOCS noise (seed 0) and its boxes are scored by :func:`raptor.eval_boxes.evaluate_boxes` against
gt_boxes' silhouette min-area box on frames with visible >= 0.5. Speed: tracker updates only
(image decoding excluded), ``cv2.setNumThreads(1)``. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from raptor.eval_boxes import BoxEvalConfig, evaluate_boxes
from raptor.frontend.track.measure import MeasureConfig, measure_sequence
from raptor.io import BoxTable, Sequence, load_sequence


def _ensure(data: Path, scenario: str, seed: int, frames: int) -> Path:
    out = data / f"{scenario}_{seed}"
    if not (out / "gt_boxes.csv").is_file():
        from raptor.sim import SimConfig
        from raptor.sim.render import write_rendered_sequence

        write_rendered_sequence(SimConfig(scenario=scenario, seed=seed, frames=frames), out)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--seeds", default="2000-2009")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--trackers", default="flow,csrt,kcf,mil,medianflow,mosse")
    ap.add_argument("--init", choices=("init", "first-visible"), default="init",
                    help="first box from init.csv's pose (default), or from gt.csv's pose at the "
                    "first frame where the object is at least 90 %% visible (same 5 %% noise)")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    lo, _, hi = args.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    seqs = [_ensure(args.data, sc, s, args.frames) for sc in ("drone", "tabletop") for s in seeds]
    loaded = [load_sequence(p) for p in seqs]
    if args.init == "first-visible":
        loaded = [_first_visible(q) for q in loaded]
    print("| tracker | scenario | sequences | scored frames | coverage | median IoU | mean IoU "
          "| IoU > 0.5 | median IoU (missing = 0) | centre err px (median) | angle err deg "
          "(median) | frames to drop after exit (median) | updates/s |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in args.trackers.split(","):
        per: dict[str, list[tuple[BoxTable, Sequence]]] = {"drone": [], "tabletop": []}
        n_upd, secs = 0, 0.0
        for p, seq in zip(seqs, loaded, strict=True):
            t0 = time.perf_counter()
            r = measure_sequence(seq, MeasureConfig(tracker=name, seed=0))
            _ = time.perf_counter() - t0
            n_upd += len(r.all_boxes)
            secs += r.seconds
            per[p.name.split("_")[0]].append((r.boxes, seq))
        for sc in ("drone", "tabletop", "all"):
            items = per["drone"] + per["tabletop"] if sc == "all" else per[sc]
            ious: list[np.ndarray] = []
            ctr: list[float] = []
            ang: list[float] = []
            drops: list[int] = []
            ious_m: list[float] = []
            cov_n, vis_n = 0, 0
            for boxes, seq in items:
                assert seq.gt_boxes is not None
                rep = evaluate_boxes(boxes, seq.gt_boxes, seq.n_frames,
                                     BoxEvalConfig(min_visible=0.5))
                m = rep.overall
                from raptor.eval_boxes import rotated_iou  # noqa: F401
                ious.append(np.array([m.iou_median]))
                vis_n += m.frames
                cov_n += round(m.coverage * m.frames) if m.frames else 0
                ctr.append(m.centre_px_median)
                ang.append(m.angle_deg_median)
                drops.extend(d for d in m.frames_to_drop if d is not None)
                ious_m.append(m.iou_with_missing_median)
            # pooled per-frame statistics
            pooled = _pooled(items)
            print(f"| {name} | {sc} | {len(items)} | {vis_n} | {cov_n / max(vis_n, 1):.2f} "
                  f"| {np.median(pooled[0]):.3f} | {np.mean(pooled[0]):.3f} "
                  f"| {np.mean(pooled[0] > 0.5):.2f} | {np.median(pooled[1]):.3f} "
                  f"| {np.median(pooled[2]):.2f} | {np.median(pooled[3]):.2f} "
                  f"| {np.median(drops) if drops else float('nan'):.1f} "
                  f"| {n_upd / secs:.0f} |")


def _first_visible(seq: Sequence) -> Sequence:
    """``seq`` with init.csv replaced by gt.csv's pose at the first frame where the (first)
    object is at least 90 % visible in gt_boxes.csv (rendered sequences may start with the object
    hidden, where no tracker can learn its appearance)."""
    g = seq.gt_boxes
    if g is None or seq.gt is None or seq.init is None:
        return seq
    oid = int(seq.init.object_id[0])
    vis = g.frame[(g.object_id == oid) & (g.visible >= 0.9)]
    if vis.size == 0:
        return seq
    f0 = int(vis.min())
    sel = np.nonzero((seq.gt.frame == f0) & (seq.gt.object_id == oid))[0]
    return replace(seq, init=seq.gt.take(sel)) if sel.size else seq


def _pooled(items: list[tuple[BoxTable, Sequence]]) -> tuple[np.ndarray, ...]:
    """Per-frame IoU (frames with a box), IoU with missing = 0, centre and angle errors."""
    from raptor.eval_boxes import rotated_iou
    from raptor.geometry import box_residual

    iou_all, iou_m, ctr, ang = [], [], [], []
    for boxes, seq in items:
        g = seq.gt_boxes
        assert g is not None
        g = g.take(g.visible >= 0.5)
        bm = {(int(f), int(o)): i for i, (f, o) in enumerate(zip(boxes.frame, boxes.object_id,
                                                                strict=True))}
        for j in range(len(g)):
            i = bm.get((int(g.frame[j]), int(g.object_id[j])))
            if i is None:
                iou_m.append(0.0)
                continue
            v = float(rotated_iou(boxes.box[i], g.box[j]))
            r = box_residual(boxes.box[i], g.box[j])
            iou_all.append(v)
            iou_m.append(v)
            ctr.append(float(np.hypot(r[0], r[1])))
            ang.append(float(np.degrees(abs(r[4]))))
    return (np.array(iou_all), np.array(iou_m), np.array(ctr), np.array(ang))


if __name__ == "__main__":
    main()
