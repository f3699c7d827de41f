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
        ukf = dataclasses.replace(ukf, gate_probability=options.gate_probability)
    base = BackendConfig()
    return BackendConfig(
        ukf=ukf,
        lost_after_s=base.lost_after_s if options.lost_after_s is None else options.lost_after_s,
        use_init=options.use_init,
        dynamics=options.dynamics,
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
    print(f"raptor track: {sequence.root}")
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
    return run_backend(options_from_args(args))
