"""The back-end runner: one on-manifold UKF per object, driven by angled boxes (no images).

:func:`track_boxes` runs :class:`BoxBackend` over every frame of a sequence. The per-frame logic is
in :meth:`BoxBackend.step`, so the image loop (front-end) can feed the same back-end frame by frame.

Object life cycle (per ``object_id``)
    * **Start.** With init.csv (``BackendConfig.use_init`` True, or None and the sequence has one),
      an object that has an init row starts at that row's frame from the given pose
      (:meth:`PoseUKF.from_pose`), and a box in that same frame then updates it. Boxes of that
      object before its init frame are ignored (the evaluation protocol starts there). An object
      without an init row starts at its first box, from that box alone (:meth:`PoseUKF.from_box`);
      that box is not applied a second time.
    * **Every frame** after its start the filter is predicted to the frame's timestamp (dt from
      frames.csv, so variable frame rates are handled) and, if the frame has a box of the object,
      the box is gated and, if accepted, applied. Status ``tracking`` = an accepted box this frame;
      ``predicted`` = no box, or a box the gate rejected (the gate outcome is still recorded).
    * **Lost.** When no box has been accepted for more than ``lost_after_s`` seconds, the estimate
      is dropped: rows get status ``lost`` and an empty pose, and the object keeps one row per
      frame. The next box of a lost object re-initialises it from that box (re-acquisition,
      outcome ``reinitialised``). A box that arrives after the deadline is therefore never gated
      against the stale prediction: a filter that has coasted for seconds restarts from the
      evidence in front of it.
    * **Ego motion (optional).** With camera poses ``T_world_cam`` (``BackendConfig.ego_poses``, a
      TUM file such as the simulator's camera_poses.txt, or ``BoxBackend(ego=...)``), every
      filter is re-expressed in the new camera frame after each prediction
      (:meth:`PoseUKF.transform_frame` with ``inv(T_world_cam(t)) T_world_cam(t_prev)``), so it
      tracks the object's motion in the world: a static object is exactly the class's
      ``static`` model and a drone's own motion is separated from the camera's. Without camera
      poses the filter only sees the motion relative to the camera: a class whose dynamics is
      ``static`` (static in the world) is then tracked with ``constant_velocity``, and the
      camera's own motion (``camera_accel_std``, ``camera_ang_accel_std``) is added to every
      class's process noise. The output is ``T_cam_obj`` either way.
    * **Divergence.** When the gate rejects ``max_consecutive_rejections`` boxes in a row (or
      reports ``filter_diverged``), the filter is re-initialised from the current box (the row is
      ``tracking``; the gate log keeps the gate's status for that box).

Outputs: a :class:`TrackingResult` with the poses as a :class:`raptor.io.PoseTable` (status and
standard-deviation columns), the 12-D covariances aligned with those rows, a :class:`GateLog` of
every box's outcome, step timing and a :class:`TrackingSummary`. ``on_frame`` receives each
:class:`FrameRecord` as soon as the frame is done (e.g.
:meth:`raptor.pipeline.PoseWriter.write_frame` for an incremental poses.csv).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.filter import (
    DynamicsModel,
    GateResult,
    GateStatus,
    PoseUKF,
    UKFConfig,
    available_dynamics,
    get_dynamics,
)
from raptor.filter.init import pose_init_covariance
from raptor.filter.manifold import boxminus
from raptor.geometry import matrix_from_quat, quat_normalize
from raptor.io import BoxTable, FrameTable, PoseTable, Sequence, TumTrajectory, read_tum
from raptor.objects import ObjectClass

#: Status values of poses.csv rows.
STATUS_TRACKING = "tracking"
STATUS_PREDICTED = "predicted"
STATUS_LOST = "lost"

#: Gate-log outcomes that are not filter gate statuses.
OUTCOME_INITIALISED = "initialised"  # the object's first box started its filter
OUTCOME_REINITIALISED = "reinitialised"  # a box re-acquired a lost object
OUTCOME_IGNORED = "ignored"  # a box before the object's init.csv frame
OUTCOME_SOFTENED = "softened"  # after a run of rejections: accepted by the softened filter


@dataclass(frozen=True)
class BackendConfig:
    """Settings of the boxes-only back-end.

    Attributes:
        ukf: the filter's settings (sigma points, gate probability, edge test).
        lost_after_s: an object with no accepted box for longer than this (seconds) is reported
            ``lost`` and its next box re-initialises it. ``inf`` never drops an object.
        use_init: start objects from init.csv rows: True (required; error if the sequence has no
            init.csv), False (ignore init.csv, start every object from its first box), None
            (auto: use init.csv when the sequence has one).
        reacquire: re-initialise a lost object from its next box (otherwise it stays lost).
        max_consecutive_rejections: when the gate rejects this many boxes of an object in a row,
            the filter (not the boxes) is taken to be wrong and is re-initialised from the last
            of them (a run of genuine outliers that long is very unlikely: at a 2 % outlier rate
            five in a row has probability 3e-9). 0 disables the rule.
        dynamics: a dynamics-registry name used for every object instead of its class's own
            ``dynamics`` (None: the class's).
        record_covariance: keep the (12, 12) covariance of every row in the result (for NEES).
        ego_poses: camera poses ``T_world_cam`` (TUM file) of the sequence: the filter then
            tracks each object's motion in the world (see the module docstring). None: the
            camera's motion is unknown (``track_boxes`` never picks camera_poses.txt up by
            itself; pass it here, or ``raptor track --ego``).
        camera_accel_std: without ego poses, the camera's own motion as a white-noise
            acceleration density (m/s^2/sqrt(Hz)), added in quadrature to each class's
            ``accel_std`` (the apparent motion of an object is its own plus the camera's).
        camera_ang_accel_std: the same for the angular acceleration (rad/s^2/sqrt(Hz)).
        upright_std: std-dev (rad) of the upright prior applied once per frame to every class
            with an ``up`` axis (:meth:`PoseUKF.update_upright`): the world's up is
            ``world_up`` turned into the camera frame by the ego pose; without ego poses the
            prior is applied only with ``level_camera`` (up = camera ``-y``); ``inf`` disables
            it. The issue allows both trackers the
            upright prior; the single-frame baseline uses 0.25.
        world_up: (3,) the world frame's up direction (ego poses only; z up by default).
        level_camera: without ego poses, take the camera as level (world up = camera ``-y``)
            for the upright prior (a hovering drone's camera; not a camera looking down at a
            table).
        camera_vel_std, camera_angvel_std: without ego poses, the typical speed (m/s) and
            angular rate (rad/s) of the camera, added in quadrature to the class's initial
            velocity and angular-rate std-devs (a track starts with zero apparent velocity, but
            a moving camera gives a static object an apparent velocity).
        mirror_window_s: for classes whose dynamics couples the lean to the motion
            (``quadrotor``) and whose up is known (ego poses or ``level_camera``): a twin filter
            with the lean mirrored in the line of sight (:meth:`PoseUKF.reflected_tilt`; under
            orthographic projection the two outlines are the same, so one box cannot tell a
            lean toward the camera from one away from it) is run on the same boxes for
            ``mirror_window_s`` seconds (closed on the first frame with a box after that: a
            window does not end while the object coasts); the filter is replaced by the twin
            when the twin explains the window's boxes better by more than ``mirror_margin``
            (log-likelihood); then a new twin is started. While a twin runs, the reported
            covariance is the two-hypothesis mixture's (see :func:`reported_state`).
            0 disables the test.
        mirror_margin: the log-likelihood margin (natural log) for the switch.
        soften_before_reinit: when ``max_consecutive_rejections`` boxes in a row fail the gate,
            first add the class's initial uncertainty back to the filter and try the box again
            (outcome ``softened``): a filter that became over-confident in a slightly wrong
            pose keeps what it knows (a tabletop object's yaw, which one box does not give);
            only when the box fails that gate too is the filter re-initialised from it.
        mirror_min_separation: a twin is started only when it is at least this far (rad) from
            the filter's lean (twice the lean along the line of sight): near zero lean the two
            coincide and comparing them says nothing, so the test waits until the lean grows.
        mirror_twin_vel_std: std-dev (m/s) added to the twin's velocity along the line of sight
            when it starts. The filter's velocity is what its own lean implied (with
            ``quadrotor`` dynamics a lean is an acceleration), so a twin that kept it would be
            judged with a velocity fitted to the other hypothesis; with this added it re-fits
            the velocity to its own lean within the window. 1 m/s, the quadrotor's
            ``init_vel_std``; 0 keeps the velocity as it is.
        init_min_pos_std, init_min_rot_std: floors (m, rad) on the uncertainty that init.csv's
            optional ``std_*`` columns state for an initial pose. A source may state an exact
            pose (the 6-PACK protocol's ground-truth rotation: std 0), but the filter's box model
            (a class's points) only approximates the object, so it never starts more certain than
            1 mm / 0.01 rad (0.57 deg), about what one box resolves of a tabletop object at
            arm's length. Without std columns the class's ``init_pos_std`` / ``init_rot_std``
            apply.
    """

    ukf: UKFConfig = field(default_factory=UKFConfig)
    lost_after_s: float = 1.0
    use_init: bool | None = None
    reacquire: bool = True
    max_consecutive_rejections: int = 5
    dynamics: str | None = None
    record_covariance: bool = True
    ego_poses: Path | None = None
    camera_accel_std: float = 0.5
    camera_ang_accel_std: float = 0.5
    camera_vel_std: float = 0.3
    upright_std: float = 0.3
    world_up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    level_camera: bool = False
    camera_angvel_std: float = 0.7
    mirror_window_s: float = 0.5
    mirror_margin: float = 3.0
    mirror_min_separation: float = 0.1
    mirror_twin_vel_std: float = 1.0
    soften_before_reinit: bool = True
    init_min_pos_std: float = 0.001
    init_min_rot_std: float = 0.01

    def __post_init__(self) -> None:
        if not self.lost_after_s > 0:
            raise InputError(f"lost_after_s must be positive, not {self.lost_after_s}")
        for name in (
            "camera_accel_std", "camera_ang_accel_std", "camera_vel_std", "camera_angvel_std",
            "init_min_pos_std", "init_min_rot_std", "mirror_twin_vel_std",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"{name} must be a finite number >= 0, not {v}")


@dataclass(frozen=True)
class Measurement:
    """One angled box of one object in one frame.

    Attributes:
        object_id: the object's id.
        class_name: its class (a key of the sequence's classes).
        box: (5,) ``[cx, cy, w, h, angle]`` in pixels / radians, any equivalent representation.
        score: the front-end's confidence in [0, 1].
    """

    object_id: int
    class_name: str
    box: np.ndarray
    score: float = 1.0


@dataclass(frozen=True)
class ObjectEstimate:
    """The back-end's output for one object in one frame (one poses.csv row).

    Attributes:
        frame, timestamp, object_id, class_name: the row's keys.
        status: ``tracking`` (a box updated or started the filter this frame) | ``predicted`` |
            ``lost``.
        position: (3,) ``p_cam_obj`` in metres (NaN when lost).
        quat_xyzw: (4,) ``q_cam_obj`` (NaN when lost).
        position_std: (3,) per-axis standard deviation of the position, camera frame (NaN if lost).
        rotation_std: (3,) per-axis standard deviation of the rotation-vector error, radians.
        covariance: (12, 12) error-state covariance ``[dp, dv, dtheta, dw]`` or None when lost or
            not recorded.
        outcome: what happened to this frame's box of the object (a :class:`GateStatus` value,
            ``initialised``, ``reinitialised``, ``ignored``), None when there was no box.
        d2: the box's squared Mahalanobis distance when it was gated, else NaN.
    """

    frame: int
    timestamp: float
    object_id: int
    class_name: str
    status: str
    position: np.ndarray
    quat_xyzw: np.ndarray
    position_std: np.ndarray
    rotation_std: np.ndarray
    covariance: np.ndarray | None
    outcome: str | None
    d2: float


@dataclass(frozen=True)
class FrameRecord:
    """All object estimates of one frame, in increasing object_id order.

    Attributes:
        frame, timestamp: the frame.
        estimates: one :class:`ObjectEstimate` per started object.
        step_time_s: wall time of the whole frame's back-end work.
    """

    frame: int
    timestamp: float
    estimates: tuple[ObjectEstimate, ...]
    step_time_s: float


@dataclass(frozen=True)
class GateLog:
    """The outcome of every box the back-end received (one entry per box).

    Attributes:
        frame: (k,) int64.
        object_id: (k,) int64.
        outcome: (k,) str: a :class:`GateStatus` value, ``initialised``, ``reinitialised`` or
            ``ignored``.
        d2: (k,) squared Mahalanobis distance of gated boxes (NaN otherwise).
        updated: (k,) bool: the box updated a running filter (``accepted``, and ``near_edge``
            when ``UKFConfig.update_near_edge``); False for boxes that started a filter.
    """

    frame: np.ndarray
    object_id: np.ndarray
    outcome: np.ndarray
    d2: np.ndarray
    updated: np.ndarray

    def counts(self) -> dict[str, int]:
        """Outcome -> number of boxes, sorted by outcome."""
        names, counts = np.unique(self.outcome.astype(str), return_counts=True)
        return {str(n): int(c) for n, c in zip(names, counts, strict=True)}

    def per_frame(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        """Outcome -> (len(frames),) int64 count of that outcome in each of ``frames``."""
        frames = np.asarray(frames, dtype=np.int64)
        pos = np.searchsorted(frames, self.frame) if len(frames) else np.zeros(0, np.int64)
        out: dict[str, np.ndarray] = {}
        for name in self.counts():
            sel = self.outcome == name
            out[name] = np.bincount(pos[sel], minlength=len(frames)).astype(np.int64)
        return out


@dataclass(frozen=True)
class TrackingTiming:
    """Wall-clock timing of the back-end.

    Attributes:
        steps: number of single-object filter steps (predict + gated update) timed.
        step_mean_s, step_median_s: time of one object's predict + update (NaN without steps).
        frame_mean_s, frame_median_s: time of one whole frame (all objects).
    """

    steps: int
    step_mean_s: float
    step_median_s: float
    frame_mean_s: float
    frame_median_s: float


@dataclass(frozen=True)
class TrackingSummary:
    """Counts over a whole run.

    Attributes:
        frames: frames processed.
        objects: distinct objects started.
        rows_tracking, rows_predicted, rows_lost: poses rows by status.
        boxes: boxes received; accepted: boxes that updated a running filter (gate status
            ``accepted``, or ``near_edge`` with ``UKFConfig.update_near_edge``); rejected: gated
            boxes that did not update it; initialised / reinitialised: boxes that started /
            re-started a filter; ignored: boxes before the object's init frame or of a lost
            object when ``reacquire`` is off.
    """

    frames: int
    objects: int
    rows_tracking: int
    rows_predicted: int
    rows_lost: int
    boxes: int
    accepted: int
    rejected: int
    initialised: int
    reinitialised: int
    ignored: int


@dataclass(frozen=True)
class TrackingResult:
    """Everything :func:`track_boxes` produced.

    Attributes:
        poses: one row per frame per started object, sorted by (frame, object_id), with status and
            per-axis standard deviations; lost rows have NaN poses.
        covariance: (m, 12, 12) error-state covariance aligned with ``poses`` rows (NaN where lost
            or when ``record_covariance`` is off).
        gate: the outcome of every box.
        timing: step timing.
        summary: counts.
    """

    poses: PoseTable
    covariance: np.ndarray
    gate: GateLog
    timing: TrackingTiming
    summary: TrackingSummary

    def summary_text(self) -> str:
        """A few human-readable lines describing the run."""
        s, t = self.summary, self.timing
        lines = [
            f"frames: {s.frames}   objects: {s.objects}",
            f"rows: {s.rows_tracking} tracking, {s.rows_predicted} predicted, {s.rows_lost} lost",
            f"boxes: {s.boxes} = {s.accepted} accepted + {s.rejected} rejected + "
            f"{s.initialised} initialised + {s.reinitialised} re-initialised + {s.ignored} ignored",
        ]
        counts = self.gate.counts()
        if counts:
            lines.append("box outcomes: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
        if t.steps:
            lines.append(
                f"step time (one object, predict+update): median {t.step_median_s * 1e6:.0f} us, "
                f"mean {t.step_mean_s * 1e6:.0f} us; frame mean {t.frame_mean_s * 1e3:.2f} ms"
            )
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------


@dataclass
class MirrorState:
    """The mirrored-lean hypothesis of one object (``BackendConfig.mirror_window_s``), shared by
    :class:`BoxBackend` and the image loop (internal, mutable).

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


@dataclass
class _Track:
    """Mutable per-object state of the runner (internal)."""

    object_id: int
    obj: ObjectClass
    ukf: PoseUKF | None
    t_filter: float  # timestamp the filter is at
    t_accepted: float  # timestamp of the last accepted box (or of the start)
    rejections: int = 0  # consecutive gated boxes that did not update the filter
    cam: tuple[np.ndarray, np.ndarray] | None = None  # (R_world_cam, p_world_cam) of the state
    mirror: MirrorState = field(default_factory=MirrorState)


def camera_pose_at(traj: TumTrajectory, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(R_world_cam (3, 3), p_world_cam (3,))`` of a TUM trajectory at time ``t`` (linear
    position, normalised-lerp rotation between the neighbouring poses; clamped at the ends)."""
    ts = np.asarray(traj.timestamp, dtype=np.float64)
    if len(ts) == 1 or t <= ts[0]:
        return matrix_from_quat(traj.quat_xyzw[0]), np.array(traj.position[0], dtype=float)
    if t >= ts[-1]:
        return matrix_from_quat(traj.quat_xyzw[-1]), np.array(traj.position[-1], dtype=float)
    i = int(np.searchsorted(ts, t, side="right")) - 1
    a = (t - ts[i]) / (ts[i + 1] - ts[i])
    p = (1.0 - a) * traj.position[i] + a * traj.position[i + 1]
    q0 = np.asarray(traj.quat_xyzw[i], dtype=float)
    q1 = np.asarray(traj.quat_xyzw[i + 1], dtype=float)
    if float(q0 @ q1) < 0.0:
        q1 = -q1
    return matrix_from_quat(quat_normalize((1.0 - a) * q0 + a * q1)), np.asarray(p, dtype=float)


def load_ego_trajectory(path: str | Path) -> TumTrajectory:
    """Camera poses ``T_world_cam`` from a TUM file, validated (increasing timestamps)."""
    traj = read_tum(path)
    if len(traj) < 1:
        raise InputError("the camera-pose file has no poses", Path(path))
    if len(traj) > 1 and not np.all(np.diff(traj.timestamp) > 0):
        raise InputError("camera-pose timestamps must strictly increase", Path(path))
    return traj


def _nan(n: int) -> np.ndarray:
    return np.full(n, np.nan)


class BoxBackend:
    """Multi-object back-end: one :class:`PoseUKF` per object id, stepped frame by frame.

    Args:
        camera: the calibrated camera.
        classes: class name -> :class:`ObjectClass` (the sequence's objects.yaml).
        config: back-end settings.
        init: init.csv rows to start objects from (None: every object starts at its first box).
        ego: camera poses ``T_world_cam`` (None: ``config.ego_poses`` is loaded when set, else
            the camera motion is unknown).
    """

    def __init__(
        self,
        camera: Camera,
        classes: Mapping[str, ObjectClass],
        config: BackendConfig = BackendConfig(),
        init: PoseTable | None = None,
        ego: TumTrajectory | None = None,
    ) -> None:
        if ego is None and config.ego_poses is not None:
            ego = load_ego_trajectory(config.ego_poses)
        self.ego = ego
        self._filter_classes: dict[str, ObjectClass] = {}
        self.camera = camera
        self.classes = dict(classes)
        self.config = config
        if config.dynamics is not None and config.dynamics not in available_dynamics():
            raise InputError(
                f"unknown dynamics {config.dynamics!r}; "
                f"available: {', '.join(available_dynamics())}"
            )
        self._tracks: dict[int, _Track] = {}
        self._init_rows: dict[int, int] = {}  # object_id -> row index in init
        self._init = init
        if init is not None:
            for i, oid in enumerate(np.asarray(init.object_id, dtype=np.int64).tolist()):
                self._init_rows.setdefault(int(oid), i)
        self._last_frame: int | None = None
        # logs
        self._est: list[ObjectEstimate] = []
        self._gate_frame: list[int] = []
        self._gate_oid: list[int] = []
        self._gate_outcome: list[str] = []
        self._gate_d2: list[float] = []
        self._gate_updated: list[bool] = []
        self._step_times: list[float] = []
        self._frame_times: list[float] = []
        self._frames = 0

    # ---------------------------------------------------------------- filter construction
    def _class(self, name: str) -> ObjectClass:
        try:
            return self.classes[name]
        except KeyError:
            raise InputError(
                f"unknown class {name!r} (objects.yaml has {sorted(self.classes)})"
            ) from None

    def _dynamics_model(self) -> DynamicsModel | None:
        return None if self.config.dynamics is None else get_dynamics(self.config.dynamics)

    def filter_class(self, obj: ObjectClass) -> ObjectClass:
        """The class as the filter sees it: unchanged with ego poses; without them a ``static``
        class moves with ``constant_velocity`` (relative to a moving camera) and the camera's
        motion noise is added to the process noise (see :class:`BackendConfig`)."""
        if self.ego is not None:
            return obj
        out = self._filter_classes.get(obj.name)
        if out is None:
            cfg = self.config
            noise = dataclasses.replace(
                obj.noise,
                accel_std=math.hypot(obj.noise.accel_std, cfg.camera_accel_std),
                ang_accel_std=math.hypot(obj.noise.ang_accel_std, cfg.camera_ang_accel_std),
                init_vel_std=math.hypot(obj.noise.init_vel_std, cfg.camera_vel_std),
                init_angvel_std=math.hypot(obj.noise.init_angvel_std, cfg.camera_angvel_std),
            )
            dyn = "constant_velocity" if obj.dynamics == "static" else obj.dynamics
            out = dataclasses.replace(obj, noise=noise, dynamics=dyn)
            self._filter_classes[obj.name] = out
        return out

    def filter_from_box(self, obj: ObjectClass, box: np.ndarray) -> PoseUKF:
        """A filter of class ``obj`` started from one box ``(5,)`` (:meth:`PoseUKF.from_box`,
        with this back-end's filter settings, dynamics override and :meth:`filter_class`)."""
        return PoseUKF.from_box(
            self.filter_class(obj), self.camera, box, config=self.config.ukf,
            dynamics=self._dynamics_model(),
        )

    def _from_pose(
        self, obj: ObjectClass, p: np.ndarray, q: np.ndarray,
        pos_std: np.ndarray | None = None, rot_std: np.ndarray | None = None,
    ) -> PoseUKF:
        return PoseUKF.from_pose(
            self.filter_class(obj), self.camera, p, q, config=self.config.ukf,
            pos_std=pos_std, rot_std=rot_std, dynamics=self._dynamics_model(),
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

    def filter_from_init(self, obj: ObjectClass, init: PoseTable, row: int) -> PoseUKF:
        """A filter for ``obj`` started from init.csv's ``row``: its pose, with the uncertainty
        the row states (:meth:`init_pose_std`) or else the class's."""
        pos_std, rot_std = self.init_pose_std(init, row)
        return self._from_pose(
            obj, np.asarray(init.position[row], dtype=np.float64),
            np.asarray(init.quat_xyzw[row], dtype=np.float64), pos_std, rot_std,
        )

    def camera_pose(self, timestamp: float) -> tuple[np.ndarray, np.ndarray] | None:
        """``(R_world_cam (3, 3), p_world_cam (3,))`` at ``timestamp`` from the ego poses
        (interpolated, :func:`camera_pose_at`), or None without ego poses."""
        return None if self.ego is None else camera_pose_at(self.ego, timestamp)

    def _upright(self, tr: _Track, cam_now: tuple[np.ndarray, np.ndarray] | None) -> None:
        """Apply the upright prior of :class:`BackendConfig` to ``tr``'s filter."""
        if tr.ukf is not None:
            self.apply_upright(tr.ukf, tr.obj, cam_now)

    def apply_upright(
        self, ukf: PoseUKF, obj: ObjectClass, cam_now: tuple[np.ndarray, np.ndarray] | None
    ) -> None:
        """The upright prior (:meth:`PoseUKF.update_upright`, ``BackendConfig.upright_std``) on
        ``ukf`` of class ``obj`` whose state is in the camera frame ``cam_now``: the world's up
        from the ego pose, camera ``-y`` with ``level_camera``; nothing for a class without an
        ``up`` axis, without a known up, or with ``upright_std = inf``."""
        std = self.config.upright_std
        if obj.up_axis is None or not math.isfinite(std):
            return
        if cam_now is None:
            if not self.config.level_camera:
                return
            g = np.array([0.0, -1.0, 0.0])
        else:
            g = cam_now[0].T @ np.asarray(self.config.world_up, dtype=np.float64)
        ukf.update_upright(g, std)

    def _up_cam(self, cam: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray | None:
        """The world's up (3,) in the camera frame ``cam`` (ego), camera ``-y`` for a level
        camera without ego poses, else None."""
        if cam is not None:
            return cam[0].T @ np.asarray(self.config.world_up, dtype=np.float64)
        if self.ego is None and self.config.level_camera:
            return np.array([0.0, -1.0, 0.0])
        return None

    def set_up_direction(
        self, ukf: PoseUKF, obj: ObjectClass, cam: tuple[np.ndarray, np.ndarray] | None
    ) -> None:
        """Tell a dynamics model that uses the world's up (``up_cam``, e.g. ``quadrotor``) where
        it is in the filter's frame ``cam`` (before the prediction)."""
        dyn = ukf.dynamics
        if not hasattr(dyn, "up_cam"):
            return
        up = self._up_cam(cam) if obj.up_axis is not None else None
        if obj.up_axis is not None:
            dyn.up_axis_obj = tuple(float(c) for c in obj.up_axis)  # type: ignore[attr-defined]
        dyn.up_cam = up

    def soften(self, ukf: PoseUKF, obj: ObjectClass, box: np.ndarray) -> PoseUKF | None:
        """After a run of rejected boxes: the filter with its initial uncertainty added back
        (``pose_init_covariance``), updated with ``box``, when the box passes that filter's gate;
        None when it does not (then the caller re-initialises from the box)."""
        if not self.config.soften_before_reinit:
            return None
        soft = ukf.inflated(pose_init_covariance(obj))
        res = soft.update(box)
        return soft if res.status == GateStatus.ACCEPTED and res.updated else None

    def mirror_enabled(
        self, ukf: PoseUKF | None, obj: ObjectClass, cam: tuple[np.ndarray, np.ndarray] | None
    ) -> bool:
        """Whether the twin-lean test runs for ``ukf`` of class ``obj`` in camera frame ``cam``:
        ``mirror_window_s > 0``, a class with an up axis whose dynamics uses the world's up
        (``quadrotor``), and a known up (ego poses or ``level_camera``)."""
        return (
            self.config.mirror_window_s > 0.0
            and ukf is not None
            and obj.up_axis is not None
            and hasattr(ukf.dynamics, "up_cam")
            and self._up_cam(cam) is not None
        )

    def mirror_step(
        self,
        state: MirrorState,
        ukf: PoseUKF,
        obj: ObjectClass,
        timestamp: float,
        dt: float,
        cam_prev: tuple[np.ndarray, np.ndarray] | None,
        cam_now: tuple[np.ndarray, np.ndarray] | None,
        box: np.ndarray | None,
        res: GateResult | None,
    ) -> PoseUKF:
        """One frame of the twin-lean test, after ``ukf`` was predicted by ``dt`` to
        ``timestamp``, moved from ``cam_prev`` to ``cam_now`` and updated with ``box`` (gate
        result ``res``; both None without a box): the twin takes the same steps, the two
        likelihoods are compared, and at the end of the window (on a frame with a box: the
        window is held open while the object coasts) the twin replaces the filter
        when it explains the boxes better by ``mirror_margin``; then a new twin starts when it
        is distinct. The twin takes the box as the filter did: forced when the filter's update
        was (a ``near_edge`` box that updated). Returns the object's filter (``ukf`` or the twin
        that won)."""
        twin = state.twin
        if twin is not None:
            if dt > 0:
                self.set_up_direction(twin, obj, cam_prev)
                twin.predict(dt)
            if cam_prev is not None and cam_now is not None:
                (R_old, p_old), (R_now, p_now) = cam_prev, cam_now
                twin.transform_frame(R_now.T @ R_old, R_now.T @ (p_old - p_now))
            self.apply_upright(twin, obj, cam_now)
            if box is not None and res is not None:
                force = bool(res.updated and res.status == GateStatus.NEAR_EDGE)
                res_twin = twin.update(box, force=force)
                state.llr += _log_likelihood(res) - _log_likelihood(res_twin)
        # the window closes on a frame with a box: while the object coasts (no boxes) the two
        # hypotheses' predictions drift apart (their leans push opposite ways), the mixture
        # covariance keeps that spread, and the first box after the gap tells them apart
        if (
            twin is not None
            and box is not None
            and timestamp - state.t_twin >= self.config.mirror_window_s
        ):
            if state.llr < -self.config.mirror_margin:
                ukf = twin
                state.flips += 1
            state.twin = twin = None
        if twin is None:
            # the mirror image of the lean in the line of sight (the outline of the object
            # under orthographic projection is the same); only a distinct twin is worth running:
            # near a lean of zero along the line of sight the two hypotheses coincide, and the
            # branch is decided when the lean grows again
            los = ukf.position / max(float(np.linalg.norm(ukf.position)), 1e-9)
            up_axis = obj.up_axis
            assert up_axis is not None
            u = matrix_from_quat(ukf.quaternion) @ np.asarray(up_axis, dtype=np.float64)
            separation = 2.0 * math.asin(min(1.0, abs(float(u @ los))))
            if separation >= self.config.mirror_min_separation:
                twin = ukf.reflected_tilt(los)
                sv = self.config.mirror_twin_vel_std
                if sv > 0.0:
                    add = np.zeros((12, 12))
                    add[3:6, 3:6] = sv * sv * np.outer(los, los)
                    twin = twin.inflated(add)
                state.twin = twin
                state.llr = 0.0
                state.t_twin = timestamp
        return ukf

    @staticmethod
    def _to_frame(
        tr: _Track, cam_now: tuple[np.ndarray, np.ndarray] | None
    ) -> None:
        """Re-express ``tr``'s filter in the camera frame ``cam_now`` (ego motion)."""
        if cam_now is None or tr.ukf is None:
            return
        if tr.cam is not None:
            R_old, p_old = tr.cam
            R_now, p_now = cam_now
            tr.ukf.transform_frame(R_now.T @ R_old, R_now.T @ (p_old - p_now))
        tr.cam = cam_now

    # ---------------------------------------------------------------- stepping
    def _log_gate(
        self, frame: int, oid: int, outcome: str, d2: float, updated: bool = False
    ) -> None:
        self._gate_updated.append(updated)
        self._gate_frame.append(frame)
        self._gate_oid.append(oid)
        self._gate_outcome.append(outcome)
        self._gate_d2.append(d2)

    def _start_from_init(self, frame: int, timestamp: float) -> None:
        """Start the objects whose init.csv frame is ``frame`` (or earlier, if skipped)."""
        if self._init is None:
            return
        for oid, i in self._init_rows.items():
            if oid in self._tracks or int(self._init.frame[i]) > frame:
                continue
            obj = self._class(str(self._init.class_name[i]))
            ukf = self.filter_from_init(obj, self._init, i)
            self._tracks[oid] = _Track(
                oid, obj, ukf, timestamp, timestamp, cam=self.camera_pose(timestamp)
            )

    def step(
        self, frame: int, timestamp: float, measurements: Iterable[Measurement] = ()
    ) -> FrameRecord:
        """Process one frame: start objects, predict every filter to ``timestamp``, apply boxes.

        Frames must come in increasing order. ``measurements`` holds at most one box per object.
        """
        if self._last_frame is not None and frame <= self._last_frame:
            raise ValueError(f"frames must increase: {frame} after {self._last_frame}")
        self._last_frame = frame
        t_frame = time.perf_counter()
        self._start_from_init(frame, timestamp)
        cam_now = self.camera_pose(timestamp)
        by_oid: dict[int, Measurement] = {}
        for m in measurements:
            if m.object_id in by_oid:
                raise InputError(f"two boxes for object {m.object_id} in frame {frame}")
            by_oid[m.object_id] = m
        lost_after = self.config.lost_after_s
        box_started: set[int] = set()
        for oid in sorted(set(by_oid) - set(self._tracks)):
            m = by_oid.pop(oid)
            if oid in self._init_rows:  # before its init frame
                self._log_gate(frame, oid, OUTCOME_IGNORED, np.nan)
                continue
            obj = self._class(m.class_name)
            t0 = time.perf_counter()
            ukf = self.filter_from_box(obj, np.asarray(m.box, float))
            self._step_times.append(time.perf_counter() - t0)
            self._tracks[oid] = _Track(oid, obj, ukf, timestamp, timestamp, cam=cam_now)
            self._log_gate(frame, oid, OUTCOME_INITIALISED, np.nan)
            box_started.add(oid)
        estimates: list[ObjectEstimate] = []
        for oid in sorted(self._tracks):
            tr = self._tracks[oid]
            meas = by_oid.get(oid)
            outcome: str | None = None
            d2 = np.nan
            updated = False
            status = STATUS_PREDICTED
            t0 = time.perf_counter()
            if tr.ukf is not None and timestamp - tr.t_accepted > lost_after:
                tr.ukf = None  # coasted too long: drop the estimate
                tr.mirror.reset()
            if oid in box_started:
                status = STATUS_TRACKING  # its filter was started from this frame's box
                outcome = OUTCOME_INITIALISED  # (logged above)
            elif tr.ukf is None:
                if meas is not None and self.config.reacquire:
                    tr.ukf = self.filter_from_box(tr.obj, np.asarray(meas.box, float))
                    tr.t_filter = tr.t_accepted = timestamp
                    tr.cam = cam_now
                    outcome, status = OUTCOME_REINITIALISED, STATUS_TRACKING
                    self._step_times.append(time.perf_counter() - t0)
                else:
                    status = STATUS_LOST
                    if meas is not None:
                        outcome = OUTCOME_IGNORED
            else:
                dt = timestamp - tr.t_filter
                cam_prev = tr.cam
                res: GateResult | None = None
                if dt > 0:
                    self.set_up_direction(tr.ukf, tr.obj, cam_prev)
                    tr.ukf.predict(dt)
                    tr.t_filter = timestamp
                self._to_frame(tr, cam_now)
                self._upright(tr, cam_now)
                ukf_before = tr.ukf
                if meas is not None:
                    res = tr.ukf.update(np.asarray(meas.box, float))
                    outcome = res.status.value
                    d2 = float(res.d2)
                    tr.rejections = 0 if res.updated else tr.rejections + 1
                    n_max = self.config.max_consecutive_rejections
                    if res.updated:
                        updated = True
                        status = STATUS_TRACKING
                        tr.t_accepted = timestamp
                    elif self.config.reacquire and (
                        res.status == GateStatus.FILTER_DIVERGED
                        or (n_max > 0 and tr.rejections >= n_max)
                    ):
                        tr.rejections = 0
                        box = np.asarray(meas.box, float)
                        soft = (
                            self.soften(tr.ukf, tr.obj, box)
                            if res.status != GateStatus.FILTER_DIVERGED else None
                        )
                        if soft is not None:  # the estimate was over-confident, not lost
                            tr.ukf, outcome, updated = soft, OUTCOME_SOFTENED, True
                        else:
                            tr.ukf = self.filter_from_box(tr.obj, box)
                            tr.cam = cam_now
                        tr.t_filter = tr.t_accepted = timestamp
                        status = STATUS_TRACKING
                if tr.ukf is not ukf_before:  # re-initialised
                    tr.mirror.reset()
                elif self.mirror_enabled(tr.ukf, tr.obj, cam_now):
                    tr.ukf = self.mirror_step(
                        tr.mirror, tr.ukf, tr.obj, timestamp, dt, cam_prev, cam_now,
                        None if meas is None else np.asarray(meas.box, float), res,
                    )
                if tr.ukf is not None and not (
                    np.all(np.isfinite(tr.ukf.position))
                    and float(tr.ukf.position[2]) > tr.obj.bounding_radius
                ):
                    # numerically broken, or predicted to within its own size of the camera
                    # plane (or behind it), where it cannot be seen: report lost, re-acquire
                    tr.ukf = None
                    tr.mirror.reset()
                    status = STATUS_LOST
                self._step_times.append(time.perf_counter() - t0)
            if outcome is not None and oid not in box_started:
                self._log_gate(frame, oid, outcome, d2, updated)
            estimates.append(self._estimate(frame, timestamp, tr, status, outcome, d2))
        self._frames += 1
        record = FrameRecord(frame, timestamp, tuple(estimates), time.perf_counter() - t_frame)
        self._frame_times.append(record.step_time_s)
        self._est.extend(estimates)
        return record

    def _estimate(
        self, frame: int, timestamp: float, tr: _Track, status: str, outcome: str | None, d2: float
    ) -> ObjectEstimate:
        if tr.ukf is None:
            return ObjectEstimate(
                frame, timestamp, tr.object_id, tr.obj.name, STATUS_LOST, _nan(3), _nan(4),
                _nan(3), _nan(3), None, outcome, d2,
            )
        x, P = reported_state(tr.ukf, tr.mirror)
        d = np.sqrt(np.diag(P))
        pos_std, rot_std = d[0:3], d[6:9]
        cov = P if self.config.record_covariance else None
        return ObjectEstimate(
            frame, timestamp, tr.object_id, tr.obj.name, status, x[0:3].copy(), x[6:10].copy(),
            np.asarray(pos_std, dtype=float).copy(), np.asarray(rot_std, dtype=float).copy(),
            cov, outcome, d2,
        )

    # ---------------------------------------------------------------- results
    def result(self) -> TrackingResult:
        """The run so far as a :class:`TrackingResult`."""
        est = self._est
        m = len(est)
        poses = PoseTable(
            frame=np.array([e.frame for e in est], dtype=np.int64),
            timestamp=np.array([e.timestamp for e in est], dtype=np.float64),
            object_id=np.array([e.object_id for e in est], dtype=np.int64),
            class_name=np.array([e.class_name for e in est], dtype=str),
            position=np.array([e.position for e in est], dtype=np.float64).reshape(m, 3),
            quat_xyzw=np.array([e.quat_xyzw for e in est], dtype=np.float64).reshape(m, 4),
            status=np.array([e.status for e in est], dtype=str),
            position_std=np.array([e.position_std for e in est], dtype=np.float64).reshape(m, 3),
            rotation_std=np.array([e.rotation_std for e in est], dtype=np.float64).reshape(m, 3),
        )
        cov = np.full((m, 12, 12), np.nan)
        for i, e in enumerate(est):
            if e.covariance is not None:
                cov[i] = e.covariance
        gate = GateLog(
            frame=np.array(self._gate_frame, dtype=np.int64),
            object_id=np.array(self._gate_oid, dtype=np.int64),
            outcome=np.array(self._gate_outcome, dtype=str),
            d2=np.array(self._gate_d2, dtype=np.float64),
            updated=np.array(self._gate_updated, dtype=bool),
        )
        st = np.array(self._step_times) if self._step_times else np.full(1, np.nan)
        ft = np.array(self._frame_times) if self._frame_times else np.full(1, np.nan)
        timing = TrackingTiming(
            steps=len(self._step_times),
            step_mean_s=float(np.mean(st)),
            step_median_s=float(np.median(st)),
            frame_mean_s=float(np.mean(ft)),
            frame_median_s=float(np.median(ft)),
        )
        counts = gate.counts()
        special = (OUTCOME_INITIALISED, OUTCOME_REINITIALISED, OUTCOME_IGNORED)
        gated = ~np.isin(gate.outcome, np.array(special))
        status = poses.status if poses.status is not None else np.zeros(0, str)
        summary = TrackingSummary(
            frames=self._frames,
            objects=len(self._tracks),
            rows_tracking=int(np.sum(status == STATUS_TRACKING)),
            rows_predicted=int(np.sum(status == STATUS_PREDICTED)),
            rows_lost=int(np.sum(status == STATUS_LOST)),
            boxes=len(self._gate_outcome),
            accepted=int(np.sum(gate.updated)),
            rejected=int(np.sum(gated & ~gate.updated)),
            initialised=counts.get(OUTCOME_INITIALISED, 0),
            reinitialised=counts.get(OUTCOME_REINITIALISED, 0),
            ignored=counts.get(OUTCOME_IGNORED, 0),
        )
        return TrackingResult(poses, cov, gate, timing, summary)


# --------------------------------------------------------------------------------------------


def reported_state(ukf: PoseUKF, mirror: MirrorState | None) -> tuple[np.ndarray, np.ndarray]:
    """The reported state ``x (13,)`` (the filter's) and covariance ``P (12, 12)`` of ``ukf``.

    While a mirrored-lean twin runs (``BackendConfig.mirror_window_s``), the two hypotheses form
    a mixture: the twin has probability ``p = 1 / (1 + exp(llr))`` from the likelihood ratio of
    the boxes since it started, and the reported covariance is the mixture's second moment
    about the filter's mean, ``(1 - p) P + p (P_twin + d d^T)`` with ``d = x_twin [-] x``: the
    uncertainty a box cannot resolve (a lean toward the camera or away from it) is reported
    instead of hidden. The mean stays the filter's (a blend of the two leans would be neither).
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


def _log_likelihood(res: GateResult) -> float:
    """Gaussian log-likelihood (up to a constant) of a gated box, with ``d2`` capped at the gate
    threshold (an outlier costs the same to every hypothesis)."""
    d2 = min(float(res.d2), float(res.threshold)) if math.isfinite(res.d2) else res.threshold
    sign, logdet = np.linalg.slogdet(res.S) if np.all(np.isfinite(res.S)) else (0.0, 0.0)
    return -0.5 * (d2 + (float(logdet) if sign > 0 else 0.0))


def group_boxes(boxes: BoxTable | None) -> dict[int, list[Measurement]]:
    """Frame -> the frame's measurements (in file order)."""
    out: dict[int, list[Measurement]] = {}
    if boxes is None:
        return out
    frames = np.asarray(boxes.frame, dtype=np.int64)
    for i in range(len(frames)):
        out.setdefault(int(frames[i]), []).append(
            Measurement(
                object_id=int(boxes.object_id[i]),
                class_name=str(boxes.class_name[i]),
                box=np.asarray(boxes.box[i], dtype=float),
                score=float(boxes.score[i]),
            )
        )
    return out


def _resolve_init(sequence: Sequence, config: BackendConfig) -> PoseTable | None:
    if config.use_init is False:
        return None
    if config.use_init and sequence.init is None:
        raise InputError("init.csv is required (use_init=True) but missing", sequence.root)
    return sequence.init


def make_backend(sequence: Sequence, config: BackendConfig = BackendConfig()) -> BoxBackend:
    """A :class:`BoxBackend` for ``sequence`` (its camera, classes and, per config, init.csv)."""
    return BoxBackend(sequence.camera, sequence.classes, config, _resolve_init(sequence, config))


def sequence_ego_poses(sequence: Sequence) -> Path | None:
    """``SEQ/camera_poses.txt`` when the sequence has one (for ``BackendConfig(ego_poses=...)``)."""
    p = Path(sequence.root) / "camera_poses.txt"
    return p if p.is_file() else None


def iter_frames(
    backend: BoxBackend, frames: FrameTable, boxes: BoxTable | None, *, path: object = None
) -> Iterator[FrameRecord]:
    """Step ``backend`` through every frame of ``frames`` with ``boxes``, yielding each record.

    Raises:
        InputError: a box refers to a frame that frames.csv does not have.
    """
    by_frame = group_boxes(boxes)
    frame_ids = np.asarray(frames.frame, dtype=np.int64)
    unknown = sorted(set(by_frame) - set(frame_ids.tolist()))
    if unknown:
        raise InputError(
            f"boxes refer to frame {unknown[0]}, which frames.csv does not list",
            path if isinstance(path, str) else None,
        )
    empty: SequenceABC[Measurement] = ()
    for f, t in zip(frame_ids.tolist(), np.asarray(frames.timestamp, float).tolist(), strict=True):
        yield backend.step(int(f), float(t), by_frame.get(int(f), empty))


def track_boxes(
    sequence: Sequence,
    boxes: BoxTable | None = None,
    config: BackendConfig = BackendConfig(),
    on_frame: Callable[[FrameRecord], None] | None = None,
) -> TrackingResult:
    """Track every object of ``sequence`` from angled boxes (no images).

    Args:
        sequence: a loaded sequence (camera, classes, frames; init.csv used per ``config``).
        boxes: the measurements; None means ``sequence.boxes`` (boxes.csv).
        config: back-end settings.
        on_frame: called with each frame's :class:`FrameRecord` as soon as it is done.

    Returns:
        The :class:`TrackingResult` (see the module docstring for the object life cycle).

    Raises:
        InputError: no boxes, an unknown class, a box for a frame not in frames.csv, or
            ``use_init=True`` without init.csv.
    """
    if boxes is None:
        boxes = sequence.boxes
    if boxes is None:
        raise InputError("the sequence has no boxes.csv and no boxes were given", sequence.root)
    backend = make_backend(sequence, config)
    for record in iter_frames(backend, sequence.frames, boxes, path=str(sequence.root)):
        if on_frame is not None:
            on_frame(record)
    return backend.result()
