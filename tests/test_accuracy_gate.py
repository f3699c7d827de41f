"""Accuracy regression gate of the back-end on small simulated sequences (fixed seeds).

Thresholds sit with a margin (about 1.5x, at least a few mm / a degree) above the errors measured
when the gate was set (150 frames each):

* drone seed 7 with camera poses (ego; ``quadrotor`` dynamics + mirror test): 0.035 m / 1.68 deg
  median, 88.7 % coverage in the current revision (0.043 m / 3.00 deg when the gate was set;
  0.063 m / 2.95 deg before the drone's noise was re-tuned and the mirror twin reflected in the
  line of sight; 0.076 m / 4.6 deg with the constant-velocity model); without them (level
  camera, upright prior): 0.149 m / 6.07 deg now, 88.0 % (6.83 deg when the gate was set;
  0.112 m / 4.50 deg before adaptive fading, ``UKFConfig.fading``; over drone seeds 0-39
  at 150 frames fading leaves this configuration's medians as they were: 0.154 m / 5.29 deg
  against 0.153 m / 5.20 deg);
* tabletop can seed 8 with ego: 0.7 mm / 0.35 deg, 100 %; tabletop camera seed 9 with ego:
  1.3 mm / 0.87 deg, 100 %.

The tabletop without camera poses is not gated tightly (can seed 8: 0.018 m / 7.0 deg now, 32 deg
in other revisions: the box's flip ambiguity, see docs/FILTER.md), only its translation. The
accuracy targets themselves are measured by benchmarks/bench_backend_accuracy.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from raptor.eval import EvalConfig, evaluate
from raptor.io import load_sequence
from raptor.pipeline import BackendConfig, UprightPrior, track_boxes
from raptor.sim import SimConfig, write_simulated_sequence

CASES = [
    # scenario, seed, class, ego, max median translation (m), max median rotation (deg),
    # min coverage
    ("drone", 7, None, True, 0.07, 4.5, 0.85),
    ("drone", 7, None, False, 0.22, 9.5, 0.85),
    ("tabletop", 8, "can", True, 0.004, 1.5, 0.98),
    ("tabletop", 9, "camera", True, 0.004, 2.0, 0.98),
    ("tabletop", 8, "can", False, 0.02, 180.0, 0.98),
]


@pytest.mark.parametrize(
    ("scenario", "seed", "class_name", "ego", "t_max", "r_max", "cov_min"), CASES
)
def test_accuracy_gate(
    tmp_path: Path, scenario: str, seed: int, class_name: str | None, ego: bool, t_max: float,
    r_max: float, cov_min: float,
) -> None:
    seq_dir = tmp_path / "seq"
    write_simulated_sequence(
        SimConfig(scenario=scenario, seed=seed, frames=150, class_name=class_name), seq_dir
    )
    seq = load_sequence(seq_dir)
    config = BackendConfig(
        ego_poses=seq_dir / "camera_poses.txt" if ego else None,
        upright=UprightPrior(level_camera=scenario == "drone"),
    )
    result = track_boxes(seq, config=config)
    report = evaluate(seq, result.poses, EvalConfig(symmetric_classes={"quadrotor": "z"}))
    m = report.overall
    assert m.translation_median_m is not None and m.rotation_median_deg is not None
    assert m.translation_median_m < t_max, m
    assert m.rotation_median_deg < r_max, m
    assert m.coverage >= cov_min, m
