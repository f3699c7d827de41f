"""Benchmark of the box-measurement simulator (raptor.sim).

Times, per scenario, building the ground truth (``make_scenario``), simulating the boxes
(``simulate_boxes``) and writing the whole sequence directory (``write_simulated_sequence``), best
of ``--repeat`` runs after a warm-up (numba compilation of ``min_area_rect``). Also reports the
share of object-frames with a box and the range covered, over ``--seeds`` seeds.

Usage: ``.venv/bin/python benchmarks/bench_sim.py [--repeat N] [--seeds N]``; prints a markdown
table.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from _timing import best_time
from raptor.sim import (
    BoxNoise,
    SimConfig,
    fully_in_view,
    make_scenario,
    simulate_boxes,
    write_simulated_sequence,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    cases = [
        ("drone", 300, 1),
        ("drone", 3000, 1),
        ("tabletop", 200, 1),
        ("tabletop", 200, 3),
    ]
    print("| scenario | frames | objects | make_scenario (ms) | simulate_boxes (ms) "
          "| write sequence (ms) | frames with box (%) | range min-max (m) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, frames, n_obj in cases:
        config = SimConfig(scenario=name, seed=0, frames=frames, n_objects=n_obj)
        scn = make_scenario(config)
        simulate_boxes(scn, BoxNoise(), np.random.default_rng(0))  # warm-up
        t_make = best_time(lambda: make_scenario(config), args.repeat)  # noqa: B023
        t_boxes = best_time(
            lambda: simulate_boxes(scn, BoxNoise(), np.random.default_rng(0)),  # noqa: B023
            args.repeat,
        )
        with tempfile.TemporaryDirectory() as tmp:
            t_write = best_time(
                lambda: write_simulated_sequence(config, Path(tmp) / "seq"),  # noqa: B023
                args.repeat,
            )
        shares, r_lo, r_hi = [], np.inf, 0.0
        for seed in range(args.seeds):
            s = make_scenario(SimConfig(scenario=name, seed=seed, frames=frames, n_objects=n_obj))
            for i in range(n_obj):
                shares.append(float(fully_in_view(s, i).mean()))
                r = s.ranges(i)
                r_lo, r_hi = min(r_lo, float(r.min())), max(r_hi, float(r.max()))
        print(f"| {name} | {frames} | {n_obj} | {1e3 * t_make:.1f} | {1e3 * t_boxes:.1f} "
              f"| {1e3 * t_write:.1f} | {100 * np.mean(shares):.1f} | {r_lo:.2f}-{r_hi:.2f} |")


if __name__ == "__main__":
    main()
