"""``raptor evaluate SEQ POSES.csv [--out DIR] [--protocol pooled|nocs] [--symmetric CLASS=AXIS]``.

Prints the metrics table (overall, per class, per object); with ``--out`` also writes metrics.json,
errors.csv and the error CDF plots. (Front-end box evaluation, ``--boxes FILE``, is to be added
here as a separate option; the pose evaluation does not depend on it.)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from raptor.errors import InputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help="compare tracked poses with a sequence's ground truth",
        description=(
            "Match POSES.csv rows to SEQ/gt.csv by (frame, object_id) and report translation, "
            "rotation, in-plane / depth errors, coverage and the 5deg5cm share per object, per "
            "class and overall."
        ),
    )
    parser.add_argument(
        "sequence", type=Path, metavar="SEQ", help="sequence directory (with gt.csv)"
    )
    parser.add_argument("poses", type=Path, metavar="POSES.csv", help="estimated poses (poses.csv)")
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
    parser.set_defaults(run=run)


def parse_symmetric(items: list[str]) -> dict[str, str]:
    """``["quadrotor=z", ...]`` -> ``{"quadrotor": "z", ...}``."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, axis = item.partition("=")
        if not sep or not name or axis not in ("x", "y", "z", "none"):
            raise InputError(f"--symmetric expects CLASS=x|y|z|none, got {item!r}")
        out[name] = axis
    return out


def run(args: argparse.Namespace) -> int:
    from raptor.eval import EvalConfig, evaluate, format_table, write_report
    from raptor.io import load_sequence, read_poses

    config = EvalConfig(protocol=args.protocol, symmetric_classes=parse_symmetric(args.symmetric))
    sequence = load_sequence(args.sequence)
    poses = read_poses(args.poses, classes=sequence.classes)
    report = evaluate(sequence, poses, config)
    print(format_table(report))
    if args.out is not None:
        paths = write_report(report, args.out)
        print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0
