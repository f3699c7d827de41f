"""``raptor measure SEQ --out boxes.csv [--tracker NAME] [--init-box cx,cy,w,h,angle] [--seed N]``.

Runs a visual tracker over SEQ/images and writes angled boxes in the boxes.csv layout, ready for
``raptor track SEQ --boxes boxes.csv``. The first box is the projection of init.csv's pose (plus
uniform noise up to ``--init-noise`` of its w and h, NOCS protocol) unless ``--init-box`` is given.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from raptor.cli._common import parse_key_values
from raptor.errors import InputError

#: The subcommand: its name, one-line help and description.
NAME = "measure"
HELP = "track angled boxes through a sequence's images (front-end) -> boxes.csv"
DESCRIPTION = """\
Follow each object of SEQ (from init.csv, or --init-box) through SEQ/images with an angled-box
tracker and write boxes.csv (frame,timestamp,object_id,class,cx,cy,w,h,angle,score). Frames
where the tracker's score is below --min-score get no row."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sequence", type=Path, metavar="SEQ", help="sequence directory")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE",
                        help="output boxes.csv")
    parser.add_argument("--tracker", default="flow", metavar="NAME",
                        help="tracker: flow (default), csrt, kcf, mil, medianflow, mosse, "
                        "nano, vit, dasiamrpn (see raptor.frontend.track)")
    parser.add_argument("--model", action="append", default=[], metavar="KEY=PATH",
                        help="ONNX model file of a learned tracker, repeatable: nano "
                        "backbone=..., neckhead=...; vit net=...; dasiamrpn model=..., "
                        "kernel_cls1=..., kernel_r1=...")
    parser.add_argument("--init-box", default=None, metavar="cx,cy,w,h,angle",
                        help="first box (px, px, px, px, rad) instead of init.csv")
    parser.add_argument("--init-noise", type=float, default=0.05, metavar="SHARE",
                        help="uniform noise bound on the first box from init.csv, share of its "
                        "w and h (default 0.05)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the initial-box noise")
    parser.add_argument("--min-score", type=float, default=0.3, metavar="S",
                        help="drop frames with a tracker score below S (default 0.3)")


def parse_init_box(text: str) -> tuple[float, float, float, float, float]:
    """``"cx,cy,w,h,angle"`` -> 5 floats."""
    parts = text.split(",")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError as exc:
        raise InputError(f"--init-box expects 5 numbers cx,cy,w,h,angle, got {text!r}") from exc
    if len(vals) != 5:
        raise InputError(f"--init-box expects 5 numbers cx,cy,w,h,angle, got {len(vals)}")
    return (vals[0], vals[1], vals[2], vals[3], vals[4])


def parse_models(items: list[str]) -> dict[str, str]:
    """``["net=vit.onnx"]`` -> ``{"net": "vit.onnx"}``."""
    return parse_key_values(items, "--model", "KEY=PATH")


def run(args: argparse.Namespace) -> int:
    from raptor.cli._common import progress, quiet
    from raptor.frontend.track.measure import MeasureConfig, measure_sequence
    from raptor.io import load_sequence, write_boxes

    if not 0.0 <= args.min_score <= 1.0:
        raise InputError(f"--min-score must be in [0, 1], got {args.min_score}")
    if not 0.0 <= args.init_noise < 1.0:
        raise InputError(f"--init-noise must be in [0, 1), got {args.init_noise}")
    models = parse_models(args.model)
    config = MeasureConfig(
        tracker=args.tracker,
        tracker_config={"models": models} if models else {},
        init_box=parse_init_box(args.init_box) if args.init_box else None,
        init_noise=args.init_noise, seed=args.seed, min_score=args.min_score,
    )
    sequence = load_sequence(args.sequence, require_images=True)
    result = measure_sequence(
        sequence, config,
        progress=lambda it, n: progress(it, n, "measure", min_total=50, enabled=not quiet(args)))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_boxes(args.out, result.boxes)
    n_all = len(result.all_boxes)
    fps = n_all / result.seconds if result.seconds > 0 else float("inf")
    print(f"wrote {args.out}: {len(result.boxes)} boxes of {n_all} tracked frames "
          f"({args.tracker}, {fps:.0f} updates/s)")
    return 0
