"""Run every benchmark in this folder, one after the other, and print their tables.

Usage::

    .venv/bin/python benchmarks/run_all.py            # quick settings where a script has them
    .venv/bin/python benchmarks/run_all.py --full     # the settings docs/BENCHMARKS.md reports
    .venv/bin/python benchmarks/run_all.py --only geometry,filter_speed

Each script is run in its own process (``python benchmarks/bench_<name>.py ARGS``) so that one
benchmark's warm caches and threads do not skew the next. The scripts print markdown tables; the
numbers in docs/BENCHMARKS.md were produced by the commands written beside each table.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: name -> (quick arguments, full arguments)
BENCHMARKS: dict[str, tuple[list[str], list[str]]] = {
    "geometry": (["--repeats", "1000"], []),
    "camera": (["--repeat", "2"], []),
    "io": (["--repeat", "1"], []),
    "eval": (["--repeat", "1"], []),
    "sim": (["--repeat", "2", "--seeds", "5"], []),
    "filter_speed": (["--steps", "500"], []),
    "backend_accuracy": (["--quick"], ["--seeds", "10"]),
    "render": (["--frames", "30", "--repeat", "1"], []),
    "sources": (["--frames", "30"], []),
    "detector": (["--speed-only"], []),
    "tracker": (["--data", "runs/bench_tracker", "--seeds", "2000-2002"],
                ["--data", "runs/bench_tracker"]),
    "loop": (["--seeds", "2", "--frames", "120"], []),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="the settings the docs report")
    parser.add_argument("--only", default="", help="comma-separated benchmark names")
    args = parser.parse_args(argv)
    names = [n for n in args.only.split(",") if n] or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        parser.error(f"unknown benchmark(s) {unknown}; choose from {', '.join(BENCHMARKS)}")
    failed: list[str] = []
    for name in names:
        quick, full = BENCHMARKS[name]
        cmd = [sys.executable, str(HERE / f"bench_{name}.py"), *(full if args.full else quick)]
        print(f"\n### {name}: {' '.join(cmd[1:])}", flush=True)
        start = time.perf_counter()
        rc = subprocess.call(cmd)
        print(f"({name}: exit {rc}, {time.perf_counter() - start:.1f} s)", flush=True)
        if rc != 0:
            failed.append(name)
    if failed:
        print(f"\nfailed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
