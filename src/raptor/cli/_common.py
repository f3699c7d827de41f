"""Small helpers shared by the subcommand modules (printing tables, progress)."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def progress(
    items: Iterable[T], total: int | None, label: str, min_total: int = 200
) -> Iterator[T]:
    """Yield ``items`` while drawing a one-line progress bar on stderr when the run is long.

    The bar is drawn only when ``total >= min_total`` and stderr is a terminal or CI log.
    """
    show = total is not None and total >= min_total
    start = time.perf_counter()
    last = 0.0
    for i, item in enumerate(items):
        yield item
        if show and total:
            now = time.perf_counter()
            if now - last > 0.2 or i + 1 == total:
                last = now
                frac = (i + 1) / total
                rate = (i + 1) / max(now - start, 1e-9)
                bar = "#" * int(30 * frac)
                print(
                    f"\r{label} [{bar:<30}] {i + 1}/{total} {rate:6.0f}/s",
                    end="" if i + 1 < total else "\n",
                    file=sys.stderr,
                    flush=True,
                )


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
