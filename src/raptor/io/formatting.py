"""Number and text formatting shared by every CSV writer: identical input gives byte-identical
files."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def format_float(x: float) -> str:
    """Float formatting used by all writers: ``%.10g`` (relative round-trip error < 1e-9)."""
    return f"{x:.10g}"


def format_timestamp(t: float) -> str:
    """Timestamp formatting: seconds with nanosecond resolution, trailing zeros dropped."""
    s = f"{t:.9f}"
    s = s.rstrip("0").rstrip(".")
    return "0" if s in ("", "-0") else s


def quote_field(s: str) -> str:
    """A CSV field: quoted (inner quotes doubled) when it holds a comma, quote, line break or
    surrounding whitespace, else as is."""
    if any(c in s for c in ',"\n\r') or s != s.strip():
        return '"' + s.replace('"', '""') + '"'
    return s


def float_cells(arr: np.ndarray, fmt: Callable[[float], str] = format_float,
                empty: np.ndarray | None = None) -> list[str]:
    """The cells of a float column, formatted with ``fmt``; empty where ``empty (m,)`` is True."""
    out = [fmt(x) for x in arr.tolist()]
    if empty is not None:
        for i in np.flatnonzero(empty).tolist():
            out[i] = ""
    return out


def int_cells(arr: np.ndarray) -> list[str]:
    """The cells of an integer column."""
    return [str(x) for x in arr.tolist()]


def text_cells(arr: np.ndarray) -> list[str]:
    """The cells of a text column, quoted where needed (:func:`quote_field`)."""
    return [quote_field(str(x)) for x in arr.tolist()]
