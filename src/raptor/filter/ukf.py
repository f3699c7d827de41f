"""On-manifold unscented Kalman filter of one object's pose from angled boxes.

See docs/FILTER.md for the design (state, error state, sigma points, noise models, gating,
symmetric objects, observability). Summary:

* state ``[p, v, q, w]`` (13,), error state ``[dp, dv, dtheta, dw]`` (12,), rotation error on the
  left in the camera frame: ``q = exp(dtheta) * q_mean``;
* scaled unscented transform, sigma points from the columns of the lower Cholesky factor;
* quaternion mean by Gauss-Newton on the manifold (never component-wise);
* the update ``P <- P - K S K^T`` is symmetrised and checked by a Cholesky factorisation; when that
  fails the nearest SPD matrix is taken (eigenvalue clipping);
* compiled numba kernels on the hot path (``backend="numba"``), a pure-numpy reference otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

from raptor._jit import numba_disabled
from raptor.camera import Camera
from raptor.geometry import (
    box_residual,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_to_rotvec,
)
from raptor.objects import ObjectClass

from . import manifold
from .dynamics import DynamicsModel, get_dynamics
from .gating import GateResult, GateStatus, chi2_threshold, edge_z_scores
from .init import box_init_covariance, init_pose_from_box, pose_init_covariance
from .measurement import MeasurementPrediction, measurement_noise, unscented_measurement

__all__ = ["FilterBank", "PoseStd", "PoseUKF", "UKFConfig", "numba_available"]

FloatArray = np.ndarray
Backend = Literal["auto", "numba", "numpy"]

try:  # the compiled kernels are optional at import time (numpy reference otherwise)
    if numba_disabled():
        raise ImportError("RAPTOR_NO_NUMBA is set")
    from . import kernels as _k

    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    _k = None  # type: ignore[assignment]
    _HAVE_NUMBA = False


def numba_available() -> bool:
    """True when the compiled kernels can be used."""
    return _HAVE_NUMBA


_NO_PARAMS = np.zeros(7)  # kernel dynamics parameters of models that take none
#: gate codes of kernels.gate_status_kernel that pass the validity checks
_GATE_STATUS = (GateStatus.ACCEPTED, GateStatus.REJECTED_OUTLIER, GateStatus.NEAR_EDGE)

_CHI2_MEDIAN_5 = 4.35146
#: the relative covariance caps use a distance of at least this (m): a coasting estimate whose
#: mean drifts to the camera must not have its covariance collapse with the distance
_MIN_CAP_DISTANCE_M = 0.1


def _chi2_ppf5(p: float) -> float:
    from scipy.stats import chi2

    return float(chi2.ppf(p, 5))


@dataclass(frozen=True)
class UKFConfig:
    """Configuration of :class:`PoseUKF`.

    Attributes:
        alpha, beta, kappa: scaled unscented transform parameters for the 12-D error state:
            ``lambda = alpha^2 (12 + kappa) - 12``; sigma points at ``+-sqrt(12 + lambda)``
            standard deviations. The default ``alpha = 1, kappa = 0`` (spread sqrt(12) sigma, all
            weights >= 0, so the predicted covariances are sums of PSD terms); ``beta = 2`` is
            optimal for Gaussian priors.
        gate_probability: probability of the chi-square (5 dof) gate on the SQUARED Mahalanobis
            distance of the innovation.
        edge_z: threshold of the edge z-tests (2.33 = one-sided 99 %).
        edge_margin_px: distance from the border (px) that counts as the edge.
        update_near_edge: whether a box inside the gate but near an image edge (status
            ``NEAR_EDGE``) still updates the filter. True suits back-end-only input whose boxes are
            known to be complete (the simulator emits boxes only for objects fully in view); set
            False for an image front-end that may return truncated boxes.
        symmetry_pin_std: std-dev (rad, rad/s) at which the unobservable rotation and angular rate
            about a symmetry axis are pinned.
        init_depth_rel_std: single-box initialisation depth std-dev as a fraction of the depth.
        init_box_rot_std: single-box initialisation rotation std-dev (rad) about the axes other
            than the up axis.
        init_yaw_std: single-box initialisation std-dev (rad) about the up axis (yaw: not
            observable from one box) and about every axis for classes without an up axis.
        max_position_rel_std: cap on the position std-dev (any direction) as a fraction of the
            distance ``|p|`` to the camera (not the depth ``z``, which falls toward zero for an
            object beside a camera that looked away), and ``max_rotation_std`` (rad) on the
            rotation std-dev. Beyond them (long gaps) the sigma points would put the object
            behind the camera or wrap rotations past pi; the covariance is then scaled down
            congruently (``D P D``, still SPD) on those rows.
        max_velocity_rel_std: the same cap on the velocity std-dev, as a fraction of the
            distance per second; ``max_angular_rate_std`` (rad/s) on the angular rate std-dev
            (they keep P well conditioned over long gaps).
        max_cap_depth_m: the distance used by the relative caps is at most this (m), so a lost
            filter whose mean runs away cannot let its covariance grow with it without bound
            (P stays well conditioned).
        max_consecutive_rejections: after this many consecutive ``REJECTED_OUTLIER`` boxes the
            next one is used anyway (status stays ``REJECTED_OUTLIER``, ``updated`` True): a
            long run of rejections means the prediction has drifted, not that every box is
            wrong. 0 disables it (then only the caller's re-initialisation recovers).
        progressive_ratio: when some ``S_ii`` exceeds this multiple of ``R_ii`` (the state
            uncertainty dominates the box noise, e.g. after initialisation or a gap) the update is
            split into ``1 + ceil(log2(max S_ii / R_ii / ratio))`` progressive steps with noise
            ``n R`` each, re-drawing sigma points after every step (exact for a linear model; much
            better than one statistical linearisation over a wide spread).
        max_progressive_steps: cap on those steps (1 disables progressive updates).
        robust_probability: robust (Huber-type) update: a box inside the gate whose ``d2``
            exceeds ``chi2.ppf(robust_probability, 5)`` updates with its innovation covariance
            ``S`` inflated by ``d2 / threshold`` (a Huber weight on the innovation; gain and
            covariance reduction shrink together), so a gross error that slips through the gate
            kicks the state less. None disables it.
        shape_angle_gain: extra angle variance of near-square boxes, ``gain (R_ww + R_hh) /
            (w - h)^2`` (rad^2, capped at (pi/4)^2) added to ``S[4, 4]``: the rectangle's angle
            around a near-round outline is ill-conditioned. None (default): the class's
            ``FilterNoise.shape_angle_gain`` (1 for the round tabletop classes, 0 for the
            quadrotor, whose 2:1 boxes carry the sideways lean in the angle); a number overrides
            it for every class (0 disables it), see docs/FILTER.md.
        fading_window, fading_quantile, fading_max, fading_state_ratio: adaptive fading. When
            the median squared Mahalanobis distance ``d2`` of the last ``fading_window`` gated
            boxes (accepted or rejected) exceeds ``chi2.ppf(fading_quantile, 5)`` while the
            filter believes it has converged (``S_ii - R_ii <= fading_state_ratio R_ii`` for
            every component), the filter is taken to be over-confident (its linearisation
            collapsed P faster than its error fell, e.g. a near object whose box pins the pose in
            a slightly wrong place) and P is scaled by ``median / chi2_5 median`` (at most
            ``fading_max``) before the box is gated again. The median test alone fires with
            probability ~2.7 % per box on a consistent filter (5, 0.85); one outlier in the
            window does not move the median. ``fading_window = 0`` disables it.
        backend: ``"numba"`` (compiled kernels), ``"numpy"`` (reference) or ``"auto"``.
    """

    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0
    gate_probability: float = 0.999
    edge_z: float = 2.33
    edge_margin_px: float = 0.0
    update_near_edge: bool = True
    symmetry_pin_std: float = 1e-3
    init_depth_rel_std: float = 0.15
    init_box_rot_std: float = 0.3
    init_yaw_std: float = 0.8
    max_position_rel_std: float = 0.25
    max_rotation_std: float = 0.6
    max_velocity_rel_std: float = 1.0
    max_angular_rate_std: float = 3.0
    max_cap_depth_m: float = 100.0
    max_consecutive_rejections: int = 0
    progressive_ratio: float = 25.0
    max_progressive_steps: int = 8
    robust_probability: float | None = 0.99
    shape_angle_gain: float | None = None
    fading_window: int = 5
    fading_quantile: float = 0.85
    fading_max: float = 3.0
    fading_state_ratio: float = 3.0
    backend: Backend = "auto"

    def __post_init__(self) -> None:
        if not (self.alpha > 0 and math.isfinite(self.alpha)):
            raise ValueError(f"alpha must be positive, got {self.alpha}")
        if 12 + self.alpha**2 * (12 + self.kappa) - 12 <= 0:
            raise ValueError("alpha and kappa give a non-positive sigma-point spread")
        if self.fading_window < 0 or not 0.5 < self.fading_quantile < 1.0:
            raise ValueError("fading_window must be >= 0 and fading_quantile in (0.5, 1)")
        if not self.fading_max >= 1.0:
            raise ValueError(f"fading_max must be >= 1, got {self.fading_max}")
        if not 0.0 < self.gate_probability < 1.0:
            raise ValueError(f"gate_probability must be in (0, 1), got {self.gate_probability}")
        rp = self.robust_probability
        if rp is not None and not self.gate_probability >= rp > 0.0:
            raise ValueError("robust_probability must be in (0, gate_probability] or None")
        if self.backend not in ("auto", "numba", "numpy"):
            raise ValueError(f"backend must be auto, numba or numpy, got {self.backend!r}")
        if self.backend == "numba" and not _HAVE_NUMBA:
            raise ValueError("backend 'numba' requested but numba is not available")

    @property
    def use_numba(self) -> bool:
        """Whether the compiled kernels are used."""
        return self.backend != "numpy" and _HAVE_NUMBA

    @property
    def gate_threshold(self) -> float:
        """``chi2.ppf(gate_probability, 5)``."""
        return chi2_threshold(self.gate_probability, 5)


@dataclass(frozen=True, eq=False)
class PoseStd:
    """Standard deviations of the pose estimate.

    Attributes:
        position: (3,) m along camera x, y, z.
        rotation: (3,) rad of the rotation error (rotation vector, camera frame, left).
    """

    position: FloatArray
    rotation: FloatArray


class PoseUKF:
    """UKF of one object's pose ``T_cam_obj`` from angled-box measurements.

    Args:
        obj: the object class (points, symmetry, up axis, dynamics name, noise).
        camera: the calibrated camera.
        p_cam_obj: (3,) initial position (m, camera frame).
        q_cam_obj: (4,) initial orientation, xyzw.
        P: (12, 12) initial error-state covariance (``[dp, dv, dtheta, dw]``), SPD.
        v: (3,) initial velocity (m/s), default zero.
        w: (3,) initial angular velocity (rad/s, camera frame), default zero.
        config: filter configuration.
        dynamics: dynamics model; default ``get_dynamics(obj.dynamics)``.
    """

    def __init__(
        self,
        obj: ObjectClass,
        camera: Camera,
        p_cam_obj: FloatArray,
        q_cam_obj: FloatArray,
        P: FloatArray,
        *,
        v: FloatArray | None = None,
        w: FloatArray | None = None,
        config: UKFConfig | None = None,
        dynamics: DynamicsModel | None = None,
    ) -> None:
        self.obj = obj
        self.camera = camera
        self.config = config if config is not None else UKFConfig()
        self.dynamics = dynamics if dynamics is not None else get_dynamics(obj.dynamics)
        x = np.zeros(13)
        x[0:3] = np.asarray(p_cam_obj, dtype=np.float64).reshape(3)
        x[3:6] = 0.0 if v is None else np.asarray(v, dtype=np.float64).reshape(3)
        x[6:10] = quat_normalize(np.asarray(q_cam_obj, dtype=np.float64).reshape(4))
        x[10:13] = 0.0 if w is None else np.asarray(w, dtype=np.float64).reshape(3)
        P = np.array(P, dtype=np.float64)
        if P.shape != (12, 12):
            raise ValueError(f"P must be (12, 12), got {P.shape}")
        if not np.all(np.isfinite(x)) or not np.all(np.isfinite(P)):
            raise ValueError("initial state and covariance must be finite")
        self._x = x
        self._P = manifold.nearest_spd(P) if not _is_spd(P) else 0.5 * (P + P.T)
        self._points = np.ascontiguousarray(obj.points, dtype=np.float64)
        self._K = np.ascontiguousarray(camera.K, dtype=np.float64)
        self._dist = np.ascontiguousarray(camera.dist, dtype=np.float64)
        self._R = measurement_noise(obj.noise.meas_std)
        self._R_base = self._R.copy()
        self._shape_scale = 1.0
        cg = self.config.shape_angle_gain
        self._shape_gain = float(obj.noise.shape_angle_gain if cg is None else cg)
        self._gamma, self._wm, self._wc = manifold.scaled_ut_weights(
            12, self.config.alpha, self.config.beta, self.config.kappa
        )
        self._threshold = self.config.gate_threshold
        self._numba = self.config.use_numba
        kid = getattr(self.dynamics, "kernel_id", None)
        self._kernel_id: int | None = kid if (self._numba and kid is not None) else None
        axis = obj.symmetry_axis
        self._sym_axis = None if axis is None else np.array(axis, dtype=np.float64)
        self._pin_var = self.config.symmetry_pin_std**2
        # kernel arguments: axis (zeros when not symmetric) and pin variance (0 disables pinning)
        self._sym_k = np.zeros(3) if self._sym_axis is None else self._sym_axis.copy()
        self._pin_k = 0.0 if self._sym_axis is None else self._pin_var
        self._up_k = np.zeros(3) if obj.up_axis is None else np.array(obj.up_axis, dtype=np.float64)
        cfg = self.config
        self._cap_k = np.array([cfg.max_position_rel_std, cfg.max_velocity_rel_std,
                                cfg.max_rotation_std, cfg.max_angular_rate_std,
                                cfg.max_cap_depth_m, _MIN_CAP_DISTANCE_M])  # fmt: skip
        self._wh = (float(camera.width), float(camera.height))
        self._xb = np.empty(13)  # double buffers of the compiled path
        self._Pb = np.empty((12, 12))
        self._q_ref = x[6:10].copy()
        self._pred: MeasurementPrediction | None = None
        self._q_cache: tuple[float, FloatArray] | None = None
        self.n_repairs = 0
        self.n_consecutive_rejections = 0
        self.n_fadings = 0
        self._recent_d2: list[float] = []
        if self.dynamics.name == "static":
            self._x[3:6] = 0.0
            self._x[10:13] = 0.0
        self._apply_symmetry()

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_box(
        cls,
        obj: ObjectClass,
        camera: Camera,
        box: FloatArray,
        config: UKFConfig | None = None,
        dynamics: DynamicsModel | None = None,
    ) -> PoseUKF:
        """Start from a single box: :func:`raptor.filter.init.init_pose_from_box` and the
        single-box covariance (depth std proportional to depth, large yaw std)."""
        cfg = config if config is not None else UKFConfig()
        p, q = init_pose_from_box(obj, camera, box)
        P = box_init_covariance(
            obj,
            camera,
            p,
            q,
            depth_rel_std=cfg.init_depth_rel_std,
            rot_std=cfg.init_box_rot_std,
            yaw_std=cfg.init_yaw_std,
        )
        return cls(obj, camera, p, q, P, config=cfg, dynamics=dynamics)

    @classmethod
    def from_pose(
        cls,
        obj: ObjectClass,
        camera: Camera,
        p: FloatArray,
        q: FloatArray,
        config: UKFConfig | None = None,
        pos_std: float | FloatArray | None = None,
        rot_std: float | FloatArray | None = None,
        dynamics: DynamicsModel | None = None,
    ) -> PoseUKF:
        """Start from a given pose (init.csv): class ``init_pos_std`` / ``init_rot_std`` unless
        overridden (a number or ``(3,)`` per-axis std-devs: m, rad), zero velocity with the
        class's velocity std-devs."""
        P = pose_init_covariance(obj, pos_std, rot_std)
        return cls(obj, camera, p, q, P, config=config, dynamics=dynamics)

    # ------------------------------------------------------------------ state access

    @property
    def state(self) -> FloatArray:
        """(13,) copy of ``[p, v, q_xyzw, w]``."""
        return self._x.copy()

    @property
    def position(self) -> FloatArray:
        """(3,) ``p_cam_obj`` (m)."""
        return self._x[0:3].copy()

    @property
    def velocity(self) -> FloatArray:
        """(3,) m/s in the camera frame."""
        return self._x[3:6].copy()

    @property
    def quaternion(self) -> FloatArray:
        """(4,) ``q_cam_obj`` xyzw (for symmetric classes the canonical representative)."""
        return self._x[6:10].copy()

    @property
    def angular_velocity(self) -> FloatArray:
        """(3,) rad/s in the camera frame."""
        return self._x[10:13].copy()

    @property
    def covariance(self) -> FloatArray:
        """(12, 12) copy of the error-state covariance."""
        return self._P.copy()

    @property
    def std(self) -> PoseStd:
        """Per-axis standard deviations of position (m) and rotation (rad)."""
        d = np.sqrt(np.diag(self._P))
        return PoseStd(position=d[0:3].copy(), rotation=d[6:9].copy())

    def pose_nees(self, p_true: FloatArray, q_true: FloatArray) -> tuple[float, int]:
        """Normalised estimation error squared of the pose and its degrees of freedom.

        ``e = [p_true - p, log(q_true q^-1)]``; for a symmetric class the rotation about the
        axis is removed from ``e`` and the covariance (dof 5), otherwise dof 6.
        """
        e = np.empty(6)
        e[0:3] = np.asarray(p_true, dtype=np.float64) - self._x[0:3]
        e[3:6] = quat_to_rotvec(
            quat_multiply(np.asarray(q_true, dtype=np.float64), quat_conjugate(self._x[6:10]))
        )
        idx = [0, 1, 2, 6, 7, 8]
        C = self._P[np.ix_(idx, idx)]
        if self._sym_axis is None:
            return float(e @ np.linalg.solve(C, e)), 6
        from raptor.geometry import matrix_from_quat

        u_cam = matrix_from_quat(self._x[6:10]) @ self._sym_axis
        # the symmetric error: the rotation taking the estimated axis onto the true axis
        a_true = matrix_from_quat(np.asarray(q_true, dtype=np.float64)) @ self._sym_axis
        c = float(np.clip(u_cam @ a_true, -1.0, 1.0))
        ax = np.cross(u_cam, a_true)
        n = np.linalg.norm(ax)
        e[3:6] = ax / n * math.acos(c) if n > 1e-12 else 0.0
        # basis of the 5-dof subspace: position and the two rotation directions normal to the axis
        B = np.zeros((6, 5))
        B[0:3, 0:3] = np.eye(3)
        _, _, vt = np.linalg.svd(u_cam[None, :])
        B[3:6, 3:5] = vt[1:3].T
        eb = B.T @ e
        Cb = B.T @ C @ B
        return float(eb @ np.linalg.solve(Cb, eb)), 5

    # ------------------------------------------------------------------ filter steps

    def transform_frame(self, R_new_old: FloatArray, t_new_old: FloatArray) -> None:
        """Re-express the state in a new camera frame (known ego motion, exact, no noise added).

        ``T_new_old = (R_new_old (3, 3), t_new_old (3,))`` maps points of the old camera frame to
        the new one (``T_cam_now_cam_prev = inv(T_world_cam_now) T_world_cam_prev``):
        ``p <- R p + t``, ``q <- q_R * q``, and the velocity ``v`` and angular rate ``w`` (the
        object's motion relative to the world, in camera axes) turn with ``R``. The covariance is
        rotated congruently (``B P B^T``, ``B = diag(R, R, R, R)``; the left rotation error turns
        with the frame: ``exp(R dtheta) q_R q``), so it stays SPD and its eigenvalues do not
        change. Used with camera poses (odometry): the filter then tracks the object's motion in
        the world, so a static object is exactly ``static`` whatever the camera does.
        """
        R = np.ascontiguousarray(R_new_old, dtype=np.float64).reshape(3, 3)
        t = np.ascontiguousarray(t_new_old, dtype=np.float64).reshape(3)
        self._pred = None
        if self._numba:
            _k.transform_kernel(self._x, self._P, R, t, self._q_ref)
            return
        from raptor.geometry import quat_from_matrix

        q_r = quat_normalize(quat_from_matrix(R))
        x = self._x
        x[0:3] = R @ x[0:3] + t
        x[3:6] = R @ x[3:6]
        x[6:10] = quat_normalize(quat_multiply(q_r, x[6:10]))
        x[10:13] = R @ x[10:13]
        P = self._P.reshape(4, 3, 4, 3)
        P = np.einsum("ij,ajbk,lk->aibl", R, P, R).reshape(12, 12)
        self._P = 0.5 * (P + P.T)
        self._q_ref = quat_normalize(quat_multiply(q_r, self._q_ref))
        self._pred = None

    def update_upright(self, up_cam: FloatArray, std_rad: float) -> bool:
        """Upright prior as a pseudo-measurement: the class's up axis should point along
        ``up_cam (3,)`` (the world's up in the camera frame: from the ego pose, or camera ``-y``
        for a level camera) with std-dev ``std_rad`` (per component of the unit-vector
        difference, as the single-frame baseline's prior).

        ``h(x) = R(q) a_up``; with the left rotation error ``R(exp(dtheta) q) a = u - [u]x dtheta``
        the Jacobian is ``H = -[u]x`` on the rotation block (an EKF update: the prior is linear
        enough near upright). Only the tilt is affected: ``H`` has no component about ``u``, so
        yaw about the up axis is untouched. Returns False (no change) for a class without an up
        axis or when the update is not possible.
        """
        up = self.obj.up_axis
        if up is None or not (std_rad > 0.0 and math.isfinite(std_rad)):
            return False
        from raptor.geometry import matrix_from_quat

        g = np.asarray(up_cam, dtype=np.float64).reshape(3)
        g = g / np.linalg.norm(g)
        if self._numba:
            code = _k.upright_kernel(
                self._x, self._P, self._up_k, g, std_rad**2, self._xb, self._Pb,
                self._sym_k, self._pin_k, self._q_ref,
            )
            if code == 1:
                return False
            self._xb, self._Pb, self._x, self._P = self._x, self._P, self._xb, self._Pb
            self._pred = None
            self._after_kernel(code)
            return True
        u = matrix_from_quat(self._x[6:10]) @ np.asarray(up, dtype=np.float64)
        H = np.zeros((3, 12))
        H[:, 6:9] = -np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        PHt = self._P @ H.T
        S = H @ PHt + std_rad**2 * np.eye(3)
        try:
            K = np.linalg.solve(S, PHt.T).T
        except np.linalg.LinAlgError:
            return False
        x_new = manifold.boxplus(self._x, K @ (g - u))
        P_new = self._P - K @ S @ K.T
        P_new = 0.5 * (P_new + P_new.T)
        if not _is_spd(P_new):
            P_new = manifold.nearest_spd(P_new)
            self.n_repairs += 1
        self._x, self._P = np.ascontiguousarray(x_new), np.ascontiguousarray(P_new)
        self._pred = None
        self._apply_symmetry()
        return True

    def copy(self) -> PoseUKF:
        """An independent copy (state, covariance, buffers and dynamics-model instance; the
        class, camera and configuration are shared, they are not modified)."""
        import copy

        twin = copy.copy(self)
        twin._x, twin._P = self._x.copy(), self._P.copy()
        twin._xb, twin._Pb = np.empty(13), np.empty((12, 12))
        twin._q_ref = self._q_ref.copy()
        twin._pred = None
        twin._recent_d2 = list(self._recent_d2)
        twin.dynamics = copy.copy(self.dynamics)
        return twin

    def inflated(self, P_add: FloatArray) -> PoseUKF:
        """A copy of this filter with ``P_add (12, 12)`` (symmetric PSD) added to its covariance:
        the same estimate, less sure of itself (e.g. the initial uncertainty added back when the
        boxes keep failing the gate of an over-confident filter)."""
        A = np.asarray(P_add, dtype=np.float64).reshape(12, 12)
        twin = self.copy()
        twin._P = np.ascontiguousarray(self._P + 0.5 * (A + A.T))
        twin._pred = None
        twin._apply_symmetry()
        return twin

    def reflected_tilt(self, normal_cam: FloatArray) -> PoseUKF:
        """A copy of this filter whose up axis is mirrored in the plane perpendicular to
        ``normal_cam (3,)`` (camera frame): ``u' = u - 2 (u . n) n``.

        A box of an object seen from the side does not tell a lean toward the camera from the
        same lean away from it (the two outlines are mirror images); with ``n`` the horizontal
        line of sight the copy is that twin hypothesis. The rotation is ``q' = r q`` with ``r``
        the minimal rotation taking ``u`` to ``u'``, and the rotation and rate blocks of the
        covariance are turned by ``r``. The angular rate (camera frame) is mirrored, as the
        pseudo-vector it is: ``w' = -M w`` with ``M = I - 2 n n^T``, so that the twin's up axis
        moves as the mirror image of the filter's (``d/dt (M u) = (-M w) x (M u)``): a lean
        toward the camera that is growing becomes a lean away that is growing. (Turning ``w``
        by ``r`` instead keeps the rate of tilt about the axis ``u x u'``, so the twin's lean
        ran the filter's way, through zero onto the filter's own side.) A class without an up
        axis gives an unchanged copy.
        """
        from raptor.geometry import matrix_from_quat, quat_from_rotvec

        twin = self.copy()
        up = self.obj.up_axis
        if up is None:
            return twin
        n = np.asarray(normal_cam, dtype=np.float64).reshape(3)
        n = n / np.linalg.norm(n)
        u = matrix_from_quat(self._x[6:10]) @ np.asarray(up, dtype=np.float64)
        u2 = u - 2.0 * float(u @ n) * n
        axis = np.cross(u, u2)
        s_ang = float(np.linalg.norm(axis))
        if s_ang < 1e-12:
            return twin
        rv = axis / s_ang * math.atan2(s_ang, float(u @ u2))
        r_q = quat_from_rotvec(rv)
        Rr = matrix_from_quat(r_q)
        x = twin._x
        x[6:10] = quat_normalize(quat_multiply(r_q, x[6:10]))
        w = x[10:13]
        x[10:13] = 2.0 * float(w @ n) * n - w  # -M w
        B = np.eye(12)
        B[6:9, 6:9] = Rr
        B[9:12, 9:12] = Rr
        twin._P = np.ascontiguousarray(B @ self._P @ B.T)
        twin._pred = None
        twin._apply_symmetry()
        return twin

    def predict(self, dt: float) -> None:
        """Propagate the state ``dt`` s (``dt >= 0``; 0 is a no-op) with the dynamics model."""
        dt = float(dt)
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and >= 0, got {dt}")
        if dt == 0.0:
            return
        Q = self._process_noise(dt)
        if self._kernel_id is not None:
            x_new, P_new = self._xb, self._Pb
            kid, params = self._kernel_id, _NO_PARAMS
            if kid == _k.DYN_QUADROTOR:
                pr = self.dynamics.kernel_params()  # type: ignore[attr-defined]
                if pr is None:
                    kid = _k.DYN_CONSTANT_VELOCITY
                else:
                    params = pr
            args = (Q, dt, kid, self._gamma, self._wm, self._wc, x_new, P_new,
                    self._sym_k, self._pin_k, self._q_ref, params)  # fmt: skip
            code = _k.predict_kernel(self._x, self._P, *args)
            if code == 1:
                self._repair()
                code = _k.predict_kernel(self._x, self._P, *args)
            self._xb, self._Pb = self._x, self._P
            self._x, self._P = x_new, P_new
            self._pred = None
            self._after_kernel(code)
            self._limit_covariance()
            return
        else:
            L = self._cholesky()
            X = manifold.sigma_points(self._x, L, self._gamma)
            Y = self.dynamics.propagate(X, dt)
            x_new, P_new = manifold.state_mean_cov(Y, self._wm, self._wc)
            P_new = P_new + Q
        if not _is_spd(P_new):
            P_new = manifold.nearest_spd(P_new)
            self.n_repairs += 1
        self._x, self._P = x_new, P_new
        self._pred = None
        self._apply_symmetry()
        self._limit_covariance()

    def _cap_distance(self) -> float:
        """The distance ``|p|`` (m) the relative caps scale with: the camera-to-object distance,
        not the depth ``z``. With ego poses the filter frame is the current camera's, and
        while the camera looks away (the object beside or behind it) ``z`` falls toward zero
        or below though the object is as far away as before; caps on ``z`` then shrank the
        covariance of a prediction that should have grown (seen on the drone's look-aways:
        position NEES in the hundreds at the end of a 0.8 s gap)."""
        x = self._x
        return math.sqrt(float(x[0]) ** 2 + float(x[1]) ** 2 + float(x[2]) ** 2)

    def _limit_covariance(self) -> None:
        """Scale the position / velocity / rotation / rate rows and columns down to the caps."""
        P = self._P
        d = P.diagonal()
        cfg = self.config
        dist = self._cap_distance()
        d_cap = min(max(dist, _MIN_CAP_DISTANCE_M), cfg.max_cap_depth_m)
        caps = (
            (cfg.max_position_rel_std * d_cap) ** 2,
            (cfg.max_velocity_rel_std * d_cap) ** 2,
            cfg.max_rotation_std**2,
            cfg.max_angular_rate_std**2,
        )
        if self._numba:
            if not _k.exceeds_caps_at(P, dist, self._cap_k):
                return
        elif all(d[3 * b : 3 * b + 3].max() <= caps[b] for b in range(4)):
            return
        scale = np.ones(12)
        for b in range(4):
            e = float(np.linalg.eigvalsh(P[3 * b : 3 * b + 3, 3 * b : 3 * b + 3]).max())
            if e > caps[b]:
                scale[3 * b : 3 * b + 3] = math.sqrt(caps[b] / e)
        self._P = P * np.outer(scale, scale)

    def _after_kernel(self, code: int) -> None:
        """Handle a kernel status: repair a non-SPD result and pin it, re-anchor the symmetry
        reference (code 8)."""
        if code & 2:
            self._P = manifold.nearest_spd(self._P)
            self.n_repairs += 1
            self._apply_symmetry()
        elif code & 8:
            self._q_ref = self._x[6:10].copy()

    def _process_noise(self, dt: float) -> FloatArray:
        """Q(dt); cached per dt for models whose noise does not depend on the state."""
        if self._q_cache is not None and self._q_cache[0] == dt:
            return self._q_cache[1]
        noise = self.obj.noise
        Q = np.ascontiguousarray(
            self.dynamics.process_noise(self._x, dt, noise.accel_std, noise.ang_accel_std),
            dtype=np.float64,
        )
        if getattr(self.dynamics, "state_independent_noise", False):
            self._q_cache = (dt, Q)
        return Q

    def predict_measurement(self) -> MeasurementPrediction:
        """Unscented prediction of the box: ``z_hat (5,)``, ``S (5, 5)`` (with R), ``P_xz (12, 5)``.

        Cached until the next predict or update.
        """
        if self._pred is not None:
            return self._pred
        if self._numba:
            z_hat = np.empty(5)
            S = np.empty((5, 5))
            Pxz = np.empty((12, 5))
            ok = _k.measure_kernel(
                self._x, self._P, self._points, self._K, self._dist, self._R,
                self._gamma, self._wm, self._wc, z_hat, S, Pxz,
            )  # fmt: skip
            if not ok:
                self._repair()
                _k.measure_kernel(
                    self._x, self._P, self._points, self._K, self._dist, self._R,
                    self._gamma, self._wm, self._wc, z_hat, S, Pxz,
                )  # fmt: skip
            self._add_shape_noise(z_hat, S)
            self._pred = MeasurementPrediction(z_hat=z_hat, S=S, P_xz=Pxz)
        else:
            self._pred = unscented_measurement(
                self._x,
                self._cholesky(),
                self._gamma,
                self._wm,
                self._wc,
                self._points,
                self.camera,
                self._R,
            )
            self._add_shape_noise(self._pred.z_hat, self._pred.S)
        return self._pred

    def _add_shape_noise(self, z_hat: FloatArray, S: FloatArray) -> None:
        """In place: ``S[4, 4] += shape_angle_gain (R_ww + R_hh) / (w - h)^2`` (capped at
        ``(pi/4)^2``): the angle of the rectangle around a near-round outline is ill-conditioned
        (a side error of ``s`` px turns it by about ``s / |w - h|`` rad), which a diagonal R does
        not say. Scaled like R in the progressive update."""
        gain = self._shape_gain
        if gain <= 0.0:
            return
        dwh = float(z_hat[2] - z_hat[3])
        var = gain * (self._R_base[2, 2] + self._R_base[3, 3]) / max(dwh * dwh, 1e-12)
        S[4, 4] += self._shape_scale * min(var, (0.25 * math.pi) ** 2)

    def gate(self, z: FloatArray) -> GateResult:
        """Test box ``z (5,)`` against the prediction without updating (see :class:`GateStatus`)."""
        z = np.asarray(z, dtype=np.float64).reshape(5)
        pred = self.predict_measurement()
        thr = self._threshold
        cfg = self.config
        if self._numba:
            r = np.empty(5)
            edge = np.empty(4)
            d2o = np.empty(1)
            code = _k.gate_status_kernel(
                z, pred.z_hat, pred.S, self._wh[0], self._wh[1], float(cfg.edge_margin_px),
                thr, float(cfg.edge_z), r, edge, d2o,
            )  # fmt: skip
            if code == _k.GATE_DIVERGED:
                return GateResult(
                    GateStatus.FILTER_DIVERGED, False, math.inf, thr, pred.z_hat, pred.S,
                    np.full(5, np.nan), np.full(4, np.nan), cfg.edge_z,
                )  # fmt: skip
            if code == _k.GATE_INVALID:
                return GateResult(
                    GateStatus.REJECTED_INVALID, False, math.inf, thr, pred.z_hat, pred.S,
                    np.full(5, np.nan), edge, cfg.edge_z,
                )  # fmt: skip
            return GateResult(
                _GATE_STATUS[code], False, float(d2o[0]), thr, pred.z_hat, pred.S, r, edge,
                cfg.edge_z,
            )  # fmt: skip
        if not math.isfinite(float(pred.z_hat.sum() + pred.S.sum())):
            return GateResult(
                GateStatus.FILTER_DIVERGED, False, math.inf, thr, pred.z_hat, pred.S,
                np.full(5, np.nan), np.full(4, np.nan), cfg.edge_z,
            )  # fmt: skip
        if self._numba:
            r = np.empty(5)
            edge = np.empty(4)
            d2 = float(
                _k.gate_kernel(
                    z,
                    pred.z_hat,
                    pred.S,
                    float(self.camera.width),
                    float(self.camera.height),
                    float(cfg.edge_margin_px),
                    r,
                    edge,
                )
            )
        else:
            edge = edge_z_scores(
                pred.z_hat, pred.S, self.camera.width, self.camera.height, cfg.edge_margin_px
            )
            r = box_residual(z, pred.z_hat)
            d2 = _mahalanobis2_np(r, pred.S)
        if not (math.isfinite(float(z.sum())) and z[2] > 0.0 and z[3] > 0.0):
            return GateResult(
                GateStatus.REJECTED_INVALID, False, math.inf, thr, pred.z_hat, pred.S,
                np.full(5, np.nan), edge, cfg.edge_z,
            )  # fmt: skip
        if not d2 <= thr:
            status = GateStatus.REJECTED_OUTLIER
        elif float(edge.min()) < cfg.edge_z:
            status = GateStatus.NEAR_EDGE
        else:
            status = GateStatus.ACCEPTED
        return GateResult(status, False, d2, thr, pred.z_hat, pred.S, r, edge, cfg.edge_z)

    def update(
        self, z: FloatArray, *, force: bool = False, noise_scale: FloatArray | None = None
    ) -> GateResult:
        """Gate box ``z (5,)`` and update with it when accepted (or near the edge with
        ``update_near_edge``, or with ``force=True`` unless the box is invalid).

        ``noise_scale (5,)`` (each >= 1) multiplies the measurement variances of this box only,
        for a box whose parts are not all measurements: e.g. ``[1, 1, 1e4, 1e4, 1e4]`` for a
        box whose size and angle were carried over rather than measured (only its centre
        counts, in the gate and in the update).

        A rejected box leaves the state untouched. Returns the gate result with ``updated`` set.
        """
        if noise_scale is not None:
            scale = np.asarray(noise_scale, dtype=np.float64).reshape(5)
            if not np.all(np.isfinite(scale) & (scale >= 1.0)):
                raise ValueError(f"noise_scale must be finite and >= 1, got {scale}")
            R_saved = self._R
            self._R = np.ascontiguousarray(R_saved * np.sqrt(np.outer(scale, scale)))
            self._pred = None
            try:
                return self.update(z, force=force)
            finally:
                self._R = R_saved
                self._pred = None
        g = self.gate(z)
        if self._fade(g):
            g = self.gate(z)
        st = g.status
        use = st is GateStatus.ACCEPTED or (
            st is GateStatus.NEAR_EDGE and self.config.update_near_edge
        )
        if st is GateStatus.REJECTED_OUTLIER:
            self.n_consecutive_rejections += 1
            limit = self.config.max_consecutive_rejections
            if limit > 0 and self.n_consecutive_rejections > limit:
                force = True  # the prediction, not the boxes, is wrong: re-acquire
        elif st is not GateStatus.REJECTED_INVALID:
            self.n_consecutive_rejections = 0
        if force and st in (GateStatus.REJECTED_OUTLIER, GateStatus.NEAR_EDGE):
            use = True
            self.n_consecutive_rejections = 0
        if not use:
            return g
        pred = self._pred
        assert pred is not None
        n_steps = self._progressive_steps(pred.S)
        rp = self.config.robust_probability
        inflate = 1.0
        if rp is not None and math.isfinite(g.d2):
            thr_r = chi2_threshold(rp, 5)
            if g.d2 > thr_r:
                inflate = g.d2 / thr_r
        if inflate > 1.0 and n_steps == 1:
            # Huber-type weight thr / d2 on the innovation: the update uses S * d2 / thr (the
            # gain and the covariance reduction shrink together, so P stays consistent)
            robust = MeasurementPrediction(z_hat=pred.z_hat, S=pred.S * inflate, P_xz=pred.P_xz)
            self._apply_update(g.residual, robust)
        elif n_steps == 1:
            self._apply_update(g.residual, pred)
        else:
            # progressive update: n steps with noise n R each (exact for a linear model), sigma
            # points re-drawn after each step, so a large prior is not collapsed by one
            # statistical linearisation over a wide spread
            zb = np.asarray(z, dtype=np.float64).reshape(5)
            R_saved = self._R
            # robust weight: the noise R + (inflate - 1) S makes the whole update use S * inflate
            R_eff = R_saved + (inflate - 1.0) * pred.S if inflate > 1.0 else R_saved
            self._R = np.ascontiguousarray(R_eff * n_steps)
            self._shape_scale = float(n_steps)
            try:
                for _ in range(n_steps):
                    self._pred = None
                    pr = self.predict_measurement()
                    self._apply_update(box_residual(zb, pr.z_hat), pr)
            finally:
                self._R = R_saved
                self._shape_scale = 1.0
                self._pred = None
        object.__setattr__(g, "updated", True)
        return g

    # ------------------------------------------------------------------ internals

    def _fade(self, g: GateResult) -> bool:
        """Adaptive fading (:class:`UKFConfig` ``fading_*``): record ``g.d2``; when the median
        of the last ``fading_window`` exceeds the chi-square ``fading_quantile``, scale ``P`` by
        the ratio of that median to chi-square's median (at most ``fading_max``) and clear the
        window. Returns True when ``P`` was scaled."""
        n = self.config.fading_window
        if n <= 0 or not math.isfinite(g.d2) or g.status is GateStatus.REJECTED_INVALID:
            return False
        buf = self._recent_d2
        buf.append(float(g.d2))
        if len(buf) > n:
            del buf[0]
        if len(buf) < n:
            return False
        med = float(np.median(buf))
        if med <= _chi2_ppf5(self.config.fading_quantile):
            return False
        # only a filter that believes it has converged (the state's part of S within
        # fading_state_ratio x R in every component) is over-confident; large d2 while the state
        # is still uncertain are the linearisation's business (progressive update)
        rd = np.diag(self._R)
        if float(np.max((np.diag(g.S) - rd) / rd)) > self.config.fading_state_ratio:
            return False
        factor = min(med / _CHI2_MEDIAN_5, self.config.fading_max)
        self._P = np.ascontiguousarray(self._P * factor)
        self._pred = None
        buf.clear()
        self.n_fadings += 1
        return True

    def _progressive_steps(self, S: FloatArray) -> int:
        """Number of progressive update steps: 1 when the measurement noise dominates S, up to
        ``config.max_progressive_steps`` when the state uncertainty dwarfs it."""
        cfg = self.config
        if cfg.max_progressive_steps <= 1:
            return 1
        if self._numba:
            ratio = float(_k.max_variance_ratio(S, self._R))
        else:
            ratio = float(np.max(np.diag(S) / np.diag(self._R)))
        if ratio <= cfg.progressive_ratio:
            return 1
        return int(
            min(cfg.max_progressive_steps, math.ceil(math.log2(ratio / cfg.progressive_ratio)) + 1)
        )

    def _apply_update(self, r: FloatArray, pred: MeasurementPrediction) -> None:
        if self._numba:
            x_out, P_out = self._xb, self._Pb
            code = _k.update_kernel(
                self._x, self._P, np.ascontiguousarray(r), pred.S, pred.P_xz, x_out, P_out,
                self._sym_k, self._pin_k, self._q_ref,
            )  # fmt: skip
            if code == 1:  # S not SPD: cannot update
                return
            self._xb, self._Pb = self._x, self._P
            self._x, self._P = x_out, P_out
            self._pred = None
            self._after_kernel(code)
        else:
            x_new, P_new = _update_np(self._x, self._P, r, pred.S, pred.P_xz)
            if not _is_spd(P_new):
                P_new = manifold.nearest_spd(P_new)
                self.n_repairs += 1
            self._x, self._P = x_new, P_new
            self._pred = None
            self._apply_symmetry()

    def _apply_symmetry(self) -> None:
        if self._sym_axis is None:
            return
        if self._numba:
            ok = bool(_k.pin_symmetry(self._x, self._P, self._sym_k, self._pin_var, self._q_ref))
        else:
            self._x, self._P, ok = manifold.pin_symmetry(
                self._x, self._P, self._sym_axis, self._pin_var, self._q_ref
            )
        if not ok:  # the axis turned far from the reference: re-anchor the representative
            self._q_ref = self._x[6:10].copy()

    def _cholesky(self) -> FloatArray:
        try:
            return np.linalg.cholesky(self._P)
        except np.linalg.LinAlgError:
            self._repair()
            return np.linalg.cholesky(self._P)

    def _repair(self) -> None:
        self._P = manifold.nearest_spd(self._P, min_eig=1e-12)
        self.n_repairs += 1


def _is_spd(P: FloatArray) -> bool:
    if not np.all(np.isfinite(P)):
        return False
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return False
    return True


def _mahalanobis2_np(r: FloatArray, S: FloatArray) -> float:
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return math.inf
    y = np.linalg.solve(L, r)
    return float(y @ y)


def _update_np(
    x: FloatArray, P: FloatArray, r: FloatArray, S: FloatArray, Pxz: FloatArray
) -> tuple[FloatArray, FloatArray]:
    K = np.linalg.solve(S, Pxz.T).T  # (12, 5)
    x_new = manifold.boxplus(x, K @ r)
    P_new = P - K @ S @ K.T
    return x_new, 0.5 * (P_new + P_new.T)


class FilterBank(Mapping[int, PoseUKF]):
    """Independent :class:`PoseUKF` per object id; objects come and go.

    Each filter is independent, so ``k`` objects cost ``k`` times one.
    """

    def __init__(self) -> None:
        self._filters: dict[int, PoseUKF] = {}

    def __getitem__(self, object_id: int) -> PoseUKF:
        return self._filters[object_id]

    def __iter__(self) -> Iterator[int]:
        return iter(self._filters)

    def __len__(self) -> int:
        return len(self._filters)

    def add(self, object_id: int, ukf: PoseUKF) -> None:
        """Start (or replace) the track of ``object_id``."""
        self._filters[int(object_id)] = ukf

    def remove(self, object_id: int) -> None:
        """Drop the track of ``object_id`` (no error when absent)."""
        self._filters.pop(int(object_id), None)

    def predict_all(self, dt: float) -> None:
        """Predict every track by ``dt`` seconds."""
        for f in self._filters.values():
            f.predict(dt)

    def update_all(self, boxes: Mapping[int, FloatArray]) -> dict[int, GateResult]:
        """Update the tracks named in ``boxes`` (object id -> box (5,)); unknown ids are skipped."""
        out: dict[int, GateResult] = {}
        for oid, z in boxes.items():
            f = self._filters.get(int(oid))
            if f is not None:
                out[int(oid)] = f.update(z)
        return out
