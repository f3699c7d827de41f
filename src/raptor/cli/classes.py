"""``raptor classes [--objects FILE]``: list object classes (size, symmetry, points, dynamics)."""

from __future__ import annotations

import argparse
from pathlib import Path

from raptor.objects import ObjectClass, builtin_classes, load_objects

HELP = "list the built-in object classes, or those of an objects.yaml"


#: The subcommand: its name, one-line help and description.
NAME = "classes"
DESCRIPTION = (
    HELP + ": size (m), symmetry axis, up axis, number of points, dynamics, "
    "detection aspect-ratio bounds."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--objects",
        type=Path,
        metavar="FILE",
        help="an objects.yaml to list instead of the built-in library",
    )


def format_table(classes: dict[str, ObjectClass]) -> str:
    """A fixed-width table of the classes, one row each."""
    header = ("class", "size x,y,z (m)", "symmetry", "up", "points", "dynamics", "aspect w/h")
    rows = [header]
    for name, c in classes.items():
        aspect = "-" if c.aspect_ratio is None else f"{c.aspect_ratio[0]:g}-{c.aspect_ratio[1]:g}"
        rows.append(
            (
                name,
                " x ".join(f"{s:.3g}" for s in c.size),
                c.symmetry or "none",
                c.up or "-",
                str(len(c.points)),
                c.dynamics,
                aspect,
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = [
        "  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip() for r in rows
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    objects: Path | None = args.objects
    classes = builtin_classes() if objects is None else load_objects(objects)
    print(format_table(classes))
    return 0
