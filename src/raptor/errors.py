"""Error types raised at raptor's public boundary.

Every problem with user input is reported as an :class:`InputError` that names the file, the
line (1-based, when the problem is on a line) and what is wrong. The CLI prints these without a
traceback.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable
from pathlib import Path
from typing import Any


class RaptorError(Exception):
    """Base class of raptor's own errors."""


class InputError(RaptorError):
    """A bad input file or value.

    Attributes:
        path: The file at fault, or None when the problem is not tied to a file.
        line: 1-based line number in that file, or None.
        problem: Human-readable description of what is wrong.
    """

    def __init__(self, problem: str, path: str | Path | None = None, line: int | None = None):
        self.problem = problem
        self.path = Path(path) if path is not None else None
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        where = ""
        if self.path is not None:
            where = str(self.path)
            if self.line is not None:
                where += f", line {self.line}"
            where += ": "
        return f"{where}{self.problem}"


def num(x: Any) -> str:
    """A number as error messages show it: ``0.1``, ``3``, ``nan`` (never numpy 2's
    ``np.float64(0.1)``). Floats use the shortest text that reads back to the same value."""
    if isinstance(x, numbers.Integral):
        return str(int(x))
    try:
        return repr(float(x))
    except (TypeError, ValueError):
        return str(x)


def nums(values: Iterable[Any]) -> str:
    """A sequence of numbers as error messages show it: ``[0.1, 0.2, 3]``."""
    return "[" + ", ".join(num(v) for v in values) + "]"


class MissingExtraError(RaptorError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""

    def __init__(self, package: str, extra: str, purpose: str = ""):
        self.package = package
        self.extra = extra
        what = f" (needed for {purpose})" if purpose else ""
        super().__init__(
            f"{package} is not installed{what}. Install it with: "
            f"pip install 'raptor-tracker[{extra}]'"
        )


def require(module: str, extra: str, purpose: str = "") -> object:
    """Import an optional dependency, or raise :class:`MissingExtraError` naming the extra."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingExtraError(module.split(".")[0], extra, purpose) from exc
