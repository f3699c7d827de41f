"""The image loop (Fig. 1 of the MSL-RAPTOR paper): detect, initialise, track, gate, re-detect.

:class:`ImageLoop` turns frames (:class:`~raptor.pipeline.sources.Frame`) into poses. Each object
is an :class:`~raptor.pipeline.track.ObjectTrack` (its filter and the filter's life cycle, as in
the boxes-only back-end) followed by one visual tracker
(:class:`~raptor.frontend.track.BoxTracker`).

Per frame, for every live track:

1. **Predict.** The filter is predicted to the frame's timestamp (with ego motion, re-expressed
   in the new camera frame) and gives the predicted box ``z_hat (5,)`` and its innovation
   covariance ``S (5, 5)``.
2. **Track.** ``tracker.update(image, TrackPrior(z_hat, S))`` returns an angled box and a score.
3. **Gate.** A box with a score of at least ``tracker_min_score`` is gated by the filter
   (chi-square test on the squared Mahalanobis distance, 5 dof; edge z-tests): ``accepted``
   updates the filter (status ``tracking``, source ``tracker``); a rejected box (outlier) or a
   low score puts the track in *detection mode*. A ``near_edge`` box (the *predicted* box comes
   within ``edge_z`` standard deviations of the border) updates the filter when the
   *measured* box is fully in view (:func:`~raptor.pipeline.track.measured_box_in_view`), and
   with its sides in view only when the border cuts it (``near_edge_partial``,
   docs/FILTER.md "Boxes cut by the border").

**Detection** runs when a track is in detection mode, when there is no live track, and every
``redetect_period_s`` (drift correction and new objects). Detections pass the detection checks
(:func:`raptor.frontend.detect.checks.check_detections`), are restricted to the classes of
interest and associated to the live tracks of their class
(:func:`~raptor.pipeline.associate.associate`): an optimal assignment
(:func:`scipy.optimize.linear_sum_assignment`) on the squared Mahalanobis distance between the
detection's axis-aligned box ``[cx, cy, W, H]`` and the axis-aligned extent of the predicted
angled box (linearised: ``S_aabb = J S J^T + R_det``), gated at the chi-square quantile for 4 dof.
A track too uncertain for that test (predicted centre std above ``uncertain_centre_std_px``)
takes the highest-confidence remaining detection of its class instead. A matched track in
detection mode re-starts its tracker on the detection, and the tracker's first angled box on that
image is gated and applied (source ``detector``); a tracking track whose box has drifted from the
detection (IoU below ``drift_iou``) re-starts its tracker there. An unmatched detection
re-acquires a lost object of its class (same object_id, outcome ``reinitialised``), or starts a
new object: tracker init + single-box filter init (Sec. 3.1) from the tracker's first angled box.

**Lost objects.** A track with no accepted box for ``BackendConfig.lost_after_s`` is dropped: its
tracker and filter are released, its rows get status ``lost`` (empty pose) until it is
re-acquired.

**Protocol mode** (NOCS / 6-PACK): objects start from init.csv rows (their pose; the tracker is
started on the pose's projected box), detection is disabled, and a lost track keeps following its
tracker (it is never dropped).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.filter import GateResult, GateStatus
from raptor.frontend.detect import Detection, Detector
from raptor.frontend.detect.checks import check_detections
from raptor.frontend.track import BoxTracker, TrackPrior, make_tracker
from raptor.io import BoxTable, PoseTable
from raptor.objects import ObjectClass
from raptor.pipeline.associate import (
    AssocTrack,
    aabb_of_box,
    associate,
    detection_aabb,
    iou_xyxy,
    xyxy_of_aabb,
    xyxy_of_box,
)
from raptor.pipeline.backend import FrameRecord
from raptor.pipeline.config import LoopConfig
from raptor.pipeline.ego import CameraPose, load_ego_trajectory
from raptor.pipeline.sources import Frame, FrameSource, SkippedFrame
from raptor.pipeline.timing import StageStats, StageTimer
from raptor.pipeline.track import (
    FilterSetup,
    ObjectEstimate,
    ObjectTrack,
    Outcome,
    Status,
    pose_table,
)


class Source(StrEnum):
    """Where a measurement came from (boxes.csv ``source`` column)."""

    DETECTOR = "detector"  #: a detection: the tracker was (re-)started on it
    TRACKER = "tracker"  #: the tracker's box on a running track
    RECORDED = "recorded"  #: a recorded box (boxes mode), drawn on an overlay


class Mode(StrEnum):
    """What a live track's front-end is doing."""

    TRACK = "track"  #: the tracker follows the object
    DETECT = "detect"  #: the tracker failed; waiting for a detection


# -------------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class LoopMeasurement:
    """A box the loop gave the filter of one object in one frame (a boxes.csv row).

    Attributes:
        object_id, class_name: the object.
        box: (5,) angled box ``[cx, cy, w, h, angle]`` (px, rad).
        score: the tracker's score (detector-initialised boxes: the detection's confidence).
        source: see :class:`Source`.
        outcome: what the filter did with it (an :class:`~raptor.pipeline.track.Outcome`).
        updated: the box updated (or started) the filter.
    """

    object_id: int
    class_name: str
    box: np.ndarray
    score: float
    source: Source
    outcome: Outcome
    updated: bool


@dataclass(frozen=True)
class TrackEvent:
    """Something that happened to a track: ``kind`` is ``started``, ``reacquired``,
    ``detect_mode`` (tracker failed: ``reason``), ``recovered``, ``retracked`` (tracker re-started
    on a detection), ``softened`` / ``reinitialised`` (filter softened / restarted) or
    ``dropped`` (lost)."""

    frame: int
    object_id: int
    kind: str
    reason: str = ""


@dataclass(frozen=True, eq=False)
class LoopFrameResult:
    """The outcome of one frame.

    Attributes:
        frame, timestamp: the frame.
        record: the per-object estimates (a :class:`FrameRecord`, as the back-end gives).
        measurements: the boxes given to the filters this frame.
        detections: the detections that passed the checks and the class filter (empty when
            detection did not run).
        detected: detection ran this frame.
        predicted: object_id -> ``(z_hat (5,), S (5, 5))`` predicted box of each live track
            (before this frame's update).
        events: track events of this frame.
        times: stage -> seconds spent in this frame (``detect``, ``track``, ``filter``).
    """

    frame: int
    timestamp: float
    record: FrameRecord
    measurements: tuple[LoopMeasurement, ...]
    detections: tuple[Detection, ...]
    detected: bool
    predicted: Mapping[int, tuple[np.ndarray, np.ndarray]]
    events: tuple[TrackEvent, ...]
    times: Mapping[str, float]


@dataclass(frozen=True)
class LoopSummary:
    """Counts over a run: frames processed / skipped (unreadable), frames with detection,
    objects started, rows by status, measurements by source, events by kind."""

    frames: int
    skipped: int
    detect_frames: int
    objects: int
    rows_tracking: int
    rows_predicted: int
    rows_lost: int
    measurements_tracker: int
    measurements_detector: int
    events: Mapping[str, int]

    def text(self) -> str:
        """A few human-readable lines."""
        ev = ", ".join(f"{k} {v}" for k, v in sorted(self.events.items())) or "none"
        return "\n".join([
            f"frames: {self.frames} ({self.skipped} unreadable skipped), detection ran on "
            f"{self.detect_frames}; objects: {self.objects}",
            f"rows: {self.rows_tracking} tracking, {self.rows_predicted} predicted, "
            f"{self.rows_lost} lost",
            f"boxes used: {self.measurements_tracker} from the tracker, "
            f"{self.measurements_detector} from the detector",
            f"events: {ev}",
        ])


@dataclass(frozen=True, eq=False)
class LoopResult:
    """Everything :meth:`ImageLoop.run` produced.

    Attributes:
        poses: one row per frame per started object (status, std columns; lost rows NaN).
        boxes: every measurement used, as a :class:`BoxTable`.
        box_source, box_outcome: (k,) each measurement's source and filter outcome.
        summary: counts.
        timing: per-stage timing (``io``, ``detect``, ``track``, ``filter``, ``overlay``, and
            ``frame`` for whole frames; ``frame_detect`` / ``frame_track`` split frames with and
            without detection).
        skipped: unreadable frames the source skipped.
        wall_s: wall time of the run.
    """

    poses: PoseTable
    boxes: BoxTable
    box_source: np.ndarray
    box_outcome: np.ndarray
    summary: LoopSummary
    timing: tuple[StageStats, ...]
    skipped: tuple[SkippedFrame, ...]
    wall_s: float

    @property
    def frame_rate(self) -> float:
        """Frames per second over the run (wall time)."""
        return self.summary.frames / self.wall_s if self.wall_s > 0 else float("nan")


class LoopSink(Protocol):
    """Something that receives every frame's result (poses.csv, boxes.csv, an overlay video).

    ``stage`` names the timing stage its work counts under (``io`` or ``overlay``).
    """

    stage: str

    def write(self, frame: Frame, result: LoopFrameResult) -> None: ...

    def close(self) -> None: ...


# -------------------------------------------------------------------------------- the loop


@dataclass
class _FrontEnd:
    """The image side of one object: its visual tracker, mode and last box."""

    tracker: BoxTracker | None
    mode: Mode = Mode.TRACK
    last_box: np.ndarray | None = None


@dataclass
class _FrameWork:
    """What one frame produced so far (internal)."""

    frame: Frame
    times: dict[str, float] = field(
        default_factory=lambda: {"detect": 0.0, "track": 0.0, "filter": 0.0})
    events: list[TrackEvent] = field(default_factory=list)
    meas: dict[int, LoopMeasurement] = field(default_factory=dict)
    status: dict[int, Status] = field(default_factory=dict)
    predicted: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    @property
    def t(self) -> float:
        return float(self.frame.timestamp)

    @property
    def index(self) -> int:
        return int(self.frame.index)

    def event(self, oid: int, kind: str, reason: str) -> None:
        self.events.append(TrackEvent(self.index, oid, kind, reason))


TrackerFactory = Callable[[], BoxTracker]


class ImageLoop:
    """The whole tracking loop over images (see the module docstring).

    Args:
        camera: the calibrated camera of the frames.
        classes: class name -> :class:`ObjectClass` (objects.yaml).
        config: loop settings.
        detector: the detector (None: no detection; then objects only start from ``init``).
        tracker_factory: builds one tracker per object (default: ``make_tracker(config.tracker,
            config.tracker_config)``).
        init: init.csv rows (used in protocol mode; also without protocol mode, to start those
            objects from their poses).
    """

    def __init__(
        self,
        camera: Camera,
        classes: Mapping[str, ObjectClass],
        config: LoopConfig = LoopConfig(),
        detector: Detector | None = None,
        tracker_factory: TrackerFactory | None = None,
        init: PoseTable | None = None,
    ) -> None:
        self.camera = camera
        self.classes = dict(classes)
        self.config = config
        self.detector = detector
        self._make_tracker = tracker_factory or _registry_factory(config)
        if config.protocol and init is None:
            raise InputError("protocol mode starts from init.csv, which is missing")
        self._interest = _classes_of_interest(config, self.classes)
        self._init = init
        self._init_done: set[int] = set()
        backend = config.backend
        ego = load_ego_trajectory(backend.ego_poses) if backend.ego_poses is not None else None
        self.setup = FilterSetup(camera, backend, ego, truncation_test=True)
        self._cam_now: CameraPose | None = None
        self._tracks: dict[int, ObjectTrack] = {}
        self._front: dict[int, _FrontEnd] = {}
        self._next_id = 0
        if init is not None:
            self._next_id = int(np.max(init.object_id)) + 1 if len(init.object_id) else 0
        self._last_detect_t = -math.inf
        self._last_frame: int | None = None
        self.timer = StageTimer()

    @property
    def tracks(self) -> dict[int, str]:
        """object_id -> ``track`` / ``detect`` (mode) / ``lost`` of every object so far."""
        return {oid: (Status.LOST if tr.ukf is None else self._front[oid].mode)
                for oid, tr in self._tracks.items()}

    @property
    def object_tracks(self) -> Mapping[int, ObjectTrack]:
        """object_id -> its :class:`~raptor.pipeline.track.ObjectTrack` (filter and life cycle)."""
        return self._tracks

    # ------------------------------------------------------------------ one frame
    def step(self, frame: Frame) -> LoopFrameResult:
        """Process one frame (frames must come in increasing index and time order)."""
        if self._last_frame is not None and frame.index <= self._last_frame:
            raise ValueError(f"frames must increase: {frame.index} after {self._last_frame}")
        self._last_frame = frame.index
        work = _FrameWork(frame)
        clock = time.perf_counter
        t0 = clock()
        self._cam_now = self.setup.camera_pose(work.t)
        started_now = self._start_from_init(work)
        self._drop_stale(work)
        self._predict(work)
        work.times["filter"] += clock() - t0
        self._track(work, started_now)
        detections, detected = self._detect(work)
        t1 = clock()
        for oid in work.predicted:
            self._tracks[oid].finish_step(work.t)
        estimates = [
            tr.estimate(work.index, work.t, work.status.get(oid, Status.LOST),
                        None if oid not in work.meas else work.meas[oid].outcome)
            for oid, tr in sorted(self._tracks.items())
        ]
        work.times["filter"] += clock() - t1
        for k, v in work.times.items():
            self.timer.add(k, v)
        record = FrameRecord(work.index, work.t, tuple(estimates), sum(work.times.values()))
        return LoopFrameResult(
            work.index, work.t, record, tuple(work.meas[k] for k in sorted(work.meas)),
            tuple(detections), detected, work.predicted, tuple(work.events), work.times,
        )

    def _start_from_init(self, work: _FrameWork) -> set[int]:
        """Start the objects whose init.csv frame has come: filter from the pose, tracker on
        the pose's projected box. Returns their ids."""
        started: set[int] = set()
        if self._init is None:
            return started
        init, frame = self._init, work.frame
        for i in range(len(init.object_id)):
            oid = int(init.object_id[i])
            if oid in self._init_done or int(init.frame[i]) > frame.index:
                continue
            self._init_done.add(oid)
            obj = self.classes.get(str(init.class_name[i]))
            if obj is None:
                raise InputError(f"init.csv names unknown class {str(init.class_name[i])!r}")
            tr = ObjectTrack.from_init(oid, obj, self.setup, init, i, work.t, self._cam_now)
            assert tr.ukf is not None
            tracker = self._make_tracker()
            tracker.init(frame.image, tr.ukf.predict_measurement().z_hat)
            self._tracks[oid], self._front[oid] = tr, _FrontEnd(tracker)
            work.event(oid, "started", "init.csv")
            started.add(oid)
        return started

    def _drop_stale(self, work: _FrameWork) -> None:
        """Drop tracks with no accepted box for ``lost_after_s`` (never in protocol mode)."""
        lost_after = self.config.backend.lost_after_s
        for oid, tr in self._tracks.items():
            if tr.ukf is None or self.config.protocol or work.t - tr.t_accepted <= lost_after:
                continue
            tr.drop()
            self._front[oid] = _FrontEnd(None)
            work.event(oid, "dropped", f"no accepted box for {work.t - tr.t_accepted:.2f} s")

    def _predict(self, work: _FrameWork) -> None:
        """Predict every live filter to this frame and record its predicted box."""
        for oid, tr in self._tracks.items():
            if tr.ukf is None:
                continue
            tr.predict(work.t, self._cam_now)
            pred = tr.ukf.predict_measurement()
            work.predicted[oid] = (pred.z_hat.copy(), pred.S.copy())
            work.status[oid] = Status.PREDICTED

    def _track(self, work: _FrameWork, started_now: set[int]) -> None:
        """Run every live tracker with its prediction and gate its box."""
        clock = time.perf_counter
        for oid, tr in self._tracks.items():
            if oid in started_now:
                work.status[oid] = Status.TRACKING
                continue
            front = self._front[oid]
            if tr.ukf is None or front.tracker is None:
                continue
            z_hat, S = work.predicted[oid]
            t1 = clock()
            res = front.tracker.update(work.frame.image, TrackPrior(z_hat, S))
            t2 = clock()
            work.times["track"] += t2 - t1
            if res.score < self.config.tracker_min_score:
                self._to_detect_mode(work, oid, f"tracker score {res.score:.2f}")
                continue
            box = np.asarray(res.box, float)
            g = tr.update(box)
            work.times["filter"] += clock() - t2
            work.meas[oid] = LoopMeasurement(oid, tr.obj.name, box, float(res.score),
                                             Source.TRACKER, Outcome.of(g), bool(g.updated))
            front.last_box = box
            self._after_tracker_box(work, oid, g)

    def _after_tracker_box(self, work: _FrameWork, oid: int, g: GateResult) -> None:
        """Confirm the track on an updated box; a rejected one sends it to detection mode
        (a ``near_edge`` box that did not update leaves it as it is)."""
        tr, front = self._tracks[oid], self._front[oid]
        if g.updated:
            work.status[oid] = Status.TRACKING
            tr.t_accepted = work.t
            tr.rejections = 0
            if front.mode == Mode.DETECT:
                work.event(oid, "recovered", "tracker box accepted")
            front.mode = Mode.TRACK
        elif g.status in (GateStatus.REJECTED_OUTLIER, GateStatus.REJECTED_INVALID,
                          GateStatus.FILTER_DIVERGED):
            tr.rejections += 1
            self._to_detect_mode(work, oid, f"gate: {g.status.value}")

    def _to_detect_mode(self, work: _FrameWork, oid: int, reason: str) -> None:
        front = self._front[oid]
        if front.mode != Mode.DETECT:
            work.event(oid, "detect_mode", reason)
        front.mode = Mode.DETECT

    # ------------------------------------------------------------------ detection
    def _detect(self, work: _FrameWork) -> tuple[list[Detection], bool]:
        """Run the detector when a track needs it, when nothing is tracked, or periodically,
        and use its detections: ``(detections, detected)``."""
        cfg = self.config
        live = [oid for oid, tr in self._tracks.items() if tr.ukf is not None]
        need = (
            any(self._front[oid].mode == Mode.DETECT for oid in live)
            or not live
            or work.t - self._last_detect_t >= cfg.redetect_period_s
        )
        if not need or self.detector is None or cfg.protocol:
            return [], False
        self._last_detect_t = work.t
        t1 = time.perf_counter()
        set_frame = getattr(self.detector, "set_frame", None)
        if callable(set_frame):
            set_frame(work.index, work.t)
        raw = self.detector.detect(work.frame.image)
        checked = check_detections(raw, self.camera, self.classes, cfg.checks).accepted
        detections = [d for d in checked if d.class_name in self._interest]
        work.times["detect"] += time.perf_counter() - t1
        self._use_detections(work, detections)
        return detections, True

    def _use_detections(self, work: _FrameWork, detections: list[Detection]) -> None:
        """Associate detections to tracks, then handle the matched and unmatched ones."""
        t0 = time.perf_counter()
        live = [oid for oid, tr in sorted(self._tracks.items())
                if tr.ukf is not None and oid in work.predicted]
        views = [AssocTrack(oid, self._tracks[oid].obj.name, *work.predicted[oid],
                            self._front[oid].mode == Mode.DETECT) for oid in live]
        assoc = associate(views, detections, self.config.association)
        work.times["detect"] += time.perf_counter() - t0
        taken = set(assoc.assigned.values())
        assigned = dict(assoc.assigned)
        for oid, j in assoc.assigned.items():
            self._use_matched(work, oid, detections[j], oid in assoc.outside_gate)
        for j, det in enumerate(detections):
            if j not in taken and j not in assigned.values():
                self._use_unmatched(work, j, det, live, assigned)

    def _use_matched(self, work: _FrameWork, oid: int, det: Detection,
                     outside_gate: bool) -> None:
        """A track matched ``det``: a tracking track only corrects drift; any other re-starts
        its tracker there (and its filter too when matched beyond the gate)."""
        tr, front = self._tracks[oid], self._front[oid]
        m = work.meas.get(oid)
        if not (front.mode == Mode.TRACK and m is not None and m.updated):
            self._restart_on_detection(work, oid, det, restart_filter=outside_gate)
            return
        assert front.last_box is not None and front.tracker is not None
        det_xyxy = np.asarray(det.box_xyxy, float)
        if iou_xyxy(xyxy_of_box(front.last_box), det_xyxy) < self.config.association.drift_iou:
            t1 = time.perf_counter()
            front.tracker.init(work.frame.image, det_xyxy)
            work.times["track"] += time.perf_counter() - t1
            work.event(tr.object_id, "retracked", "drift from the detection")

    def _use_unmatched(self, work: _FrameWork, j: int, det: Detection, live: list[int],
                       assigned: dict[int, int]) -> None:
        """An unmatched detection: re-start a detection-mode track it overlaps, or re-acquire
        a lost object of its class, or start a new object."""
        overlap = self._overlapping_track(work, det, live, assigned)
        if overlap is not None:
            if self._front[overlap].mode == Mode.DETECT:
                assigned[overlap] = j
                self._restart_on_detection(work, overlap, det)
            return
        obj = self.classes[det.class_name]
        n_live = sum(1 for tr in self._tracks.values()
                     if tr.ukf is not None and tr.obj.name == obj.name)
        if self.config.max_tracks_per_class is not None and \
                n_live >= self.config.max_tracks_per_class:
            return
        self._start_from_detection(work, obj, det)

    def _overlapping_track(self, work: _FrameWork, det: Detection, live: list[int],
                           assigned: Mapping[int, int]) -> int | None:
        """The first unassigned live track of ``det``'s class whose predicted extent overlaps
        ``det`` by more than ``overlap_iou``."""
        dxy = np.asarray(det.box_xyxy, float)
        for oid in live:
            if self._tracks[oid].obj.name != det.class_name or oid in assigned:
                continue
            pred_xyxy = xyxy_of_aabb(aabb_of_box(work.predicted[oid][0])[0])
            if iou_xyxy(pred_xyxy, dxy) > self.config.association.overlap_iou:
                return oid
        return None

    def _start_from_detection(self, work: _FrameWork, obj: ObjectClass, det: Detection) -> None:
        """Re-acquire the most recently seen lost object of ``obj``'s class from ``det``, or
        start a new object: a new tracker and a filter from its first box."""
        clock = time.perf_counter
        t1 = clock()
        tracker = self._make_tracker()
        box, score = self._first_box(tracker, work.frame.image, det)
        t2 = clock()
        lost = [tr for tr in self._tracks.values() if tr.ukf is None and tr.obj.name == obj.name]
        if lost:
            tr = max(lost, key=lambda x: x.t_accepted)
            tr.restart_from_box(box, work.t, self._cam_now)
            tr.rejections = 0
            outcome, kind = Outcome.REINITIALISED, "reacquired"
        else:
            tr = ObjectTrack.from_box(self._next_id, obj, self.setup, box, work.t, self._cam_now)
            self._next_id += 1
            self._tracks[tr.object_id] = tr
            outcome, kind = Outcome.INITIALISED, "started"
        work.times["track"] += t2 - t1
        work.times["filter"] += clock() - t2
        self._front[tr.object_id] = _FrontEnd(tracker, Mode.TRACK, box)
        work.meas[tr.object_id] = LoopMeasurement(tr.object_id, obj.name, box, score,
                                                  Source.DETECTOR, outcome, True)
        work.status[tr.object_id] = Status.TRACKING
        work.event(tr.object_id, kind, "detection")

    def _restart_on_detection(self, work: _FrameWork, oid: int, det: Detection,
                              restart_filter: bool = False) -> None:
        """Re-start a track's tracker on ``det`` and apply the tracker's first box; after a run
        of rejections (or with ``restart_filter``) soften or re-initialise the filter from it."""
        tr, front = self._tracks[oid], self._front[oid]
        clock = time.perf_counter
        t1 = clock()
        tracker = front.tracker if front.tracker is not None else self._make_tracker()
        box, score = self._first_box(tracker, work.frame.image, det)
        front.tracker = tracker
        t2 = clock()
        work.times["track"] += t2 - t1
        work.event(oid, "retracked", "detection")
        g = tr.update(box)
        outcome, updated = Outcome.of(g), bool(g.updated)
        if not updated and g.status is not GateStatus.NEAR_EDGE:
            tr.rejections += 1
            n_max = self.config.backend.max_consecutive_rejections
            if restart_filter or 0 < n_max <= tr.rejections:
                soften = not restart_filter and g.status is not GateStatus.FILTER_DIVERGED
                outcome, updated = tr.recover(box, work.t, self._cam_now, soften=soften), True
                work.event(oid, str(outcome),
                           "gate kept rejecting boxes the detector confirms")
        work.times["filter"] += clock() - t2
        if updated:
            tr.t_accepted = work.t
            tr.rejections = 0
            work.status[oid] = Status.TRACKING
        front.mode, front.last_box = Mode.TRACK, box
        work.meas[oid] = LoopMeasurement(oid, tr.obj.name, box, score, Source.DETECTOR, outcome,
                                         updated)

    def _first_box(self, tracker: BoxTracker, image: np.ndarray, det: Detection
                   ) -> tuple[np.ndarray, float]:
        """Start ``tracker`` on ``det`` and take its first angled box on the same image (the
        detection's axis-aligned box when the tracker gives none), with the detection's
        score."""
        tracker.init(image, np.asarray(det.box_xyxy, float))
        box = np.asarray(tracker.update(image, None).box, float)
        if not (np.all(np.isfinite(box)) and box[2] > 1 and box[3] > 1):
            a = detection_aabb(det)
            box = np.array([a[0], a[1], a[2], a[3], 0.0])
        return box, float(det.score)

    # ------------------------------------------------------------------ whole runs
    def run(
        self,
        source: FrameSource | Iterable[Frame],
        sinks: Sequence[LoopSink] = (),
        *,
        on_frame: Callable[[LoopFrameResult], None] | None = None,
        progress: Callable[[Iterable[Frame]], Iterable[Frame]] | None = None,
    ) -> LoopResult:
        """Run over every frame of ``source``, passing each result to ``sinks`` (which are
        closed at the end, also on an error) and ``on_frame``.

        ``progress`` wraps the frame iterator (a progress bar). Timing stages: ``io`` (reading
        frames and the ``io`` sinks), ``detect``, ``track``, ``filter``, ``overlay`` (sinks with
        ``stage = "overlay"``) and ``frame`` (all of a frame; ``frame_detect`` / ``frame_track``
        for frames with / without detection).
        """
        acc = _RunLog()
        start = time.perf_counter()
        frames: Iterable[Frame] = source if progress is None else progress(source)
        try:
            self._run_frames(iter(frames), sinks, on_frame, acc)
        finally:
            for sink in sinks:
                sink.close()
        skipped = tuple(getattr(source, "skipped", ()) or ())
        return acc.result(len(self._tracks), skipped, tuple(self.timer.all_stats()),
                          time.perf_counter() - start)

    def _run_frames(self, it: Iterator[Frame], sinks: Sequence[LoopSink],
                    on_frame: Callable[[LoopFrameResult], None] | None, acc: _RunLog) -> None:
        timer, clock = self.timer, time.perf_counter
        while True:
            t0 = clock()
            try:
                frame = next(it)
            except StopIteration:
                return
            timer.add("io", clock() - t0)
            res = self.step(frame)
            for sink in sinks:
                t1 = clock()
                sink.write(frame, res)
                timer.add(sink.stage, clock() - t1)
            if on_frame is not None:
                on_frame(res)
            total = clock() - t0
            timer.add("frame", total)
            timer.add("frame_detect" if res.detected else "frame_track", total)
            acc.add(res)


@dataclass
class _RunLog:
    """Everything a run produced so far (internal)."""

    frames: int = 0
    detect_frames: int = 0
    estimates: list[ObjectEstimate] = field(default_factory=list)
    rows: list[tuple[int, float, LoopMeasurement]] = field(default_factory=list)
    events: dict[str, int] = field(default_factory=dict)

    def add(self, res: LoopFrameResult) -> None:
        self.frames += 1
        self.detect_frames += int(res.detected)
        self.estimates.extend(res.record.estimates)
        self.rows.extend((res.frame, res.timestamp, m) for m in res.measurements)
        for ev in res.events:
            self.events[ev.kind] = self.events.get(ev.kind, 0) + 1

    def result(self, objects: int, skipped: tuple[SkippedFrame, ...],
               timing: tuple[StageStats, ...], wall: float) -> LoopResult:
        rows = self.rows
        poses = pose_table(self.estimates)
        boxes = BoxTable(
            frame=np.array([r[0] for r in rows], dtype=np.int64),
            timestamp=np.array([r[1] for r in rows], dtype=np.float64),
            object_id=np.array([r[2].object_id for r in rows], dtype=np.int64),
            class_name=np.array([r[2].class_name for r in rows], dtype=np.str_),
            box=np.array([r[2].box for r in rows], dtype=np.float64).reshape(len(rows), 5),
            score=np.array([r[2].score for r in rows], dtype=np.float64),
        )
        source_col = np.array([r[2].source for r in rows], dtype=np.str_)
        st = poses.status if poses.status is not None else np.zeros(0, np.str_)
        summary = LoopSummary(
            frames=self.frames, skipped=len(skipped), detect_frames=self.detect_frames,
            objects=objects,
            rows_tracking=int(np.sum(st == Status.TRACKING)),
            rows_predicted=int(np.sum(st == Status.PREDICTED)),
            rows_lost=int(np.sum(st == Status.LOST)),
            measurements_tracker=int(np.sum(source_col == Source.TRACKER)),
            measurements_detector=int(np.sum(source_col == Source.DETECTOR)),
            events=self.events,
        )
        return LoopResult(
            poses=poses, boxes=boxes, box_source=source_col,
            box_outcome=np.array([r[2].outcome for r in rows], dtype=np.str_),
            summary=summary, timing=timing, skipped=skipped, wall_s=wall,
        )


def _registry_factory(config: LoopConfig) -> TrackerFactory:
    """Trackers from the registry, ``make_tracker(config.tracker, config.tracker_config)``
    (checked once here, so an unknown name or bad options fail before the first frame)."""
    name, opts = config.tracker, dict(config.tracker_config)
    make_tracker(name, opts)

    def factory() -> BoxTracker:
        return make_tracker(name, opts)

    return factory


def _classes_of_interest(config: LoopConfig, classes: Mapping[str, ObjectClass]) -> set[str]:
    if config.classes_of_interest is None:
        return set(classes)
    unknown = sorted(set(config.classes_of_interest) - set(classes))
    if unknown:
        raise InputError(f"classes of interest {unknown} are not in the object library "
                         f"({sorted(classes)})")
    return set(config.classes_of_interest)
