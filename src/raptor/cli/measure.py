"""``raptor measure INPUT --out boxes.csv [--tracker NAME] [--init-box BOX|FILE] [--select]
[--class NAME] [--camera YAML] [--objects YAML] [--seed N]``.

Runs a visual tracker over the frames of INPUT (a sequence's images, an image folder, a video:
the frame sources of ``raptor track``) and writes angled boxes in the boxes.csv layout, ready for
``raptor track SEQ --boxes boxes.csv``. The first boxes are ``--init-box`` / ``--select`` when
given, else the projection of init.csv's poses (plus uniform noise up to ``--init-noise`` of their
w and h, NOCS protocol).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from raptor.cli._common import parse_key_values
from raptor.errors import InputError

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

    from raptor.cli.init_boxes import InitBoxRequest
    from raptor.frontend.track.measure import BoxMeasurer, MeasureConfig
    from raptor.io import InitBox, Sequence
    from raptor.objects import ObjectClass
    from raptor.pipeline.frames import Frame
    from raptor.pipeline.sources import FrameSource

#: The subcommand: its name, one-line help and description.
NAME = "measure"
HELP = "track angled boxes through a sequence's images or a video (front-end) -> boxes.csv"
DESCRIPTION = """\
Follow each object of INPUT (from --init-box / --select, or a sequence's init.csv) through its
frames with an angled-box tracker and write boxes.csv
(frame,timestamp,object_id,class,cx,cy,w,h,angle,score). INPUT is a sequence directory, an image
folder or a video file (with --camera). Frames where the tracker's score is below --min-score get
no row."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from raptor.cli.init_boxes import add_init_box_arguments

    parser.add_argument("sequence", type=Path, metavar="INPUT",
                        help="sequence directory, image folder or video file")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE",
                        help="output boxes.csv")
    parser.add_argument("--tracker", default="flow", metavar="NAME",
                        help="tracker: flow (default), csrt, kcf, mil, medianflow, mosse, "
                        "nano, vit, dasiamrpn (see raptor.frontend.track)")
    parser.add_argument("--model", action="append", default=[], metavar="KEY=PATH",
                        help="ONNX model file of a learned tracker, repeatable: nano "
                        "backbone=..., neckhead=...; vit net=...; dasiamrpn model=..., "
                        "kernel_cls1=..., kernel_r1=...")
    add_init_box_arguments(parser, extra_help=(
        " Instead of init.csv's poses. The five-number form is the one this option had "
        "before; on a sequence with init.csv a single box without a class is init.csv's "
        "first object"))
    parser.add_argument("--camera", type=Path, default=None, metavar="YAML",
                        help="camera.yaml of an image folder or a video")
    parser.add_argument("--objects", type=Path, default=None, metavar="YAML",
                        help="objects.yaml (default: the sequence's, else the built-in classes)")
    parser.add_argument("--fps", type=float, default=None, metavar="F",
                        help="frame rate of a folder / video without timing")
    parser.add_argument("--init-noise", type=float, default=0.05, metavar="SHARE",
                        help="uniform noise bound on the first box from init.csv, share of its "
                        "w and h (default 0.05)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the initial-box noise")
    parser.add_argument("--min-score", type=float, default=0.3, metavar="S",
                        help="drop frames with a tracker score below S (default 0.3)")


def parse_models(items: list[str]) -> dict[str, str]:
    """``["net=vit.onnx"]`` -> ``{"net": "vit.onnx"}``."""
    return parse_key_values(items, "--model", "KEY=PATH")


def run(args: argparse.Namespace) -> int:
    from raptor.cli._common import progress, quiet
    from raptor.cli.init_boxes import check_display, init_box_request
    from raptor.cli.track_images import object_library
    from raptor.frontend.track.measure import BoxMeasurer, MeasureConfig
    from raptor.io import write_boxes
    from raptor.pipeline.sources import SequenceSource, open_source

    if not 0.0 <= args.min_score <= 1.0:
        raise InputError(f"--min-score must be in [0, 1], got {args.min_score}")
    if not 0.0 <= args.init_noise < 1.0:
        raise InputError(f"--init-noise must be in [0, 1), got {args.init_noise}")
    models = parse_models(args.model)
    config = MeasureConfig(
        tracker=args.tracker, tracker_config={"models": models} if models else {},
        init_noise=args.init_noise, seed=args.seed, min_score=args.min_score,
    )
    request = init_box_request(args)
    measurer = BoxMeasurer(config)
    source = open_source(args.sequence, camera_yaml=args.camera, fps=args.fps)
    try:
        seq = source.sequence if isinstance(source, SequenceSource) else None
        if seq is not None and args.camera is not None:
            raise InputError("--camera does not apply: the sequence has its own camera.yaml")
        classes = object_library(seq, args.objects)
        if request.select:
            check_display()
        measurer.add(_starts(request, seq, classes, source, config))
        frames = _frames(request, source, measurer, classes)
        for frame in progress(frames, source.length, "measure", min_total=50,
                              enabled=not quiet(args)):
            measurer.step(frame)
    finally:
        source.close()
    result = measurer.result()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_boxes(args.out, result.boxes)
    n_all = len(result.all_boxes)
    fps = n_all / result.seconds if result.seconds > 0 else float("inf")
    print(f"wrote {args.out}: {len(result.boxes)} boxes of {n_all} tracked frames "
          f"({args.tracker}, {fps:.0f} updates/s)")
    return 0


def _starts(request: InitBoxRequest, seq: Sequence | None, classes: Mapping[str, ObjectClass],
            source: FrameSource, config: MeasureConfig) -> tuple[InitBox, ...]:
    """The first boxes: the given ones (an inline box without a class, on a sequence with
    init.csv and without ``--class``, is the object of init.csv's first row, as before), else
    init.csv's projected poses with noise."""
    from dataclasses import replace

    from raptor.frontend.track.measure import init_boxes_from_init_csv

    if request.select:
        request.resolve(classes)  # the class is known before the window opens
        return ()
    if request.boxes:
        boxes = request.boxes
        ini = seq.init if seq is not None else None
        if (ini is not None and len(ini) and len(boxes) == 1 and not request.from_file
                and boxes[0].class_name is None and request.class_name is None):
            boxes = (replace(boxes[0], object_id=int(ini.object_id[0]),
                             class_name=str(ini.class_name[0])),)
        return replace(request, boxes=boxes).resolve(classes, source.length)
    if seq is None:
        raise InputError("give the first box (--init-box x0,y0,x1,y1[,class], --init-box FILE "
                         "or --select): the input is not a sequence with init.csv")
    return init_boxes_from_init_csv(seq, config.init_noise, config.seed)


def _frames(request: InitBoxRequest, source: FrameSource, measurer: BoxMeasurer,
            classes: Mapping[str, ObjectClass]) -> Iterable[Frame]:
    """The frames to measure on; with ``--select`` the box drawn on the first one starts the
    object there."""
    if not request.select:
        return source
    from raptor.cli.init_boxes import SelectOnFirstFrame, selected_init_box

    return SelectOnFirstFrame(source, lambda frame: measurer.add(
        [selected_init_box(frame, classes, request.class_name)]))
