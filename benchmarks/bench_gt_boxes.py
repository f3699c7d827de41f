"""Rendered ground truth vs the class points: silhouette box / projected-points box sizes.

Run: ``.venv/bin/python benchmarks/bench_gt_boxes.py [--frames N] [--seeds K] [--width W
--height H]``.

For every built-in rendered class (the drone scenario for ``quadrotor``, the tabletop scenario
with one object of the class for the others), several seeds, renders the sequence and reads
gt_boxes.csv. On the rows that are unoccluded and fully in view (``visible >= 0.999`` and the
projected-points box inside the image), it compares the silhouette's min-area box (w, h) with
the min-area box of the class's projected 3D points (pw, ph), sides sorted (long side ``a``, short
side ``b``) so that the comparison does not depend on the box's representation. Prints a markdown
table of the median and 10/90 % quantiles of the ratios and the median difference in pixels,
and the median ratio of the mask's estimate (:func:`raptor.sim.render.silhouette_boxes`, used
for partly visible rows) to the points' box.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from raptor.geometry import box_corners
from raptor.sim import SimConfig
from raptor.sim.meshes import PROCEDURAL_CLASSES
from raptor.sim.render import (
    RenderConfig,
    read_gt_boxes,
    silhouette_boxes,
    write_rendered_sequence,
)
from raptor.sim.scene import SceneConfig


@dataclass(frozen=True)
class SizeStats:
    """Side-length agreement of one class: ratios silhouette / points (long a, short b)."""

    name: str
    rows: int
    size_px: float  # median long side of the points' box
    ratio_a: tuple[float, float, float]  # 10 %, 50 %, 90 %
    ratio_b: tuple[float, float, float]
    diff_a_px: float  # median silhouette - points, long side
    diff_b_px: float
    mask_ratio: tuple[float, float]  # median long, short: the mask's estimate / points


def class_stats(name: str, seeds: int, frames: int, width: int, height: int) -> SizeStats | None:
    """Render ``seeds`` sequences of class ``name`` and compare the boxes of their clean rows."""
    ra, rb, da, db, sz, rm = [], [], [], [], [], []
    for seed in range(seeds):
        scenario = "drone" if name == "quadrotor" else "tabletop"
        cfg = SimConfig(scenario=scenario, seed=seed, frames=frames, width=width, height=height,
                        class_name=name, n_objects=1)
        with tempfile.TemporaryDirectory() as tmp:
            write_rendered_sequence(cfg, tmp, RenderConfig(scene=SceneConfig(texture_size=64),
                                                           masks=True))
            gt = read_gt_boxes(Path(tmp) / "gt_boxes.csv")
            masks: dict[tuple[int, int], np.ndarray] = {}
            for f, o in zip(gt.frame, gt.object_id, strict=True):
                img = cv2.imread(str(Path(tmp) / "masks" / f"{f:06d}_{o}.png"),
                                 cv2.IMREAD_GRAYSCALE)
                masks[(int(f), int(o))] = np.asarray(img) > 0
        corners = box_corners(np.nan_to_num(gt.pbox))  # (r, 4, 2)
        inside = (
            np.isfinite(gt.pbox).all(axis=1)
            & (corners[..., 0] >= 0).all(axis=1) & (corners[..., 0] <= width - 1).all(axis=1)
            & (corners[..., 1] >= 0).all(axis=1) & (corners[..., 1] <= height - 1).all(axis=1)
        )
        ok = inside & (gt.visible >= 0.999)
        s = np.sort(gt.box[ok, 2:4], axis=1)[:, ::-1]
        p = np.sort(gt.pbox[ok, 2:4], axis=1)[:, ::-1]
        ra.append(s[:, 0] / p[:, 0])
        rb.append(s[:, 1] / p[:, 1])
        da.append(s[:, 0] - p[:, 0])
        db.append(s[:, 1] - p[:, 1])
        sz.append(p[:, 0])
        for k, pk in zip(np.flatnonzero(ok), p, strict=True):
            sb = silhouette_boxes(masks[(int(gt.frame[k]), int(gt.object_id[k]))])
            if sb is not None:
                rm.append(np.sort(sb.box[2:4])[::-1] / pk)
    a, b = np.concatenate(ra), np.concatenate(rb)
    if len(a) == 0:
        return None

    def q(x: np.ndarray) -> tuple[float, float, float]:
        lo, mid, hi = np.quantile(x, [0.1, 0.5, 0.9])
        return float(lo), float(mid), float(hi)

    mr = np.median(np.array(rm), axis=0)
    return SizeStats(name, len(a), float(np.median(np.concatenate(sz))), q(a), q(b),
                     float(np.median(np.concatenate(da))), float(np.median(np.concatenate(db))),
                     (float(mr[0]), float(mr[1])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--classes", nargs="*", default=list(PROCEDURAL_CLASSES))
    args = ap.parse_args()
    print(f"{args.width}x{args.height}, {args.seeds} seeds x {args.frames} frames; "
          "clean rows: visible >= 0.999, points in view; a/b = long/short side")
    print()
    print("| class | rows | median pw (px) | w/pw a (10/50/90 %) | h/ph b (10/50/90 %) "
          "| median diff a (px) | median diff b (px) | mask estimate a, b (median) |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.classes:
        st = class_stats(name, args.seeds, args.frames, args.width, args.height)
        if st is None:
            print(f"| {name} | 0 | | | | | | |")
            continue
        fa = "/".join(f"{x:.3f}" for x in st.ratio_a)
        fb = "/".join(f"{x:.3f}" for x in st.ratio_b)
        print(f"| {st.name} | {st.rows} | {st.size_px:.1f} | {fa} | {fb} | "
              f"{st.diff_a_px:+.2f} | {st.diff_b_px:+.2f} | "
              f"{st.mask_ratio[0]:.3f}, {st.mask_ratio[1]:.3f} |", flush=True)


if __name__ == "__main__":
    main()
