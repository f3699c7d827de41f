"""Whole-loop benchmark: accuracy in detection mode on rendered drone and tabletop seeds, and the
end-to-end frame rate with per-stage costs.

    .venv/bin/python benchmarks/bench_loop.py [--seeds 10] [--frames 300] [--cache DIR]

Seeds 1000.. are not used in any tuning. Uses the default detector model when it is installed,
else the oracle detector (gt_boxes.csv), and says which in the table.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def _render(root: Path, scenario: str, seed: int, frames: int) -> Path:
    from raptor.sim import SimConfig
    from raptor.sim.render import write_rendered_sequence

    out = root / f"{scenario}_{seed}_{frames}"
    if not (out / "gt_boxes.csv").is_file():
        write_rendered_sequence(SimConfig(scenario=scenario, seed=seed, frames=frames), out)
    return out


def _detector(root: Path) -> tuple[object, str]:
    from raptor.frontend.detect import default_model_path, make_detector
    from raptor.pipeline.oracle import oracle_detector

    if default_model_path().is_file():
        return make_detector("default"), "default model"
    return oracle_detector(root), "ORACLE (default model not installed)"


def _run(root: Path, scenario: str) -> dict[str, float | str]:
    from raptor.eval import evaluate
    from raptor.io import read_gt_boxes
    from raptor.pipeline.loop import ImageLoop, LoopConfig
    from raptor.pipeline.sources import SequenceSource

    src = SequenceSource(root)
    seq = src.sequence
    det, det_name = _detector(root)
    base = LoopConfig()
    backend = base.backend
    if scenario == "tabletop":
        import dataclasses

        backend = dataclasses.replace(backend, dynamics="static")
    cfg = LoopConfig(backend=backend, ego_poses=root / "camera_poses.txt")
    loop = ImageLoop(seq.camera, seq.classes, cfg, det)  # type: ignore[arg-type]
    res = loop.run(src)
    rep = evaluate(seq, res.poses).overall
    g = read_gt_boxes(root / "gt_boxes.csv")
    full = np.sort(g.frame[g.visible >= 0.99])
    st = dict(zip(res.poses.frame.tolist(), res.poses.status.tolist(), strict=True))
    cov_full = float(np.mean([st.get(int(f)) == "tracking" for f in full])) if len(full) else 0.0
    # re-acquisition: frames from re-entering full view to the first tracking row
    delays = []
    starts = full[1:][np.diff(full) > 1]
    for f0 in starts.tolist():
        k = next((k for k in range(60) if st.get(f0 + k) == "tracking"), 60)
        delays.append(k)
    assert seq.gt is not None
    return {
        "t_med": float(rep.translation_median_m or np.nan),
        "r_med": float(rep.rotation_median_deg or np.nan),
        "range": float(np.mean(np.linalg.norm(seq.gt.position, axis=1))),
        "cov_full": cov_full,
        "reacq_max": float(max(delays)) if delays else float("nan"),
        "det": det_name,
        "fps": res.frame_rate,
    }


def _speed(root: Path) -> str:
    from raptor.pipeline.loop import ImageLoop, LoopConfig
    from raptor.pipeline.sources import SequenceSource

    src = SequenceSource(root)
    seq = src.sequence
    det, det_name = _detector(root)
    # warm-up run (numba compilation), then the timed one
    ImageLoop(seq.camera, seq.classes, LoopConfig(), det).run(  # type: ignore[arg-type]
        list(SequenceSource(root))[:5])
    loop = ImageLoop(seq.camera, seq.classes, LoopConfig(ego_poses=root / "camera_poses.txt"),
                     det)  # type: ignore[arg-type]
    t0 = time.perf_counter()
    res = loop.run(src)
    wall = time.perf_counter() - t0
    lines = [f"speed: {seq.camera.width}x{seq.camera.height}, one object, detector {det_name}: "
             f"{res.summary.frames} frames in {wall:.2f} s = {res.summary.frames / wall:.1f} fps",
             "", "| stage | runs | median ms | mean ms | ms/frame |", "|---|---|---|---|---|"]
    for s in loop.timer.all_stats():
        lines.append(f"| {s.name} | {s.count} | {1e3 * s.median_s:.2f} | {1e3 * s.mean_s:.2f} | "
                     f"{1e3 * s.total_s / max(res.summary.frames, 1):.2f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--cache", type=Path, default=Path("runs/bench_loop"))
    a = ap.parse_args()
    rows = []
    for scenario in ("drone", "tabletop"):
        for seed in range(1000, 1000 + a.seeds):
            root = _render(a.cache, scenario, seed, a.frames)
            rows.append((scenario, seed, _run(root, scenario)))
    print("| scenario | seed | detector | t_med m | t_med / range | r_med deg | coverage of "
          "fully visible | worst re-acquisition (frames) | fps |")
    print("|---|---|---|---|---|---|---|---|---|")
    for sc, seed, r in rows:
        print(f"| {sc} | {seed} | {r['det']} | {r['t_med']:.3f} | "
              f"{100 * float(r['t_med']) / float(r['range']):.1f} % | {r['r_med']:.1f} | "
              f"{100 * float(r['cov_full']):.1f} % | {r['reacq_max']:.0f} | {r['fps']:.1f} |")
    for sc in ("drone", "tabletop"):
        sel = [r for s, _, r in rows if s == sc]
        med_rel = np.median([float(r["t_med"]) / float(r["range"]) for r in sel])
        print(f"| **{sc} median** | | | {np.median([float(r['t_med']) for r in sel]):.3f} | "
              f"{100 * med_rel:.1f} % | {np.median([float(r['r_med']) for r in sel]):.1f} | "
              f"{100 * np.median([float(r['cov_full']) for r in sel]):.1f} % | "
              f"{np.nanmax([float(r['reacq_max']) for r in sel]):.0f} | |")
    print()
    print(_speed(_render(a.cache, "drone", 1000, a.frames)))


if __name__ == "__main__":
    main()
