"""Accuracy regression gate of the back-end on small simulated sequences (fixed seeds).

Thresholds sit with a margin (about 1.5x, at least a few mm / a degree) above the errors measured
when the gate was set (150 frames each):

* drone seed 7 with camera poses (ego; ``quadrotor`` dynamics + mirror test): 0.035 m / 1.68 deg
  median, 88.7 % coverage in the current revision (0.043 m / 3.00 deg when the gate was set;
  0.063 m / 2.95 deg before the drone's noise was re-tuned and the mirror twin reflected in the
  line of sight; 0.076 m / 4.6 deg with the constant-velocity model);
* tabletop can seed 8 with ego: 0.7 mm / 0.35 deg, 100 %; tabletop camera seed 9 with ego:
  1.3 mm / 0.87 deg, 100 %.

Without camera poses (the default setting) one seed says little: the box's ambiguities make a
single sequence's rotation jump between revisions (docs/FILTER.md, "Without camera poses"). So
that setting is gated on the median over sequences of each sequence's median, with the
defaults (the class's camera attitude: ``no_roll`` for the tabletop classes, ``level`` for the
quadrotor): tabletop seeds 0-23 (four per class, 200 frames) 0.012 m / 3.4 deg, drone seeds
0-3 (150 frames) 0.123 m / 3.06 deg when the gate was set (issue 18). The defaults before it
(no upright prior without camera poses, the former camera noise) give 0.021 m / 17.0 deg and
0.163 m / 10.1 deg there.
The accuracy targets themselves are measured by benchmarks/bench_backend_accuracy.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from raptor.eval import EvalConfig, evaluate
from raptor.io import load_sequence
from raptor.pipeline import BackendConfig, UprightPrior, track_boxes
from raptor.sim import TABLETOP_CLASSES, SimConfig, write_simulated_sequence

CASES = [
    # scenario, seed, class, ego (camera poses), max median translation (m), max median
    # rotation (deg), min coverage
    ("drone", 7, None, True, 0.07, 4.5, 0.85),
    ("tabletop", 8, "can", True, 0.004, 1.5, 0.98),
    ("tabletop", 9, "camera", True, 0.004, 2.0, 0.98),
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
        upright=UprightPrior(),
    )
    result = track_boxes(seq, config=config)
    report = evaluate(seq, result.poses, EvalConfig(symmetric_classes={"quadrotor": "z"}))
    m = report.overall
    assert m.translation_median_m is not None and m.rotation_median_deg is not None
    assert m.translation_median_m < t_max, m
    assert m.rotation_median_deg < r_max, m
    assert m.coverage >= cov_min, m


NO_EGO_CASES = [
    # scenario, seeds, frames, max median-of-medians translation (m), rotation (deg)
    ("tabletop", range(24), 200, 0.02, 6.0),
    ("drone", range(4), 150, 0.19, 4.6),
]


@pytest.mark.parametrize(("scenario", "seeds", "frames", "t_max", "r_max"), NO_EGO_CASES)
def test_accuracy_gate_without_camera_poses(
    tmp_path: Path, scenario: str, seeds: range, frames: int, t_max: float, r_max: float
) -> None:
    t_med, r_med = [], []
    for seed in seeds:
        seq_dir = tmp_path / f"seq{seed}"
        class_name = TABLETOP_CLASSES[seed % len(TABLETOP_CLASSES)] if scenario == "tabletop" \
            else None
        write_simulated_sequence(
            SimConfig(scenario=scenario, seed=seed, frames=frames, class_name=class_name), seq_dir
        )
        seq = load_sequence(seq_dir)
        result = track_boxes(seq, config=BackendConfig())
        errors = evaluate(seq, result.poses, EvalConfig(symmetric_classes={"quadrotor": "z"}))
        assert errors.overall.coverage >= 0.85, (seed, errors.overall)
        t_med.append(errors.overall.translation_median_m)
        r_med.append(errors.overall.rotation_median_deg)
    assert float(np.median(t_med)) < t_max, t_med
    assert float(np.median(r_med)) < r_max, r_med
