"""``raptor evaluate SEQ POSES.csv [--out DIR] [--protocol pooled|nocs] [--symmetric CLASS=AXIS]
[--time-tolerance S]``.

Prints the metrics table (overall, per class, per object) and how the estimated rows were matched
to gt.csv (by frame, by timestamp, unmatched); with ``--out`` also writes metrics.json, errors.csv
and the error CDF plots. When POSES.csv has estimates and none of them matches a ground-truth row,
it stops with an error naming POSES.csv (exit status 2) and writes nothing. ``--boxes FILE`` also
scores front-end boxes; the pose evaluation does not depend on it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from raptor.cli._common import parse_key_values
from raptor.errors import InputError
from raptor.eval.config import TIMESTAMP_TOLERANCE_S

#: The subcommand: its name, one-line help and description.
NAME = "evaluate"
HELP = "compare tracked poses with a sequence's ground truth"
DESCRIPTION = """\
Match POSES.csv rows to SEQ/gt.csv by (frame, object_id) where their timestamps agree (within
--time-tolerance), else by timestamp (a dropped or extra frame shifts the frame numbers), and
report translation, rotation, in-plane / depth errors, coverage and the 5deg5cm share per object,
per class and overall, with how many rows matched by frame, by timestamp or not at all."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "sequence", type=Path, metavar="SEQ", help="sequence directory (with gt.csv)"
    )
    parser.add_argument("poses", type=Path, metavar="POSES.csv", nargs="?", default=None,
                        help="estimated poses (poses.csv); optional with --boxes")
    parser.add_argument(
        "--boxes", type=Path, default=None, metavar="FILE",
        help="also score front-end boxes (boxes.csv layout) against SEQ/gt_boxes.csv: rotated "
        "IoU, centre and angle error, frames until the score drops after leaving the view",
    )
    parser.add_argument(
        "--out", type=Path, default=None, metavar="DIR",
        help="write metrics.json, errors.csv and CDF plots (PNG) into DIR",
    )
    parser.add_argument(
        "--protocol", choices=("pooled", "nocs"), default="pooled",
        help="overall metrics: pool all frames (default) or average per class then over classes "
        "(NOCS-REAL275 / 6-PACK tables)",
    )
    parser.add_argument(
        "--symmetric", action="append", default=[], metavar="CLASS=AXIS",
        help="for evaluation only, treat CLASS as symmetric about AXIS (x, y, z) or as not "
        "symmetric (none); repeatable, e.g. --symmetric quadrotor=z",
    )
    parser.add_argument(
        "--time-tolerance", type=float, default=TIMESTAMP_TOLERANCE_S, metavar="S",
        help="seconds two timestamps may differ and still be the same frame "
        f"(default {TIMESTAMP_TOLERANCE_S:g})",
    )


def parse_symmetric(items: list[str]) -> dict[str, str]:
    """``["quadrotor=z", ...]`` -> ``{"quadrotor": "z", ...}``."""
    return parse_key_values(items, "--symmetric", "CLASS=x|y|z|none", ("x", "y", "z", "none"))


def _run_boxes(args: argparse.Namespace) -> None:
    from raptor.eval_boxes import evaluate_boxes, format_box_table, write_box_report
    from raptor.io import load_sequence, read_boxes

    sequence = load_sequence(args.sequence)
    if sequence.gt_boxes is None:
        raise InputError("gt_boxes.csv is missing (needed by --boxes)",
                         args.sequence / "gt_boxes.csv")
    boxes = read_boxes(args.boxes, frames=sequence.frames, classes=sequence.classes)
    report = evaluate_boxes(boxes, sequence.gt_boxes, sequence.n_frames)
    print(format_box_table(report))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        print(f"wrote {write_box_report(report, args.out / 'box_metrics.json')}")


def run(args: argparse.Namespace) -> int:
    from raptor.eval import EvalConfig, evaluate, format_table, write_report
    from raptor.io import load_sequence, read_poses

    if args.boxes is not None:
        _run_boxes(args)
        if args.poses is None:
            return 0
    if args.poses is None:
        raise InputError("give POSES.csv (or --boxes FILE)")

    config = EvalConfig(protocol=args.protocol, symmetric_classes=parse_symmetric(args.symmetric),
                        timestamp_tolerance_s=args.time_tolerance)
    sequence = load_sequence(args.sequence)
    poses = read_poses(args.poses, classes=sequence.classes)
    report = evaluate(sequence, poses, config)
    if report.matching is not None and report.matching.nothing_matched:
        raise InputError(report.matching.problem(), args.poses)
    print(format_table(report))
    if args.out is not None:
        paths = write_report(report, args.out)
        print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0
