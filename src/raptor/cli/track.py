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

import numpy as np

from raptor.errors import InputError

if TYPE_CHECKING:
    from collections.abc import Mapping

    from raptor.io import BoxTable, PoseTable, Sequence
    from raptor.pipeline import BackendConfig, BoxBackend, FrameRecord
    from raptor.pipeline.frames import FrameStamp
    from raptor.pipeline.outdir import RunDirectory


#: The subcommand: its name, one-line help and description.
NAME = "track"
HELP = "track objects from recorded boxes (back-end) or from images (the whole loop)"
DESCRIPTION = """\
Track every object of SEQ with one on-manifold UKF per object_id: from SEQ/boxes.csv (or --boxes:
boxes mode), or with the whole image loop (detector, tracker, filter) on a sequence's images, an
image folder, a video, a camera index or a ROS 1/2 bag; there the objects may start from given
boxes (--init-box, --select) without a detector. Writes OUT/poses.csv (status tracking /
predicted / lost and per-axis standard deviations) and OUT/tum/<object_id>.txt; evaluates against
SEQ/gt.csv when present. OUT belongs to one run: a second run on it fails, and the outputs of an
earlier run are replaced only with --overwrite."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sequence", type=Path, metavar="SEQ",
                        help="sequence directory (image loop: also an image folder, a video "
                        "file, a camera index or a ROS 1/2 bag)")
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
        "--cut-boxes", choices=("sides", "whole", "aside"), default=None,
        help="a box cut by the image border: update the filter with its sides in view, use it "
        "whole, or set it aside (default: sides in boxes mode, aside in the image loop, whose "
        "tracker boxes at the border are unreliable; docs/FILTER.md, \"Boxes cut by the "
        "border\")",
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
    parser.add_argument(
        "--overwrite", action="store_true",
        help="replace the outputs of an earlier run in OUT (and an existing --bag-out file); "
        "without it such an OUT is refused",
    )
    _add_image_args(parser)


def _add_image_args(parser: argparse.ArgumentParser) -> None:
    from raptor.cli.init_boxes import add_init_box_arguments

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
    g.add_argument("--detector", default=None, metavar="NAME|MODEL",
                   help="detector: default (the shipped model), oracle (SEQ/gt_boxes.csv of a "
                   "rendered sequence), auto (the default model if a probe on the rendered "
                   "sequence finds its objects, else the oracle, announced), none (no "
                   "detection: objects start from --init-box / --select or init.csv only), or "
                   "a .onnx / .pt model (default: default; with init boxes the run goes on "
                   "without it when it cannot be loaded)")
    g.add_argument("--tracker", default=None, metavar="NAME",
                   help="visual tracker (default: flow)")
    g.add_argument("--redetect", type=float, default=None, metavar="S",
                   help="periodic re-detection every S seconds (default 5)")
    g.add_argument("--min-score", type=float, default=None, metavar="X",
                   help="tracker score below which an object is re-detected (default 0.3)")
    g.add_argument("--min-confidence", type=float, default=None, metavar="X",
                   help="detection check: minimum detector confidence (default 0.5)")
    add_init_box_arguments(g)
    g.add_argument("--protocol", action="store_true",
                   help="NOCS / 6-PACK protocol: start from init.csv, no detection")
    g.add_argument("--classes", default=None, metavar="A,B",
                   help="classes of interest (default: every class of the object library)")
    g.add_argument("--max-per-class", type=int, default=None, metavar="N",
                   help="at most N objects of a class at once")
    g.add_argument("--ego", default=None, metavar="TUM",
                   help="camera poses T_world_cam (TUM) to filter in a world frame; 'auto' = "
                   "SEQ/camera_poses.txt (boxes mode and image loop)")
    g.add_argument("--camera-attitude", choices=("no_roll", "level", "free"), default=None,
                   help="without camera poses, what the upright prior assumes about the camera: "
                   "no_roll (the world's up in the camera's y-z plane: a hand-held camera), "
                   "level (also no pitch: a drone's camera), free (nothing); default: each "
                   "class's camera_attitude (level for quadrotor dynamics, else no_roll)")
    g.add_argument("--video", type=Path, default=None, metavar="OUT.mp4",
                   help="write an overlay video (boxes mode: needs the sequence's images)")
    g.add_argument("--show", action="store_true", help="show the overlay in a window")
    g.add_argument("--bag-out", type=Path, default=None, metavar="BAG",
                   help="also write the poses as a bag: PoseWithCovarianceStamped and the class "
                   "(std_msgs/String) per object, stamped exactly as the input images. BAG.bag: "
                   "ROS 1; BAG.mcap: MCAP; another path: a ROS 2 bag folder (sqlite3)")
    g.add_argument("--bag-format", choices=("ros1", "ros2", "mcap"), default=None,
                   help="format of --bag-out instead of the one its path implies")
    g.add_argument("--frame-id", default=None, metavar="ID",
                   help="frame_id of the --bag-out messages (default: the input bag's image "
                   "header frame_id, else camera)")


@dataclasses.dataclass(frozen=True)
class Outputs:
    """What ``raptor track`` writes besides poses.csv and tum/, and whether it evaluates."""

    out: Path
    evaluate: bool = True
    symmetric: tuple[tuple[str, str], ...] = ()
    video: Path | None = None
    show: bool = False
    bag_out: Path | None = None
    overwrite: bool = False
    bag_format: str | None = None
    frame_id: str | None = None


@dataclasses.dataclass(frozen=True)
class BoxesJob:
    """``raptor track`` on recorded boxes: the sequence, its boxes and the back-end's settings."""

    sequence: Path
    boxes: Path | None
    backend: BackendConfig
    outputs: Outputs


#: Options of the image loop only: (argparse dest, flag).
IMAGE_LOOP_FLAGS: tuple[tuple[str, str], ...] = (
    ("camera", "--camera"), ("objects", "--objects"), ("image_topic", "--image-topic"),
    ("camera_info_topic", "--camera-info-topic"), ("fps", "--fps"), ("detector", "--detector"),
    ("tracker", "--tracker"), ("redetect", "--redetect"), ("min_score", "--min-score"),
    ("min_confidence", "--min-confidence"), ("protocol", "--protocol"),
    ("classes", "--classes"), ("max_per_class", "--max-per-class"), ("show", "--show"),
    ("init_box", "--init-box"), ("select", "--select"), ("init_class", "--class"),
)


def given_flags(args: argparse.Namespace, flags: tuple[tuple[str, str], ...]) -> list[str]:
    """The flags of ``flags`` that the command line set (not None / False / empty)."""
    return [flag for dest, flag in flags if getattr(args, dest, None) not in (None, False, [])]


def run(args: argparse.Namespace) -> int:
    import signal

    from raptor.cli._common import quiet
    from raptor.cli.track_images import image_job, run_images

    mode, why = choose_mode(args.sequence, args.front_end, args.boxes)
    check_mode_flags(args, mode, why)
    print(f"raptor track: mode {mode} ({why})", flush=True)
    signal.signal(signal.SIGTERM, _terminate)  # finish the outputs as on Ctrl-C
    if mode == "boxes":
        return run_backend(boxes_job(args), show_progress=not quiet(args))
    return run_images(image_job(args), show_progress=not quiet(args))


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def check_mode_flags(args: argparse.Namespace, mode: str, why: str) -> None:
    """Refuse options that do not apply to the chosen mode.

    Raises:
        InputError: naming the flags and why they do not apply.
    """
    if mode == "boxes":
        ignored = given_flags(args, IMAGE_LOOP_FLAGS)
        if ignored:
            raise InputError(f"{', '.join(ignored)} only apply to the image loop, and this run "
                             f"tracks recorded boxes ({why})")
    elif args.boxes is not None:
        raise InputError(f"--boxes applies to boxes mode, and this run is the image loop ({why})")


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


def outputs_from_args(args: argparse.Namespace) -> Outputs:
    """The outputs a command line asks for, checked before any work starts."""
    from raptor.cli.evaluate import parse_symmetric
    from raptor.pipeline.outdir import check_output_file

    outputs = Outputs(out=args.out, evaluate=not args.no_eval,
                      symmetric=tuple(parse_symmetric(args.symmetric).items()),
                      video=args.video, show=bool(args.show), bag_out=args.bag_out,
                      overwrite=args.overwrite, bag_format=check_bag_out(args),
                      frame_id=args.frame_id)
    for path, option in ((outputs.bag_out, "--bag-out"), (outputs.video, "--video")):
        ros2_folder = option == "--bag-out" and path is not None and path.is_dir()
        if path is not None and not _inside(path, outputs.out) and not ros2_folder:
            check_output_file(path, option, overwrite=outputs.overwrite)
    return outputs


def _inside(path: Path, folder: Path) -> bool:
    return path.resolve().is_relative_to(folder.resolve())


def backend_from_args(args: argparse.Namespace, *, image_loop: bool) -> BackendConfig:
    """The back-end settings the options ask for (the configs validate the values)."""
    from raptor.cli._common import for_flag
    from raptor.filter import GateConfig, UKFConfig
    from raptor.objects import CameraAttitude
    from raptor.pipeline import BackendConfig, UprightPrior
    from raptor.pipeline.ego import resolve_ego_poses

    cut = args.cut_boxes or ("aside" if image_loop else "sides")
    gate = GateConfig(update_near_edge=cut == "whole" or (cut == "sides" and not image_loop),
                      partial_near_edge=cut == "sides")
    if args.gate_prob is not None:
        with for_flag("--gate-prob"):
            gate = dataclasses.replace(gate, probability=args.gate_prob)
    config = BackendConfig(
        ukf=UKFConfig(gate=gate),
        use_init=False if args.no_init else None,
        dynamics=args.dynamics,
        ego_poses=resolve_ego_poses(args.ego, args.sequence),
        upright=UprightPrior(camera=None if args.camera_attitude is None
                             else CameraAttitude(args.camera_attitude)),
    )
    if args.lost_after is not None:
        with for_flag("--lost-after"):
            config = dataclasses.replace(config, lost_after_s=args.lost_after)
    return config


def boxes_job(args: argparse.Namespace) -> BoxesJob:
    """The boxes-mode job of a ``raptor track`` command line."""
    return BoxesJob(sequence=args.sequence, boxes=args.boxes,
                    backend=backend_from_args(args, image_loop=False),
                    outputs=outputs_from_args(args))


# ------------------------------------------------------------------------------ boxes mode


def run_backend(job: BoxesJob, *, show_progress: bool = True) -> int:
    """The back-end path of ``raptor track``: load, track (writing poses.csv as it goes), write
    TUM files (and the bag and the overlay video when asked), print the summary and the
    evaluation. Interrupted (Ctrl-C, SIGTERM), it finishes the outputs of the frames done."""
    from raptor.cli._common import ego_text
    from raptor.io import load_sequence
    from raptor.pipeline import make_backend
    from raptor.pipeline.outdir import RunDirectory

    sequence = load_sequence(job.sequence)
    boxes = _boxes(job, sequence)
    if job.outputs.video is not None and not (sequence.root / "images").is_dir():
        raise InputError("--video draws on the sequence's images, and it has no images/",
                         sequence.root)
    backend = make_backend(sequence, job.backend)
    with RunDirectory(job.outputs.out, overwrite=job.outputs.overwrite) as run_dir:
        interrupted = _track_boxes(job, sequence, boxes, backend, run_dir, show_progress)
        result = backend.result()
        tum = finish_tum(run_dir, result.poses)
        ego = job.backend.ego_poses
        print(f"raptor track: {sequence.root}; {ego_text(ego, sequence.root)}")
        print(result.summary_text())
        print(f"wrote {run_dir.final('poses.csv')} ({len(result.poses.frame)} rows) and "
              f"{len(tum)} TUM file(s) in {run_dir.final('tum')}")
        write_bag(job.outputs, result.poses)
        if interrupted:
            print(f"raptor track: interrupted after {result.summary.frames} frames; the "
                  "outputs cover those frames", file=sys.stderr)
            return 130
        evaluate_and_report(sequence, result.poses, job.outputs, run_dir)
    return 0


def _boxes(job: BoxesJob, sequence: Sequence) -> BoxTable:
    from raptor.io import read_boxes

    if job.boxes is not None:
        return read_boxes(job.boxes, frames=sequence.frames, classes=sequence.classes)
    if sequence.boxes is None:
        raise InputError("missing boxes.csv (give --boxes FILE to track from another file)",
                         job.sequence / "boxes.csv")
    return sequence.boxes


def _track_boxes(job: BoxesJob, sequence: Sequence, boxes: BoxTable, backend: BoxBackend,
                 run_dir: RunDirectory, show_progress: bool) -> bool:
    """Step the back-end through the sequence, streaming poses.csv (and the overlay video);
    returns whether the run was interrupted. The streamed files are committed either way."""
    from raptor.cli._common import progress
    from raptor.pipeline import PoseWriter, iter_frames

    frames = iter_frames(backend, sequence.frames, boxes, path=str(job.boxes or sequence.root))
    overlay = _BoxOverlay(sequence, boxes, job.outputs, run_dir) if job.outputs.video else None
    interrupted = False
    try:
        with PoseWriter(run_dir.partial("poses.csv")) as writer:
            min_total = 200 if show_progress else 1 << 62
            for record in progress(frames, len(sequence.frames), "track", min_total):
                writer.write_frame(record)
                if overlay is not None:
                    overlay.write(record)
    except KeyboardInterrupt:
        interrupted = True
    if overlay is not None:
        overlay.close()
    run_dir.commit("poses.csv")
    return interrupted


class _BoxOverlay:
    """The overlay video of a boxes-mode run: each frame's estimates and recorded boxes drawn
    on the sequence's image."""

    def __init__(self, sequence: Sequence, boxes: BoxTable, outputs: Outputs,
                 run_dir: RunDirectory) -> None:
        from raptor.pipeline import group_boxes
        from raptor.pipeline.sinks import OverlaySink
        from raptor.pipeline.sources import SequenceSource

        assert outputs.video is not None
        self._frames = iter(SequenceSource(sequence.root))
        self._boxes = group_boxes(boxes)
        self._video = outputs.video
        self._target = staged_path(outputs.video)
        self.sink = OverlaySink(sequence.camera, sequence.classes, self._target,
                                fps=frame_rate(sequence))

    def write(self, record: FrameRecord) -> None:
        from raptor.pipeline.loop import LoopFrameResult, LoopMeasurement, Source
        from raptor.pipeline.track import Outcome

        frame = next(self._frames)
        outcome = {e.object_id: e.outcome for e in record.estimates}
        meas = tuple(
            LoopMeasurement(m.object_id, m.class_name, np.asarray(m.box, float), m.score,
                            Source.RECORDED, outcome.get(m.object_id) or Outcome.IGNORED,
                            outcome.get(m.object_id) in (Outcome.ACCEPTED, Outcome.INITIALISED))
            for m in self._boxes.get(record.frame, ())
        )
        self.sink.write(frame, LoopFrameResult(record.frame, record.timestamp, record, meas,
                                               (), False, {}, (), {}))

    def close(self) -> None:
        self.sink.close()
        commit_staged(self._video, self._target)
        if self.sink.writer is not None:
            print(f"wrote the overlay video {self._video} ({self.sink.writer.codec})")


def staged_path(path: Path) -> Path:
    """Where an output file the user named is written until complete: its partial name."""
    from raptor.pipeline.outdir import partial_name

    return path.with_name(partial_name(path.name))


def commit_staged(path: Path, staged: Path) -> None:
    """Rename a complete staged output to the name the user gave."""
    import os

    if staged.exists():
        os.replace(staged, path)


def frame_rate(sequence: Sequence) -> float:
    """Frames per second of a sequence from its first two timestamps (30 with fewer frames)."""
    ts = sequence.frames.timestamp
    if len(ts) > 1:
        return float(1.0 / max(float(sys.float_info.epsilon), float(ts[1] - ts[0])))
    return 30.0


def finish_tum(run_dir: RunDirectory, poses: PoseTable) -> dict[int, Path]:
    """Write tum/ under its partial name and commit it; the final paths by object id."""
    from raptor.pipeline import write_tum_files

    written = write_tum_files(poses, run_dir.partial("tum"))
    run_dir.commit("tum")
    return {oid: run_dir.final("tum") / p.name for oid, p in written.items()}


def check_bag_out(args: argparse.Namespace) -> str | None:
    """The format of ``--bag-out`` (``ros1`` | ``ros2`` | ``mcap``; None without it), checked
    before the run: the path and ``--bag-format`` agree; an existing folder is replaced only
    with ``--overwrite`` and only when it is a ROS 2 bag (metadata.yaml)."""
    bag, fmt, frame_id = args.bag_out, args.bag_format, args.frame_id
    if bag is None:
        if fmt is not None or frame_id is not None:
            raise InputError("--bag-format and --frame-id apply to --bag-out, which is not given")
        return None
    from raptor.pipeline.rosbag import bag_format_for

    resolved = bag_format_for(bag, fmt)
    if bag.is_dir():
        if not args.overwrite:
            raise InputError("--bag-out exists (pass --overwrite to replace it)", bag)
        if not (bag / "metadata.yaml").is_file():
            raise InputError("--bag-out names a folder that is not a ROS 2 bag (no "
                             "metadata.yaml): not replacing it", bag)
    return resolved


def write_bag(outputs: Outputs, poses: PoseTable,
              stamps: Mapping[int, FrameStamp] | None = None) -> None:
    """The poses as a bag (``--bag-out``), written in a staging folder next to it and moved to
    its name when complete. ``stamps`` (frame index -> the input frame's exact stamp and frame
    id, from a :class:`~raptor.pipeline.sinks.StampSink`) stamp the messages; without them (boxes
    mode) the rows' timestamps are converted to ns once."""
    if outputs.bag_out is None:
        return
    import os
    import shutil

    from raptor.pipeline.rosbag import bag_format_for, write_pose_bag

    bag = outputs.bag_out
    fmt = bag_format_for(bag, outputs.bag_format)
    staging = staged_path(bag)
    if staging.is_dir():
        shutil.rmtree(staging)
    elif staging.exists():
        staging.unlink()
    staging.mkdir(parents=True)
    topics = write_pose_bag(staging / bag.name, poses, outputs.frame_id, bag_format=fmt,
                            stamps=stamps)
    if bag.is_dir():
        shutil.rmtree(bag)
    os.replace(staging / bag.name, bag)
    staging.rmdir()
    print(f"wrote {bag} ({fmt}; {', '.join(topics.values()) or 'no poses'}, with a "
          "class topic per object)")


def evaluate_and_report(sequence: Sequence | None, poses: PoseTable, outputs: Outputs,
                        run_dir: RunDirectory) -> None:
    """Print the evaluation table and write metrics.json, errors.csv and the CDF plots when the
    sequence has gt.csv."""
    if not outputs.evaluate or sequence is None or sequence.gt is None:
        return
    from raptor.eval import EvalConfig, evaluate, format_table, write_report

    report = evaluate(sequence, poses, EvalConfig(symmetric_classes=dict(outputs.symmetric)))
    print()
    print(format_table(report))
    write_report(report, run_dir.partial("report"))
    written = run_dir.commit_contents("report")
    print(f"wrote {run_dir.final('metrics.json')} and {len(written)} report file(s)")
