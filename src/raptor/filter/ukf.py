"""On-manifold unscented Kalman filter of one object's pose from angled boxes.

See docs/FILTER.md for the design (state, error state, sigma points, noise models, gating,
symmetric objects, observability). Summary:

* state ``[p, v, q, w]`` (13,), error state ``[dp, dv, dtheta, dw]`` (12,), rotation error on the
  left in the camera frame: ``q = exp(dtheta) * q_mean``;
* scaled unscented transform, sigma points from the columns of the lower Cholesky factor;
* quaternion mean by Gauss-Newton on the manifold (never component-wise);
* the update ``P <- P - K S K^T`` is symmetrised and checked by a Cholesky factorisation; when that
  fails the nearest SPD matrix is taken (eigenvalue clipping);
* the numerical steps run on one backend chosen at construction (:mod:`raptor.filter.ops`):
  compiled numba kernels (``backend="numba"``) or the pure-numpy reference.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from raptor.camera import Camera
from raptor.geometry import (
    box_residual,
    matrix_from_quat,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
    quat_to_rotvec,
)
from raptor.objects import ObjectClass

from . import edge, manifold
from .codes import GateCode, StepCode
from .config import UKFConfig
from .dynamics import DynamicsModel, get_dynamics
from .gating import GateResult, GateStatus, chi2_threshold, mahalanobis2
from .init import box_init_covariance, init_pose_from_box, pose_init_covariance
from .measurement import MeasurementPrediction, measurement_noise
from .ops import FilterModel, is_spd, numba_available, select_ops

__all__ = ["PoseStd", "PoseUKF", "UKFConfig", "numba_available"]

FloatArray = np.ndarray

#: :class:`GateStatus` of the gate codes that pass the validity checks (ACCEPTED, OUTLIER,
#: NEAR_EDGE)
_GATE_STATUS = (GateStatus.ACCEPTED, GateStatus.REJECTED_OUTLIER, GateStatus.NEAR_EDGE)

#: median of the chi-square distribution with 5 dof (to 6 digits), the consistent filter's
#: median ``d2``: adaptive fading scales P by the observed median over it
_CHI2_MEDIAN_5 = 4.35146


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

    Attributes:
        n_repairs: how many covariances were not SPD and were replaced by the nearest SPD matrix.
        n_fadings: how many times adaptive fading scaled P up.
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
        cfg = self.config
        self._x = x
        self._P = manifold.nearest_spd(P) if not is_spd(P) else 0.5 * (P + P.T)
        self._R = measurement_noise(obj.noise.meas_std)  # scaled during a progressive update
        self._R_base = self._R.copy()
        self._shape_scale = 1.0
        cg = cfg.shape_angle_gain
        self._shape_gain = float(obj.noise.shape_angle_gain if cg is None else cg)
        sp = cfg.sigma_points
        weights = manifold.scaled_ut_weights(12, sp.alpha, sp.beta, sp.kappa)
        self._threshold = cfg.gate.threshold
        self._ops = select_ops(cfg.use_numba)
        self._model = FilterModel.build(obj, camera, weights, cfg.symmetry_pin_std, cfg.caps,
                                        self.dynamics, cfg.use_numba)  # fmt: skip
        self._xb = np.empty(13)  # spare buffers the steps write into, then swapped in
        self._Pb = np.empty((12, 12))
        self._q_ref = x[6:10].copy()
        self._pred: MeasurementPrediction | None = None
        self._q_cache: tuple[float, FloatArray] | None = None
        self.n_repairs = 0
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
        single-box covariance (``UKFConfig.box_init``: depth std proportional to depth, large
        yaw std)."""
        cfg = config if config is not None else UKFConfig()
        p, q = init_pose_from_box(obj, camera, box)
        bi = cfg.box_init
        P = box_init_covariance(obj, camera, p, q, depth_rel_std=bi.depth_rel_std,
                                rot_std=bi.rot_std, yaw_std=bi.yaw_std)  # fmt: skip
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
        axis = self._model.sym_axis
        if axis is None:
            return float(e @ np.linalg.solve(C, e)), 6
        u_cam = matrix_from_quat(self._x[6:10]) @ axis
        # the symmetric error: the rotation taking the estimated axis onto the true axis
        a_true = matrix_from_quat(np.asarray(q_true, dtype=np.float64)) @ axis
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

    # ------------------------------------------------------------------ copies

    def copy(self) -> PoseUKF:
        """An independent copy (state, covariance, buffers and dynamics-model instance; the
        class, camera, configuration and constants are shared, they are not modified)."""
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
        toward the camera that is growing becomes a lean away that is growing. A class without
        an up axis gives an unchanged copy.
        """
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
        self._x, self._P, self._q_ref = self._ops.transform(
            self._model, self._x, self._P, R, t, self._q_ref
        )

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
        if self.obj.up_axis is None or not (std_rad > 0.0 and math.isfinite(std_rad)):
            return False
        g = np.asarray(up_cam, dtype=np.float64).reshape(3)
        g = g / np.linalg.norm(g)
        code = self._ops.upright(self._model, self._x, self._P, g, std_rad**2, self._q_ref,
                                 self._xb, self._Pb)  # fmt: skip
        if code == StepCode.INPUT_NOT_SPD:
            return False
        self._commit(code)
        return True

    def update_upright_plane(self, normal_cam: FloatArray, std_rad: float) -> bool:
        """Half an upright prior: the class's up axis should lie in the plane through the
        camera centre whose normal is ``normal_cam (3,)`` (camera ``x`` for a camera without
        roll: the world's up is then somewhere in the camera's y-z plane), with std-dev
        ``std_rad`` on ``n . u``.

        Scalar pseudo-measurement ``h(x) = n . R(q) a_up = 0``; with the left rotation error
        ``R(exp(dtheta) q) a = u + dtheta x u`` the Jacobian is ``H = (u x n)^T`` on the rotation
        block (an EKF update). Only the tilt about the plane's in-plane axis ``n x u`` is
        affected; the lean within the plane (the camera's unknown pitch) and the rotation about
        ``u`` are untouched. Returns False (no change) for a class without an up axis or when
        the update is not possible.
        """
        if self.obj.up_axis is None or not (std_rad > 0.0 and math.isfinite(std_rad)):
            return False
        n = np.asarray(normal_cam, dtype=np.float64).reshape(3)
        n = n / np.linalg.norm(n)
        x, P = self._x, self._P
        u = matrix_from_quat(x[6:10]) @ self.obj.up_axis
        H = np.zeros(12)
        H[6:9] = np.cross(u, n)
        PH = P @ H
        s = float(H @ PH) + std_rad**2
        K = PH / s
        P_new = P - np.outer(K, K) * s
        self._xb[:] = manifold.boxplus(x, K * (-float(n @ u)))
        self._Pb[:] = 0.5 * (P_new + P_new.T)
        spd = is_spd(self._Pb)
        self._commit(StepCode.OK if spd else StepCode.OUTPUT_NOT_SPD)
        if spd:
            self._apply_symmetry()
        return True

    def predict(self, dt: float) -> None:
        """Propagate the state ``dt`` s (``dt >= 0``; 0 is a no-op) with the dynamics model."""
        dt = float(dt)
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and >= 0, got {dt}")
        if dt == 0.0:
            return
        Q = self._process_noise(dt)
        code, P_fixed = self._ops.predict(self._model, self._x, self._P, Q, dt, self.dynamics,
                                          self._q_ref, self._xb, self._Pb)  # fmt: skip
        if P_fixed is not None:
            self._P = P_fixed
            self.n_repairs += 1
        self._commit(code)
        self._limit_covariance()

    def predict_measurement(self) -> MeasurementPrediction:
        """Unscented prediction of the box: ``z_hat (5,)``, ``S (5, 5)`` (with R), ``P_xz (12, 5)``.

        Cached until the next predict or update.
        """
        if self._pred is not None:
            return self._pred
        pred, P_fixed = self._ops.measure(self._model, self._x, self._P, self._R)
        if P_fixed is not None:
            self._P = P_fixed
            self.n_repairs += 1
        self._add_shape_noise(pred.z_hat, pred.S)
        self._pred = pred
        return pred

    def gate(self, z: FloatArray) -> GateResult:
        """Test box ``z (5,)`` against the prediction without updating (see :class:`GateStatus`)."""
        z = np.asarray(z, dtype=np.float64).reshape(5)
        pred = self.predict_measurement()
        thr = self._threshold
        gc = self.config.gate
        code, d2, r, edge = self._ops.gate(self._model, z, pred, thr, gc.edge_z, gc.edge_margin_px)
        if code == GateCode.DIVERGED:
            return GateResult(GateStatus.FILTER_DIVERGED, False, math.inf, thr, pred.z_hat,
                              pred.S, r, edge, gc.edge_z)  # fmt: skip
        if code == GateCode.INVALID:
            return GateResult(GateStatus.REJECTED_INVALID, False, math.inf, thr, pred.z_hat,
                              pred.S, np.full(5, np.nan), edge, gc.edge_z)  # fmt: skip
        return GateResult(_GATE_STATUS[code], False, d2, thr, pred.z_hat, pred.S, r, edge,
                          gc.edge_z)  # fmt: skip

    def update(self, z: FloatArray, *, force: bool = False) -> GateResult:
        """Gate box ``z (5,)`` and update with it when accepted (or near the edge with
        ``UKFConfig.gate.update_near_edge``, or with ``force=True`` unless the box is invalid).

        Before the update :meth:`_fade` may scale an over-confident covariance up (and the box is
        gated again); a box beyond the robust threshold updates with an inflated ``S``; a
        prediction much less certain than the box is updated progressively
        (:class:`~raptor.filter.config.ProgressiveUpdate`).

        A box near the edge whose measured box is cut by the image border updates with the
        sides in view only (``gate.partial_near_edge``, :meth:`_update_cut`).

        A rejected box leaves the state untouched. Returns the gate result with ``updated`` set.
        """
        g = self.gate(z)
        if self._maybe_cut(z, g):
            res = self._update_cut(np.asarray(z, dtype=np.float64).reshape(5), g, force)
            if res is not None:
                return res
        if self._fade(g):
            g = self.gate(z)
        st = g.status
        use = st is GateStatus.ACCEPTED or (
            st is GateStatus.NEAR_EDGE and self.config.gate.update_near_edge
        )
        if force and st in (GateStatus.REJECTED_OUTLIER, GateStatus.NEAR_EDGE):
            use = True
        if not use:
            return g
        pred = self._pred
        assert pred is not None
        n_steps = self._progressive_steps(pred.S)
        thr_r = self.config.gate.robust_threshold
        inflate = 1.0
        if thr_r is not None and math.isfinite(g.d2) and g.d2 > thr_r:
            inflate = g.d2 / thr_r
        if inflate > 1.0 and n_steps == 1:
            # Huber-type weight thr / d2 on the innovation: the update uses S * d2 / thr (the
            # gain and the covariance reduction shrink together, so P stays consistent)
            robust = MeasurementPrediction(z_hat=pred.z_hat, S=pred.S * inflate, P_xz=pred.P_xz)
            self._apply_update(g.residual, robust)
        elif n_steps == 1:
            self._apply_update(g.residual, pred)
        else:
            self._update_progressive(z, pred, inflate, n_steps)
        object.__setattr__(g, "updated", True)
        return g

    # ------------------------------------------------------------------ boxes cut by the border

    def _maybe_cut(self, z: FloatArray, g: GateResult) -> bool:
        """Whether box ``z`` may be cut by the image border: ``gate.partial_near_edge``, the
        box is near the edge (``NEAR_EDGE``, or an outlier whose predicted box is near the
        edge) and a side of the measured box reaches the border
        (:func:`raptor.filter.edge.cut_sides` without the prediction's contact points)."""
        gc = self.config.gate
        if not gc.partial_near_edge:
            return False
        st = g.status
        near = st is GateStatus.NEAR_EDGE or (
            st is GateStatus.REJECTED_OUTLIER and bool(np.nanmin(g.edge_z) < gc.edge_z)
        )
        if not near:
            return False
        cam = self.camera
        return bool(edge.cut_sides(z, self._R_base, cam.width, cam.height, gc.edge_z,
                                   gc.edge_margin_px).any())  # fmt: skip

    def _update_cut(self, z: FloatArray, g: GateResult, force: bool) -> GateResult | None:
        """Partial update with the sides of box ``z (5,)`` that the border does not cut
        (:mod:`raptor.filter.edge`): each kept side is the support value of the projected
        class points in the side's outward direction at the measured angle (an unscented
        function of the sigma points), noise ``J R J^T``; the cut sides and the angle are not
        used. Gated with chi-square of ``k`` dof (``gate.probability``); robust weight and
        progressive steps as the whole box's update. Fewer than ``gate.partial_min_sides``
        sides: no update (status ``NEAR_EDGE``, ``sides`` set: set aside, not an outlier).
        None when no side is cut after all (the whole box's rules apply). Adaptive fading
        does not see these boxes."""
        gc, cam = self.config.gate, self.camera
        dirs = edge.side_directions(z)
        E, contacts, L = self._sigma_sides(dirs)
        cut = edge.cut_sides(z, self._R_base, cam.width, cam.height, gc.edge_z,
                             gc.edge_margin_px, contacts)  # fmt: skip
        if not cut.any():
            return None
        keep = np.flatnonzero(~cut)
        if keep.size < gc.partial_min_sides:
            return dataclasses.replace(g, status=GateStatus.NEAR_EDGE, updated=False,
                                       sides=~cut)  # fmt: skip
        k, m = int(keep.size), self._model
        R_s = np.ascontiguousarray(edge.support_noise(z, self._R_base)[np.ix_(keep, keep)])
        dirs = np.ascontiguousarray(dirs[keep])
        s_meas = edge.side_supports(z)[keep]
        pred = edge.support_moments(E[:, keep], L, m.gamma, m.wm, m.wc, R_s)
        d2 = mahalanobis2(s_meas - pred.s_hat, pred.S)
        thr = chi2_threshold(gc.probability, k)
        if not (d2 <= thr or (force and math.isfinite(d2))):
            return dataclasses.replace(g, status=GateStatus.REJECTED_OUTLIER, updated=False,
                                       d2=d2, threshold=thr, sides=~cut)  # fmt: skip
        inflate = 1.0
        rp = gc.robust_probability
        if rp is not None and d2 > chi2_threshold(rp, k):
            inflate = d2 / chi2_threshold(rp, k)
        n_steps = self.config.progressive.steps(float(np.max(np.diag(pred.S) / np.diag(R_s))))
        R_step = (R_s + (inflate - 1.0) * pred.S) * n_steps
        for _ in range(n_steps):
            if n_steps > 1 or inflate > 1.0:
                E, _, L = self._sigma_sides(dirs)
                pred = edge.support_moments(E, L, m.gamma, m.wm, m.wc, R_step)
            code = self._ops.update_sides(m, self._x, self._P, s_meas - pred.s_hat, pred,
                                          self._q_ref, self._xb, self._Pb)  # fmt: skip
            if code == StepCode.INPUT_NOT_SPD:
                break
            self._commit(code)
        self._pred = None
        return dataclasses.replace(g, status=GateStatus.NEAR_EDGE_PARTIAL, updated=True, d2=d2,
                                   threshold=thr, sides=~cut)  # fmt: skip

    def _sigma_sides(self, dirs: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`NumpyOps.measure_sides` on the current state (a repaired P is kept)."""
        E, contacts, L, P_fixed = self._ops.measure_sides(self._model, self._x, self._P, dirs)
        if P_fixed is not None:
            self._P = P_fixed
            self.n_repairs += 1
        return E, contacts, L

    # ------------------------------------------------------------------ internals

    def _update_progressive(
        self, z: FloatArray, pred: MeasurementPrediction, inflate: float, n_steps: int
    ) -> None:
        """Update with box ``z (5,)`` in ``n_steps`` steps with noise ``n R`` each (exact for a
        linear model), the sigma points re-drawn after each step, so a large prior is not
        collapsed by one statistical linearisation over a wide spread. The robust weight
        ``inflate`` enters as the noise ``R + (inflate - 1) S`` (the whole update then uses
        ``S * inflate``)."""
        zb = np.asarray(z, dtype=np.float64).reshape(5)
        R_saved = self._R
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

    def _fade(self, g: GateResult) -> bool:
        """Adaptive fading (:class:`~raptor.filter.config.FadingConfig`): record ``g.d2``; when
        the median of the last ``window`` exceeds the chi-square ``quantile`` while the filter
        believes it has converged, scale ``P`` by the ratio of that median to the chi-square
        median (at most ``max_factor``) and clear the window. Returns True when ``P`` was
        scaled."""
        fc = self.config.fading
        n = fc.window
        if n <= 0 or not math.isfinite(g.d2) or g.status is GateStatus.REJECTED_INVALID:
            return False
        buf = self._recent_d2
        buf.append(float(g.d2))
        if len(buf) > n:
            del buf[0]
        if len(buf) < n:
            return False
        med = float(np.median(buf))
        if med <= fc.threshold:
            return False
        # only a filter that believes it has converged (the state's part of S within
        # state_ratio x R in every component) is over-confident; large d2 while the state is
        # still uncertain are the linearisation's business (progressive update)
        rd = np.diag(self._R)
        if float(np.max((np.diag(g.S) - rd) / rd)) > fc.state_ratio:
            return False
        factor = min(med / _CHI2_MEDIAN_5, fc.max_factor)
        self._P = np.ascontiguousarray(self._P * factor)
        self._pred = None
        buf.clear()
        self.n_fadings += 1
        return True

    def _progressive_steps(self, S: FloatArray) -> int:
        """Number of progressive update steps for the innovation covariance ``S (5, 5)``."""
        if self.config.progressive.max_steps <= 1:
            return 1
        return self.config.progressive.steps(self._ops.variance_ratio(S, self._R))

    def _apply_update(self, r: FloatArray, pred: MeasurementPrediction) -> None:
        code = self._ops.update(self._model, self._x, self._P, r, pred, self._q_ref, self._xb,
                                self._Pb)  # fmt: skip
        if code != StepCode.INPUT_NOT_SPD:  # S not SPD: no update
            self._commit(code)

    def _commit(self, code: StepCode) -> None:
        """Swap in the state a step wrote into the spare buffers and finish it (``code``):
        repair and pin a covariance that is not SPD, or re-anchor the symmetry reference."""
        self._xb, self._Pb, self._x, self._P = self._x, self._P, self._xb, self._Pb
        self._pred = None
        if code == StepCode.OUTPUT_NOT_SPD:
            self._P = manifold.nearest_spd(self._P)
            self.n_repairs += 1
            self._apply_symmetry()
        elif code == StepCode.REANCHOR:
            self._q_ref = self._x[6:10].copy()

    def _apply_symmetry(self) -> None:
        if self._model.sym_axis is None:
            return
        self._x, self._P, ok = self._ops.pin_symmetry(self._model, self._x, self._P, self._q_ref)
        if not ok:  # the axis turned far from the reference: re-anchor the representative
            self._q_ref = self._x[6:10].copy()

    def _cap_distance(self) -> float:
        """The distance ``|p|`` (m) the relative covariance caps scale with: the
        camera-to-object distance, which (unlike the depth ``z``) does not fall toward zero
        while the camera looks away from the object."""
        x = self._x
        return math.sqrt(float(x[0]) ** 2 + float(x[1]) ** 2 + float(x[2]) ** 2)

    def _limit_covariance(self) -> None:
        """Scale the position / velocity / rotation / rate rows and columns down to the caps
        (:class:`~raptor.filter.config.CovarianceCaps`)."""
        P = self._P
        dist = self._cap_distance()
        caps = self.config.caps.variances(dist)
        if not self._ops.caps_exceeded(self._model, P, dist, caps):
            return
        scale = np.ones(12)
        for b in range(4):
            e = float(np.linalg.eigvalsh(P[3 * b : 3 * b + 3, 3 * b : 3 * b + 3]).max())
            if e > caps[b]:
                scale[3 * b : 3 * b + 3] = math.sqrt(caps[b] / e)
        self._P = P * np.outer(scale, scale)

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
