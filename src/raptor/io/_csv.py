"""CSV reading core of the readers: a parsed file with its header, string columns and the 1-based
line of every row, and typed column access that raises :class:`~raptor.errors.InputError` naming
the file, the line and the problem."""

from __future__ import annotations

import csv
import io as _stdio
import itertools
from collections.abc import Sequence as _Seq
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from raptor.errors import InputError
from raptor.io.columns import PathLike


@dataclass(frozen=True, eq=False)
class CsvFile:
    """A parsed CSV file: header, string columns and the 1-based line of each data row."""

    path: Path
    what: str
    header: list[str]
    header_line: int
    index: dict[str, int]
    columns: list[list[str]]
    lines: np.ndarray

    @property
    def n(self) -> int:
        return int(self.lines.shape[0])

    def fail(self, problem: str, row: int | None = None) -> InputError:
        line = int(self.lines[row]) if row is not None else None
        return InputError(problem, self.path, line)

    def has(self, name: str) -> bool:
        return name in self.index

    def strings(self, name: str) -> list[str]:
        return self.columns[self.index[name]] if self.n else []

    def text(self, name: str) -> np.ndarray:
        """A non-empty text column (e.g. class), stripped."""
        vals = [s.strip() for s in self.strings(name)]
        for i, s in enumerate(vals):
            if not s:
                raise self.fail(f"empty value in column '{name}'", i)
        return np.array(vals, dtype=np.str_) if vals else np.zeros(0, np.str_)

    def ints(self, name: str) -> np.ndarray:
        strs = self.strings(name)
        try:
            return np.array(strs, dtype=np.int64) if strs else np.zeros(0, dtype=np.int64)
        except (ValueError, OverflowError):
            for i, s in enumerate(strs):
                try:
                    v = int(s)
                    if abs(v) >= 2**63:
                        raise OverflowError
                except (ValueError, OverflowError):
                    raise self.fail(f"column '{name}' must be an integer, got {s!r}", i) from None
            raise AssertionError("unreachable") from None

    def floats(self, name: str, allow_empty: np.ndarray | None = None) -> np.ndarray:
        """A finite float column. Where ``allow_empty`` (m,) bool is True an empty field or
        ``nan`` is accepted and read as NaN."""
        strs = self.strings(name)
        if allow_empty is not None and allow_empty.any():
            edited = list(strs)
            for i in np.flatnonzero(allow_empty).tolist():
                if not edited[i].strip():
                    edited[i] = "nan"
            strs = edited
        try:
            arr = np.array(strs, dtype=np.float64) if strs else np.zeros(0, dtype=np.float64)
        except ValueError:
            for i, s in enumerate(strs):
                try:
                    float(s)
                except ValueError:
                    if not s.strip():
                        raise self.fail(f"empty value in column '{name}'", i) from None
                    raise self.fail(f"column '{name}' must be a number, got {s!r}", i) from None
            raise AssertionError("unreachable") from None
        bad = ~np.isfinite(arr)
        if allow_empty is not None:
            bad &= ~(allow_empty & np.isnan(arr))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise self.fail(f"non-finite value {strs[i].strip()!r} in column '{name}'", i)
        return arr

    def float_block(self, names: _Seq[str], allow_empty: np.ndarray | None = None) -> np.ndarray:
        if not self.n:
            return np.zeros((0, len(names)))
        return np.stack([self.floats(n, allow_empty) for n in names], axis=1)


def read_csv(path: PathLike, required: _Seq[str], what: str) -> CsvFile:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} not found" if not p.exists() else f"{what} is not a file", p)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text ({exc.reason})", p) from exc
    except OSError as exc:
        raise InputError(f"cannot read {what}: {exc.strerror or exc}", p) from exc
    rows: list[list[str]]
    lines: list[int]
    if '"' not in text and "\r" not in text:
        # fast path: one record per physical line, fields split on commas
        all_rows = [ln.split(",") for ln in text.split("\n")]
        keep = [i for i, r in enumerate(all_rows) if len(r) > 1 or r[0].strip()]
        rows = [all_rows[i] for i in keep]
        lines = [i + 1 for i in keep]
    else:
        reader = csv.reader(_stdio.StringIO(text, newline=""), strict=True)
        rows, lines = [], []
        try:
            for row in reader:
                if not row or (len(row) == 1 and not row[0].strip()):
                    continue  # blank line
                rows.append(row)
                lines.append(reader.line_num)
        except csv.Error as exc:
            raise InputError(f"malformed CSV ({exc})", p, reader.line_num) from exc
    if not rows:
        raise InputError(
            f"file is empty; expected a header line: {','.join(required)}", p, 1
        )
    header = [h.strip() for h in rows[0]]
    hline = lines[0]
    index: dict[str, int] = {}
    for j, name in enumerate(header):
        if name in index:
            raise InputError(f"duplicate column '{name}' in header", p, hline)
        index[name] = j
    require_columns(p, what, header, hline, required)
    data = rows[1:]
    data_lines = np.array(lines[1:], dtype=np.int64)
    width = len(header)
    lengths = np.fromiter((len(r) for r in data), dtype=np.int64, count=len(data))
    bad = np.flatnonzero(lengths != width)
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"row has {lengths[i]} fields but the header has {width}", p, int(data_lines[i])
        )
    flat = list(itertools.chain.from_iterable(data))
    columns = [flat[j::width] for j in range(width)] if data else []
    return CsvFile(p, what, header, hline, index, columns, data_lines)


def require_columns(
    path: Path, what: str, header: _Seq[str], line: int, required: _Seq[str]
) -> None:
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(
            f"missing column(s) {', '.join(missing)}; expected header: "
            f"{','.join(required)} (more columns may follow); got: {','.join(header)}",
            path,
            line,
        )
