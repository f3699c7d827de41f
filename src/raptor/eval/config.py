"""Evaluation settings (:class:`EvalConfig`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from raptor.errors import InputError

Protocol = Literal["pooled", "nocs"]
PROTOCOLS: tuple[str, ...] = ("pooled", "nocs")

AXES: dict[str, np.ndarray] = {
    "x": np.array([1.0, 0.0, 0.0]),
    "y": np.array([0.0, 1.0, 0.0]),
    "z": np.array([0.0, 0.0, 1.0]),
}

#: Default of :attr:`EvalConfig.timestamp_tolerance_s`: 1 ms.
TIMESTAMP_TOLERANCE_S = 1e-3


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation settings.

    Attributes:
        protocol: ``"pooled"`` (overall pools all frames) or ``"nocs"`` (overall = average of the
            per-class metrics).
        symmetric_classes: class name -> ``"x" | "y" | "z" | "none"``: the rotation error of that
            class uses this symmetry axis (or, for ``"none"``, the full geodesic angle) instead of
            the class's own ``symmetry``; for evaluation only.
        rotation_threshold_deg: the rotation bound of the ``within_5deg_5cm`` share.
        translation_threshold_m: the translation bound of the ``within_5deg_5cm`` share.
        timestamp_tolerance_s: how far apart (s) an estimate's and a ground-truth row's
            timestamps may be and still be the same instant (default 1 ms). An estimate is
            matched to the ground-truth row of its ``(frame, object_id)`` when their timestamps
            agree within it; otherwise (a frame dropped or inserted on the way) to the same
            object's ground-truth row nearest in time, if within it (see
            :func:`raptor.eval.match_estimates`). Keep it below half the frame interval.
    """

    protocol: Protocol = "pooled"
    symmetric_classes: Mapping[str, str] = field(default_factory=dict)
    rotation_threshold_deg: float = 5.0
    translation_threshold_m: float = 0.05
    timestamp_tolerance_s: float = TIMESTAMP_TOLERANCE_S

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise InputError(
                f"unknown evaluation protocol {self.protocol!r}; use one of {PROTOCOLS}"
            )
        for name, axis in self.symmetric_classes.items():
            if axis not in (*AXES, "none"):
                raise InputError(
                    f"symmetry axis for class {name!r} must be x, y, z or none, not {axis!r}"
                )
        if not (self.rotation_threshold_deg > 0 and self.translation_threshold_m > 0):
            raise InputError("evaluation thresholds must be positive")
        tol = self.timestamp_tolerance_s
        if not (math.isfinite(tol) and tol >= 0):
            raise InputError(f"timestamp_tolerance_s must be finite and >= 0, got {tol!r}")



#: The default settings (a frozen dataclass: safe as a shared argument default).
DEFAULT_CONFIG = EvalConfig()
