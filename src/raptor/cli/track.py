"""``raptor track SEQ --out OUT [--boxes FILE] [--no-init] [--gate-prob P] [--lost-after S] ...``.

Runs the back-end (one UKF per object) on SEQ/boxes.csv or ``--boxes FILE``, starting from
init.csv when the sequence has one (unless ``--no-init``), otherwise from each object's first box.
Writes OUT/poses.csv incrementally (flushed every frame, so an interrupted run leaves a readable
file with every finished frame), then OUT/tum/<object_id>.txt (one TUM trajectory per object).
Prints a summary and, when SEQ has gt.csv, the evaluation table (also written to OUT/metrics.json).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from raptor.errors import InputError

if TYPE_CHECKING:
    from raptor.io import BoxTable
    from raptor.pipeline import BackendConfig


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "track",
        help="track objects of a sequence from its angled boxes (back-end UKF)",
        description=(
            "Track every object of SEQ with one on-manifold UKF per object_id, from SEQ/boxes.csv "
            "(or --boxes). Writes OUT/poses.csv (status tracking / predicted / lost and per-axis "
            "standard deviations) and OUT/tum/<object_id>.txt; evaluates against SEQ/gt.csv when "
            "present."
        ),
    )
    parser.add_argument("sequence", type=Path, metavar="SEQ", help="sequence directory")
    parser.add_argument("--out", type=Path, required=True, metavar="OUT", help="output directory")
    parser.add_argument(
        "--boxes", type=Path, default=None, metavar="FILE",
        help="angled boxes to track from (boxes.csv layout; default SEQ/boxes.csv)",
    )
    parser.add_argument(
        "--no-init", action="store_true",
        help="ignore SEQ/init.csv and start every object from its first box",
    )
    parser.add_argument(
        "--gate-prob", type=float, default=None, metavar="P",
        help="chi-square gate probability for 5 dof (default: the filter's, 0.999)",
    )
    parser.add_argument(
        "--lost-after", type=float, default=None, metavar="S",
        help="report an object lost after S seconds without an accepted box, and re-initialise "
        "it from its next box (default 1.0)",
    )
    parser.add_argument(
        "--dynamics", default=None, metavar="NAME",
        help="dynamics model for every object instead of each class's own "
        "(constant_velocity, static, ...)",
    )
    parser.add_argument(
        "--symmetric", action="append", default=[], metavar="CLASS=AXIS",
        help="evaluation only: treat CLASS as symmetric about AXIS (see raptor evaluate)",
    )
    parser.add_argument("--no-eval", action="store_true", help="do not evaluate against gt.csv")
    g = parser.add_argument_group(
        "image loop (SEQ with images/ and no boxes.csv, or --front-end images; SEQ may also be "
        "an image folder, a video file, a camera index or a ROS 1/2 bag)"
    )
    g.add_argument(
        "--front-end", choices=("auto", "boxes", "images"), default="auto",
        help="boxes: back-end on boxes.csv; images: the whole image loop; auto (default): "
        "boxes when SEQ has boxes.csv, else images",
    )
    g.add_argument("--camera", type=Path, default=None, metavar="YAML",
                   help="camera.yaml for folders, videos, cameras and bags without CameraInfo")
    g.add_argument("--objects", type=Path, default=None, metavar="YAML",
                   help="objects.yaml for inputs that are not sequences (default: built-ins)")
    g.add_argument("--image-topic", default=None, metavar="TOPIC", help="bag image topic")
    g.add_argument("--camera-info-topic", default=None, metavar="TOPIC",
                   help="bag CameraInfo topic")
    g.add_argument("--fps", type=float, default=None, metavar="F",
                   help="frame rate of folders / videos without timing")
    g.add_argument("--detector", default="default", metavar="NAME|MODEL",
                   help="detector: default (the shipped model), oracle (SEQ/gt_boxes.csv of a "
                   "rendered sequence), auto (the default model if a probe on the rendered "
                   "sequence finds its objects, else the oracle, announced), or a .onnx / .pt "
                   "model")
    g.add_argument("--tracker", default="flow", metavar="NAME", help="visual tracker (flow)")
    g.add_argument("--redetect", type=float, default=5.0, metavar="S",
                   help="periodic re-detection every S seconds (default 5)")
    g.add_argument("--min-score", type=float, default=0.3, metavar="X",
                   help="tracker score below which an object is re-detected (default 0.3)")
    g.add_argument("--min-confidence", type=float, default=None, metavar="X",
                   help="detection check: minimum detector confidence (default 0.5)")
    g.add_argument("--protocol", action="store_true",
                   help="NOCS / 6-PACK protocol: start from init.csv, no detection")
    g.add_argument("--classes", default=None, metavar="A,B",
                   help="classes of interest (default: every class of the object library)")
    g.add_argument("--max-per-class", type=int, default=None, metavar="N",
                   help="at most N objects of a class at once")
    g.add_argument("--ego", default=None, metavar="TUM",
                   help="camera poses T_world_cam (TUM) to filter in a world frame; 'auto' = "
                   "SEQ/camera_poses.txt (boxes mode and image loop)")
    g.add_argument("--video", type=Path, default=None, metavar="OUT.mp4",
                   help="write an overlay video")
    g.add_argument("--show", action="store_true", help="show the overlay in a window")
    g.add_argument("--bag-out", type=Path, default=None, metavar="BAG",
                   help="also write the poses as a bag (PoseWithCovarianceStamped per object)")
    parser.set_defaults(run=run)


@dataclasses.dataclass(frozen=True)
class TrackOptions:
    """What ``raptor track`` was asked to do (built from the command line)."""

    sequence: Path
    out: Path
    boxes: Path | None = None
    use_init: bool | None = None
    gate_probability: float | None = None
    lost_after_s: float | None = None
    dynamics: str | None = None
    evaluate: bool = True
    symmetric: tuple[tuple[str, str], ...] = ()
    ego: str | None = None  # camera poses T_world_cam (TUM path) or "auto" = SEQ/camera_poses.txt


def resolve_ego(ego: str | None, root: Path) -> Path | None:
    """The camera-pose file for ``--ego`` (``auto`` = ``root/camera_poses.txt``), or None.

    Raises:
        InputError: ``auto`` without ``root/camera_poses.txt``, or a path that does not exist.
    """
    if ego is None:
        return None
    if ego == "auto":
        path = Path(root) / "camera_poses.txt"
        if not path.is_file():
            raise InputError("--ego auto needs SEQ/camera_poses.txt", path)
        return path
    path = Path(ego)
    if not path.is_file():
        raise InputError("--ego: no such camera-pose file", path)
    return path


def options_from_args(args: argparse.Namespace) -> TrackOptions:
    from raptor.cli.evaluate import parse_symmetric

    if args.gate_prob is not None and not 0.0 < args.gate_prob < 1.0:
        raise InputError(f"--gate-prob must be in (0, 1), got {args.gate_prob}")
    if args.lost_after is not None and not args.lost_after > 0:
        raise InputError(f"--lost-after must be > 0 seconds, got {args.lost_after}")
    return TrackOptions(
        sequence=args.sequence,
        out=args.out,
        boxes=args.boxes,
        use_init=False if args.no_init else None,
        gate_probability=args.gate_prob,
        lost_after_s=args.lost_after,
        dynamics=args.dynamics,
        evaluate=not args.no_eval,
        symmetric=tuple(parse_symmetric(args.symmetric).items()),
        ego=getattr(args, "ego", None),
    )


def backend_config(options: TrackOptions) -> BackendConfig:
    """The :class:`raptor.pipeline.BackendConfig` for ``options``."""
    from raptor.filter import UKFConfig, available_dynamics
    from raptor.pipeline import BackendConfig

    if options.dynamics is not None and options.dynamics not in available_dynamics():
        raise InputError(
            f"unknown dynamics {options.dynamics!r}; available: {', '.join(available_dynamics())}"
        )
    ukf = UKFConfig()
    if options.gate_probability is not None:
        ukf = dataclasses.replace(
            ukf, gate=dataclasses.replace(ukf.gate, probability=options.gate_probability)
        )
    base = BackendConfig()
    return BackendConfig(
        ukf=ukf,
        lost_after_s=base.lost_after_s if options.lost_after_s is None else options.lost_after_s,
        use_init=options.use_init,
        dynamics=options.dynamics,
        ego_poses=resolve_ego(options.ego, options.sequence),
    )


def run_backend(options: TrackOptions, *, show_progress: bool = True) -> int:
    """The back-end path of ``raptor track``: load, track (writing poses.csv as it goes), write
    TUM files, print the summary and the evaluation."""
    from raptor.cli._common import progress
    from raptor.io import load_sequence, read_boxes
    from raptor.pipeline import PoseWriter, iter_frames, make_backend, write_tum_files

    sequence = load_sequence(options.sequence)
    boxes: BoxTable | None
    if options.boxes is not None:
        boxes = read_boxes(options.boxes, frames=sequence.frames, classes=sequence.classes)
    else:
        boxes = sequence.boxes
        if boxes is None:
            raise InputError(
                "missing boxes.csv (give --boxes FILE to track from another file)",
                options.sequence / "boxes.csv",
            )
    config = backend_config(options)
    backend = make_backend(sequence, config)
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    poses_path = out / "poses.csv"
    frames = iter_frames(backend, sequence.frames, boxes, path=str(options.boxes or sequence.root))
    with PoseWriter(poses_path) as writer:
        min_total = 200 if show_progress else 1 << 62
        for record in progress(frames, len(sequence.frames), "track", min_total):
            writer.write_frame(record)
    result = backend.result()
    tum = write_tum_files(result.poses, out / "tum")
    print(f"raptor track: {sequence.root}"
          + (f" (ego poses: {config.ego_poses})" if config.ego_poses else ""))
    print(result.summary_text())
    print(f"wrote {poses_path} ({writer.rows} rows) and {len(tum)} TUM file(s) in {out / 'tum'}")
    if options.evaluate and sequence.gt is not None:
        from raptor.eval import EvalConfig, evaluate, format_table, write_report

        report = evaluate(
            sequence, result.poses, EvalConfig(symmetric_classes=dict(options.symmetric))
        )
        print()
        print(format_table(report))
        write_report(report, out)
    return 0


def run(args: argparse.Namespace) -> int:
    mode, why = choose_mode(args.sequence, args.front_end, args.boxes)
    print(f"raptor track: mode {mode} ({why})", flush=True)
    if mode == "boxes":
        return run_backend(options_from_args(args))
    return run_images(image_options_from_args(args))


# ------------------------------------------------------------------------------ image loop


def choose_mode(spec: Path, front_end: str, boxes: Path | None) -> tuple[str, str]:
    """``("boxes" | "images", reason)`` for ``raptor track SPEC``."""
    p = Path(spec)
    is_seq = p.is_dir() and (p / "frames.csv").is_file()
    has_boxes = boxes is not None or (is_seq and (p / "boxes.csv").is_file())
    if front_end == "boxes":
        return "boxes", "--front-end boxes"
    if front_end == "images":
        return "images", "--front-end images"
    if is_seq:
        if has_boxes:
            return "boxes", "the sequence has boxes.csv; --front-end images runs the image loop"
        if (p / "images").is_dir():
            return "images", "the sequence has images/ and no boxes.csv"
        raise InputError("the sequence has neither boxes.csv nor images/", p)
    return "images", "the input is not a sequence directory"


@dataclasses.dataclass(frozen=True)
class ImageTrackOptions:
    """What ``raptor track`` in image mode was asked to do."""

    source: str
    out: Path
    camera: Path | None = None
    objects: Path | None = None
    image_topic: str | None = None
    camera_info_topic: str | None = None
    fps: float | None = None
    detector: str = "default"
    tracker: str = "flow"
    redetect_s: float = 5.0
    min_score: float = 0.3
    min_confidence: float | None = None
    protocol: bool = False
    classes: tuple[str, ...] | None = None
    max_per_class: int | None = None
    ego: str | None = None
    video: Path | None = None
    show: bool = False
    bag_out: Path | None = None
    backend: TrackOptions | None = None
    evaluate: bool = True


def image_options_from_args(args: argparse.Namespace) -> ImageTrackOptions:
    if args.redetect is not None and not args.redetect > 0:
        raise InputError(f"--redetect must be > 0 seconds, got {args.redetect}")
    if not 0.0 <= args.min_score <= 1.0:
        raise InputError(f"--min-score must be in [0, 1], got {args.min_score}")
    classes = None
    if args.classes:
        classes = tuple(c.strip() for c in args.classes.split(",") if c.strip())
    return ImageTrackOptions(
        source=str(args.sequence), out=args.out, camera=args.camera, objects=args.objects,
        image_topic=args.image_topic, camera_info_topic=args.camera_info_topic, fps=args.fps,
        detector=args.detector, tracker=args.tracker, redetect_s=args.redetect,
        min_score=args.min_score, min_confidence=args.min_confidence, protocol=args.protocol,
        classes=classes, max_per_class=args.max_per_class, ego=args.ego, video=args.video,
        show=args.show, bag_out=args.bag_out, backend=options_from_args(args),
        evaluate=not args.no_eval,
    )


def _make_loop_detector(options: ImageTrackOptions, root: Path | None) -> tuple[object, str]:
    """The detector and a one-line description (the oracle fallback is announced loudly)."""
    from raptor.frontend.detect import default_model_path, make_detector
    from raptor.pipeline.oracle import ORACLE_NAME, oracle_detector

    if options.detector == ORACLE_NAME:
        if root is None:
            raise InputError("--detector oracle needs a rendered sequence directory")
        return oracle_detector(root), f"ORACLE (ground-truth boxes from {root}/gt_boxes.csv)"
    from raptor.frontend.detect import DetectorConfig

    def fallback(why: str) -> tuple[object, str]:
        assert root is not None
        banner = "!" * 78
        print(
            f"{banner}\n!! {why}:\n!! FALLING BACK TO THE ORACLE DETECTOR (ground-truth boxes "
            "of gt_boxes.csv).\n!! Detection quality is NOT being measured in this run.\n"
            f"{banner}", flush=True,
        )
        return oracle_detector(root), f"ORACLE fallback ({why})"

    rendered = root is not None and (root / "gt_boxes.csv").is_file()
    if options.detector in ("default", "auto") and not default_model_path().is_file():
        if rendered:
            return fallback(f"the default detector model ({default_model_path()}) is not "
                            "installed")
        if options.detector == "auto":
            raise InputError("--detector auto: the default model is not installed and the "
                             "input is not a rendered sequence")
    if options.detector == "auto":
        from raptor.pipeline.oracle import probe_detector

        det = make_detector("default", DetectorConfig())
        if not rendered:
            return det, "default (auto)"
        assert root is not None
        probe = probe_detector(det, root)
        text = (f"finds {probe.found} of {probe.frames} fully visible objects "
                f"(IoU >= {probe.iou:g})")
        if probe.frames and probe.recall >= 0.5:
            return det, f"default model (auto: {text})"
        return fallback(f"the default detector model {text}")
    det = make_detector(options.detector, DetectorConfig())
    return det, f"{options.detector}"


def run_images(options: ImageTrackOptions, *, show_progress: bool = True) -> int:
    """The image-loop path of ``raptor track``."""
    import sys

    from raptor.cli._common import progress
    from raptor.objects import builtin_classes, load_objects
    from raptor.pipeline import write_tum_files
    from raptor.pipeline.loop import (
        BoxCsvSink,
        ImageLoop,
        LoopConfig,
        LoopSink,
        OverlaySink,
        PoseCsvSink,
    )
    from raptor.pipeline.sources import SequenceSource, open_source

    source = open_source(
        options.source, camera_yaml=options.camera, image_topic=options.image_topic,
        camera_info_topic=options.camera_info_topic, fps=options.fps,
    )
    seq = source.sequence if isinstance(source, SequenceSource) else None
    root = seq.root if seq is not None else None
    if seq is not None:
        classes = dict(seq.classes)
        if options.objects is not None:
            classes.update(load_objects(options.objects))
    else:
        classes = load_objects(options.objects) if options.objects else builtin_classes()
    init = seq.init if seq is not None else None
    if options.protocol and init is None:
        raise InputError("--protocol starts from init.csv, which the input does not have")
    ego: Path | None = None
    if options.ego == "auto":
        if root is None or not (root / "camera_poses.txt").is_file():
            raise InputError("--ego auto needs SEQ/camera_poses.txt")
        ego = root / "camera_poses.txt"
    elif options.ego is not None:
        ego = Path(options.ego)
    bopts = options.backend or TrackOptions(sequence=Path(options.source), out=options.out)
    base = LoopConfig()
    bcfg = backend_config(dataclasses.replace(bopts, ego=None))  # the loop takes ego_poses
    gate = dataclasses.replace(bcfg.ukf.gate, update_near_edge=False)
    bcfg = dataclasses.replace(bcfg, ukf=dataclasses.replace(bcfg.ukf, gate=gate))
    checks = base.checks
    if options.min_confidence is not None:
        checks = dataclasses.replace(checks, min_score=options.min_confidence)
    config = LoopConfig(
        backend=bcfg, tracker=options.tracker, detector=options.detector, checks=checks,
        redetect_period_s=options.redetect_s, tracker_min_score=options.min_score,
        lost_after_s=bcfg.lost_after_s, protocol=options.protocol,
        classes_of_interest=options.classes, ego_poses=ego,
        max_tracks_per_class=options.max_per_class,
    )
    detector = None
    det_text = "none (protocol mode)"
    if not options.protocol:
        det_root = root
        if det_root is None and (Path(options.source).parent / "gt_boxes.csv").is_file():
            det_root = Path(options.source).parent  # the images/ folder of a rendered sequence
        detector, det_text = _make_loop_detector(options, det_root)
    loop = ImageLoop(source.camera, classes, config, detector,  # type: ignore[arg-type]
                     init=init if (options.protocol or bopts.use_init is not False) else None)
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    sinks: list[LoopSink] = [PoseCsvSink(out / "poses.csv"), BoxCsvSink(out / "boxes.csv")]
    overlay: OverlaySink | None = None
    if options.video is not None or options.show:
        rate = 30.0
        if seq is not None and len(seq.frames.timestamp) > 1:
            rate = float(1.0 / max(float(sys.float_info.epsilon),
                                   float(seq.frames.timestamp[1] - seq.frames.timestamp[0])))
        overlay = OverlaySink(source.camera, classes, options.video, fps=rate, show=options.show)
        sinks.append(overlay)
    print(f"input: {source.description}; detector: {det_text}; tracker: {options.tracker}"
          + (f"; ego poses: {ego}" if ego else ""), flush=True)
    total = source.length
    min_total = 100 if show_progress else 1 << 62
    try:
        result = loop.run(source, sinks,
                          progress=lambda frames: progress(frames, total, "track", min_total))
    finally:
        source.close()
    tum = write_tum_files(result.poses, out / "tum")
    print(result.summary.text())
    print(f"wrote {out / 'poses.csv'}, {out / 'boxes.csv'} and {len(tum)} TUM file(s) in "
          f"{out / 'tum'}")
    if overlay is not None and overlay.path is not None:
        print(f"wrote the overlay video {overlay.path}")
    if options.bag_out is not None:
        from raptor.pipeline.rosbag import write_pose_bag

        topics = write_pose_bag(options.bag_out, result.poses)
        print(f"wrote {options.bag_out} ({', '.join(topics.values()) or 'no poses'})")
    print()
    print("time per stage:")
    print(loop.timer.format_breakdown(result.summary.frames, result.wall_s))
    print(f"frame rate: {result.frame_rate:.1f} frames/s end to end")
    if options.evaluate and seq is not None and seq.gt is not None:
        from raptor.eval import EvalConfig, evaluate, format_table, write_report

        symmetric = dict(bopts.symmetric)
        report = evaluate(seq, result.poses, EvalConfig(symmetric_classes=symmetric))
        print()
        print(format_table(report))
        written = write_report(report, out)
        print(f"wrote {out / 'metrics.json'} and {len(written)} report file(s)")
    return 0
