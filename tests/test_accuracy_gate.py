"""Accuracy regression gate of the back-end on two small simulated sequences (fixed seeds).

Thresholds sit with a margin (about 1.5x) above the errors measured when the gate was set
(drone seed 7: 0.204 m / 16.8 deg median, 88.7 % coverage; tabletop can seed 8: 0.020 m /
6.9 deg, 100 %). They catch regressions of the runner or the filter; the accuracy targets
themselves are measured by benchmarks/bench_backend_accuracy.py. Tighten them when the filter
improves.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from raptor.eval import EvalConfig, evaluate
from raptor.io import load_sequence
from raptor.pipeline import BackendConfig, track_boxes
from raptor.sim import SimConfig, write_simulated_sequence

CASES = [
    # scenario, seed, class, max median translation (m), max median rotation (deg), min coverage
    ("drone", 7, None, 0.30, 25.0, 0.80),
    ("tabletop", 8, "can", 0.035, 11.0, 0.98),
]


@pytest.mark.parametrize(("scenario", "seed", "class_name", "t_max", "r_max", "cov_min"), CASES)
def test_accuracy_gate(
    tmp_path: Path, scenario: str, seed: int, class_name: str | None, t_max: float,
    r_max: float, cov_min: float,
) -> None:
    seq_dir = tmp_path / "seq"
    write_simulated_sequence(
        SimConfig(scenario=scenario, seed=seed, frames=150, class_name=class_name), seq_dir
    )
    seq = load_sequence(seq_dir)
    result = track_boxes(seq, config=BackendConfig())
    report = evaluate(seq, result.poses, EvalConfig(symmetric_classes={"quadrotor": "z"}))
    m = report.overall
    assert m.translation_median_m is not None and m.rotation_median_deg is not None
    assert m.translation_median_m < t_max, m
    assert m.rotation_median_deg < r_max, m
    assert m.coverage >= cov_min, m
