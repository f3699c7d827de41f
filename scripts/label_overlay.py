"""Draw the hand-made keyframe labels of a real video onto its frames, for checking them by eye.

    python scripts/label_overlay.py OUT_DIR [--name visp-cube-pillar]
    python scripts/label_overlay.py OUT_DIR [--video ../shared/real/visp-cube-handheld/video.mp4]
                                    [--labels tests/data/real/visp-cube-handheld/keyframes.csv]

--name picks the video folder (visp-cube-handheld, the default, or visp-cube-pillar) for both
paths; --video / --labels override it.

Writes OUT_DIR/frame_NNNN.png for every labelled frame: the cube's angled box in red (label text
with visible/occluded), axis-aligned boxes of other classes in blue. The video is read from the
given path; no frames are stored in the repository.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = "visp-cube-handheld"
REAL = ROOT.parent / "shared" / "real"
DATA = ROOT / "tests" / "data" / "real"


def read_labels(path: Path) -> dict[int, list[dict[str, str]]]:
    out: dict[int, list[dict[str, str]]] = {}
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            out.setdefault(int(row["frame"]), []).append(row)
    return out


def corners(cx: float, cy: float, w: float, h: float, angle: float) -> np.ndarray:
    """Corners of the angled box (angle in radians, OpenCV minAreaRect convention)."""
    return cv2.boxPoints(((cx, cy), (w, h), math.degrees(angle)))


def draw(frame: np.ndarray, rows: list[dict[str, str]]) -> np.ndarray:
    img = frame.copy()
    for r in rows:
        if not r["cx"]:
            continue
        cx, cy, w, h, a = (float(r[k]) for k in ("cx", "cy", "w", "h", "angle"))
        colour = (0, 0, 255) if r["class"] == "cube" else (255, 0, 0)
        pts = corners(cx, cy, w, h, a).astype(np.int32)
        cv2.polylines(img, [pts], True, colour, 1, cv2.LINE_AA)
        text = f"{r['class']} vis={r['visible']} occ={r['occluded']}"
        x, y = pts.min(axis=0)
        cv2.putText(img, text, (int(x), max(12, int(y) - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    colour, 1, cv2.LINE_AA)
    return img


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("out", type=Path, help="folder for the PNGs")
    p.add_argument("--name", default=DEFAULT, help="video folder under ../shared/real")
    p.add_argument("--video", type=Path, default=None)
    p.add_argument("--labels", type=Path, default=None)
    args = p.parse_args()
    args.video = args.video or REAL / args.name / "video.mp4"
    args.labels = args.labels or DATA / args.name / "keyframes.csv"
    labels = read_labels(args.labels)
    args.out.mkdir(parents=True, exist_ok=True)
    cap = cv2.VideoCapture(str(args.video))
    if not cap.isOpened():
        raise SystemExit(f"cannot open {args.video}")
    i, written = 0, 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        if i in labels:
            img = draw(frame, labels[i])
            cv2.putText(img, f"frame {i}", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 255, 255), 2)
            cv2.imwrite(str(args.out / f"frame_{i:04d}.png"), img)
            written += 1
        i += 1
    cap.release()
    print(f"{written} overlays written to {args.out}")


if __name__ == "__main__":
    main()
