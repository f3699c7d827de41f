"""The ``raptor`` command line.

Each subcommand lives in its own module in this package and exposes::

    NAME, HELP, DESCRIPTION: str          # the subcommand's name, one-line help, description
    def add_arguments(parser: argparse.ArgumentParser) -> None
    def run(args: argparse.Namespace) -> int
        # converts args to typed config, calls the library, prints; progress bars only when
        # not args.quiet (raptor -q / --quiet, before or after COMMAND)

The CLI never passes the namespace into the library. :class:`raptor.errors.RaptorError` raised by
the library is printed as ``raptor: error: <message>`` with exit code 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from raptor import __version__
from raptor.errors import RaptorError

#: Subcommand modules, in the order ``raptor --help`` lists them.
SUBCOMMANDS: tuple[str, ...] = (
    "simulate",
    "measure",
    "detect",
    "track",
    "evaluate",
    "train_detector",
    "classes",
)


QUIET_HELP = ("no progress bars (they are drawn only when stderr is a terminal, with the "
              "rate and the time left)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="raptor",
        description="Monocular 6DoF object pose tracking from angled boxes (MSL-RAPTOR design).",
    )
    parser.add_argument("--version", action="version", version=f"raptor {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"raptor.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"raptor.cli.{name}":
                continue  # subcommand not available in this build
            raise
        sub = subparsers.add_parser(module.NAME, help=module.HELP,
                                    description=module.DESCRIPTION)
        module.add_arguments(sub)
        # also after the subcommand; SUPPRESS keeps a `raptor -q CMD` from being reset
        sub.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                         help=QUIET_HELP)
        sub.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    import logging

    level = logging.WARNING
    if args.verbose:
        level = logging.DEBUG if args.verbose >= 2 else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        rc: int = args.run(args)
    except RaptorError as exc:
        print(f"raptor: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("raptor: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (`raptor track ... | head`): stop quietly, as Unix
        # tools do; further writes (and the interpreter's final flush) go to /dev/null
        _silence_stdout()
        return 141
    return rc


def _silence_stdout() -> None:
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout is not a real file (tests)
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
