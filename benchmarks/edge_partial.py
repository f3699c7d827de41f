"""Boxes cut by the image border: the partial update against dropping the box and using it whole.

A close-range scene (``tests/_edge_sim.py``): the camera orbits an object close enough that it
nearly fills the frame and pans, so the object runs past the left and right borders; the boxes
are the min-area rectangles of the outline clipped to the image. The filter is the bare
:class:`raptor.filter.PoseUKF` with the camera's motion known (``transform_frame``), started
from the ground truth perturbed per seed. Reported: median translation / rotation error over
the frames whose outline leaves the image, per mode, median over seeds.

    .venv/bin/python benchmarks/edge_partial.py --seeds 0:8
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _edge_sim import MODES, cut_scene, run_filter
from raptor.camera import Camera
from raptor.objects import builtin_classes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0:8", help="first:last (exclusive)")
    ap.add_argument("--cls", default="laptop")
    ap.add_argument("--radius", type=float, default=0.6)
    ap.add_argument("--pan", type=float, default=0.45)
    ap.add_argument("--accel", type=float, default=None,
                    help="constant_velocity dynamics with this accel / ang-accel noise "
                         "(default: the class's dynamics and noise)")
    ap.add_argument("--backend", default="numba")
    ap.add_argument("--min-sides", type=int, default=1)
    a = ap.parse_args()
    lo, hi = (int(v) for v in a.seeds.split(":"))
    obj = builtin_classes()[a.cls]
    if a.accel is not None:
        obj = dataclasses.replace(obj, dynamics="constant_velocity", noise=dataclasses.replace(
            obj.noise, accel_std=a.accel, ang_accel_std=a.accel))
    cam = Camera.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
    res: dict[str, list[tuple[float, float, float, float]]] = {m: [] for m in MODES}
    t_mode = dict.fromkeys(MODES, 0.0)
    n_cut = 0
    for seed in range(lo, hi):
        sc = cut_scene(obj, cam, radius=a.radius, pan_rad=a.pan, seed=seed)
        n_cut += int(sc.cut.sum())
        for mode in MODES:
            t0 = time.perf_counter()
            et, er, _ = run_filter(obj, cam, sc, mode, seed=seed, backend=a.backend,
                                   min_sides=a.min_sides)
            t_mode[mode] += time.perf_counter() - t0
            c = sc.cut
            res[mode].append((float(np.median(et[c])), float(np.median(er[c])),
                              float(np.median(et[~c])), float(np.median(er[~c]))))
    n = hi - lo
    print(f"{a.cls} radius {a.radius} pan {a.pan} accel {a.accel} seeds {a.seeds}: "
          f"{n_cut} of {n * len(sc.t)} frames cut")
    for mode in MODES:
        v = np.median(np.array(res[mode]), axis=0)
        print(f"  {mode:8s} cut frames {1000 * v[0]:7.2f} mm {v[1]:6.2f} deg | "
              f"in view {1000 * v[2]:7.2f} mm {v[3]:6.2f} deg | {t_mode[mode] / n:.2f} s/seed")


if __name__ == "__main__":
    main()
