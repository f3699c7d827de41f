"""Front-end tracker on the shared real footage (issue 19): keyframe labels and forward-backward.

For each real video in ``../shared/real`` that has hand-labelled keyframes
(``tests/data/real/<video>/keyframes.csv``), the tracker starts from the video's init_box.csv
box in frame 0 and runs over every frame. Reported:

* the rotated IoU against the labelled cube box on every keyframe: median over all keyframes,
  median and minimum over the unoccluded ones, and how many keyframes have IoU <= 0.3 (the box
  has left the object or grown onto the background);
* a label-free forward-backward check: track forward to the last frame, then backward from the
  last box to frame 0, and report the rotated IoU of the returned box with the first one and the
  centre error (px);
* updates per second (tracker updates only, decoding excluded, ``cv2.setNumThreads(1)``).

Usage::

    .venv/bin/python benchmarks/bench_real_tracker.py [--trackers flow] [--frames N]
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import av
import cv2
import numpy as np

from raptor.eval_boxes import rotated_iou
from raptor.frontend.track import as_angled_box, make_tracker

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "real"
LABELS = ROOT / "tests" / "data" / "real"


def read_frames(video: Path, limit: int | None = None) -> list[np.ndarray]:
    """The video's frames as BGR arrays (grey videos are converted)."""
    out = []
    with av.open(str(video)) as container:
        for i, frame in enumerate(container.decode(video=0)):
            if limit is not None and i >= limit:
                break
            out.append(frame.to_ndarray(format="bgr24"))
    return out


def read_init_box(path: Path) -> np.ndarray:
    """init_box.csv's first row as x0, y0, x1, y1."""
    with path.open() as f:
        row = next(csv.DictReader(f))
    return np.array([float(row[k]) for k in ("x0", "y0", "x1", "y1")])


def read_keyframes(path: Path, object_id: int = 1) -> dict[int, tuple[np.ndarray, bool]]:
    """frame -> (labelled angled box (5,), occluded) for the object's visible keyframes."""
    out: dict[int, tuple[np.ndarray, bool]] = {}
    with path.open() as f:
        for row in csv.DictReader(f):
            if int(row["object_id"]) != object_id or float(row["visible"]) <= 0:
                continue
            box = np.array([float(row[k]) for k in ("cx", "cy", "w", "h", "angle")])
            out[int(row["frame"])] = (box, row["occluded"].strip() == "1")
    return out


def run_tracker(name: str, frames: list[np.ndarray], first: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """Boxes (m, 5) and scores (m,) for every frame (frame 0: the first box), updates/s."""
    tracker = make_tracker(name)
    tracker.init(frames[0], first)
    boxes = [np.asarray(as_angled_box(first), dtype=np.float64)]
    scores = [1.0]
    t0 = time.perf_counter()
    for image in frames[1:]:
        res = tracker.update(image)
        boxes.append(np.asarray(res.box, dtype=np.float64))
        scores.append(float(res.score))
    rate = (len(frames) - 1) / max(time.perf_counter() - t0, 1e-9)
    return np.stack(boxes), np.asarray(scores), rate


def evaluate_video(name: str, tracker: str, limit: int | None) -> str:
    frames = read_frames(REAL / name / "video.mp4", limit)
    first = read_init_box(REAL / name / "init_box.csv")
    keys = read_keyframes(LABELS / name / "keyframes.csv")
    boxes, _scores, rate = run_tracker(tracker, frames, first)
    ious, clean = [], []
    for f, (label, occluded) in sorted(keys.items()):
        if f >= len(frames):
            continue
        iou = float(rotated_iou(boxes[f][None], label[None])[0])
        ious.append(iou)
        if not occluded:
            clean.append(iou)
    back, _, _ = run_tracker(tracker, frames[::-1], boxes[-1])
    fb_iou = float(rotated_iou(back[-1][None], as_angled_box(first)[None])[0])
    fb_px = float(np.hypot(*(back[-1][:2] - as_angled_box(first)[:2])))
    iou_a, clean_a = np.asarray(ious), np.asarray(clean)
    return (f"| {name} | {tracker} | {len(frames)} | {len(ious)} | {np.median(iou_a):.2f} | "
            f"{np.median(clean_a):.2f} | {clean_a.min():.2f} | {int(np.sum(iou_a <= 0.3))} | "
            f"{fb_iou:.2f} / {fb_px:.0f} px | {rate:.0f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trackers", default="flow", help="comma-separated tracker names")
    ap.add_argument("--frames", type=int, default=None, help="at most N frames per video")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    print("| video | tracker | frames | keyframes | median IoU | median IoU (unoccluded) | "
          "min IoU (unoccluded) | keyframes IoU <= 0.3 | forward-backward IoU / centre | "
          "updates/s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in ("visp-cube-handheld", "visp-cube-pillar"):
        if not (LABELS / name / "keyframes.csv").is_file() or not (REAL / name).is_dir():
            print(f"| {name} | (no labels or no footage) | | | | | | | | |")
            continue
        for tracker in args.trackers.split(","):
            print(evaluate_video(name, tracker, args.frames), flush=True)


if __name__ == "__main__":
    main()
