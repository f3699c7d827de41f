"""Small helpers shared by the subcommand modules (progress bars, ``KEY=VALUE`` options)."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TypeVar

T = TypeVar("T")


def progress(
    items: Iterable[T], total: int | None, label: str, min_total: int = 200, *,
    enabled: bool = True, unit: str = "frame",
) -> Iterator[T]:
    """Yield ``items`` while a tqdm progress bar (count, rate, elapsed and ETA) on stderr
    follows them.

    The bar is drawn only when ``enabled`` (``raptor -q`` turns it off), ``total`` is known
    and ``>= min_total`` (short runs stay quiet) and stderr is a terminal: a redirected log
    or a pipe gets nothing (no carriage-return updates in files).
    """
    show = (enabled and total is not None and total >= min_total
            and isatty(sys.stderr))
    if not show:
        yield from items
        return
    from tqdm import tqdm

    yield from tqdm(items, total=total, desc=label, file=sys.stderr, unit=unit,
                    dynamic_ncols=True, leave=True)


def isatty(stream: object) -> bool:
    method = getattr(stream, "isatty", None)
    try:
        return bool(method()) if callable(method) else False
    except (OSError, ValueError):  # a closed stream
        return False


def quiet(args: object) -> bool:
    """Whether the command line asked for no progress bars (``raptor -q`` / ``--quiet``)."""
    return bool(getattr(args, "quiet", False))


def parse_key_values(
    items: list[str], option: str, form: str, allowed: tuple[str, ...] | None = None
) -> dict[str, str]:
    """``["a=1", "b=2"]`` -> ``{"a": "1", "b": "2"}`` for a repeatable ``--option KEY=VALUE``.

    Raises :class:`raptor.errors.InputError` (``"<option> expects <form>, got '<item>'"``) for an
    item without ``=``, with an empty side, or, when ``allowed`` is given, whose value is not one
    of ``allowed``.
    """
    from raptor.errors import InputError

    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key or not value or (allowed is not None and value not in allowed):
            raise InputError(f"{option} expects {form}, got {item!r}")
        out[key] = value
    return out


@contextmanager
def for_flag(flag: str) -> Iterator[None]:
    """Name the command-line ``flag`` in an :class:`~raptor.errors.InputError` raised while its
    value is put into a config (the configs validate; the message should say which option)."""
    from raptor.errors import InputError

    try:
        yield
    except InputError as exc:
        raise InputError(f"{flag}: {exc.problem}", exc.path, exc.line) from None


def ego_text(ego: object | None, sequence_root: object | None) -> str:
    """How a run handles the camera's motion, for the run's header line: the ego poses used,
    or that there are none (and that SEQ/camera_poses.txt would give them, when it exists)."""
    from pathlib import Path

    if ego is not None:
        return f"ego poses: {ego}"
    text = "ego poses: none (camera motion unknown; upright prior from the camera attitude)"
    if sequence_root is not None and (Path(str(sequence_root)) / "camera_poses.txt").is_file():
        text += "; the sequence has camera_poses.txt: --ego auto uses it"
    return text
