"""Detector benchmark: accuracy (mAP@0.5 per class on freshly rendered scenes) and speed.

    .venv/bin/python benchmarks/bench_detector.py [--model PATH] [--count 200] [--seed 1000]
        [--threads 2] [--speed-only] [--nms-only]

Accuracy: renders ``--count`` images of new random scenes (``raptor.sim.dataset``, seed
``--seed``, which the training script never uses: it renders with seed 0) and scores the model
with :func:`raptor.frontend.detect.metrics.evaluate_detections` (VOC all-point AP at IoU 0.5,
confidence threshold 0.01). Speed: frames/s of ``Detector.detect`` (letterbox + onnxruntime +
decoding + NMS) on a 640 x 480 rendered frame at 320, 416 and 640 px input. NMS: the
class-aware NMS the decoder runs (:func:`~raptor.frontend.detect.boxops.fast_nms`, cv2.dnn)
against the numpy reference (``batched_nms``) on detector-like candidate sets (clusters of
jittered boxes around a few objects, 4 classes), checking they keep the same boxes
(``--nms-only`` runs only this). Prints markdown tables.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from raptor.frontend.detect import DetectorConfig, default_model_path
from raptor.frontend.detect.boxops import batched_nms, edges_to_inclusive, fast_nms
from raptor.frontend.detect.metrics import DetectionMetrics, GroundTruth, evaluate_detections
from raptor.frontend.detect.train.data import load_yolo_dataset
from raptor.frontend.detect.yolo_onnx import YoloOnnxDetector


def render_eval_set(out: Path, count: int, seed: int) -> Path:
    from raptor.sim.dataset import write_yolo_dataset

    # Both splits of this freshly rendered set are scored: none of it was seen in training.
    write_yolo_dataset(out, count, seed=seed)
    return out


def accuracy(model: Path, data: Path, threads: int | None, imgsz: int | None
             ) -> tuple[DetectionMetrics, int]:
    ds = load_yolo_dataset(data)
    det = YoloOnnxDetector(model, DetectorConfig(conf_threshold=0.01, iou_threshold=0.5,
                                                 threads=threads, imgsz=imgsz,
                                                 keep_unmapped=True))
    paths = ds.train.image_paths + ds.val.image_paths
    labels = ds.train.labels + ds.val.labels
    preds, gts = [], []
    for path, lab in zip(paths, labels, strict=True):
        img = cv2.imread(str(path))
        h, w = img.shape[:2]
        cx, cy, bw, bh = lab[:, 1] * w, lab[:, 2] * h, lab[:, 3] * w, lab[:, 4] * h
        edges = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], 1).reshape(-1, 4)
        gts.append(GroundTruth(edges_to_inclusive(edges, w, h),
                               np.array([ds.names[int(c)] for c in lab[:, 0]])))
        preds.append(det.detect(img))
    return evaluate_detections(preds, gts, 0.5), len(paths)


def speed(model: Path, image: np.ndarray, imgsz: int, threads: int | None, n: int = 60
          ) -> float:
    det = YoloOnnxDetector(model, DetectorConfig(imgsz=imgsz, threads=threads))
    for _ in range(5):
        det.detect(image)
    times = []
    for _ in range(n):
        t = time.perf_counter()
        det.detect(image)
        times.append(time.perf_counter() - t)
    return 1.0 / float(np.median(times))


def nms_candidates(n: int, seed: int = 0, objects: int = 12
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` detector-like candidates: jittered copies of ``objects`` objects' boxes (in a
    640 x 480 frame), float32 scores, 4 classes."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(40, 600, (objects, 2))
    sizes = rng.uniform(20, 160, (objects, 2))
    obj = rng.integers(0, objects, n)
    c = centres[obj] + rng.normal(0, 4, (n, 2))
    wh = sizes[obj] * rng.uniform(0.8, 1.2, (n, 2))
    boxes = np.concatenate([c - wh / 2, c + wh / 2], axis=1)
    scores = rng.uniform(0.25, 1.0, n).astype(np.float32).astype(np.float64)
    return boxes, scores, obj % 4


def nms_speed(cases: tuple[tuple[int, int], ...] = ((15, 3), (30, 12), (150, 6), (300, 12),
                                                    (3000, 12), (300, 300), (3000, 3000)),
              repeat: int = 50) -> None:
    """One row per ``(candidates, objects)``: the default model gives 15-33 candidates per
    rendered frame at its default confidence 0.25, up to ~150 at 0.01."""
    print("### NMS: cv2.dnn.NMSBoxesBatched (fast_nms) vs the numpy reference (batched_nms), "
          f"IoU 0.5, median of {repeat}\n")
    print("| candidates | objects | kept | numpy ms | cv2.dnn ms | speed-up | same kept |")
    print("|---|---|---|---|---|---|---|")
    for n, objects in cases:
        boxes, scores, cls = nms_candidates(n, objects=objects)
        row = []
        for fn in (batched_nms, lambda b, s, c, t: fast_nms(b, s, t, c)):
            times = []
            for _ in range(repeat):
                t = time.perf_counter()
                keep = fn(boxes, scores, cls, 0.5)
                times.append(time.perf_counter() - t)
            row.append((1000.0 * float(np.median(times)), keep))
        (t_np, k_np), (t_cv, k_cv) = row
        print(f"| {n} | {objects} | {len(k_np)} | {t_np:.3f} | {t_cv:.3f} | {t_np / t_cv:.1f}x | "
              f"{'yes' if np.array_equal(k_np, k_cv) else 'NO'} |")
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=Path, default=default_model_path())
    ap.add_argument("--data", type=Path, default=None, help="existing YOLO eval set")
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--imgsz", type=int, default=None, help="accuracy input size")
    ap.add_argument("--speed-only", action="store_true")
    ap.add_argument("--nms-only", action="store_true", help="only the NMS comparison")
    args = ap.parse_args()
    nms_speed()
    if args.nms_only:
        return

    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or render_eval_set(Path(tmp) / "eval", args.count, args.seed)
        ds = load_yolo_dataset(data)
        frame = cv2.imread(str((ds.train.image_paths + ds.val.image_paths)[0]))
        if not args.speed_only:
            metrics, n_img = accuracy(args.model, data, args.threads, args.imgsz)
            print(f"### Accuracy: {args.model.name} on {n_img} rendered images "
                  f"(seed {args.seed}), IoU 0.5\n")
            print("| class | AP@0.5 | ground-truth boxes | predictions (conf >= 0.01) |")
            print("|---|---|---|---|")
            for name, ap50 in metrics.ap.items():
                print(f"| {name} | {ap50:.3f} | {metrics.n_ground_truth[name]} | "
                      f"{metrics.n_predictions.get(name, 0)} |")
            print(f"| **mAP@0.5** | **{metrics.mean_ap:.3f}** | "
                  f"{sum(metrics.n_ground_truth.values())} | |\n")
        print(f"### Speed: {args.model.name}, 640x480 frame, onnxruntime CPU, "
              f"{args.threads} threads\n")
        print("| input | frames/s (median of 60) | ms/frame |")
        print("|---|---|---|")
        for size in (320, 416, 640):
            fps = speed(args.model, frame, size, args.threads)
            print(f"| {size} px | {fps:.1f} | {1000.0 / fps:.1f} |")


if __name__ == "__main__":
    main()
