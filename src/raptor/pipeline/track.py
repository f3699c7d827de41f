"""One tracked object: its filter and the filter's life cycle, shared by both runners.

:class:`ObjectTrack` owns one object's :class:`~raptor.filter.PoseUKF` and everything that
happens to it between two frames: start (from init.csv's pose or from one box), prediction with
the camera's motion, the gated update with a box, softening or re-initialising after a run of
rejected boxes, the mirrored-lean test and the estimate row. :class:`FilterSetup` holds what
every track of a run shares: the camera, the back-end settings and the ego poses.

:class:`~raptor.pipeline.backend.BoxBackend` (boxes only) and
:class:`~raptor.pipeline.loop.ImageLoop` (images) both drive their objects through these
methods; they only decide *when* each step runs.

The mirrored lean (``BackendConfig.mirror``)
    Under orthographic projection an object leaning toward the camera and one leaning away
    from it have the same outline, so one box cannot tell them apart. For classes whose
    dynamics couples the lean to the motion (``quadrotor``) and whose up is known, a twin
    filter with the lean mirrored in the line of sight (:meth:`PoseUKF.reflected_tilt`) takes
    the same steps for ``window_s`` seconds (the window closes on a frame with a box); the
    filter is replaced by the twin when the twin explains the window's boxes better by more
    than ``margin`` (log-likelihood). While a twin runs, the reported covariance is the
    two-hypothesis mixture's (:func:`reported_state`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.filter import (
    DynamicsModel,
    GateResult,
    GateStatus,
    PoseUKF,
    available_dynamics,
    edge_z_scores,
    get_dynamics,
)
from raptor.filter.init import pose_init_covariance
from raptor.filter.manifold import boxminus
from raptor.geometry import matrix_from_quat
from raptor.io import PoseTable, TumTrajectory
from raptor.objects import CameraAttitude, ObjectClass
from raptor.pipeline.config import BackendConfig
from raptor.pipeline.ego import CameraPose, cam_now_from_cam_prev, camera_pose_at


class Status(StrEnum):
    """Status of a poses.csv row."""

    TRACKING = "tracking"  #: a box updated or started the filter this frame
    PREDICTED = "predicted"  #: no box this frame, or the box did not update the filter
    LOST = "lost"  #: no estimate (never started, dropped, or not re-acquired yet)


class Outcome(StrEnum):
    """What happened to a box: a gate status, or a step of the track's life cycle."""

    ACCEPTED = GateStatus.ACCEPTED.value
    REJECTED_OUTLIER = GateStatus.REJECTED_OUTLIER.value
    NEAR_EDGE = GateStatus.NEAR_EDGE.value
    NEAR_EDGE_PARTIAL = GateStatus.NEAR_EDGE_PARTIAL.value  #: updated with the sides in view
    REJECTED_INVALID = GateStatus.REJECTED_INVALID.value
    FILTER_DIVERGED = GateStatus.FILTER_DIVERGED.value
    INITIALISED = "initialised"  #: the object's first box started its filter
    REINITIALISED = "reinitialised"  #: the box re-started the filter (re-acquired, or reset)
    IGNORED = "ignored"  #: a box before the object's init.csv frame, or of a lost object
    SOFTENED = "softened"  #: after a run of rejections: accepted by the softened filter

    @classmethod
    def of(cls, gate: GateResult) -> Outcome:
        """The outcome of a gated box."""
        return cls(gate.status.value)


#: Outcomes of boxes that were not gated against a running filter.
LIFECYCLE_OUTCOMES = (Outcome.INITIALISED, Outcome.REINITIALISED, Outcome.IGNORED)


@dataclass(frozen=True)
class ObjectEstimate:
    """The output for one object in one frame (one poses.csv row).

    Attributes:
        frame, timestamp, object_id, class_name: the row's keys.
        status: see :class:`Status`.
        position: (3,) ``p_cam_obj`` in metres (NaN when lost).
        quat_xyzw: (4,) ``q_cam_obj`` (NaN when lost).
        position_std: (3,) per-axis standard deviation of the position, camera frame (NaN if lost).
        rotation_std: (3,) per-axis standard deviation of the rotation-vector error, radians.
        covariance: (12, 12) error-state covariance ``[dp, dv, dtheta, dw]``, or None when lost or
            not recorded.
        outcome: what happened to this frame's box of the object (an :class:`Outcome`), None
            when there was no box.
        d2: the box's squared Mahalanobis distance when it was gated, else NaN.
    """

    frame: int
    timestamp: float
    object_id: int
    class_name: str
    status: Status
    position: np.ndarray
    quat_xyzw: np.ndarray
    position_std: np.ndarray
    rotation_std: np.ndarray
    covariance: np.ndarray | None
    outcome: Outcome | None
    d2: float


@dataclass
class MirrorState:
    """The mirrored-lean hypothesis of one object (mutable).

    Attributes:
        twin: the filter with the lean mirrored in the line of sight, or None when none runs.
        llr: log-likelihood of the object's filter minus the twin's, over the boxes since
            ``t_twin``.
        t_twin: timestamp the twin started.
        flips: how often the twin won and replaced the filter.
    """

    twin: PoseUKF | None = None
    llr: float = 0.0
    t_twin: float = 0.0
    flips: int = 0

    def reset(self) -> None:
        """Drop the running twin (the filter was re-initialised or lost)."""
        self.twin = None
        self.llr = 0.0


def reported_state(ukf: PoseUKF, mirror: MirrorState | None) -> tuple[np.ndarray, np.ndarray]:
    """The reported state ``x (13,)`` (the filter's) and covariance ``P (12, 12)`` of ``ukf``.

    While a mirrored-lean twin runs, the two hypotheses form a mixture: the twin has
    probability ``p = 1 / (1 + exp(llr))`` from the likelihood ratio of the boxes since it
    started, and the reported covariance is the mixture's second moment about the filter's
    mean, ``(1 - p) P + p (P_twin + d d^T)`` with ``d = x_twin [-] x``: the uncertainty a box
    cannot resolve (a lean toward the camera or away from it) is reported instead of hidden.
    The mean stays the filter's (a blend of the two leans would be neither).
    """
    x = np.array(ukf.state, dtype=float)
    P = np.array(ukf.covariance, dtype=float)
    twin = None if mirror is None else mirror.twin
    if twin is None or mirror is None:
        return x, P
    p = 1.0 / (1.0 + math.exp(min(mirror.llr, 700.0)))
    if p < 1e-9:
        return x, P
    d = boxminus(twin.state, x)
    mix: np.ndarray = (1.0 - p) * P + p * (np.array(twin.covariance, dtype=float)
                                             + np.outer(d, d))
    return x, 0.5 * (mix + mix.T)


def user_frame_state(obj: ObjectClass, x: np.ndarray,
                     P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The state ``x (13,)`` and covariance ``P (12, 12)`` about the centre -> about the origin of
    the class's user frame: ``p_user = p - R c`` (:meth:`ObjectClass.from_centre`) and, to first
    order in the rotation error ``q = exp(dtheta) q_x``, ``dp_user = dp + [R c]x dtheta``:
    ``P_user = J P J^T`` with ``J`` the identity but ``J[0:3, 6:9] = [R c]x``. Velocities stay
    the centre's."""
    x = x.copy()
    rc = matrix_from_quat(x[6:10]) @ np.asarray(obj.centre, dtype=np.float64)
    x[0:3] = x[0:3] - rc
    J = np.eye(12)
    J[0:3, 6:9] = [[0.0, -rc[2], rc[1]], [rc[2], 0.0, -rc[0]], [-rc[1], rc[0], 0.0]]
    out: np.ndarray = J @ P @ J.T
    return x, 0.5 * (out + out.T)


def log_likelihood(res: GateResult) -> float:
    """Gaussian log-likelihood (up to a constant) of a gated box, with ``d2`` capped at the gate
    threshold (an outlier costs the same to every hypothesis)."""
    d2 = min(float(res.d2), float(res.threshold)) if math.isfinite(res.d2) else res.threshold
    sign, logdet = np.linalg.slogdet(res.S) if np.all(np.isfinite(res.S)) else (0.0, 0.0)
    return -0.5 * (d2 + (float(logdet) if sign > 0 else 0.0))


def measured_box_in_view(
    box: np.ndarray, meas_std: np.ndarray, camera: Camera, z_threshold: float,
    margin_px: float = 0.0,
) -> bool:
    """Whether the *measured* angled box ``box (5,)`` is fully in view: the paper's edge
    z-tests (:func:`raptor.filter.edge_z_scores`) on the measured box with the measurement
    noise ``R = diag(meas_std (5,) ** 2)`` instead of the prediction's ``S``; every z-score must
    reach ``z_threshold``.

    The z-test on the predicted box asks whether the object is fully in view *before* it is
    measured; with a wide ``S`` (after coasting, right after a start) the predicted box reaches
    the border with the object in the middle of the image. Once a box is measured the question
    is whether *that* box is cut by the border: a cut box touches the border and fails this
    test, a complete box well inside passes.
    """
    R = np.diag(np.asarray(meas_std, dtype=np.float64).reshape(5) ** 2)
    z = edge_z_scores(np.asarray(box, dtype=np.float64).reshape(5), R, camera.width,
                      camera.height, margin_px)
    return bool(np.all(np.isfinite(z)) and float(z.min()) >= z_threshold)


class FilterSetup:
    """What every track of one run shares: the camera, the back-end settings, the ego poses.

    Builds filters (:meth:`from_box`, :meth:`from_init`) with the class as the filter sees it
    (:meth:`filter_class`), and knows the world's up in a camera frame.

    Args:
        camera: the calibrated camera.
        config: the back-end settings.
        ego: camera poses ``T_world_cam``, or None when the camera's motion is unknown.
        truncation_test: a ``near_edge`` box that did not update the filter is re-tested on the
            measured box (:func:`measured_box_in_view`) and updates it when fully in view (the
            image loop, whose boxes may be cut by the border).
    """

    def __init__(self, camera: Camera, config: BackendConfig, ego: TumTrajectory | None,
                 *, truncation_test: bool = False) -> None:
        if config.dynamics is not None and config.dynamics not in available_dynamics():
            raise InputError(
                f"unknown dynamics {config.dynamics!r}; "
                f"available: {', '.join(available_dynamics())}"
            )
        self.camera = camera
        self.config = config
        self.ego = ego
        self.truncation_test = truncation_test
        self._filter_classes: dict[str, ObjectClass] = {}

    def _dynamics_model(self) -> DynamicsModel | None:
        return None if self.config.dynamics is None else get_dynamics(self.config.dynamics)

    def filter_class(self, obj: ObjectClass) -> ObjectClass:
        """The class as the filter sees it: unchanged with ego poses; without them a ``static``
        class moves with ``constant_velocity`` (relative to a moving camera) and the camera's
        motion noise (``BackendConfig.camera_noise``) is added to the process noise."""
        if self.ego is not None:
            return obj
        out = self._filter_classes.get(obj.name)
        if out is None:
            cn = self.config.camera_noise
            noise = dataclasses.replace(
                obj.noise,
                accel_std=math.hypot(obj.noise.accel_std, cn.accel_std),
                ang_accel_std=math.hypot(obj.noise.ang_accel_std, cn.ang_accel_std),
                init_vel_std=math.hypot(obj.noise.init_vel_std, cn.vel_std),
                init_angvel_std=math.hypot(obj.noise.init_angvel_std, cn.angvel_std),
            )
            dyn = "constant_velocity" if obj.dynamics == "static" else obj.dynamics
            out = dataclasses.replace(obj, noise=noise, dynamics=dyn)
            self._filter_classes[obj.name] = out
        return out

    def from_box(self, obj: ObjectClass, box: np.ndarray) -> PoseUKF:
        """A filter of class ``obj`` started from one box ``(5,)`` (:meth:`PoseUKF.from_box`)."""
        return PoseUKF.from_box(
            self.filter_class(obj), self.camera, box, config=self.config.ukf,
            dynamics=self._dynamics_model(),
        )

    def init_pose_std(
        self, init: PoseTable, row: int
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The ``(pos_std (3,), rot_std (3,))`` that init.csv states for ``row`` (floored at
        ``init_min_pos_std`` / ``init_min_rot_std``), or ``(None, None)`` when it has no std
        columns (the class's initial std-devs then apply)."""
        if init.position_std is None or init.rotation_std is None:
            return None, None
        cfg = self.config
        return (
            np.maximum(np.asarray(init.position_std[row], dtype=np.float64), cfg.init_min_pos_std),
            np.maximum(np.asarray(init.rotation_std[row], dtype=np.float64), cfg.init_min_rot_std),
        )

    def from_init(self, obj: ObjectClass, init: PoseTable, row: int) -> PoseUKF:
        """A filter for ``obj`` started from init.csv's ``row``: its pose, with the uncertainty
        the row states (:meth:`init_pose_std`) or else the class's. The row's pose is in the
        class's user frame; the filter's is about the centre (:meth:`ObjectClass.to_centre`)."""
        pos_std, rot_std = self.init_pose_std(init, row)
        position = np.asarray(init.position[row], dtype=np.float64)
        quat = np.asarray(init.quat_xyzw[row], dtype=np.float64)
        if not obj.is_centred:
            position = obj.to_centre(position, quat)
        return PoseUKF.from_pose(
            self.filter_class(obj), self.camera, position, quat, config=self.config.ukf,
            pos_std=pos_std, rot_std=rot_std, dynamics=self._dynamics_model(),
        )

    def camera_pose(self, timestamp: float) -> CameraPose | None:
        """The camera pose at ``timestamp`` from the ego poses (interpolated,
        :func:`~raptor.pipeline.ego.camera_pose_at`), or None without ego poses."""
        return None if self.ego is None else camera_pose_at(self.ego, timestamp)

    def camera_attitude(self, obj: ObjectClass) -> CameraAttitude:
        """What is assumed about the camera's attitude without ego poses: the config's
        ``upright.camera``, else the class's
        (:attr:`~raptor.objects.ObjectClass.assumed_camera_attitude`)."""
        cfg = self.config.upright.camera
        return obj.assumed_camera_attitude if cfg is None else cfg

    def up_cam(self, cam: CameraPose | None, obj: ObjectClass) -> np.ndarray | None:
        """The world's up (3,) in the camera frame ``cam`` (ego), camera ``-y`` for a level
        camera without ego poses, else None."""
        if cam is not None:
            return cam[0].T @ np.asarray(self.config.upright.world_up, dtype=np.float64)
        if self.ego is None and self.camera_attitude(obj) == CameraAttitude.LEVEL:
            return np.array([0.0, -1.0, 0.0])
        return None

    def set_up_direction(self, ukf: PoseUKF, obj: ObjectClass, cam: CameraPose | None) -> None:
        """Tell a dynamics model that uses the world's up (``up_cam``, e.g. ``quadrotor``) where
        it is in the filter's frame ``cam`` (before the prediction)."""
        dyn = ukf.dynamics
        if not hasattr(dyn, "up_cam"):
            return
        up = self.up_cam(cam, obj) if obj.up_axis is not None else None
        if obj.up_axis is not None:
            dyn.up_axis_obj = tuple(float(c) for c in obj.up_axis)  # type: ignore[attr-defined]
        dyn.up_cam = up

    def apply_upright(self, ukf: PoseUKF, obj: ObjectClass, cam_now: CameraPose | None) -> None:
        """The upright prior (:meth:`PoseUKF.update_upright`, ``BackendConfig.upright.std``) on
        ``ukf`` of class ``obj`` whose state is in the camera frame ``cam_now``: the world's up
        from the ego pose; without ego poses per :meth:`camera_attitude`: camera ``-y`` for a
        level camera, the camera's y-z plane (:meth:`PoseUKF.update_upright_plane`) for one
        without roll (``upright.no_roll_std``). Nothing for a class without an ``up`` axis, a
        ``free`` camera, or an infinite std."""
        cfg = self.config.upright
        if obj.up_axis is None:
            return
        g = self.up_cam(cam_now, obj)
        if g is not None and math.isfinite(cfg.std):
            ukf.update_upright(g, cfg.std)
        elif g is None and self.ego is None and math.isfinite(cfg.no_roll_std) \
                and self.camera_attitude(obj) == CameraAttitude.NO_ROLL:
            ukf.update_upright_plane(np.array([1.0, 0.0, 0.0]), cfg.no_roll_std)

    def mirror_enabled(self, ukf: PoseUKF | None, obj: ObjectClass,
                       cam: CameraPose | None) -> bool:
        """Whether the mirrored-lean test runs for ``ukf`` of class ``obj`` in camera frame
        ``cam``: ``mirror.window_s > 0``, a class with an up axis whose dynamics uses the world's
        up (``quadrotor``), and a known up (ego poses or a ``level`` camera)."""
        return (
            self.config.mirror.window_s > 0.0
            and ukf is not None
            and obj.up_axis is not None
            and hasattr(ukf.dynamics, "up_cam")
            and self.up_cam(cam, obj) is not None
        )

    def soften(self, ukf: PoseUKF, obj: ObjectClass, box: np.ndarray) -> PoseUKF | None:
        """After a run of rejected boxes: the filter with its initial uncertainty added back
        (``pose_init_covariance``), updated with ``box``, when the box passes that filter's gate;
        None when it does not, or when ``soften_before_reinit`` is off."""
        if not self.config.soften_before_reinit:
            return None
        soft = ukf.inflated(pose_init_covariance(obj))
        res = soft.update(box)
        return soft if res.status == GateStatus.ACCEPTED and res.updated else None


@dataclass
class _StepLog:
    """What a track's filter went through this frame, for the mirrored-lean test."""

    dt: float = 0.0  # the prediction's time step
    cam_prev: CameraPose | None = None  # the camera frame before the prediction
    ukf: PoseUKF | None = None  # the filter that was predicted
    box: np.ndarray | None = None  # the box it was given
    gate: GateResult | None = None  # and its gate result


@dataclass
class ObjectTrack:
    """One object's filter and its life cycle (mutable).

    Attributes:
        object_id, obj: the object and its class.
        setup: the run's shared :class:`FilterSetup`.
        ukf: the filter, or None while the object is lost.
        t_filter: timestamp the filter is at.
        t_accepted: timestamp of the last box that updated (or started) the filter.
        rejections: consecutive boxes that did not update the filter.
        cam: the camera pose the filter's state is expressed in (None without ego poses).
        mirror: the mirrored-lean hypothesis.
    """

    object_id: int
    obj: ObjectClass
    setup: FilterSetup
    ukf: PoseUKF | None
    t_filter: float
    t_accepted: float
    rejections: int = 0
    cam: CameraPose | None = None
    mirror: MirrorState = field(default_factory=MirrorState)
    _step: _StepLog = field(default_factory=_StepLog, repr=False)

    # ---------------------------------------------------------------- start
    @classmethod
    def from_box(cls, object_id: int, obj: ObjectClass, setup: FilterSetup, box: np.ndarray,
                 t: float, cam: CameraPose | None) -> ObjectTrack:
        """A track started from one box ``(5,)`` at time ``t`` in camera frame ``cam``."""
        return cls(object_id, obj, setup, setup.from_box(obj, box), t, t, cam=cam)

    @classmethod
    def from_init(cls, object_id: int, obj: ObjectClass, setup: FilterSetup, init: PoseTable,
                  row: int, t: float, cam: CameraPose | None) -> ObjectTrack:
        """A track started from init.csv's ``row`` at time ``t`` in camera frame ``cam``."""
        return cls(object_id, obj, setup, setup.from_init(obj, init, row), t, t, cam=cam)

    def restart_from_box(self, box: np.ndarray, t: float, cam: CameraPose | None) -> None:
        """Re-start the filter from one box (re-acquisition or reset); the twin is dropped."""
        self.ukf = self.setup.from_box(self.obj, box)
        self.t_filter = self.t_accepted = t
        self.cam = cam
        self.mirror.reset()

    def drop(self) -> None:
        """Drop the estimate: the object is lost until it is re-started."""
        self.ukf = None
        self.mirror.reset()

    # ---------------------------------------------------------------- one frame
    def predict(self, t: float, cam_now: CameraPose | None) -> None:
        """Predict the filter to ``t`` and re-express it in the camera frame ``cam_now``.

        The world's up for dynamics that use it (``quadrotor``), the prediction in the previous
        camera frame, :meth:`PoseUKF.transform_frame` with ``T_cam_now_cam_prev`` (ego poses),
        then the upright prior.
        """
        ukf = self.ukf
        assert ukf is not None
        cam_prev = self.cam
        dt = t - self.t_filter
        self._step = _StepLog(max(dt, 0.0), cam_prev, ukf)
        if dt > 0:
            self.setup.set_up_direction(ukf, self.obj, cam_prev)
            ukf.predict(dt)
            self.t_filter = t
        if cam_now is not None:
            if cam_prev is not None:
                ukf.transform_frame(*cam_now_from_cam_prev(cam_prev, cam_now))
            self.cam = cam_now
        self.setup.apply_upright(ukf, self.obj, cam_now)

    def update(self, box: np.ndarray) -> GateResult:
        """Gate ``box (5,)`` and update the filter with it when the gate accepts it.

        A box cut by the image border updates the filter with its sides in view (outcome
        ``near_edge_partial``, ``UKFConfig.gate.partial_near_edge``, in
        :meth:`PoseUKF.update`). With ``FilterSetup.truncation_test``, a ``near_edge`` box
        that did not update the filter updates it when the *measured* box is fully in view
        (:func:`measured_box_in_view`). An updated box resets the rejection count and confirms
        the track at the filter's time.
        """
        ukf = self.ukf
        assert ukf is not None
        g = ukf.update(box)
        if self.setup.truncation_test and g.status is GateStatus.NEAR_EDGE and not g.updated:
            gate = self.setup.config.ukf.gate
            if measured_box_in_view(box, np.asarray(ukf.obj.noise.meas_std, float),
                                    self.setup.camera, gate.edge_z, gate.edge_margin_px):
                g = ukf.update(box, force=True)
        self._step.box, self._step.gate = box, g
        return g

    def recover(self, box: np.ndarray, t: float, cam_now: CameraPose | None, *,
                soften: bool) -> Outcome:
        """After a run of rejected boxes (or a diverged filter): soften the filter and apply
        ``box`` (:meth:`FilterSetup.soften`, when ``soften``), or else re-start it from ``box``.
        Returns ``softened`` or ``reinitialised``; either way ``box`` updated the track."""
        assert self.ukf is not None
        soft = self.setup.soften(self.ukf, self.obj, box) if soften else None
        self.rejections = 0
        if soft is not None:  # the estimate was over-confident, not lost
            self.ukf = soft
            self.t_filter = self.t_accepted = t
            return Outcome.SOFTENED
        self.restart_from_box(box, t, cam_now)
        return Outcome.REINITIALISED

    def finish_step(self, t: float) -> None:
        """End of the frame: the mirrored-lean test on the filter predicted this frame
        (:meth:`mirror_step`); a filter re-started or dropped since then drops its twin."""
        step = self._step
        if (self.ukf is None or self.ukf is not step.ukf
                or not self.setup.mirror_enabled(self.ukf, self.obj, self.cam)):
            self.mirror.reset()
            return
        self.ukf = self.mirror_step(t, step.dt, step.cam_prev, step.box, step.gate)

    def mirror_step(self, t: float, dt: float, cam_prev: CameraPose | None,
                    box: np.ndarray | None, res: GateResult | None) -> PoseUKF:
        """One frame of the mirrored-lean test, after the filter was predicted by ``dt`` to
        ``t``, moved from ``cam_prev`` to ``self.cam`` and updated with ``box`` (gate result
        ``res``; both None without a box): the twin takes the same steps, the two likelihoods
        are compared, and at the end of the window (on a frame with a box) the twin replaces
        the filter when it explains the boxes better by ``mirror.margin``; then a new twin
        starts when it is distinct. Returns the object's filter (``ukf`` or the twin)."""
        ukf = self.ukf
        assert ukf is not None
        state, cfg = self.mirror, self.setup.config.mirror
        twin = state.twin
        if twin is not None:
            self._twin_step(twin, dt, cam_prev, box, res)
        if twin is not None and box is not None and t - state.t_twin >= cfg.window_s:
            if state.llr < -cfg.margin:
                ukf = twin
                state.flips += 1
            state.twin = twin = None
        if twin is None:
            self._start_twin(ukf, t)
        return ukf

    def _twin_step(self, twin: PoseUKF, dt: float, cam_prev: CameraPose | None,
                   box: np.ndarray | None, res: GateResult | None) -> None:
        """The twin takes the filter's steps of this frame; its box's likelihood is compared.
        The twin takes the box as the filter did: forced when the filter's update was (a
        ``near_edge`` box that updated)."""
        setup, cam_now = self.setup, self.cam
        if dt > 0:
            setup.set_up_direction(twin, self.obj, cam_prev)
            twin.predict(dt)
        if cam_prev is not None and cam_now is not None:
            twin.transform_frame(*cam_now_from_cam_prev(cam_prev, cam_now))
        setup.apply_upright(twin, self.obj, cam_now)
        if box is not None and res is not None:
            force = bool(res.updated and res.status in (GateStatus.NEAR_EDGE,
                                                        GateStatus.NEAR_EDGE_PARTIAL))
            res_twin = twin.update(box, force=force)
            self.mirror.llr += log_likelihood(res) - log_likelihood(res_twin)

    def _start_twin(self, ukf: PoseUKF, t: float) -> None:
        """Start the mirror image of ``ukf``'s lean in the line of sight, when it is at least
        ``mirror.min_separation`` from the lean (near a lean of zero the two coincide)."""
        cfg = self.setup.config.mirror
        los = ukf.position / max(float(np.linalg.norm(ukf.position)), 1e-9)
        up_axis = self.obj.up_axis
        assert up_axis is not None
        u = matrix_from_quat(ukf.quaternion) @ np.asarray(up_axis, dtype=np.float64)
        separation = 2.0 * math.asin(min(1.0, abs(float(u @ los))))
        if separation < cfg.min_separation:
            return
        twin = ukf.reflected_tilt(los)
        sv = cfg.twin_vel_std
        if sv > 0.0:
            add = np.zeros((12, 12))
            add[3:6, 3:6] = sv * sv * np.outer(los, los)
            twin = twin.inflated(add)
        self.mirror.twin = twin
        self.mirror.llr = 0.0
        self.mirror.t_twin = t

    def in_front_of_camera(self) -> bool:
        """Whether the estimate is finite and farther than the object's own size in front of
        the camera plane (closer, or behind it, the object cannot be seen)."""
        assert self.ukf is not None
        return bool(np.all(np.isfinite(self.ukf.position))
                    and float(self.ukf.position[2]) > self.obj.bounding_radius)

    # ---------------------------------------------------------------- output
    def estimate(self, frame: int, t: float, status: Status, outcome: Outcome | None,
                 d2: float = math.nan, *, with_covariance: bool = False) -> ObjectEstimate:
        """This frame's row: the reported state (:func:`reported_state`) and its per-axis
        standard deviations; status ``lost`` with NaN poses when the object is lost. The pose
        is in the class's user frame (:func:`user_frame_state`)."""
        if self.ukf is None:
            nan3, nan4 = np.full(3, np.nan), np.full(4, np.nan)
            return ObjectEstimate(frame, t, self.object_id, self.obj.name, Status.LOST, nan3,
                                  nan4, nan3.copy(), nan3.copy(), None, outcome, d2)
        x, P = reported_state(self.ukf, self.mirror)
        if not self.obj.is_centred:
            x, P = user_frame_state(self.obj, x, P)
        d = np.sqrt(np.diag(P))
        return ObjectEstimate(
            frame, t, self.object_id, self.obj.name, status, x[0:3].copy(), x[6:10].copy(),
            d[0:3].copy(), d[6:9].copy(), P if with_covariance else None, outcome, d2,
        )


def pose_table(estimates: list[ObjectEstimate]) -> PoseTable:
    """The rows ``estimates`` as a :class:`~raptor.io.PoseTable` (status and std columns)."""
    m = len(estimates)
    return PoseTable(
        frame=np.array([e.frame for e in estimates], dtype=np.int64),
        timestamp=np.array([e.timestamp for e in estimates], dtype=np.float64),
        object_id=np.array([e.object_id for e in estimates], dtype=np.int64),
        class_name=np.array([e.class_name for e in estimates], dtype=str),
        position=np.array([e.position for e in estimates], dtype=np.float64).reshape(m, 3),
        quat_xyzw=np.array([e.quat_xyzw for e in estimates], dtype=np.float64).reshape(m, 4),
        status=np.array([e.status for e in estimates], dtype=str),
        position_std=np.array([e.position_std for e in estimates],
                              dtype=np.float64).reshape(m, 3),
        rotation_std=np.array([e.rotation_std for e in estimates],
                              dtype=np.float64).reshape(m, 3),
    )


def class_of(classes: Mapping[str, ObjectClass], name: str) -> ObjectClass:
    """``classes[name]``, or an InputError naming the classes that objects.yaml has."""
    try:
        return classes[name]
    except KeyError:
        raise InputError(
            f"unknown class {name!r} (objects.yaml has {sorted(classes)})"
        ) from None
