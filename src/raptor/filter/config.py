"""Configuration of :class:`raptor.filter.PoseUKF`: :class:`UKFConfig` and its groups.

Each group is a small frozen dataclass that owns one concept of the filter and validates its own
fields (:class:`raptor.errors.InputError`); :class:`UKFConfig` holds one of each:

* :class:`SigmaPoints` (``sigma_points``): the scaled unscented transform;
* :class:`GateConfig` (``gate``): the chi-square gate, the robust update and the image-edge test;
* :class:`ProgressiveUpdate` (``progressive``): splitting an update whose prior dwarfs the noise;
* :class:`CovarianceCaps` (``caps``): bounds on the covariance over long gaps;
* :class:`FadingConfig` (``fading``): adaptive fading of an over-confident filter;
* :class:`BoxInitConfig` (``box_init``): the covariance of a filter started from one box.

Design and history: docs/FILTER.md.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from raptor.errors import InputError

from .gating import chi2_threshold
from .ops import numba_available

__all__ = [
    "MIN_CAP_DISTANCE_M",
    "Backend",
    "BoxInitConfig",
    "CovarianceCaps",
    "FadingConfig",
    "GateConfig",
    "ProgressiveUpdate",
    "SigmaPoints",
    "UKFConfig",
]

Backend = Literal["auto", "numba", "numpy"]

#: The relative covariance caps use a distance of at least this (m), so that the covariance of an
#: estimate whose mean drifts to the camera does not collapse with the distance.
MIN_CAP_DISTANCE_M = 0.1


def _finite(value: object) -> bool:
    return isinstance(value, numbers.Real) and math.isfinite(value)


def _require(ok: bool, problem: str) -> None:
    if not ok:
        raise InputError(problem)


@dataclass(frozen=True)
class SigmaPoints:
    """Scaled unscented transform of the 12-D error state.

    ``lambda = alpha^2 (12 + kappa) - 12``; the sigma points lie at ``+-sqrt(12 + lambda)``
    standard deviations. The default ``alpha = 1, kappa = 0`` spreads them ``sqrt(12)`` sigma with
    every weight ``>= 0``, so each predicted covariance is a sum of PSD terms; ``beta = 2`` is
    optimal for Gaussian priors.
    """

    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0

    def __post_init__(self) -> None:
        _require(_finite(self.alpha) and self.alpha > 0,
                 f"sigma_points.alpha must be positive and finite, got {self.alpha}")
        _require(_finite(self.beta), f"sigma_points.beta must be finite, got {self.beta}")
        _require(_finite(self.kappa), f"sigma_points.kappa must be finite, got {self.kappa}")
        _require(12 + self.alpha**2 * (12 + self.kappa) - 12 > 0,
                 f"sigma_points: alpha={self.alpha}, kappa={self.kappa} give a non-positive "
                 "sigma-point spread (12 + lambda <= 0)")  # fmt: skip


@dataclass(frozen=True)
class GateConfig:
    """Gating of a box against the filter's prediction (:class:`raptor.filter.GateStatus`).

    Attributes:
        probability: probability of the chi-square (5 dof) gate on the squared Mahalanobis
            distance ``d2`` of the innovation.
        robust_probability: robust (Huber-type) update: a box inside the gate whose ``d2``
            exceeds ``chi2.ppf(robust_probability, 5)`` updates with its innovation covariance
            ``S`` inflated by ``d2 / threshold`` (gain and covariance reduction shrink together),
            so a gross error that slips through the gate moves the state less. None disables it;
            otherwise at most ``probability``.
        edge_z: threshold of the image-edge z-tests (2.33 = one-sided 99 %).
        edge_margin_px: distance from the image border (px) that counts as the edge.
        update_near_edge: whether a box inside the gate but near an image edge (status
            ``NEAR_EDGE``) updates the filter. True suits boxes known to be complete (the
            simulator's, which exist only for objects fully in view); False suits an image
            front-end that may return truncated boxes.
        partial_near_edge: a box near an image edge (``NEAR_EDGE``, or an outlier whose
            predicted box is near the edge) whose *measured* box has sides at the border (the
            edge z-test on the measured box with the measurement noise) updates the filter with
            its other sides only: the axis-aligned extents that are in view, gated with their
            own chi-square test (status ``NEAR_EDGE_PARTIAL``, docs/FILTER.md "Boxes cut by the
            border"). Applies whatever ``update_near_edge`` says: a cut box is never used
            whole. False: the whole box or nothing, as ``update_near_edge`` says.
        partial_min_sides: the fewest sides in view (1 to 4) a partial update needs; a box
            with fewer does not update.
    """

    probability: float = 0.999
    robust_probability: float | None = 0.99
    edge_z: float = 2.33
    edge_margin_px: float = 0.0
    update_near_edge: bool = True
    partial_near_edge: bool = True
    partial_min_sides: int = 1

    def __post_init__(self) -> None:
        _require(_finite(self.probability) and 0.0 < self.probability < 1.0,
                 f"gate.probability must be in (0, 1), got {self.probability}")
        rp = self.robust_probability
        _require(rp is None or (_finite(rp) and self.probability >= rp > 0.0),
                 f"gate.robust_probability must be None or in (0, gate.probability = "
                 f"{self.probability}], got {rp}")  # fmt: skip
        _require(_finite(self.edge_z), f"gate.edge_z must be finite, got {self.edge_z}")
        _require(_finite(self.edge_margin_px),
                 f"gate.edge_margin_px must be finite, got {self.edge_margin_px}")
        _require(1 <= self.partial_min_sides <= 4,
                 f"gate.partial_min_sides must be 1 to 4, got {self.partial_min_sides}")

    @property
    def threshold(self) -> float:
        """The gate on ``d2``: ``chi2.ppf(probability, 5)``."""
        return chi2_threshold(self.probability, 5)

    @property
    def robust_threshold(self) -> float | None:
        """``chi2.ppf(robust_probability, 5)``, or None without the robust update."""
        rp = self.robust_probability
        return None if rp is None else chi2_threshold(rp, 5)


@dataclass(frozen=True)
class ProgressiveUpdate:
    """Progressive update of a box whose prediction is much less certain than the box.

    When some ``S_ii`` exceeds ``ratio`` times ``R_ii`` (after initialisation or a gap) the update
    is split into ``1 + ceil(log2(max S_ii / R_ii / ratio))`` steps (at most ``max_steps``) with
    noise ``n R`` each, the sigma points re-drawn after every step: exact for a linear model, and
    much better than one statistical linearisation over a wide spread. ``max_steps = 1``
    disables it.
    """

    ratio: float = 25.0
    max_steps: int = 8

    def __post_init__(self) -> None:
        _require(_finite(self.ratio) and self.ratio > 0,
                 f"progressive.ratio must be positive, got {self.ratio}")
        _require(isinstance(self.max_steps, numbers.Integral) and self.max_steps >= 1,
                 f"progressive.max_steps must be an integer >= 1, got {self.max_steps}")

    def steps(self, variance_ratio: float) -> int:
        """Number of update steps for ``variance_ratio = max_i S_ii / R_ii``."""
        if self.max_steps <= 1 or variance_ratio <= self.ratio:
            return 1
        return int(min(self.max_steps, math.ceil(math.log2(variance_ratio / self.ratio)) + 1))


@dataclass(frozen=True)
class CovarianceCaps:
    """Caps on the standard deviations of the error state, applied after every prediction.

    Beyond them (long gaps) the sigma points would put the object behind the camera or wrap
    rotations past pi, and P would become ill-conditioned; the covariance is then scaled down
    congruently (``D P D``, still SPD) on the rows of the block that exceeds its cap.

    Attributes:
        position_rel_std: position std-dev (any direction) as a fraction of the distance ``|p|``
            to the camera (not the depth ``z``, which falls toward zero for an object beside a
            camera that looked away).
        velocity_rel_std: velocity std-dev as a fraction of that distance, per second.
        rotation_std: rotation std-dev (rad).
        angular_rate_std: angular-rate std-dev (rad/s).
        max_distance_m: the distance used by the relative caps is at most this (m), so the
            covariance of a lost filter whose mean runs away stays bounded; it is at least
            :data:`MIN_CAP_DISTANCE_M`.
    """

    position_rel_std: float = 0.25
    velocity_rel_std: float = 1.0
    rotation_std: float = 0.6
    angular_rate_std: float = 3.0
    max_distance_m: float = 100.0

    def __post_init__(self) -> None:
        for name in ("position_rel_std", "velocity_rel_std", "rotation_std", "angular_rate_std",
                     "max_distance_m"):  # fmt: skip
            v = getattr(self, name)
            _require(_finite(v) and v > 0, f"caps.{name} must be positive, got {v}")

    def variances(self, distance: float) -> tuple[float, float, float, float]:
        """The variance caps of the position, velocity, rotation and rate blocks for an object
        ``distance`` m from the camera (clamped to ``[MIN_CAP_DISTANCE_M, max_distance_m]``)."""
        d_cap = min(max(distance, MIN_CAP_DISTANCE_M), self.max_distance_m)
        return (
            (self.position_rel_std * d_cap) ** 2,
            (self.velocity_rel_std * d_cap) ** 2,
            self.rotation_std**2,
            self.angular_rate_std**2,
        )

    def kernel_array(self) -> np.ndarray:
        """``(6,) [position_rel_std, velocity_rel_std, rotation_std, angular_rate_std,
        max_distance_m, MIN_CAP_DISTANCE_M]`` for :func:`raptor.filter.kernels.exceeds_caps_at`."""
        return np.array([self.position_rel_std, self.velocity_rel_std, self.rotation_std,
                         self.angular_rate_std, self.max_distance_m,
                         MIN_CAP_DISTANCE_M])  # fmt: skip


@dataclass(frozen=True)
class FadingConfig:
    """Adaptive fading of an over-confident filter.

    When the median squared Mahalanobis distance ``d2`` of the last ``window`` gated boxes
    (accepted or rejected) exceeds ``chi2.ppf(quantile, 5)`` while the filter believes it has
    converged (``S_ii - R_ii <= state_ratio R_ii`` for every component), the filter is taken to be
    over-confident (its linearisation collapsed P faster than its error fell) and P is scaled by
    ``median / (chi-square median)`` (at most ``max_factor``) before the box is gated again. On a
    consistent filter the median test fires with probability ~2.7 % per box (window 5, quantile
    0.85); one outlier in the window does not move the median. ``window = 0`` disables it.
    """

    window: int = 5
    quantile: float = 0.85
    max_factor: float = 3.0
    state_ratio: float = 3.0

    def __post_init__(self) -> None:
        _require(isinstance(self.window, numbers.Integral) and self.window >= 0,
                 f"fading.window must be an integer >= 0, got {self.window}")
        _require(_finite(self.quantile) and 0.5 < self.quantile < 1.0,
                 f"fading.quantile must be in (0.5, 1), got {self.quantile}")
        _require(_finite(self.max_factor) and self.max_factor >= 1.0,
                 f"fading.max_factor must be >= 1, got {self.max_factor}")
        _require(_finite(self.state_ratio) and self.state_ratio > 0,
                 f"fading.state_ratio must be positive, got {self.state_ratio}")

    @property
    def threshold(self) -> float:
        """The median ``d2`` above which the filter fades: ``chi2.ppf(quantile, 5)``."""
        return chi2_threshold(self.quantile, 5)


@dataclass(frozen=True)
class BoxInitConfig:
    """Covariance of a filter started from a single box (:meth:`raptor.filter.PoseUKF.from_box`).

    Attributes:
        depth_rel_std: std-dev along the viewing ray as a fraction of the depth.
        rot_std: rotation std-dev (rad) about the axes other than the class's up axis.
        yaw_std: std-dev (rad) about the up axis (yaw is not observable from one box), and about
            every axis for a class without an up axis.
    """

    depth_rel_std: float = 0.15
    rot_std: float = 0.3
    yaw_std: float = 0.8

    def __post_init__(self) -> None:
        for name in ("depth_rel_std", "rot_std", "yaw_std"):
            v = getattr(self, name)
            _require(_finite(v) and v > 0, f"box_init.{name} must be positive, got {v}")


_GROUPS = {
    "sigma_points": SigmaPoints,
    "gate": GateConfig,
    "progressive": ProgressiveUpdate,
    "caps": CovarianceCaps,
    "fading": FadingConfig,
    "box_init": BoxInitConfig,
}


@dataclass(frozen=True)
class UKFConfig:
    """Configuration of :class:`raptor.filter.PoseUKF`.

    Attributes:
        sigma_points: the scaled unscented transform (:class:`SigmaPoints`).
        gate: chi-square gate, robust update and image-edge test (:class:`GateConfig`).
        progressive: progressive update (:class:`ProgressiveUpdate`).
        caps: covariance caps (:class:`CovarianceCaps`).
        fading: adaptive fading (:class:`FadingConfig`).
        box_init: single-box initialisation covariance (:class:`BoxInitConfig`).
        symmetry_pin_std: std-dev (rad, rad/s) at which the unobservable rotation and angular
            rate about a class's symmetry axis are pinned.
        shape_angle_gain: extra angle variance of near-square boxes, ``gain (R_ww + R_hh) /
            (w - h)^2`` (rad^2, capped at ``(pi/4)^2``) added to ``S[4, 4]``: the rectangle's
            angle around a near-round outline is ill-conditioned. None: the class's
            ``FilterNoise.shape_angle_gain``; a number overrides it for every class (0 disables
            it).
        backend: ``"numba"`` (compiled kernels), ``"numpy"`` (reference) or ``"auto"`` (numba
            when it is importable).
    """

    sigma_points: SigmaPoints = field(default_factory=SigmaPoints)
    gate: GateConfig = field(default_factory=GateConfig)
    progressive: ProgressiveUpdate = field(default_factory=ProgressiveUpdate)
    caps: CovarianceCaps = field(default_factory=CovarianceCaps)
    fading: FadingConfig = field(default_factory=FadingConfig)
    box_init: BoxInitConfig = field(default_factory=BoxInitConfig)
    symmetry_pin_std: float = 1e-3
    shape_angle_gain: float | None = None
    backend: Backend = "auto"

    def __post_init__(self) -> None:
        for name, cls in _GROUPS.items():
            v = getattr(self, name)
            _require(isinstance(v, cls),
                     f"UKFConfig.{name} must be a {cls.__name__}, got {type(v).__name__}")
        _require(_finite(self.symmetry_pin_std) and self.symmetry_pin_std >= 0,
                 f"symmetry_pin_std must be >= 0, got {self.symmetry_pin_std}")
        g = self.shape_angle_gain
        _require(g is None or (_finite(g) and g >= 0),
                 f"shape_angle_gain must be None or >= 0, got {g}")
        _require(self.backend in ("auto", "numba", "numpy"),
                 f"backend must be auto, numba or numpy, got {self.backend!r}")
        _require(self.backend != "numba" or numba_available(),
                 "backend 'numba' requested but numba is not available")

    @property
    def use_numba(self) -> bool:
        """Whether the compiled kernels are used."""
        return self.backend != "numpy" and numba_available()
