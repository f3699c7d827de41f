"""``raptor track`` on images: the whole image loop on a sequence, an image folder, a video, a
camera or a ROS bag (the parser and boxes mode are in :mod:`raptor.cli.track`)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from raptor.cli.init_boxes import InitBoxRequest
from raptor.cli.track import (
    Outputs,
    backend_from_args,
    commit_staged,
    evaluate_and_report,
    finish_tum,
    frame_rate,
    outputs_from_args,
    staged_path,
    write_bag,
)
from raptor.errors import InputError

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

    from raptor.camera import Camera
    from raptor.frontend.detect import Detector
    from raptor.io import InitBox, PoseTable, Sequence
    from raptor.objects import ObjectClass
    from raptor.pipeline import LoopConfig, LoopResult, LoopSink
    from raptor.pipeline.frames import Frame, FrameStamp
    from raptor.pipeline.loop import ImageLoop
    from raptor.pipeline.outdir import RunDirectory
    from raptor.pipeline.sinks import OverlaySink
    from raptor.pipeline.sources import FrameSource


@dataclasses.dataclass(frozen=True)
class ImageJob:
    """``raptor track`` on images: the input, how to read it, the detector, the loop and the
    objects' first boxes. ``detector`` None is the default model, which a run that starts from
    init boxes may go without when it cannot be loaded."""

    source: str
    loop: LoopConfig
    outputs: Outputs
    detector: str | None = None
    camera: Path | None = None
    objects: Path | None = None
    image_topic: str | None = None
    camera_info_topic: str | None = None
    fps: float | None = None
    init: InitBoxRequest = dataclasses.field(default_factory=InitBoxRequest)


def image_job(args: argparse.Namespace) -> ImageJob:
    """The image-loop job of a ``raptor track`` command line (unset options take the loop's
    defaults)."""
    from raptor.cli._common import for_flag
    from raptor.cli.init_boxes import init_box_request
    from raptor.frontend.detect.checks import DetectionCheckConfig
    from raptor.pipeline import LoopConfig

    checks = DetectionCheckConfig()
    if args.min_confidence is not None:
        with for_flag("--min-confidence"):
            checks = dataclasses.replace(checks, min_score=args.min_confidence)
    classes = None
    if args.classes:
        classes = tuple(c.strip() for c in args.classes.split(",") if c.strip())
    loop = LoopConfig(backend=backend_from_args(args, image_loop=True), checks=checks,
                      protocol=bool(args.protocol), classes_of_interest=classes)
    for value, flag, field in ((args.tracker, "--tracker", "tracker"),
                               (args.redetect, "--redetect", "redetect_period_s"),
                               (args.min_score, "--min-score", "tracker_min_score"),
                               (args.max_per_class, "--max-per-class", "max_tracks_per_class")):
        if value is not None:
            with for_flag(flag):
                loop = dataclasses.replace(loop, **{field: value})
    return ImageJob(
        source=str(args.sequence), loop=loop, outputs=outputs_from_args(args),
        detector=args.detector, camera=args.camera, objects=args.objects,
        image_topic=args.image_topic, camera_info_topic=args.camera_info_topic, fps=args.fps,
        init=init_box_request(args),
    )


def check_source_flags(job: ImageJob, source: FrameSource) -> None:
    """Refuse input options that the opened input does not use.

    Raises:
        InputError: naming the option and why it does not apply.
    """
    from raptor.pipeline.sources import FolderSource, SequenceSource, VideoSource

    is_seq = isinstance(source, SequenceSource)
    is_bag = type(source).__name__ == "BagSource"
    if is_seq and job.camera is not None:
        raise InputError("--camera does not apply: the sequence has its own camera.yaml")
    if is_seq and job.fps is not None:
        raise InputError("--fps does not apply: the sequence's frames.csv has the timing")
    if is_bag and job.fps is not None:
        raise InputError("--fps does not apply: the bag's messages carry their stamps")
    if is_bag and job.camera is not None and job.camera_info_topic is not None:
        raise InputError("--camera and --camera-info-topic both give the camera: use one")
    topics = [f for f, v in (("--image-topic", job.image_topic),
                             ("--camera-info-topic", job.camera_info_topic)) if v is not None]
    if topics and not is_bag:
        kind = ("a sequence" if is_seq else "a video" if isinstance(source, VideoSource)
                else "an image folder" if isinstance(source, FolderSource) else "a camera")
        raise InputError(f"{', '.join(topics)} only apply to bags, and the input is {kind}")


def run_images(job: ImageJob, *, show_progress: bool = True) -> int:
    """The image-loop path of ``raptor track``: open the input, choose the detector, run the
    loop with its sinks, then write and print the results. Interrupted (Ctrl-C, SIGTERM), it
    finishes the outputs of the frames done."""
    from raptor.pipeline.loop import ImageLoop
    from raptor.pipeline.outdir import RunDirectory
    from raptor.pipeline.sources import SequenceSource, open_source

    source = open_source(
        job.source, camera_yaml=job.camera, image_topic=job.image_topic,
        camera_info_topic=job.camera_info_topic, fps=job.fps,
    )
    try:
        check_source_flags(job, source)
        seq = source.sequence if isinstance(source, SequenceSource) else None
        classes = object_library(seq, job.objects)
        boxes = _init_boxes(job, source, classes)
        init = seq.init if seq is not None else None
        if job.loop.protocol and init is None:
            raise InputError("--protocol starts from init.csv, which the input does not have")
        use_init = job.loop.protocol or job.loop.backend.use_init is not False
        if job.init.given and init is not None and use_init:
            print("init.csv is not used: the objects start from the init boxes", flush=True)
            use_init = False
        detector, det_text = None, "none (protocol mode)"
        if not job.loop.protocol:
            detector, det_text = _detector(job, seq, has_init=job.init.given or (
                init is not None and use_init))
        loop = ImageLoop(source.camera, classes, job.loop, detector,
                         init=init if use_init else None, init_boxes=boxes)
        _say_undetectable(loop, boxes, job.init)
        frames = _frames(job, source, loop)
        with RunDirectory(job.outputs.out, overwrite=job.outputs.overwrite) as run_dir:
            return _run_loop(job, loop, source, run_dir, seq, det_text, show_progress, frames)
    finally:
        source.close()


def _init_boxes(job: ImageJob, source: FrameSource, classes: Mapping[str, ObjectClass]
                ) -> tuple[InitBox, ...]:
    """The run's init boxes, resolved against the object library and the input's length; says
    how the run starts from them."""
    if not job.init.given:
        return ()
    if job.loop.protocol:
        raise InputError("--protocol starts from init.csv: --init-box and --select do not apply")
    if job.init.select:
        from raptor.cli.init_boxes import check_display

        check_display()
    boxes = job.init.resolve(classes, source.length)
    what = ", ".join(f"#{b.object_id} {b.class_name} in frame {b.frame}" for b in boxes)
    print(f"init boxes: {what or 'drawn on the first frame (--select)'}. The tracker starts "
          "on each box and the filter from it; the detector is not needed for them (when it "
          "runs, detections of their class also correct them), and a lost one keeps its "
          "tracker, which re-acquires it", flush=True)
    return boxes


def _say_undetectable(loop: ImageLoop, boxes: tuple[InitBox, ...],
                      request: InitBoxRequest) -> None:
    """Say which init-box classes the detector cannot report (re-detection cannot help them)."""
    names = {str(b.class_name) for b in boxes}
    if request.select:
        names.add(request.class_name or (next(iter(loop.classes)) if len(loop.classes) == 1
                                         else ""))
    blind = sorted(names & set(loop.undetectable_classes))
    if blind:
        print(f"no detection for class(es) {', '.join(blind)} (the detector does not report "
              "them): their objects are followed by their tracker alone, with no "
              "re-detection; a lost one is re-acquired by its tracker", flush=True)


def _frames(job: ImageJob, source: FrameSource, loop: ImageLoop) -> Iterable[Frame]:
    """The frames the loop runs on: the source, whose first frame first takes the box drawn
    on it with ``--select``."""
    if not job.init.select:
        return source
    from raptor.cli.init_boxes import SelectOnFirstFrame, selected_init_box

    def on_first(frame: Frame) -> None:
        loop.add_init_boxes([selected_init_box(frame, loop.classes, job.init.class_name)])

    return SelectOnFirstFrame(source, on_first)


def _run_loop(job: ImageJob, loop: ImageLoop, source: FrameSource, run_dir: RunDirectory,
              seq: Sequence | None, det_text: str, show_progress: bool,
              frames: Iterable[Frame]) -> int:
    from raptor.cli._common import ego_text, progress
    from raptor.io import read_poses
    from raptor.pipeline.sinks import StampSink

    sinks, overlay = _sinks(job.outputs, run_dir, source.camera, loop.classes, seq)
    stamps = StampSink()  # each frame's exact input stamp and frame id, for --bag-out
    sinks.insert(0, stamps)  # first: every frame poses.csv has, also when interrupted
    ego = job.loop.backend.ego_poses
    print(f"input: {source.description}; detector: {det_text}; tracker: {job.loop.tracker}; "
          f"{ego_text(ego, seq.root if seq is not None else None)}", flush=True)
    total = source.length
    min_total = 100 if show_progress else 1 << 62
    result = None
    try:
        result = loop.run(frames, sinks,
                          progress=lambda frames: progress(frames, total, "track", min_total))
    except KeyboardInterrupt:
        pass  # the sinks are closed: finish the outputs of the frames done
    for name in ("poses.csv", "boxes.csv"):
        run_dir.commit(name)
    if overlay is not None and overlay.path is not None and job.outputs.video is not None:
        commit_staged(job.outputs.video, overlay.path)
    if result is None:
        poses = read_poses(run_dir.final("poses.csv"))
        _finish(job.outputs, run_dir, poses, stamps.stamps)
        print(f"raptor track: interrupted after {len(set(poses.frame.tolist()))} frames; the "
              "outputs cover those frames", file=sys.stderr)
        return 130
    _finish(job.outputs, run_dir, result.poses, stamps.stamps)
    _report(result, loop, overlay, job.outputs)
    evaluate_and_report(seq, result.poses, job.outputs, run_dir)
    return 0


def _finish(outputs: Outputs, run_dir: RunDirectory, poses: PoseTable,
            stamps: Mapping[int, FrameStamp]) -> None:
    finish_tum(run_dir, poses)
    write_bag(outputs, poses, stamps)


def object_library(seq: Sequence | None, objects: Path | None) -> dict[str, ObjectClass]:
    """The object library: the sequence's objects.yaml (updated by ``--objects``), else
    ``--objects`` or the built-in classes."""
    from raptor.objects import builtin_classes, load_objects

    if seq is not None:
        classes = dict(seq.classes)
        if objects is not None:
            classes.update(load_objects(objects))
        return classes
    return dict(load_objects(objects)) if objects else dict(builtin_classes())


def _detector(job: ImageJob, seq: Sequence | None, *, has_init: bool
              ) -> tuple[Detector | None, str]:
    """The loop's detector (:func:`~raptor.pipeline.detector_choice.choose_detector`); an
    oracle standing in for the requested model is announced in a banner. ``none``: no
    detector (needs ``has_init``: objects that start from init boxes or init.csv); without
    ``--detector``, a run with ``has_init`` goes on without the default model when it cannot
    be loaded, and says so."""
    from raptor.errors import RaptorError
    from raptor.pipeline.detector_choice import choose_detector, rendered_root

    spec = job.detector or "default"
    if spec == "none":
        if not has_init:
            raise InputError("--detector none: nothing would start the objects; give "
                             "--init-box or --select (or a sequence with init.csv)")
        return None, "none (--detector none: the objects start from their init boxes)"
    try:
        choice = choose_detector(spec, rendered_root(job.source,
                                                     None if seq is None else seq.root))
    except RaptorError as exc:
        if job.detector is not None or not has_init:
            raise
        return None, f"none (the default detector cannot be loaded: {exc})"
    if choice.fallback is not None:
        banner = "!" * 78
        print(f"{banner}\n!! {choice.fallback}:\n!! FALLING BACK TO THE ORACLE DETECTOR "
              "(ground-truth boxes of gt_boxes.csv).\n!! Detection quality is NOT being "
              f"measured in this run.\n{banner}", flush=True)
    return choice.detector, choice.description


def _sinks(outputs: Outputs, run_dir: RunDirectory, camera: Camera,
           classes: dict[str, ObjectClass], seq: Sequence | None
           ) -> tuple[list[LoopSink], OverlaySink | None]:
    """poses.csv and boxes.csv sinks (under their partial names), and the overlay (video under
    its partial name, and / or a window) when asked."""
    from raptor.pipeline.sinks import BoxCsvSink, OverlaySink, PoseCsvSink

    sinks: list[LoopSink] = [PoseCsvSink(run_dir.partial("poses.csv")),
                             BoxCsvSink(run_dir.partial("boxes.csv"))]
    if outputs.video is None and not outputs.show:
        return sinks, None
    rate = 30.0 if seq is None else frame_rate(seq)
    video = None if outputs.video is None else staged_path(outputs.video)
    overlay = OverlaySink(camera, classes, video, fps=rate, show=outputs.show)
    sinks.append(overlay)
    return sinks, overlay


def _report(result: LoopResult, loop: ImageLoop, overlay: OverlaySink | None,
            outputs: Outputs) -> None:
    """Print the summary, what was written and the per-stage timing."""
    out = outputs.out
    print(result.summary.text())
    print(f"wrote {out / 'poses.csv'}, {out / 'boxes.csv'} and the TUM file(s) in "
          f"{out / 'tum'}")
    if overlay is not None and outputs.video is not None:
        codec = "" if overlay.writer is None else f" ({overlay.writer.codec})"
        print(f"wrote the overlay video {outputs.video}{codec}")
    print()
    print("time per stage:")
    print(loop.timer.format_breakdown(result.summary.frames, result.wall_s))
    print(f"frame rate: {result.frame_rate:.1f} frames/s end to end")
