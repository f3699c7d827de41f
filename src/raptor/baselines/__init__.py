"""Baseline trackers that raptor is compared with (benchmarks/bench_backend_accuracy.py).

* :func:`track_single_frame`: the pose from each box alone (least squares), no temporal fusion.
* :func:`track_filterpy`: filterpy's UnscentedKalmanFilter with an Euler-angle state.
"""

from raptor.baselines._common import BaselineResult
from raptor.baselines.filterpy_euler import EulerUKF, FilterpyConfig, track_filterpy
from raptor.baselines.single_frame import (
    SingleFrameConfig,
    SingleFrameEstimate,
    estimate_pose,
    track_single_frame,
)

__all__ = [
    "BaselineResult",
    "EulerUKF",
    "FilterpyConfig",
    "SingleFrameConfig",
    "SingleFrameEstimate",
    "estimate_pose",
    "track_filterpy",
    "track_single_frame",
]
