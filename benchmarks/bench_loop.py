"""Whole-loop benchmark: accuracy in detection mode on rendered drone and tabletop seeds (with
the real default detector and with the oracle, each labelled), the NOCS / 6-PACK protocol mode
on the tabletop seeds in the NOCS table layout, and the end-to-end frame rate with per-stage
costs.

    .venv/bin/python benchmarks/bench_loop.py [--seeds 10] [--frames 300] [--cache DIR]
        [--detectors default,oracle] [--skip-protocol] [--skip-speed] [--skip-accuracy]
        [--first-seed 1000] [--scenarios drone,tabletop] [--no-ego]

Seeds 1000.. are not used in any tuning (tune on ``--first-seed 0``). Sequences are rendered
once into ``--cache`` as JPEG images (``RenderConfig(image_format="jpg")``, as
``raptor simulate --render --image-format jpg``) so that image decoding does not dominate the
speed run.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

#: Published rows of the NOCS-REAL275 / 6-PACK tracking table (per-class means averaged over
#: classes: rotation deg, translation cm, 5deg5cm %), from shared/reference/FACTS.md.
PUBLISHED: tuple[tuple[str, str, float, float, float | None], ...] = (
    ("NOCS", "RGB-D", 20.2, 4.9, None),
    ("ICP", "RGB-D", 48.1, 10.5, None),
    ("KeypointNet", "RGB-D", 30.0, 8.4, None),
    ("6-PACK", "RGB-D", 16.0, 3.5, None),
    ("MSL-RAPTOR", "RGB (monocular)", 21.8, 8.2, None),
    ("BundleTrack", "RGB-D", 2.4, 2.1, 87.4),
)

#: Evaluation symmetry of the NOCS protocol: bottle, bowl, can about y; the mug is not symmetric.
NOCS_SYMMETRY = {"bottle": "y", "bowl": "y", "can": "y", "mug": "none", "laptop": "none",
                 "camera": "none"}


def _render(root: Path, scenario: str, seed: int, frames: int) -> Path:
    from raptor.sim import SimConfig
    from raptor.sim.render import RenderConfig, write_rendered_sequence

    out = root / f"{scenario}_{seed}_{frames}"
    if not (out / "gt_boxes.csv").is_file():
        write_rendered_sequence(SimConfig(scenario=scenario, seed=seed, frames=frames), out,
                                RenderConfig(image_format="jpg"))
    return out


def _detector(root: Path, kind: str) -> tuple[Any, str]:
    from raptor.frontend.detect import default_model_path, make_detector
    from raptor.pipeline.oracle import oracle_detector

    if kind == "default":
        if not default_model_path().is_file():
            raise SystemExit("the default detector model is not installed")
        return make_detector("default"), "default model"
    return oracle_detector(root), "ORACLE"


#: Run with the sequences' camera poses (``--no-ego``: without them, the default setting).
EGO = {"on": True}


def _config(root: Path, scenario: str, **kw: Any) -> Any:
    from raptor.pipeline.loop import LoopConfig

    if not EGO["on"]:  # the camera's motion is unknown: the defaults
        return LoopConfig(**kw)
    backend = dataclasses.replace(LoopConfig().backend, ego_poses=root / "camera_poses.txt")
    if scenario == "tabletop":
        backend = dataclasses.replace(backend, dynamics="static")
    return LoopConfig(backend=backend, **kw)


def _run(root: Path, scenario: str, kind: str) -> dict[str, Any]:
    from raptor.eval import evaluate
    from raptor.io import read_gt_boxes
    from raptor.pipeline.loop import ImageLoop
    from raptor.pipeline.sources import SequenceSource

    src = SequenceSource(root)
    seq = src.sequence
    det, det_name = _detector(root, kind)
    loop = ImageLoop(seq.camera, seq.classes, _config(root, scenario), det)
    res = loop.run(src)
    rep = evaluate(seq, res.poses).overall
    g = read_gt_boxes(root / "gt_boxes.csv")
    full = np.sort(np.unique(g.frame[g.visible >= 0.99]))
    tracking = set(res.poses.frame[res.poses.status == "tracking"].tolist())
    cov_full = float(np.mean([int(f) in tracking for f in full])) if len(full) else float("nan")
    # re-acquisition: frames from re-entering full view to the first tracking row
    delays = []
    for f0 in full[1:][np.diff(full) > 1].tolist():
        delays.append(next((k for k in range(60) if f0 + k in tracking), 60))
    assert seq.gt is not None
    return {
        "t_med": float(rep.translation_median_m if rep.translation_median_m is not None
                       else np.nan),
        "r_med": float(rep.rotation_median_deg if rep.rotation_median_deg is not None
                       else np.nan),
        "range": float(np.mean(np.linalg.norm(seq.gt.position, axis=1))),
        "cov_full": cov_full,
        "reacq_max": float(max(delays)) if delays else float("nan"),
        "det": det_name,
        "fps": res.frame_rate,
    }


def _protocol(root: Path) -> Any:
    """Protocol mode (init.csv, no detection): the per-frame errors (an ``Errors`` table)."""
    from raptor.eval import EvalConfig, evaluate
    from raptor.io import read_gt_boxes
    from raptor.pipeline.loop import ImageLoop
    from raptor.pipeline.sources import SequenceSource

    src = SequenceSource(root)
    seq = src.sequence
    loop = ImageLoop(seq.camera, seq.classes, _config(root, "tabletop", protocol=True), None,
                     init=seq.init)
    res = loop.run(src)
    g = read_gt_boxes(root / "gt_boxes.csv")
    full = {(int(f), int(o)) for f, o, v in zip(g.frame, g.object_id, g.visible, strict=True)
            if v >= 0.99}
    est = {(int(f), int(o)) for f, o, h in zip(res.poses.frame, res.poses.object_id,
                                              res.poses.has_pose, strict=True) if h}
    trk = {(int(f), int(o)) for f, o, st in zip(res.poses.frame, res.poses.object_id,
                                               res.poses.status, strict=True) if st == "tracking"}
    if full:
        print(f"<!-- protocol {root.name}: fully visible object-frames {len(full)}, with an "
              f"estimate {len(full & est) / len(full):.3f}, tracking "
              f"{len(full & trk) / len(full):.3f} -->", flush=True)
    cfg = EvalConfig(protocol="nocs", symmetric_classes=NOCS_SYMMETRY)
    return evaluate(seq, res.poses, cfg).errors


def _nocs_table(errors: list[Any]) -> str:
    """Per class: mean rotation error, mean translation error, 5deg5cm share (of ground-truth
    frames; a frame without an estimate counts as a miss); then the average over classes."""
    cls = np.concatenate([e.class_name for e in errors])
    rot = np.concatenate([e.rotation_deg for e in errors])
    tra = np.concatenate([e.translation_m for e in errors])
    has = np.concatenate([e.has_estimate for e in errors])
    lines = ["| method | input | class | frames | rotation err deg | translation err cm | "
             "5deg5cm % |", "|---|---|---|---|---|---|---|"]
    per = []
    for c in sorted(set(cls.tolist())):
        s = cls == c
        ok = s & has
        r, t = float(np.mean(rot[ok])), float(100 * np.mean(tra[ok]))
        w = float(100 * np.mean(has[s] & (rot[s] <= 5.0) & (tra[s] <= 0.05)))
        per.append((r, t, w))
        lines.append(f"| raptor (protocol mode) | RGB (monocular) | {c} | {int(np.sum(s))} | "
                     f"{r:.1f} | {t:.1f} | {w:.1f} |")
    m = np.mean(np.array(per), axis=0)
    lines.append(f"| **raptor (protocol mode)** | RGB (monocular) | **mean of {len(per)} "
                 f"classes** | {len(cls)} | **{m[0]:.1f}** | **{m[1]:.1f}** | **{m[2]:.1f}** |")
    for name, inp, r0, t0, w0 in PUBLISHED:
        w_txt = "-" if w0 is None else f"{w0:.1f}"
        lines.append(f"| {name} (published, NOCS-REAL275) | {inp} | mean of 6 classes | | "
                     f"{r0:.1f} | {t0:.1f} | {w_txt} |")
    return "\n".join(lines)


def _speed(root: Path, kind: str, scenario: str = "drone") -> str:
    from raptor.pipeline.loop import ImageLoop
    from raptor.pipeline.sources import SequenceSource

    src = SequenceSource(root)
    seq = src.sequence
    det, det_name = _detector(root, kind)
    # warm-up run (numba compilation, ONNX session), then the timed one
    ImageLoop(seq.camera, seq.classes, _config(root, scenario), det).run(
        list(SequenceSource(root))[:5])
    det, _ = _detector(root, kind)
    loop = ImageLoop(seq.camera, seq.classes, _config(root, scenario), det)
    t0 = time.perf_counter()
    res = loop.run(src)
    wall = time.perf_counter() - t0
    n = max(res.summary.frames, 1)
    lines = [f"speed, {root.name}, detector {det_name}: {seq.camera.width}x"
             f"{seq.camera.height} JPEG frames, one object: {res.summary.frames} frames in "
             f"{wall:.2f} s = "
             f"**{res.summary.frames / wall:.1f} frames/s** end to end "
             f"(detection ran on {res.summary.detect_frames} frames)", "",
             "| stage | runs | median ms | mean ms | ms/frame |", "|---|---|---|---|---|"]
    for s in loop.timer.all_stats():
        lines.append(f"| {s.name} | {s.count} | {1e3 * s.median_s:.2f} | {1e3 * s.mean_s:.2f} | "
                     f"{1e3 * s.total_s / n:.2f} |")
    return "\n".join(lines)


def add_tuning_args(ap: argparse.ArgumentParser) -> None:
    """The options the tuning tools (ab_loop.py, loop_boxes.py) share: scenario, detector,
    seeds ``first:last+1``, frames and the render cache."""
    ap.add_argument("--scenario", default="drone", choices=("drone", "tabletop"))
    ap.add_argument("--detector", default="oracle", choices=("oracle", "default"))
    ap.add_argument("--seeds", default="0:10", help="first:last+1 (default 0:10)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--cache", type=Path, default=Path("runs/bench_loop_tune"))


def _table(rows: list[tuple[str, int, dict[str, Any]]]) -> str:
    warnings.filterwarnings("ignore", "All-NaN slice", RuntimeWarning)  # no track at all
    out = ["| scenario | seed | detector | t_med m | t_med / range | r_med deg | coverage of "
           "fully visible | worst re-acquisition (frames) | fps |",
           "|---|---|---|---|---|---|---|---|---|"]
    for sc, seed, r in rows:
        out.append(f"| {sc} | {seed} | {r['det']} | {r['t_med']:.3f} | "
                   f"{100 * r['t_med'] / r['range']:.1f} % | {r['r_med']:.1f} | "
                   f"{100 * r['cov_full']:.1f} % | {r['reacq_max']:.0f} | {r['fps']:.1f} |")
    for sc in ("drone", "tabletop"):
        sel = [r for s, _, r in rows if s == sc]
        if not sel:
            continue
        rel = np.nanmedian([r["t_med"] / r["range"] for r in sel])
        reacq = [r["reacq_max"] for r in sel if np.isfinite(r["reacq_max"])]
        out.append(f"| **{sc} median** | | | {np.nanmedian([r['t_med'] for r in sel]):.3f} | "
                   f"{100 * rel:.1f} % | {np.nanmedian([r['r_med'] for r in sel]):.1f} | "
                   f"{100 * np.nanmedian([r['cov_full'] for r in sel]):.1f} % | "
                   f"{max(reacq) if reacq else float('nan'):.0f} (worst) | |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1000,
                    help="first seed (1000.. are held out; tune on 0..)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--cache", type=Path, default=Path("runs/bench_loop"))
    ap.add_argument("--detectors", default="default,oracle")
    ap.add_argument("--scenarios", default="drone,tabletop")
    ap.add_argument("--skip-protocol", action="store_true")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-accuracy", action="store_true")
    ap.add_argument("--no-ego", action="store_true",
                    help="without the camera poses (the default setting of raptor track)")
    a = ap.parse_args()
    EGO["on"] = not a.no_ego
    kinds = [k for k in a.detectors.split(",") if k]
    seeds = range(a.first_seed, a.first_seed + a.seeds)
    for kind in [] if a.skip_accuracy else kinds:
        rows = []
        for scenario in [c for c in a.scenarios.split(",") if c]:
            for seed in seeds:
                root = _render(a.cache, scenario, seed, a.frames)
                rows.append((scenario, seed, _run(root, scenario, kind)))
                print(f"<!-- {kind} {scenario} {seed} done -->", flush=True)
        print(f"\n### Detection mode, detector: {rows[0][2]['det']}\n")
        print(_table(rows), flush=True)
    if not a.skip_protocol:
        errs = [_protocol(_render(a.cache, "tabletop", s, a.frames)) for s in seeds]
        print(f"\n### Protocol mode (init.csv, no detection), {len(errs)} tabletop seeds\n")
        print(_nocs_table(errs), flush=True)
    if not a.skip_speed:
        root = _render(a.cache, "drone", a.first_seed, a.frames)
        for kind in kinds:
            print()
            print(_speed(root, kind), flush=True)
        # the real detector tracking one object (it finds the tabletop objects)
        table = _render(a.cache, "tabletop", a.first_seed + 5, a.frames)
        for kind in kinds:
            print()
            print(_speed(table, kind, "tabletop"), flush=True)


if __name__ == "__main__":
    main()
