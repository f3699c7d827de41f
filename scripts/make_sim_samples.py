"""Regenerate the sample frames of docs/SIMULATION.md (docs/img/render_*.png).

Usage: ``PYOPENGL_PLATFORM=egl .venv/bin/python scripts/make_sim_samples.py [--out docs/img]``

Renders a drone flight and a three-object tabletop scene, picks a drone frame where the target is
partly hidden and a tabletop frame with every object in view, and draws the ground truth: blue the
axis-aligned box of the visible silhouette, green its min-area box, red the min-area box of the
projected class points. Images are downscaled to 320 x 240. The same scenes are rendered again
with ``RenderConfig.realistic()`` (``--realistic``) into render_*_realistic.png.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

from raptor.geometry import box_corners
from raptor.io import read_gt_boxes
from raptor.sim import SimConfig
from raptor.sim.render import RenderConfig, write_rendered_sequence


def _draw(seq: Path, frame: int) -> np.ndarray:
    img = cv2.imread(str(next((seq / "images").glob(f"{frame:06d}.*"))))
    gt = read_gt_boxes(seq / "gt_boxes.csv")
    for k in np.flatnonzero(gt.frame == frame):
        x0, y0, x1, y1 = (int(v) for v in gt.aabb[k])
        cv2.rectangle(img, (x0, y0), (x1, y1), (255, 0, 0), 1)
        for box, colour in ((gt.box[k], (0, 200, 0)), (gt.points_box[k], (0, 0, 255))):
            if np.all(np.isfinite(box)):
                pts = np.round(box_corners(box)).astype(np.int32)
                cv2.polylines(img, [pts], True, colour, 1, cv2.LINE_AA)
    return cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for suffix, config in (("", RenderConfig()), ("_realistic", RenderConfig.realistic())):
        _samples(args.out, suffix, config)
    print(f"wrote {args.out}/render_{{drone,tabletop}}{{,_realistic}}.png")


def _samples(out: Path, suffix: str, config: RenderConfig) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        drone = Path(tmp) / "drone"
        write_rendered_sequence(SimConfig(scenario="drone", seed=0, frames=300), drone, config)
        gt = read_gt_boxes(drone / "gt_boxes.csv")
        partly = np.flatnonzero((gt.visible > 0.4) & (gt.visible < 0.85))
        frame = int(gt.frame[partly[0]] if len(partly) else gt.frame[len(gt.frame) // 2])
        cv2.imwrite(str(out / f"render_drone{suffix}.png"), _draw(drone, frame),
                    [cv2.IMWRITE_PNG_COMPRESSION, 9])
        table = Path(tmp) / "tabletop"
        write_rendered_sequence(SimConfig(scenario="tabletop", seed=1, frames=60, n_objects=3),
                                table, config)
        gt = read_gt_boxes(table / "gt_boxes.csv")
        full = [f for f in np.unique(gt.frame)
                if np.sum((gt.frame == f) & (gt.visible > 0.99)) == 3]
        frame = int(full[len(full) // 2] if full else gt.frame[0])
        cv2.imwrite(str(out / f"render_tabletop{suffix}.png"), _draw(table, frame),
                    [cv2.IMWRITE_PNG_COMPRESSION, 9])


if __name__ == "__main__":
    main()
