"""The two baselines of the accuracy benchmark (raptor.baselines) on a short simulated drone."""

from __future__ import annotations

import numpy as np
import pytest

from raptor.baselines import FilterpyConfig, track_filterpy, track_single_frame
from raptor.eval import EvalConfig, evaluate
from raptor.io import Sequence, load_sequence
from raptor.sim import SimConfig, write_simulated_sequence


@pytest.fixture(scope="module")
def drone(tmp_path_factory: pytest.TempPathFactory) -> Sequence:
    out = tmp_path_factory.mktemp("bl") / "seq"
    write_simulated_sequence(SimConfig(scenario="drone", seed=1, frames=90), out)
    return load_sequence(out)


def _medians(seq: Sequence, poses: object) -> tuple[float, float]:
    e = evaluate(seq, poses, EvalConfig(symmetric_classes={"quadrotor": "z"})).errors  # type: ignore[arg-type]
    m = e.has_estimate
    return float(np.median(e.translation_m[m])), float(np.median(e.rotation_deg[m]))


def test_filterpy_with_the_same_measurement_keeps_a_sane_tilt(drone: Sequence) -> None:
    # with raptor's box residual and mean, a plain Euler-angle UKF keeps the drone upright-ish
    # (the drone tilts <= 20 deg); the naive OpenCV-convention residual turns it a quarter turn
    _, r = _medians(drone, track_filterpy(drone, config=FilterpyConfig(use_init=False)).poses)
    assert r < 20.0, r
    naive = track_filterpy(drone, config=FilterpyConfig(use_init=False, naive_box_residual=True))
    _, r_naive = _medians(drone, naive.poses)
    assert r_naive > 45.0


def test_single_frame_baseline_is_a_real_estimate(drone: Sequence) -> None:
    res = track_single_frame(drone)
    t, r = _medians(drone, res.poses)
    # no temporal fusion, but each box alone gives the drone within a few decimetres / degrees
    assert t < 0.5 and r < 15.0
