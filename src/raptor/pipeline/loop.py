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
``redetect_period_s`` (drift correction and new objects); never when the detector cannot report
any class of interest (:func:`~raptor.frontend.detect.detector_classes`), and a track of a class
it cannot report does not call for it. Detections pass the detection checks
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

**Init boxes** (:class:`~raptor.io.InitBox`, ``raptor track --init-box``): in its frame, an init
box starts its object without a detector: the tracker is started on the box and the filter from
the box and the class's size (:meth:`PoseUKF.from_box`, Sec. 3.1); the box is that frame's
measurement (source ``init_box``, outcome ``initialised``). Such an object is then tracked as any
other; detections of its class (when the detector knows the class) are associated with it and
correct its tracker, and nothing drops it because the detector does not see it. Its tracker is
kept when the object is dropped: while lost, the tracker keeps searching on its own, and its first
confident box fully in view re-acquires the object (filter re-started from that box, outcome
``reinitialised``, event ``reacquired`` with reason ``tracker``); a detection of its class
re-acquires it as well.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.filter import GateResult, GateStatus
from raptor.frontend.detect import Detection, Detector, detector_classes
from raptor.frontend.detect.checks import check_detections
from raptor.frontend.track import BoxTracker, TrackPrior, make_tracker
from raptor.io import InitBox, PoseTable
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
from raptor.pipeline.loop_results import (
    LoopFrameResult,
    LoopMeasurement,
    LoopResult,
    LoopSink,
    LoopSummary,
    Mode,
    RunLog,
    Source,
    TrackEvent,
)
from raptor.pipeline.sources import Frame, FrameSource
from raptor.pipeline.timing import StageTimer
from raptor.pipeline.track import (
    FilterSetup,
    ObjectTrack,
    Outcome,
    Status,
    measured_box_in_view,
)

__all__ = ["ImageLoop", "LoopFrameResult", "LoopMeasurement", "LoopResult", "LoopSink",
           "LoopSummary", "Mode", "Source", "TrackEvent", "TrackerFactory"]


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
        init_boxes: first boxes of objects (see the module docstring); their ``object_id`` and
            ``class_name`` must be set (:func:`raptor.io.resolve_init_boxes`). More can be added
            before their frame with :meth:`add_init_boxes`.
    """

    def __init__(
        self,
        camera: Camera,
        classes: Mapping[str, ObjectClass],
        config: LoopConfig = LoopConfig(),
        detector: Detector | None = None,
        tracker_factory: TrackerFactory | None = None,
        init: PoseTable | None = None,
        init_boxes: Sequence[InitBox] = (),
    ) -> None:
        self.camera = camera
        self.classes = dict(classes)
        self.config = config
        self.detector = detector
        self._make_tracker = tracker_factory or _registry_factory(config)
        if config.protocol and init is None:
            raise InputError("protocol mode starts from init.csv, which is missing")
        self._interest = _classes_of_interest(config, self.classes)
        detectable = None if detector is None else detector_classes(detector)
        self._blind = frozenset(
            self._interest if detector is None or config.protocol
            else () if detectable is None else self._interest - detectable)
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
        self._init_boxes: list[InitBox] = []
        self._keep_tracker: set[int] = set()  # objects whose tracker outlives a drop
        self.add_init_boxes(init_boxes)
        self._last_detect_t = -math.inf
        self._last_frame: int | None = None
        self.timer = StageTimer()

    def add_init_boxes(self, boxes: Iterable[InitBox]) -> None:
        """Start these objects from their boxes when their frames come (a box whose frame has
        passed starts on the next frame).

        Raises:
            InputError: a box without an object_id or class, of a class not in the object
                library or not of interest, or whose object_id is taken (init.csv, an earlier
                box or a started object).
        """
        taken = {int(i) for i in self._init.object_id} if self._init is not None else set()
        taken |= {int(b.object_id) for b in self._init_boxes if b.object_id is not None}
        taken |= set(self._tracks)
        for b in boxes:
            if b.object_id is None or b.class_name is None:
                raise b.fail("an init box needs an object_id and a class "
                             "(raptor.io.resolve_init_boxes)")
            if b.class_name not in self.classes:
                raise b.fail(f"unknown class {b.class_name!r} (objects.yaml defines: "
                             f"{', '.join(sorted(self.classes))})")
            if b.class_name not in self._interest:
                raise b.fail(f"class {b.class_name!r} is not among the classes of interest "
                             f"({', '.join(sorted(self._interest))})")
            if b.object_id in taken:
                raise b.fail(f"object_id {b.object_id} is already used (init.csv or another "
                             "init box)")
            taken.add(b.object_id)
            self._init_boxes.append(b)
            self._next_id = max(self._next_id, b.object_id + 1)

    @property
    def undetectable_classes(self) -> tuple[str, ...]:
        """The classes of interest the detector cannot report (all of them without a detector;
        none when the detector does not say which classes it reports): objects of these classes
        start only from init boxes or init.csv, and no detection re-acquires them (the tracker
        of an init-box object does)."""
        return tuple(sorted(self._blind))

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
        started_now = self._start_from_init(work) | self._start_from_boxes(work)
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

    def _start_from_boxes(self, work: _FrameWork) -> set[int]:
        """Start the objects whose init box's frame has come: tracker on the box, filter from
        the box (the single-box initialisation). Returns their ids."""
        started: set[int] = set()
        due = [b for b in self._init_boxes if b.frame <= work.index]
        if not due:
            return started
        self._init_boxes = [b for b in self._init_boxes if b.frame > work.index]
        clock = time.perf_counter
        for b in due:
            assert b.object_id is not None and b.class_name is not None
            oid, obj, box = b.object_id, self.classes[b.class_name], b.angled
            t1 = clock()
            tracker = self._make_tracker()
            tracker.init(work.frame.image, box)
            t2 = clock()
            try:
                tr = ObjectTrack.from_box(oid, obj, self.setup, box, work.t, self._cam_now)
            except ValueError as exc:
                raise b.fail(f"cannot start the filter from this box: {exc}") from None
            work.times["track"] += t2 - t1
            work.times["filter"] += clock() - t2
            self._tracks[oid], self._front[oid] = tr, _FrontEnd(tracker, Mode.TRACK, box)
            self._keep_tracker.add(oid)
            work.meas[oid] = LoopMeasurement(oid, obj.name, box, 1.0, Source.INIT_BOX,
                                             Outcome.INITIALISED, True)
            work.status[oid] = Status.TRACKING
            work.event(oid, "started", f"init box ({b.where})")
            started.add(oid)
        return started

    def _drop_stale(self, work: _FrameWork) -> None:
        """Drop tracks with no accepted box for ``lost_after_s`` (never in protocol mode)."""
        lost_after = self.config.backend.lost_after_s
        for oid, tr in self._tracks.items():
            if tr.ukf is None or self.config.protocol or work.t - tr.t_accepted <= lost_after:
                continue
            tr.drop()
            front = self._front[oid]
            self._front[oid] = (_FrontEnd(front.tracker, Mode.DETECT, front.last_box)
                                if oid in self._keep_tracker else _FrontEnd(None))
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
            if front.tracker is None:
                continue
            if tr.ukf is None:
                self._track_lost(work, oid)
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

    def _track_lost(self, work: _FrameWork, oid: int) -> None:
        """A lost object that kept its tracker (an init-box object): the tracker searches on
        its own, and a confident box fully in view re-acquires the object (its filter
        re-starts from the box)."""
        tr, front = self._tracks[oid], self._front[oid]
        assert front.tracker is not None
        t1 = time.perf_counter()
        res = front.tracker.update(work.frame.image, None)
        t2 = time.perf_counter()
        work.times["track"] += t2 - t1
        box = np.asarray(res.box, float)
        gate = self.setup.config.ukf.gate
        if not (res.score >= self.config.tracker_min_score and np.all(np.isfinite(box))
                and box[2] > 1 and box[3] > 1
                and measured_box_in_view(box, np.asarray(tr.obj.noise.meas_std, float),
                                         self.camera, gate.edge_z, gate.edge_margin_px)):
            return
        try:
            tr.restart_from_box(box, work.t, self._cam_now)
        except ValueError:
            return
        tr.rejections = 0
        work.times["filter"] += time.perf_counter() - t2
        front.mode, front.last_box = Mode.TRACK, box
        work.meas[oid] = LoopMeasurement(oid, tr.obj.name, box, float(res.score),
                                         Source.TRACKER, Outcome.REINITIALISED, True)
        work.status[oid] = Status.TRACKING
        work.event(oid, "reacquired", "tracker")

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
        and use its detections: ``(detections, detected)``. Never when the detector cannot
        report any class of interest; a track in detection mode whose class it cannot report
        does not call for it."""
        cfg = self.config
        if self.detector is None or cfg.protocol or not self._interest - self._blind:
            return [], False
        live = [oid for oid, tr in self._tracks.items() if tr.ukf is not None]
        need = (
            any(self._front[oid].mode == Mode.DETECT and self._tracks[oid].obj.name
                not in self._blind for oid in live)
            or not live
            or work.t - self._last_detect_t >= cfg.redetect_period_s
        )
        if not need:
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
        acc = RunLog()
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
                    on_frame: Callable[[LoopFrameResult], None] | None, acc: RunLog) -> None:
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
