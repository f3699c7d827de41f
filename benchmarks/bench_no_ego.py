"""Back-end without camera poses (issue 18): the per-sequence medians, exact boxes, a robust start.

Three measurements on simulated box sequences (``raptor.sim`` defaults unless said), each run
with ``BackendConfig()`` (no camera poses, started from init.csv):

* ``medians``: the median over sequences of each sequence's median error (how issue 18 reports
  its held-out figures), per scenario and per tabletop class, and the mean of the seeds' ANEES;
* ``exact``: noise-free boxes and an exact init.csv: each sequence's median rotation error
  against holding the first frame's rotation (camera frame) for the whole sequence;
* ``start``: for each of the first 15 frames, the box removed, its angle set to 1e12 rad, or
  its centre moved 200 px: how far each moves the sequence's median rotation error.

Usage::

    .venv/bin/python benchmarks/bench_no_ego.py medians [--first-seed 0] [--seeds 60]
    .venv/bin/python benchmarks/bench_no_ego.py exact [--first-seed 60] [--seeds 24]
    .venv/bin/python benchmarks/bench_no_ego.py start [--first-seed 0] [--seeds 12] [--frames 120]

Tabletop seeds cycle over the six tabletop classes (``seed % 6``), as in the back-end accuracy
benchmark. Sequences are simulated into a temporary folder.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np

from raptor.eval import EvalConfig, evaluate, rotation_errors_deg
from raptor.io import BoxTable, Sequence, load_sequence
from raptor.pipeline import BackendConfig, track_boxes
from raptor.sim import TABLETOP_CLASSES, BoxNoise, SimConfig, write_simulated_sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_backend_accuracy import pose_nees

EVAL = {"drone": EvalConfig(symmetric_classes={"quadrotor": "z"}), "tabletop": EvalConfig()}


def simulate(tmp: Path, scenario: str, seed: int, frames: int | None = None,
             exact: bool = False) -> Sequence:
    """One simulated sequence (exact boxes and init.csv with ``exact``)."""
    cls = TABLETOP_CLASSES[seed % len(TABLETOP_CLASSES)] if scenario == "tabletop" else None
    cfg = SimConfig(scenario=scenario, seed=seed, frames=frames, class_name=cls)
    if exact:
        cfg = replace(cfg, noise=BoxNoise.none(), init_noise_m=0.0)
    out = tmp / f"{scenario}_{seed}_{frames}_{exact}"
    write_simulated_sequence(cfg, out)
    return load_sequence(out)


def median_errors(seq: Sequence, scenario: str, boxes: BoxTable | None = None,
                  config: BackendConfig | None = None) -> tuple[float, float, float]:
    """``(translation m, rotation deg, ANEES)`` of one run: medians over its frames."""
    res = track_boxes(seq, boxes=boxes, config=config or BackendConfig(use_init=True))
    e = evaluate(seq, res.poses, EVAL[scenario]).errors
    nees, dof = pose_nees(seq, res)
    anees = float(np.mean(nees / dof)) if nees.size else float("nan")
    return float(np.nanmedian(e.translation_m)), float(np.nanmedian(e.rotation_deg)), anees


def hold_first_rotation(seq: Sequence) -> float:
    """Median rotation error of holding init.csv's rotation (camera frame) in every frame."""
    assert seq.gt is not None and seq.init is not None
    q0 = np.broadcast_to(seq.init.quat_xyzw[0], seq.gt.quat_xyzw.shape)
    axis = seq.classes[str(seq.gt.class_name[0])].symmetry_axis
    return float(np.median(rotation_errors_deg(seq.gt.quat_xyzw, q0, axis)))


def run_medians(tmp: Path, seeds: range) -> None:
    for scenario, n in (("tabletop", len(seeds)), ("drone", max(1, len(seeds) // 2))):
        t, r, a, per_class = [], [], [], {}
        for seed in seeds[:n]:
            seq = simulate(tmp, scenario, seed)
            mt, mr, anees = median_errors(seq, scenario)
            t.append(mt), r.append(mr), a.append(anees)
            per_class.setdefault(str(seq.boxes.class_name[0]), []).append(mr)  # type: ignore[union-attr]
        classes = ", ".join(f"{c} {np.median(v):.1f}" for c, v in sorted(per_class.items()))
        print(f"{scenario} seeds {seeds[0]}-{seeds[0] + n - 1}: translation {np.median(t):.3f} m, "
              f"rotation {np.median(r):.2f} deg (medians of sequence medians), mean ANEES "
              f"{np.nanmean(a):.2f}; per class: {classes}")


def run_exact(tmp: Path, seeds: range) -> None:
    for scenario, n in (("tabletop", len(seeds)), ("drone", max(1, len(seeds) // 2))):
        rows = []
        for seed in seeds[:n]:
            seq = simulate(tmp, scenario, seed, exact=True)
            _, mr, _ = median_errors(seq, scenario)
            rows.append((seed, str(seq.boxes.class_name[0]), mr, hold_first_rotation(seq)))  # type: ignore[union-attr]
        worse = [f"{s} {c} {r:.1f} > {h:.1f}" for s, c, r, h in rows if r > h]
        print(f"{scenario}, exact boxes, seeds {seeds[0]}-{seeds[0] + n - 1}: rotation median "
              f"{np.median([x[2] for x in rows]):.2f} deg, holding the first rotation "
              f"{np.median([x[3] for x in rows]):.2f} deg; worse than holding: {len(worse)} "
              f"({'; '.join(worse) or 'none'})")


def perturbed(boxes: BoxTable, first: int = 15) -> Iterator[tuple[str, BoxTable]]:
    """Box tables with one of the first ``first`` frames' boxes removed or made wild."""
    for k in range(first):
        idx = np.flatnonzero(boxes.frame == k)
        if idx.size == 0:
            continue
        i = int(idx[0])
        yield "removed", boxes.take(np.flatnonzero(np.arange(len(boxes.frame)) != i))
        for kind, col, value in (("angle 1e12", 4, None), ("centre +200 px", 0, 200.0)):
            b = boxes.box.copy()
            b[i, col] = 1e12 if value is None else b[i, col] + value
            yield kind, replace(boxes, box=b)


def run_start(tmp: Path, seeds: range, frames: int) -> None:
    moved = 0
    for seed in seeds:
        seq = simulate(tmp, "tabletop", seed, frames=frames)
        assert seq.boxes is not None
        _, base, _ = median_errors(seq, "tabletop")
        worst: dict[str, float] = {}
        for kind, boxes in perturbed(seq.boxes):
            _, r, _ = median_errors(seq, "tabletop", boxes)
            worst[kind] = max(worst.get(kind, 0.0), abs(r - base))
        moved += max(worst.values()) > 2.0
        print(f"tabletop {seed} {seq.boxes.class_name[0]}: median {base:.1f} deg; largest change "
              + ", ".join(f"{k} {v:.2f}" for k, v in worst.items()))
    print(f"sequences moved by more than 2 deg: {moved} of {len(seeds)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("medians", "exact", "start"))
    ap.add_argument("--first-seed", type=int, default=None)
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--frames", type=int, default=120, help="frames per sequence (start)")
    args = ap.parse_args()
    first = {"medians": 0, "exact": 60, "start": 0}[args.what] if args.first_seed is None \
        else args.first_seed
    n = {"medians": 60, "exact": 24, "start": 12}[args.what] if args.seeds is None else args.seeds
    seeds = range(first, first + n)
    with tempfile.TemporaryDirectory() as tmp:
        if args.what == "medians":
            run_medians(Path(tmp), seeds)
        elif args.what == "exact":
            run_exact(Path(tmp), seeds)
        else:
            run_start(Path(tmp), seeds, args.frames)


if __name__ == "__main__":
    main()
