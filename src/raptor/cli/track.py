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
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from raptor.errors import InputError

if TYPE_CHECKING:
    from raptor.camera import Camera
    from raptor.frontend.detect import Detector
    from raptor.io import BoxTable, PoseTable, Sequence
    from raptor.objects import ObjectClass
    from raptor.pipeline import BackendConfig, LoopConfig, LoopResult, LoopSink
    from raptor.pipeline.loop import ImageLoop
    from raptor.pipeline.sinks import OverlaySink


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
    _add_image_args(parser)
    parser.set_defaults(run=run)


def _add_image_args(parser: argparse.ArgumentParser) -> None:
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


@dataclasses.dataclass(frozen=True)
class Outputs:
    """What ``raptor track`` writes besides poses.csv and tum/, and whether it evaluates."""

    out: Path
    evaluate: bool = True
    symmetric: tuple[tuple[str, str], ...] = ()
    video: Path | None = None
    show: bool = False
    bag_out: Path | None = None


@dataclasses.dataclass(frozen=True)
class BoxesJob:
    """``raptor track`` on recorded boxes: the sequence, its boxes and the back-end's settings."""

    sequence: Path
    boxes: Path | None
    backend: BackendConfig
    outputs: Outputs


@dataclasses.dataclass(frozen=True)
class ImageJob:
    """``raptor track`` on images: the input, how to read it, the detector and the loop."""

    source: str
    loop: LoopConfig
    outputs: Outputs
    detector: str = "default"
    camera: Path | None = None
    objects: Path | None = None
    image_topic: str | None = None
    camera_info_topic: str | None = None
    fps: float | None = None


def run(args: argparse.Namespace) -> int:
    mode, why = choose_mode(args.sequence, args.front_end, args.boxes)
    print(f"raptor track: mode {mode} ({why})", flush=True)
    if mode == "boxes":
        return run_backend(boxes_job(args))
    return run_images(image_job(args))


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


# ------------------------------------------------------------------------------ typed configs


def _outputs(args: argparse.Namespace) -> Outputs:
    from raptor.cli.evaluate import parse_symmetric

    return Outputs(out=args.out, evaluate=not args.no_eval,
                   symmetric=tuple(parse_symmetric(args.symmetric).items()),
                   video=args.video, show=args.show, bag_out=args.bag_out)


def _backend(args: argparse.Namespace, *, image_loop: bool) -> BackendConfig:
    """The back-end settings the options ask for (the configs validate the values)."""
    from raptor.filter import UKFConfig
    from raptor.pipeline import BackendConfig
    from raptor.pipeline.ego import resolve_ego_poses

    ukf = UKFConfig(update_near_edge=not image_loop)
    if args.gate_prob is not None:
        ukf = dataclasses.replace(ukf, gate_probability=args.gate_prob)
    base = BackendConfig()
    return BackendConfig(
        ukf=ukf,
        lost_after_s=base.lost_after_s if args.lost_after is None else args.lost_after,
        use_init=False if args.no_init else None,
        dynamics=args.dynamics,
        ego_poses=resolve_ego_poses(args.ego, args.sequence),
    )


def boxes_job(args: argparse.Namespace) -> BoxesJob:
    """The boxes-mode job of a ``raptor track`` command line."""
    return BoxesJob(sequence=args.sequence, boxes=args.boxes,
                    backend=_backend(args, image_loop=False), outputs=_outputs(args))


def image_job(args: argparse.Namespace) -> ImageJob:
    """The image-loop job of a ``raptor track`` command line."""
    from raptor.frontend.detect.checks import DetectionCheckConfig
    from raptor.pipeline import LoopConfig

    checks = DetectionCheckConfig()
    if args.min_confidence is not None:
        checks = dataclasses.replace(checks, min_score=args.min_confidence)
    classes = None
    if args.classes:
        classes = tuple(c.strip() for c in args.classes.split(",") if c.strip())
    loop = LoopConfig(
        backend=_backend(args, image_loop=True), tracker=args.tracker, checks=checks,
        redetect_period_s=args.redetect, tracker_min_score=args.min_score,
        protocol=args.protocol, classes_of_interest=classes,
        max_tracks_per_class=args.max_per_class,
    )
    return ImageJob(
        source=str(args.sequence), loop=loop, outputs=_outputs(args), detector=args.detector,
        camera=args.camera, objects=args.objects, image_topic=args.image_topic,
        camera_info_topic=args.camera_info_topic, fps=args.fps,
    )


# ------------------------------------------------------------------------------ boxes mode


def run_backend(job: BoxesJob, *, show_progress: bool = True) -> int:
    """The back-end path of ``raptor track``: load, track (writing poses.csv as it goes), write
    TUM files, print the summary and the evaluation."""
    from raptor.cli._common import progress
    from raptor.io import load_sequence, read_boxes
    from raptor.pipeline import PoseWriter, iter_frames, make_backend, write_tum_files

    sequence = load_sequence(job.sequence)
    boxes: BoxTable | None
    if job.boxes is not None:
        boxes = read_boxes(job.boxes, frames=sequence.frames, classes=sequence.classes)
    else:
        boxes = sequence.boxes
        if boxes is None:
            raise InputError(
                "missing boxes.csv (give --boxes FILE to track from another file)",
                job.sequence / "boxes.csv",
            )
    backend = make_backend(sequence, job.backend)
    out = job.outputs.out
    out.mkdir(parents=True, exist_ok=True)
    poses_path = out / "poses.csv"
    frames = iter_frames(backend, sequence.frames, boxes, path=str(job.boxes or sequence.root))
    with PoseWriter(poses_path) as writer:
        min_total = 200 if show_progress else 1 << 62
        for record in progress(frames, len(sequence.frames), "track", min_total):
            writer.write_frame(record)
    result = backend.result()
    tum = write_tum_files(result.poses, out / "tum")
    ego = job.backend.ego_poses
    print(f"raptor track: {sequence.root}" + (f" (ego poses: {ego})" if ego else ""))
    print(result.summary_text())
    print(f"wrote {poses_path} ({writer.rows} rows) and {len(tum)} TUM file(s) in {out / 'tum'}")
    _evaluate(sequence, result.poses, job.outputs)
    return 0


def _evaluate(sequence: Sequence | None, poses: PoseTable, outputs: Outputs) -> None:
    """Print the evaluation table and write metrics.json when the sequence has gt.csv."""
    if not outputs.evaluate or sequence is None or sequence.gt is None:
        return
    from raptor.eval import EvalConfig, evaluate, format_table, write_report

    report = evaluate(sequence, poses, EvalConfig(symmetric_classes=dict(outputs.symmetric)))
    print()
    print(format_table(report))
    written = write_report(report, outputs.out)
    print(f"wrote {outputs.out / 'metrics.json'} and {len(written)} report file(s)")


# ------------------------------------------------------------------------------ image loop


def run_images(job: ImageJob, *, show_progress: bool = True) -> int:
    """The image-loop path of ``raptor track``: open the input, choose the detector, run the
    loop with its sinks, then write and print the results."""
    from raptor.cli._common import progress
    from raptor.pipeline.loop import ImageLoop
    from raptor.pipeline.sources import SequenceSource, open_source

    source = open_source(
        job.source, camera_yaml=job.camera, image_topic=job.image_topic,
        camera_info_topic=job.camera_info_topic, fps=job.fps,
    )
    seq = source.sequence if isinstance(source, SequenceSource) else None
    classes = _classes(seq, job.objects)
    init = seq.init if seq is not None else None
    if job.loop.protocol and init is None:
        raise InputError("--protocol starts from init.csv, which the input does not have")
    detector, det_text = None, "none (protocol mode)"
    if not job.loop.protocol:
        detector, det_text = _detector(job, seq)
    use_init = job.loop.protocol or job.loop.backend.use_init is not False
    loop = ImageLoop(source.camera, classes, job.loop, detector, init=init if use_init else None)
    sinks, overlay = _sinks(job.outputs, source.camera, classes, seq)
    ego = job.loop.backend.ego_poses
    print(f"input: {source.description}; detector: {det_text}; tracker: {job.loop.tracker}"
          + (f"; ego poses: {ego}" if ego else ""), flush=True)
    total = source.length
    min_total = 100 if show_progress else 1 << 62
    try:
        result = loop.run(source, sinks,
                          progress=lambda frames: progress(frames, total, "track", min_total))
    finally:
        source.close()
    _report_images(job.outputs, result, loop, overlay)
    _evaluate(seq, result.poses, job.outputs)
    return 0


def _classes(seq: Sequence | None, objects: Path | None) -> dict[str, ObjectClass]:
    """The object library: the sequence's objects.yaml (updated by ``--objects``), else
    ``--objects`` or the built-in classes."""
    from raptor.objects import builtin_classes, load_objects

    if seq is not None:
        classes = dict(seq.classes)
        if objects is not None:
            classes.update(load_objects(objects))
        return classes
    return dict(load_objects(objects)) if objects else dict(builtin_classes())


def _detector(job: ImageJob, seq: Sequence | None) -> tuple[Detector, str]:
    """The loop's detector (:func:`~raptor.pipeline.detector_choice.choose_detector`); an
    oracle standing in for the requested model is announced in a banner."""
    from raptor.pipeline.detector_choice import choose_detector, rendered_root

    choice = choose_detector(job.detector, rendered_root(job.source,
                                                         None if seq is None else seq.root))
    if choice.fallback is not None:
        banner = "!" * 78
        print(f"{banner}\n!! {choice.fallback}:\n!! FALLING BACK TO THE ORACLE DETECTOR "
              "(ground-truth boxes of gt_boxes.csv).\n!! Detection quality is NOT being "
              f"measured in this run.\n{banner}", flush=True)
    return choice.detector, choice.description


def _sinks(outputs: Outputs, camera: Camera, classes: dict[str, ObjectClass],
           seq: Sequence | None) -> tuple[list[LoopSink], OverlaySink | None]:
    """poses.csv and boxes.csv sinks, and the overlay (video and / or window) when asked."""
    from raptor.pipeline.sinks import BoxCsvSink, OverlaySink, PoseCsvSink

    out = outputs.out
    out.mkdir(parents=True, exist_ok=True)
    sinks: list[LoopSink] = [PoseCsvSink(out / "poses.csv"), BoxCsvSink(out / "boxes.csv")]
    if outputs.video is None and not outputs.show:
        return sinks, None
    rate = 30.0
    if seq is not None and len(seq.frames.timestamp) > 1:
        rate = float(1.0 / max(float(sys.float_info.epsilon),
                               float(seq.frames.timestamp[1] - seq.frames.timestamp[0])))
    overlay = OverlaySink(camera, classes, outputs.video, fps=rate, show=outputs.show)
    sinks.append(overlay)
    return sinks, overlay


def _report_images(outputs: Outputs, result: LoopResult, loop: ImageLoop,
                   overlay: OverlaySink | None) -> None:
    """Write tum/ (and the bag), then print the summary and the per-stage timing."""
    from raptor.pipeline import write_tum_files

    out = outputs.out
    tum = write_tum_files(result.poses, out / "tum")
    print(result.summary.text())
    print(f"wrote {out / 'poses.csv'}, {out / 'boxes.csv'} and {len(tum)} TUM file(s) in "
          f"{out / 'tum'}")
    if overlay is not None and overlay.path is not None:
        print(f"wrote the overlay video {overlay.path}")
    if outputs.bag_out is not None:
        from raptor.pipeline.rosbag import write_pose_bag

        topics = write_pose_bag(outputs.bag_out, result.poses)
        print(f"wrote {outputs.bag_out} ({', '.join(topics.values()) or 'no poses'})")
    print()
    print("time per stage:")
    print(loop.timer.format_breakdown(result.summary.frames, result.wall_s))
    print(f"frame rate: {result.frame_rate:.1f} frames/s end to end")
