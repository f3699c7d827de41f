"""``raptor detect SEQ|IMAGE_DIR|VIDEO --out detections.csv [--model PATH] [--checked] ...``.

Runs a 2D detector on every frame and writes ``frame,class,score,x0,y0,x1,y1`` (inclusive
pixels), before the detection checks unless ``--checked``. ``--video OUT.mp4`` writes an
overlay video, ``--show`` displays it (needs an OpenCV build with GUI support).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from raptor.cli._common import parse_key_values

#: The subcommand: its name, one-line help and description.
NAME = "detect"
HELP = "run a 2D detector on a sequence, an image folder or a video"
DESCRIPTION = """\
Detect objects in every frame and write detections.csv (frame,class,score,x0,y0,x1,y1; inclusive
pixels). Frames of an image folder are its images in name order; frames of a video are its
frames."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=Path, metavar="SEQ|IMAGE_DIR|VIDEO")
    parser.add_argument("--out", type=Path, required=True, metavar="detections.csv")
    parser.add_argument(
        "--model", default="default", metavar="PATH",
        help="detector name or model file (.onnx YOLO, .pt with the ultralytics extra); "
        "default: the shipped model",
    )
    parser.add_argument("--conf", type=float, default=0.25, help="confidence threshold")
    parser.add_argument("--iou", type=float, default=0.45, help="NMS IoU threshold")
    parser.add_argument("--imgsz", type=int, default=None, help="network input size (px)")
    parser.add_argument("--threads", type=int, default=None, help="onnxruntime threads")
    parser.add_argument("--names", type=Path, default=None, metavar="FILE",
                        help="class names file (.yaml with names: or .txt), overriding metadata")
    parser.add_argument(
        "--map", action="append", default=[], metavar="MODEL=RAPTOR",
        help="map a model class name to a raptor class (repeatable), added to the default map "
        "(COCO cup=mug, bottle, bowl, laptop, person, car; raptor's own names)",
    )
    parser.add_argument("--keep-unmapped", action="store_true",
                        help="keep classes the map lacks under the model's names")
    parser.add_argument("--checked", action="store_true",
                        help="write only detections that pass the detection checks")
    parser.add_argument("--min-score", type=float, default=0.5, help="check: minimum score")
    parser.add_argument("--min-edge", type=float, default=5.0,
                        help="check: minimum distance from the image edge (px)")
    parser.add_argument("--video", type=Path, default=None, metavar="OUT.mp4",
                        help="write an overlay video")
    parser.add_argument("--show", action="store_true", help="display the overlay")


def _parse_map(items: list[str]) -> dict[str, str]:
    return parse_key_values(items, "--map", "MODEL=RAPTOR")


def run(args: argparse.Namespace) -> int:
    import cv2

    from raptor.cli._common import progress, quiet
    from raptor.frontend.detect import DetectorConfig, default_class_map, make_detector
    from raptor.frontend.detect.checks import DetectionCheckConfig, check_detections
    from raptor.frontend.detect.runner import (
        FrameDetections,
        draw_detections,
        open_source,
        write_detections_csv,
    )
    from raptor.objects import builtin_classes
    from raptor.pipeline.video import VideoWriter

    source = open_source(args.source)
    seq_names = tuple(source.classes) if source.classes else ()
    class_map = default_class_map(seq_names)
    class_map.update(_parse_map(args.map))
    config = DetectorConfig(
        conf_threshold=args.conf,
        iou_threshold=args.iou,
        imgsz=args.imgsz,
        threads=args.threads,
        class_map=class_map,
        keep_unmapped=args.keep_unmapped,
        names_file=args.names,
    )
    detector = make_detector(args.model, config)
    check_cfg = DetectionCheckConfig(min_score=args.min_score, min_edge_px=args.min_edge)
    classes = source.classes if source.classes is not None else builtin_classes()

    writer: VideoWriter | None = None
    show = args.show
    results: list[FrameDetections] = []
    n_det = n_rej = 0
    try:
        for frame, image in progress(source.frames(), source.n_frames, "detect", min_total=20,
                                     enabled=not quiet(args)):
            dets = detector.detect(image)
            rejected = []
            if args.checked or args.video or show:
                size = (
                    (source.camera.width, source.camera.height)
                    if source.camera is not None
                    else (image.shape[1], image.shape[0])
                )
                checked = check_detections(dets, size, classes, check_cfg)
                rejected = [r.detection for r in checked.rejected]
                if args.checked:
                    dets = checked.accepted
            n_det += len(dets)
            n_rej += len(rejected)
            results.append(FrameDetections(frame, dets))
            if args.video is not None or show:
                overlay = draw_detections(image, dets, rejected)
                if args.video is not None:
                    if writer is None:
                        writer = VideoWriter(args.video, 15.0, (image.shape[1], image.shape[0]))
                    writer.write(overlay)
                if show:
                    try:
                        cv2.imshow("raptor detect", overlay)
                        if cv2.waitKey(1) & 0xFF == ord("q"):
                            show = False
                    except cv2.error:
                        print("raptor: --show needs OpenCV with GUI support; not showing",
                              file=sys.stderr)
                        show = False
    finally:
        if writer is not None:
            writer.close()
    write_detections_csv(args.out, results)
    what = "checked detections" if args.checked else "detections"
    extra = f" ({n_rej} rejected by the checks)" if args.checked else ""
    print(f"{n_det} {what} in {len(results)} frames{extra} -> {args.out}")
    if writer is not None:
        print(f"wrote the overlay video {writer.path} ({writer.codec})")
    return 0
