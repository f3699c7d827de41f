"""The back-end runner: one on-manifold UKF per object, driven by angled boxes (no images).

:func:`track_boxes` runs :class:`BoxBackend` over every frame of a sequence;
:meth:`BoxBackend.step` is one frame. Each object is an
:class:`~raptor.pipeline.track.ObjectTrack`, which owns the filter's steps.

Object life cycle (per ``object_id``)
    * **Start.** With init.csv (``BackendConfig.use_init`` True, or None and the sequence has one),
      an object that has an init row starts at that row's frame from the given pose, and a box
      in that same frame then updates it. Boxes of that object before its init frame are
      ignored (the evaluation protocol starts there). An object without an init row starts at
      its first box, from that box alone; that box is not applied a second time.
    * **Every frame** after its start the filter is predicted to the frame's timestamp (dt from
      frames.csv, so variable frame rates are handled) and, if the frame has a box of the object,
      the box is gated and, if accepted, applied. Status ``tracking`` = an accepted box this frame;
      ``predicted`` = no box, or a box the gate rejected (the gate outcome is still recorded).
    * **Lost.** When no box has been accepted for more than ``lost_after_s`` seconds, the estimate
      is dropped: rows get status ``lost`` and an empty pose, and the object keeps one row per
      frame. The next box of a lost object re-initialises it from that box (outcome
      ``reinitialised``), so a filter that has coasted for seconds restarts from the evidence in
      front of it instead of gating it against a stale prediction. A filter predicted to within
      its own size of the camera plane (or behind it) is dropped too.
    * **Ego motion (optional).** With camera poses ``T_world_cam`` (``BackendConfig.ego_poses``
      or ``BoxBackend(ego=...)``), every filter is re-expressed in the new camera frame after
      each prediction, so it tracks the object's motion in the world: a static object is
      exactly the class's ``static`` model and a drone's own motion is separated from the
      camera's. Without camera poses the filter only sees the motion relative to the camera: a
      ``static`` class is then tracked with ``constant_velocity``, and the camera's own motion
      (``BackendConfig.camera_noise``) is added to every class's process noise. The output is
      ``T_cam_obj`` either way.
    * **Divergence.** When ``max_consecutive_rejections`` boxes in a row fail the gate (or the
      gate reports ``filter_diverged``), the filter is softened or re-initialised from the
      current box (the row is ``tracking``; the gate log keeps the gate's status for that box).

Outputs: a :class:`TrackingResult` with the poses as a :class:`raptor.io.PoseTable` (status and
standard-deviation columns), the 12-D covariances aligned with those rows, a :class:`GateLog` of
every box's outcome, step timing and a :class:`TrackingSummary`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass

import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.filter import GateStatus
from raptor.io import BoxTable, FrameTable, PoseTable, Sequence, TumTrajectory
from raptor.objects import ObjectClass
from raptor.pipeline.config import BackendConfig
from raptor.pipeline.ego import CameraPose, load_ego_trajectory
from raptor.pipeline.track import (
    LIFECYCLE_OUTCOMES,
    FilterSetup,
    ObjectEstimate,
    ObjectTrack,
    Outcome,
    Status,
    class_of,
    pose_table,
)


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
        outcome: (k,) str: an :class:`~raptor.pipeline.track.Outcome` value.
        d2: (k,) squared Mahalanobis distance of gated boxes (NaN otherwise).
        updated: (k,) bool: the box updated a running filter (``accepted``, and ``near_edge``
            when ``UKFConfig.gate.update_near_edge``); False for boxes that started a filter.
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
        boxes: boxes received.
        accepted: boxes that updated a running filter (gate status ``accepted``,
            ``near_edge_partial`` (the sides in view of a box cut by the border), or
            ``near_edge`` with ``UKFConfig.gate.update_near_edge``).
        rejected: gated boxes that did not update it.
        initialised, reinitialised: boxes that started / re-started a filter.
        ignored: boxes before the object's init frame, or of a lost object when ``reacquire``
            is off.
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
class _GateRecord:
    """The outcome of every box so far, column by column."""

    frame: list[int]
    object_id: list[int]
    outcome: list[str]
    d2: list[float]
    updated: list[bool]

    def add(self, frame: int, oid: int, outcome: Outcome, d2: float, updated: bool) -> None:
        self.frame.append(frame)
        self.object_id.append(oid)
        self.outcome.append(outcome)
        self.d2.append(d2)
        self.updated.append(updated)

    def log(self) -> GateLog:
        return GateLog(
            frame=np.array(self.frame, dtype=np.int64),
            object_id=np.array(self.object_id, dtype=np.int64),
            outcome=np.array(self.outcome, dtype=str),
            d2=np.array(self.d2, dtype=np.float64),
            updated=np.array(self.updated, dtype=bool),
        )


class BoxBackend:
    """Multi-object back-end: one :class:`~raptor.pipeline.track.ObjectTrack` per object id,
    stepped frame by frame.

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
        self.setup = FilterSetup(camera, config, ego)
        self.camera = camera
        self.classes = dict(classes)
        self.config = config
        self.ego = ego
        self._tracks: dict[int, ObjectTrack] = {}
        self._init = init
        self._init_rows: dict[int, int] = {}  # object_id -> row index in init
        if init is not None:
            for i, oid in enumerate(np.asarray(init.object_id, dtype=np.int64).tolist()):
                self._init_rows.setdefault(int(oid), i)
        self._last_frame: int | None = None
        self._est: list[ObjectEstimate] = []
        self._gate = _GateRecord([], [], [], [], [])
        self._step_times: list[float] = []
        self._frame_times: list[float] = []
        self._frames = 0

    @property
    def tracks(self) -> Mapping[int, ObjectTrack]:
        """object_id -> its track, for every object started so far."""
        return self._tracks

    # ---------------------------------------------------------------- stepping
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
        cam_now = self.setup.camera_pose(timestamp)
        self._start_from_init(frame, timestamp)
        by_oid = _by_object(frame, measurements)
        started = self._start_from_boxes(frame, timestamp, cam_now, by_oid)
        estimates = [
            self._step_track(self._tracks[oid], frame, timestamp, cam_now, by_oid.get(oid),
                             oid in started)
            for oid in sorted(self._tracks)
        ]
        self._frames += 1
        record = FrameRecord(frame, timestamp, tuple(estimates), time.perf_counter() - t_frame)
        self._frame_times.append(record.step_time_s)
        self._est.extend(estimates)
        return record

    def _start_from_init(self, frame: int, timestamp: float) -> None:
        """Start the objects whose init.csv frame is ``frame`` (or earlier, if skipped)."""
        if self._init is None:
            return
        for oid, i in self._init_rows.items():
            if oid in self._tracks or int(self._init.frame[i]) > frame:
                continue
            obj = class_of(self.classes, str(self._init.class_name[i]))
            self._tracks[oid] = ObjectTrack.from_init(
                oid, obj, self.setup, self._init, i, timestamp, self.setup.camera_pose(timestamp)
            )

    def _start_from_boxes(self, frame: int, timestamp: float, cam_now: CameraPose | None,
                          by_oid: dict[int, Measurement]) -> set[int]:
        """Start the objects seen for the first time, each from its box (taken out of
        ``by_oid``); boxes of objects that wait for their init.csv frame are ignored."""
        started: set[int] = set()
        for oid in sorted(set(by_oid) - set(self._tracks)):
            m = by_oid.pop(oid)
            if oid in self._init_rows:  # before its init frame
                self._gate.add(frame, oid, Outcome.IGNORED, math.nan, False)
                continue
            obj = class_of(self.classes, m.class_name)
            t0 = time.perf_counter()
            self._tracks[oid] = ObjectTrack.from_box(
                oid, obj, self.setup, np.asarray(m.box, float), timestamp, cam_now
            )
            self._step_times.append(time.perf_counter() - t0)
            self._gate.add(frame, oid, Outcome.INITIALISED, math.nan, False)
            started.add(oid)
        return started

    def _step_track(self, tr: ObjectTrack, frame: int, t: float, cam_now: CameraPose | None,
                    meas: Measurement | None, started: bool) -> ObjectEstimate:
        """One object's frame: drop it when it coasted too long, re-acquire it when lost, or
        predict and update it; log the box's outcome and return the row."""
        outcome: Outcome | None = None
        d2, updated, status = math.nan, False, Status.PREDICTED
        t0 = time.perf_counter()
        if tr.ukf is not None and t - tr.t_accepted > self.config.lost_after_s:
            tr.drop()
        if started:
            status, outcome = Status.TRACKING, Outcome.INITIALISED  # (logged at the start)
        elif tr.ukf is None:
            if meas is not None and self.config.reacquire:
                tr.restart_from_box(np.asarray(meas.box, float), t, cam_now)
                outcome, status = Outcome.REINITIALISED, Status.TRACKING
                self._step_times.append(time.perf_counter() - t0)
            else:
                status = Status.LOST
                outcome = None if meas is None else Outcome.IGNORED
        else:
            status, outcome, d2, updated = self._advance(tr, t, cam_now, meas)
            self._step_times.append(time.perf_counter() - t0)
        if outcome is not None and not started:
            self._gate.add(frame, tr.object_id, outcome, d2, updated)
        return tr.estimate(frame, t, status, outcome, d2,
                           with_covariance=self.config.record_covariance)

    def _advance(self, tr: ObjectTrack, t: float, cam_now: CameraPose | None,
                 meas: Measurement | None) -> tuple[Status, Outcome | None, float, bool]:
        """Predict a running track to ``t``, apply its box, soften or re-initialise it after a
        run of rejections, run the mirrored-lean test: ``(status, outcome, d2, updated)``."""
        assert tr.ukf is not None
        tr.predict(t, cam_now)
        status, outcome, d2, updated = Status.PREDICTED, None, math.nan, False
        if meas is not None:
            box = np.asarray(meas.box, float)
            res = tr.update(box)
            outcome, d2 = Outcome.of(res), float(res.d2)
            tr.rejections = 0 if res.updated else tr.rejections + 1
            n_max = self.config.max_consecutive_rejections
            diverged = res.status == GateStatus.FILTER_DIVERGED
            if res.updated:
                updated, status = True, Status.TRACKING
                tr.t_accepted = t
            elif self.config.reacquire and (diverged or (0 < n_max <= tr.rejections)):
                if tr.recover(box, t, cam_now, soften=not diverged) is Outcome.SOFTENED:
                    outcome, updated = Outcome.SOFTENED, True
                status = Status.TRACKING
        tr.finish_step(t)
        if tr.ukf is not None and not tr.in_front_of_camera():
            tr.drop()  # numerically broken, or too close to the camera plane to be seen
            status = Status.LOST
        return status, outcome, d2, updated

    # ---------------------------------------------------------------- results
    def result(self) -> TrackingResult:
        """The run so far as a :class:`TrackingResult`."""
        est = self._est
        poses = pose_table(est)
        cov = np.full((len(est), 12, 12), np.nan)
        for i, e in enumerate(est):
            if e.covariance is not None:
                cov[i] = e.covariance
        gate = self._gate.log()
        return TrackingResult(poses, cov, gate, self._timing(), self._summary(poses, gate))

    def _timing(self) -> TrackingTiming:
        st = np.array(self._step_times) if self._step_times else np.full(1, np.nan)
        ft = np.array(self._frame_times) if self._frame_times else np.full(1, np.nan)
        return TrackingTiming(
            steps=len(self._step_times),
            step_mean_s=float(np.mean(st)),
            step_median_s=float(np.median(st)),
            frame_mean_s=float(np.mean(ft)),
            frame_median_s=float(np.median(ft)),
        )

    def _summary(self, poses: PoseTable, gate: GateLog) -> TrackingSummary:
        counts = gate.counts()
        gated = ~np.isin(gate.outcome, np.array(LIFECYCLE_OUTCOMES, dtype=str))
        status = poses.status if poses.status is not None else np.zeros(0, str)
        return TrackingSummary(
            frames=self._frames,
            objects=len(self._tracks),
            rows_tracking=int(np.sum(status == Status.TRACKING)),
            rows_predicted=int(np.sum(status == Status.PREDICTED)),
            rows_lost=int(np.sum(status == Status.LOST)),
            boxes=len(self._gate.outcome),
            accepted=int(np.sum(gate.updated)),
            rejected=int(np.sum(gated & ~gate.updated)),
            initialised=counts.get(Outcome.INITIALISED, 0),
            reinitialised=counts.get(Outcome.REINITIALISED, 0),
            ignored=counts.get(Outcome.IGNORED, 0),
        )


# --------------------------------------------------------------------------------------------


def _by_object(frame: int, measurements: Iterable[Measurement]) -> dict[int, Measurement]:
    """object_id -> the frame's box of that object (at most one each)."""
    by_oid: dict[int, Measurement] = {}
    for m in measurements:
        if m.object_id in by_oid:
            raise InputError(f"two boxes for object {m.object_id} in frame {frame}")
        by_oid[m.object_id] = m
    return by_oid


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
