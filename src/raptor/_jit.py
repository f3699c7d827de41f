"""Lazy numba compilation shared by the modules with compiled kernels (internal).

A kernel is written as plain Python for numba's nopython mode; :func:`compiled` returns the
``numba.njit(cache=True, nogil=True)`` version, compiled (or loaded from numba's cache) on
first use, or None when numba is not importable or ``RAPTOR_NO_NUMBA`` is set (then the caller
uses its numpy reference).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

_CACHE: dict[Callable[..., Any], Callable[..., Any] | None] = {}


def numba_disabled() -> bool:
    """``RAPTOR_NO_NUMBA`` is set to something other than empty or ``0``."""
    return os.environ.get("RAPTOR_NO_NUMBA", "") not in ("", "0")


def compiled(fn: Callable[..., Any]) -> Callable[..., Any] | None:
    """The compiled ``fn`` (once per process), or None without numba."""
    if fn not in _CACHE:
        kernel: Callable[..., Any] | None = None
        if not numba_disabled():
            try:
                import numba
            except ImportError:  # pragma: no cover - depends on the environment
                pass
            else:
                kernel = numba.njit(cache=True, nogil=True)(fn)
        _CACHE[fn] = kernel
    return _CACHE[fn]
