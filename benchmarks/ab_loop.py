"""A/B runs of the whole image loop on rendered seeds: one line per seed and variant, then
medians per variant (the tuning tool behind the loop figures in docs/PIPELINE.md).

    .venv/bin/python benchmarks/ab_loop.py --scenario drone --detector oracle --seeds 0:10 \\
        --variant base= --variant nomirror=backend.mirror.window_s=0.0 \\
        --variant redetect2=redetect_period_s=2.0

A variant is ``NAME=`` (the defaults) or ``NAME=FIELD=VALUE[,FIELD=VALUE...]`` where FIELD is a
:class:`raptor.pipeline.LoopConfig` field, ``backend.<BackendConfig field>`` (nested groups
with dots: ``backend.mirror.window_s``) or
``tracker.<group>.<option>`` (an entry of ``LoopConfig.tracker_config``, e.g.
``tracker.limits.max_side_growth``) and VALUE a Python
literal (a bare word is a string). Tune on seeds 0.. only: 1000.. are the held-out
seeds of ``bench_loop.py``. Sequences are rendered once into ``--cache``.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_loop


def _value(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def replace_path(config: Any, overrides: dict[str, Any]) -> Any:
    """``config`` with ``overrides`` applied; a dotted key replaces a field of a nested
    dataclass (``mirror.window_s``)."""
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if rest:
            value = replace_path(getattr(config, head), {rest: value})
        config = dataclasses.replace(config, **{head: value})
    return config


def parse_variant(spec: str) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """``NAME=F=V,...`` -> (name, loop overrides, backend overrides)."""
    name, _, rest = spec.partition("=")
    if not name:
        raise SystemExit(f"variant {spec!r}: expected NAME= or NAME=FIELD=VALUE,...")
    loop_kw: dict[str, Any] = {}
    backend_kw: dict[str, Any] = {}
    for item in [x for x in rest.split(",") if x]:
        field, eq, value = item.partition("=")
        if not eq:
            raise SystemExit(f"variant {spec!r}: {item!r} is not FIELD=VALUE")
        if field.startswith("backend."):
            backend_kw[field.removeprefix("backend.")] = _value(value)
        elif field.startswith("tracker."):
            *groups, key = field.removeprefix("tracker.").split(".")
            opts = loop_kw.setdefault("tracker_config", {})
            for g in groups:
                opts = opts.setdefault(g, {})
            opts[key] = _value(value)
        else:
            loop_kw[field] = _value(value)
    return name, loop_kw, backend_kw


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    bench_loop.add_tuning_args(ap)
    ap.add_argument("--variant", action="append", default=[], help="NAME=FIELD=VALUE,...")
    a = ap.parse_args()
    variants = [parse_variant(v) for v in (a.variant or ["base="])]
    lo, hi = (int(x) for x in a.seeds.split(":"))
    base_config = bench_loop._config
    rows: dict[str, list[dict[str, Any]]] = {name: [] for name, _, _ in variants}
    for seed in range(lo, hi):
        root = bench_loop._render(a.cache, a.scenario, seed, a.frames)
        for name, loop_kw, backend_kw in variants:
            def config(root: Path, scenario: str, _l: dict[str, Any] = loop_kw,
                       _b: dict[str, Any] = backend_kw, **kw: Any) -> Any:
                c = base_config(root, scenario, **kw, **_l)
                return dataclasses.replace(c, backend=replace_path(c.backend, _b))

            bench_loop._config = config  # type: ignore[assignment]
            try:
                r = bench_loop._run(root, a.scenario, a.detector)
            finally:
                bench_loop._config = base_config
            rows[name].append(r)
            print(f"seed {seed} {name}: t {r['t_med']:.3f} m ({100 * r['t_med'] / r['range']:.1f} "
                  f"% of range), r {r['r_med']:.2f} deg, coverage {100 * r['cov_full']:.1f} %, "
                  f"re-acquisition {r['reacq_max']:.0f}", flush=True)
    for name, rs in rows.items():
        rel = [r["t_med"] / r["range"] for r in rs]
        print(f"== {name}: median t/range {100 * np.nanmedian(rel):.2f} % (mean "
              f"{100 * np.nanmean(rel):.2f} %), r {np.nanmedian([r['r_med'] for r in rs]):.2f} "
              f"deg, coverage {100 * np.nanmedian([r['cov_full'] for r in rs]):.1f} %, worst "
              f"re-acquisition {np.nanmax([r['reacq_max'] for r in rs]):.0f}")


if __name__ == "__main__":
    main()
