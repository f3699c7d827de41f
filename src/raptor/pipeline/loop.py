"""The image loop (Fig. 1 of the MSL-RAPTOR paper): detect, initialise, track, gate, re-detect.

:class:`ImageLoop` turns frames (:class:`~raptor.pipeline.sources.Frame`) into poses, one
on-manifold UKF (:class:`~raptor.filter.PoseUKF`) and one visual tracker
(:class:`~raptor.frontend.track.BoxTracker`) per object.

Per frame, for every live track:

1. **Predict.** The UKF is predicted to the frame's timestamp (with ego motion, re-expressed in
   the new camera frame, see below) and gives the predicted box ``z_hat (5,)`` and its innovation
   covariance ``S (5, 5)``.
2. **Track.** ``tracker.update(image, TrackPrior(z_hat, S))`` returns an angled box and a score.
3. **Gate.** A box with a score of at least ``tracker_min_score`` is gated by the UKF (chi-square
   test on the squared Mahalanobis distance, 5 dof; edge z-tests): ``accepted`` updates the
   filter (status ``tracking``, source ``tracker``); a rejected box (outlier) or a low score puts
   the track in *detection mode*. ``near_edge`` (the *predicted* box comes within ``edge_z``
   standard deviations of the border, so the object may not be fully in view) is decided on the
   *measured* box (the truncated-box rule, :func:`measured_box_in_view`): the same z-tests with
   the measurement noise ``R`` instead of ``S``; a box that passes is complete and updates the
   filter, a box that touches the border may be cut and does not.
4. **Partly hidden boxes** (``partial_z``, off by default). Before the gate, a tracker box much
   *smaller* than the prediction is held back: when ``(w - w_hat) / sqrt(S_ww)`` or
   ``(h - h_hat) / sqrt(S_hh)`` is below ``-partial_z``, the object is most likely partly
   hidden (behind an occluder the tracker sees only the visible part, whose box is short on the
   hidden side, and a short box reads as a far object). The box does not update the filter
   (outcome ``partial``, status ``predicted``); the track stays in tracking mode and is not
   confirmed by it (a box that stays short for ``lost_after_s`` drops the track and the
   detector takes over). One-sided: hiding only shrinks a box; a larger box is the gate's
   business (drift onto the background, a merged blob).

**Detection** runs when a track is in detection mode, when there is no live track, and every
``redetect_period_s`` (drift correction and new objects). Detections pass the detection checks
(:func:`raptor.frontend.detect.checks.check_detections`), are restricted to the classes of interest
and associated to the live tracks of their class by an optimal assignment
(:func:`scipy.optimize.linear_sum_assignment`) on the squared Mahalanobis distance between the
detection's axis-aligned box ``[cx, cy, W, H]`` and the axis-aligned extent of the predicted
angled box (linearised: ``S_aabb = J S J^T + R_det``), gated at the chi-square quantile for 4 dof.
A track too uncertain for that test (predicted centre std above ``uncertain_centre_std_px``)
takes the highest-confidence remaining detection of its class instead. A matched track in
detection mode re-starts its tracker on the detection, and the tracker's first angled box on that
image is gated and applied (source ``detector``); a tracking track whose box has drifted from the
detection (IoU below ``drift_iou``) re-starts its tracker there. An unmatched detection
re-acquires a lost object of its class (same object_id, outcome ``reinitialised``), or starts a
new object: tracker init + single-box UKF init (Sec. 3.1) from the tracker's first angled box.

**Lost objects.** A track with no accepted box for ``lost_after_s`` is dropped: its tracker and
filter are released, its rows get status ``lost`` (empty pose) until it is re-acquired.

**Protocol mode** (NOCS / 6-PACK): objects start from init.csv rows (their pose; the tracker is
started on the pose's projected box), detection is disabled, and a lost track keeps following its
tracker (it is never dropped).

**Filter steps are the back-end's.** Each object's filter is built and advanced by the
back-end's per-object logic (:class:`~raptor.pipeline.backend.BoxBackend`): the filter class
(without ego poses a ``static`` class moves with ``constant_velocity`` and the camera's motion
is added to the process noise), the world's up for the ``quadrotor`` dynamics, the upright
prior. The loop only splits the step in two: predict (before the tracker, which needs the
predicted box) and update (after it). The back-end's twin-lean (mirror) test is not run in the
loop.

**Ego motion.** With camera poses ``T_world_cam`` (a TUM trajectory), the filter tracks the object
in a world-fixed frame: the prediction runs in the previous camera frame, which is fixed in the
world, and the state is then re-expressed in the new one with
:meth:`PoseUKF.transform_frame` (``T_cam'_cam = inv(T_world_cam') T_world_cam``; it also turns
the symmetry reference), so the dynamics model sees the object's motion, not the camera's.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.filter import GateConfig, GateResult, GateStatus, PoseUKF, UKFConfig, edge_z_scores
from raptor.frontend.detect import Detection, Detector, DetectorConfig
from raptor.frontend.detect.checks import DetectionCheckConfig, check_detections
from raptor.frontend.track import BoxTracker, TrackPrior, TrackResult, make_tracker
from raptor.geometry import box_corners, box_residual
from raptor.io import BoxTable, PoseTable, TumTrajectory
from raptor.objects import ObjectClass
from raptor.pipeline.backend import (
    OUTCOME_INITIALISED,
    OUTCOME_REINITIALISED,
    OUTCOME_SOFTENED,
    STATUS_LOST,
    STATUS_PREDICTED,
    STATUS_TRACKING,
    BackendConfig,
    BoxBackend,
    FrameRecord,
    MirrorState,
    ObjectEstimate,
    load_ego_trajectory,
    reported_state,
)
from raptor.pipeline.sources import Frame, FrameSource, SkippedFrame
from raptor.pipeline.timing import StageStats, StageTimer

__all__ = [
    "BOX_CENTRE",
    "BOX_SKIP",
    "BOX_USE",
    "OUTCOME_CENTRE",
    "OUTCOME_PARTIAL",
    "SOURCE_DETECTOR",
    "SOURCE_TRACKER",
    "BoxCsvSink",
    "ImageLoop",
    "LoopConfig",
    "LoopFrameResult",
    "LoopMeasurement",
    "LoopResult",
    "LoopSink",
    "LoopSummary",
    "OverlaySink",
    "PoseCsvSink",
    "TrackEvent",
    "aabb_of_box",
    "detection_aabb",
    "load_ego_poses",
    "looks_partial",
    "measured_box_in_view",
]

log = logging.getLogger(__name__)

#: Sources of a measurement (boxes.csv ``source`` column).
SOURCE_DETECTOR = "detector"
SOURCE_TRACKER = "tracker"

#: Outcome of a box held back as partly hidden (the tracker's ``TrackResult.partial`` with
#: ``LoopConfig.partial_boxes = "skip"``, or ``LoopConfig.partial_z``).
OUTCOME_PARTIAL = "partial"
#: Outcome of a box without a silhouette that updated only the filter's box centre
#: (``LoopConfig.unmeasured_boxes = "centre"``).
OUTCOME_CENTRE = "centre_only"

#: Measurement-variance factors of a ``centre`` box (``PoseUKF.update(noise_scale=...)``): the
#: size and angle count for nothing (std x 100), the centre as usual.
CENTRE_ONLY_NOISE_SCALE = np.array([1.0, 1.0, 1e4, 1e4, 1e4])

#: Choices of ``LoopConfig.partial_boxes`` / ``LoopConfig.unmeasured_boxes``.
BOX_USE, BOX_SKIP, BOX_CENTRE = "use", "skip", "centre"

#: Track modes.
_MODE_TRACK = "track"
_MODE_DETECT = "detect"


def _default_backend() -> BackendConfig:
    # an image front-end may return truncated boxes near the border: do not update with them
    return BackendConfig(ukf=UKFConfig(gate=GateConfig(update_near_edge=False)))


@dataclass(frozen=True)
class LoopConfig:
    """Settings of the image loop.

    Attributes:
        backend: the filter's settings (``backend.ukf``: gate probability, edge test, ...;
            ``backend.dynamics``: a dynamics name for every object instead of the class's). The
            default does not update with ``near_edge`` boxes (they may be truncated).
        tracker: tracker registry name (:func:`raptor.frontend.track.make_tracker`).
        tracker_config: the tracker's options.
        detector: detector registry name or model path (:func:`make_detector`), used by callers
            that build the detector from the config (the CLI); :class:`ImageLoop` takes the
            detector object.
        detector_config: the detector's settings.
        checks: detection checks (confidence, aspect ratio, edge margin).
        redetect_period_s: periodic re-detection (seconds; the reference used 5 s); ``inf``
            only detects when needed.
        tracker_min_score: a tracker box with a lower score is not used and the track goes to
            detection mode (reference 0.3).
        lost_after_s: a track with no accepted box for longer than this is dropped (status
            ``lost``) until it is re-acquired.
        protocol: NOCS / 6-PACK protocol mode: start from init.csv, no detection.
        classes_of_interest: only detections of these classes are used (None: every class of
            the object library).
        ego_poses: optional TUM file of camera poses ``T_world_cam`` (see the module docstring).
        max_tracks_per_class: at most this many simultaneous objects per class (None: no limit).
        uncertain_centre_std_px: a track whose predicted box centre has a larger std than this
            (px) is associated by highest confidence instead of by Mahalanobis distance.
        assoc_gate_probability: chi-square (4 dof) gate of the detection association.
        assoc_centre_std_px, assoc_size_rel_std: the detection's axis-aligned box noise: centre
            std (px) and side std as a share of the side (a detector's box and the silhouette's
            min-area rectangle differ in extent).
        overlap_iou: an unmatched detection overlapping a live track of its class by more than
            this IoU does not start a new object (it re-starts that track when it is in
            detection mode).
        drift_iou: at a periodic re-detection, a tracking track whose box overlaps its matched
            detection by less than this IoU re-starts its tracker on the detection.
        max_consecutive_rejections: after this many rejected tracker boxes in a row, with the
            detector agreeing with the tracker, the filter is re-initialised from the box.
        partial_z: a tracker box whose width or height is this many predicted standard
            deviations (``sqrt(S)``) below the prediction is taken as partly hidden and does not
            update the filter (module docstring, step 4); None (the default) disables the test.
            On the rendered drone tuning seeds 0-9 it did not pay: 2.5 cost coverage and
            accuracy (4.0 -> 5.0 % of range), 4.0 was neutral (4.1 %).
        partial_boxes: what a box the tracker flags as partly hidden (``TrackResult.partial``:
            an occluder's edge cuts its silhouette) does: ``use`` (the default: an ordinary
            box), ``skip`` (no update, outcome ``partial``; the track stays in tracking mode
            and counts as seen) or ``centre`` (updates the box centre only). Either way the
            flag is reported (``LoopMeasurement.partial``, boxes.csv column ``partial``). The
            flow tracker sets the flag only with its occlusion evidence on (``tracker_config=
            {"occlusion": {"enabled": True}}``, off by default).
            On the drone tuning seeds 0-9 (ORACLE detector) holding the flagged boxes back did
            not pay (median 3.7 % of range with ``use``, 5.7 % ``skip``, docs/PIPELINE.md).
        unmeasured_boxes: the same for a box without a silhouette (``TrackResult.silhouette``
            False: the tracker carried its last box over by the flow, or a detection's start
            box could not be segmented; its size is no measurement): ``use`` (the default),
            ``centre`` (outcome ``centre_only`` when the gate accepts it) or ``skip``
            (outcome ``unmeasured``). Tuning seeds: ``skip`` 5.1 % with coverage 77 % against
            3.7 % for ``use``.
    """

    backend: BackendConfig = field(default_factory=_default_backend)
    tracker: str = "flow"
    tracker_config: Mapping[str, Any] = field(default_factory=dict)
    detector: str = "default"
    detector_config: DetectorConfig = field(default_factory=DetectorConfig)
    checks: DetectionCheckConfig = field(default_factory=DetectionCheckConfig)
    redetect_period_s: float = 5.0
    tracker_min_score: float = 0.3
    lost_after_s: float = 1.0
    protocol: bool = False
    classes_of_interest: tuple[str, ...] | None = None
    ego_poses: Path | None = None
    max_tracks_per_class: int | None = None
    uncertain_centre_std_px: float = 40.0
    assoc_gate_probability: float = 0.999
    assoc_centre_std_px: float = 4.0
    assoc_size_rel_std: float = 0.15
    overlap_iou: float = 0.3
    drift_iou: float = 0.5
    max_consecutive_rejections: int = 5
    partial_z: float | None = None
    partial_boxes: str = BOX_USE
    unmeasured_boxes: str = BOX_USE

    def __post_init__(self) -> None:
        if not self.redetect_period_s > 0:
            raise InputError(f"redetect_period_s must be > 0, got {self.redetect_period_s}")
        if not 0.0 <= self.tracker_min_score <= 1.0:
            raise InputError(f"tracker_min_score must be in [0, 1], got {self.tracker_min_score}")
        if not self.lost_after_s > 0:
            raise InputError(f"lost_after_s must be > 0, got {self.lost_after_s}")
        if not 0.0 < self.assoc_gate_probability < 1.0:
            raise InputError("assoc_gate_probability must be in (0, 1)")
        if self.max_tracks_per_class is not None and self.max_tracks_per_class < 1:
            raise InputError("max_tracks_per_class must be >= 1")
        if self.partial_z is not None and not self.partial_z > 0:
            raise InputError(f"partial_z must be > 0 or None, got {self.partial_z}")
        for name in ("partial_boxes", "unmeasured_boxes"):
            v = getattr(self, name)
            if v not in (BOX_USE, BOX_SKIP):
                raise InputError(f"{name} must be one of use, skip; got {v!r}")


# -------------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class LoopMeasurement:
    """A box the loop gave the filter of one object in one frame (a boxes.csv row).

    Attributes:
        object_id, class_name: the object.
        box: (5,) angled box ``[cx, cy, w, h, angle]`` (px, rad).
        score: the tracker's score (detector-initialised boxes: the detection's confidence).
        source: ``detector`` (the box came from a detection: tracker re-started on it) or
            ``tracker``.
        outcome: what the filter did with it: a :class:`GateStatus` value, ``initialised`` or
            ``reinitialised``.
        updated: the box updated (or started) the filter.
        partial: the tracker flagged the box as partly hidden (``TrackResult.partial``).
    """

    object_id: int
    class_name: str
    box: np.ndarray
    score: float
    source: str
    outcome: str
    updated: bool
    partial: bool = False


@dataclass(frozen=True)
class TrackEvent:
    """Something that happened to a track: ``kind`` is ``started``, ``reacquired``,
    ``detect_mode`` (tracker failed: ``reason``), ``recovered``, ``retracked`` (tracker re-started
    on a detection), ``reinitialised`` (filter restarted) or ``dropped`` (lost)."""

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
        boxes: every measurement used, as a :class:`BoxTable`, with ``box_source (k,)`` its
            source and ``box_outcome (k,)`` its filter outcome.
        box_source, box_outcome: see above.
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


# -------------------------------------------------------------------------------- geometry


def aabb_of_box(box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned extent ``[cx, cy, W, H] (4,)`` of an angled box ``(5,)`` and its Jacobian
    ``(4, 5)`` (``W = |w cos a| + |h sin a|``, ``H = |w sin a| + |h cos a|``)."""
    cx, cy, w, h, a = (float(v) for v in box)
    c, s = math.cos(a), math.sin(a)
    sc, ss = math.copysign(1.0, c), (math.copysign(1.0, s) if s != 0.0 else 0.0)
    W = abs(w * c) + abs(h * s)
    H = abs(w * s) + abs(h * c)
    J = np.zeros((4, 5))
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    J[2, 2:5] = [abs(c), abs(s), -w * s * sc + h * c * ss]
    J[3, 2:5] = [abs(s), abs(c), w * c * ss - h * s * sc]
    return np.array([cx, cy, W, H]), J


def detection_aabb(det: Detection) -> np.ndarray:
    """``[cx, cy, W, H] (4,)`` of a detection's inclusive box (``W = x1 - x0 + 1``)."""
    x0, y0, x1, y1 = (float(v) for v in det.box_xyxy)
    return np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1), x1 - x0 + 1.0, y1 - y0 + 1.0])


def _xyxy(aabb: np.ndarray) -> np.ndarray:
    cx, cy, w, h = aabb
    return np.array([cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h])


def _iou(a_xyxy: np.ndarray, b_xyxy: np.ndarray) -> float:
    ix = max(0.0, min(a_xyxy[2], b_xyxy[2]) - max(a_xyxy[0], b_xyxy[0]))
    iy = max(0.0, min(a_xyxy[3], b_xyxy[3]) - max(a_xyxy[1], b_xyxy[1]))
    inter = ix * iy
    area = lambda b: max(0.0, b[2] - b[0]) * max(0.0, b[3] - b[1])  # noqa: E731
    union = area(a_xyxy) + area(b_xyxy) - inter
    return float(inter / union) if union > 0 else 0.0


def _box_xyxy(box: np.ndarray) -> np.ndarray:
    c = box_corners(np.asarray(box, float))
    return np.array([c[:, 0].min(), c[:, 1].min(), c[:, 0].max(), c[:, 1].max()])


def measured_box_in_view(
    box: np.ndarray, meas_std: np.ndarray, camera: Camera, z_threshold: float,
    margin_px: float = 0.0,
) -> bool:
    """Whether the *measured* angled box ``box (5,)`` is fully in view: the edge z-tests of
    the paper (``sigma_u = sqrt(R_xx + R_ww / 4)``-style, :func:`raptor.filter.edge_z_scores`)
    on the measured box with the measurement noise ``R = diag(meas_std (5,) ** 2)`` instead of
    the prediction's ``S``; every z-score must reach ``z_threshold``.

    Why: the paper's z-test on the predicted box asks whether the object is fully in view
    *before* it is measured. When the filter is uncertain (after coasting, right after a
    start), ``S`` is wide and the predicted box reaches the border with an object in the
    middle of the image, so every box would be held back as possibly truncated and the track
    would stall. Once a box is measured the question is whether *that* box is cut by the
    border; a box cut by the border touches it, so it fails this test, while a complete box
    well inside passes (whether it is the right object is the chi-square gate's job).
    """
    R = np.diag(np.asarray(meas_std, dtype=np.float64).reshape(5) ** 2)
    z = edge_z_scores(np.asarray(box, dtype=np.float64).reshape(5), R, camera.width,
                      camera.height, margin_px)
    return bool(np.all(np.isfinite(z)) and float(z.min()) >= z_threshold)


def looks_partial(box: np.ndarray, z_hat: np.ndarray, S: np.ndarray, z_threshold: float) -> bool:
    """Whether the measured angled ``box (5,)`` is too short to be the whole object: its width
    or height (taken in the representation nearest the predicted box ``z_hat (5,)``) is more than
    ``z_threshold`` predicted standard deviations (``sqrt`` of the innovation covariance
    ``S (5, 5)``'s diagonal) below the prediction. One-sided: an occluder only shrinks the box
    the tracker sees."""
    z = np.asarray(z_hat, dtype=np.float64).reshape(5)
    r = box_residual(np.asarray(box, dtype=np.float64).reshape(5), z)
    sd = np.sqrt(np.maximum(np.diag(np.asarray(S, dtype=np.float64).reshape(5, 5))[2:4], 1e-12))
    zs = r[2:4] / sd
    return bool(np.all(np.isfinite(zs)) and float(zs.min()) < -z_threshold)


# -------------------------------------------------------------------------------- ego motion


def load_ego_poses(path: str | Path) -> TumTrajectory:
    """Camera poses ``T_world_cam`` from a TUM file, validated (the back-end's reader:
    :func:`raptor.pipeline.backend.load_ego_trajectory`)."""
    return load_ego_trajectory(path)


# -------------------------------------------------------------------------------- the loop


@dataclass
class _Track:
    object_id: int
    obj: ObjectClass
    ukf: PoseUKF | None
    tracker: BoxTracker | None
    t_filter: float
    t_confirmed: float
    mode: str = _MODE_TRACK
    rejections: int = 0
    last_box: np.ndarray | None = None
    cam: tuple[np.ndarray, np.ndarray] | None = None  # (R_world_cam, p_world_cam) of the state
    mirror: MirrorState = field(default_factory=MirrorState)  # twin-lean hypothesis
    # this frame's prediction (dt, camera frame before it) and the filter it was applied to,
    # and the box the filter was given (box, gate result, noise scale), for the twin-lean test
    step_dt: float = 0.0
    step_cam_prev: tuple[np.ndarray, np.ndarray] | None = None
    step_ukf: PoseUKF | None = None
    step_box: tuple[np.ndarray, GateResult] | None = None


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
        if tracker_factory is None:
            name, opts = config.tracker, dict(config.tracker_config)
            make_tracker(name, opts)  # fail early on an unknown name or bad options
            occ = opts.get("occlusion")
            if (name == "flow" and config.partial_boxes != BOX_USE
                    and not (isinstance(occ, Mapping) and occ.get("enabled"))):
                log.warning("partial_boxes=%s has no effect: the flow tracker's occlusion "
                            "evidence is off (tracker_config={'occlusion': {'enabled': True}})",
                            config.partial_boxes)

            def tracker_factory() -> BoxTracker:
                return make_tracker(name, opts)

        self._make_tracker = tracker_factory
        if config.protocol and init is None:
            raise InputError("protocol mode starts from init.csv, which is missing")
        if config.classes_of_interest is not None:
            unknown = sorted(set(config.classes_of_interest) - set(self.classes))
            if unknown:
                raise InputError(
                    f"classes of interest {unknown} are not in the object library "
                    f"({sorted(self.classes)})"
                )
        self._interest = (
            set(config.classes_of_interest) if config.classes_of_interest is not None
            else set(self.classes)
        )
        self._init = init
        self._init_done: set[int] = set()
        self._ego = load_ego_poses(config.ego_poses) if config.ego_poses is not None else None
        # the back-end owns the per-object filter logic (filter class without ego poses,
        # quadrotor up direction, upright prior, frame change); the loop drives it in two halves
        # (predict before the tracker, update after) through these helpers
        self._backend = BoxBackend(camera, self.classes, config.backend, ego=self._ego)
        self._cam_now: tuple[np.ndarray, np.ndarray] | None = None
        self._ukf_config = config.backend.ukf
        self._tracks: dict[int, _Track] = {}
        self._next_id = 0
        if init is not None:
            self._next_id = int(np.max(init.object_id)) + 1 if len(init.object_id) else 0
        self._last_detect_t = -math.inf
        self._last_frame: int | None = None
        from scipy.stats import chi2

        self._assoc_thr = float(chi2.ppf(config.assoc_gate_probability, 4))
        self.timer = StageTimer()

    # ------------------------------------------------------------------ helpers
    @property
    def tracks(self) -> dict[int, str]:
        """object_id -> ``track`` / ``detect`` (mode) / ``lost`` of every object so far."""
        return {
            oid: (STATUS_LOST if tr.ukf is None else tr.mode) for oid, tr in self._tracks.items()
        }

    def _new_ukf_box(self, obj: ObjectClass, box: np.ndarray) -> PoseUKF:
        """A filter started from one angled box (Sec. 3.1), as the back-end starts one."""
        return self._backend.filter_from_box(obj, box)

    def _first_box(self, tracker: BoxTracker, image: np.ndarray, det: Detection) -> tuple[
        np.ndarray, float, str, bool
    ]:
        """Start ``tracker`` on ``det`` and take its first angled box on the same image, its
        score (the detection's), how to use it (:meth:`_handling`) and whether the tracker
        flagged it partial."""
        tracker.init(image, np.asarray(det.box_xyxy, float))
        res = tracker.update(image, None)
        box = np.asarray(res.box, float)
        handling = self._handling(res)
        if not (np.all(np.isfinite(box)) and box[2] > 1 and box[3] > 1):
            a = detection_aabb(det)
            box = np.array([a[0], a[1], a[2], a[3], 0.0])
            handling = self.config.unmeasured_boxes
        return box, float(det.score), handling, bool(res.partial)

    def _handling(self, res: TrackResult) -> str:
        """How a tracker box updates the filter: ``use``, ``skip`` or ``centre``
        (``LoopConfig.partial_boxes`` for a partial box, ``unmeasured_boxes`` for a box
        without a silhouette)."""
        if res.partial:
            return self.config.partial_boxes
        if not res.silhouette:
            return self.config.unmeasured_boxes
        return BOX_USE

    def _apply_box(self, tr: _Track, box: np.ndarray, handling: str, partial: bool
                   ) -> tuple[str, bool, GateResult | None]:
        """Give ``box (5,)`` to ``ukf`` as ``handling`` says: ``(outcome, updated, gate)``."""
        if handling == BOX_SKIP:
            return (OUTCOME_PARTIAL if partial else "unmeasured"), False, None
        assert tr.ukf is not None
        g = self._gated_update(tr.ukf, box)
        tr.step_box = (box, g)
        return g.status.value, bool(g.updated), g

    def _predict(self, tr: _Track, t: float) -> None:
        """Predict ``tr``'s filter to ``t`` and re-express it in this frame's camera frame.

        The same per-object steps as :meth:`BoxBackend.step` before its update: the world's up
        for dynamics that use it (``quadrotor``), the prediction in the previous camera frame,
        :meth:`PoseUKF.transform_frame` with ``T_cam_now_cam_prev`` (ego poses), the upright
        prior.
        """
        assert tr.ukf is not None
        be = self._backend
        cam_prev, cam_now = tr.cam, self._cam_now
        dt = t - tr.t_filter
        tr.step_dt, tr.step_cam_prev = max(dt, 0.0), cam_prev
        tr.step_ukf, tr.step_box = tr.ukf, None
        if dt > 0:
            be.set_up_direction(tr.ukf, tr.obj, cam_prev)
            tr.ukf.predict(dt)
            tr.t_filter = t
        if cam_now is not None:
            if cam_prev is not None:
                (R_old, p_old), (R_now, p_now) = cam_prev, cam_now
                tr.ukf.transform_frame(R_now.T @ R_old, R_now.T @ (p_old - p_now))
            tr.cam = cam_now
        be.apply_upright(tr.ukf, tr.obj, cam_now)

    def _start_from_init(self, frame: Frame) -> list[TrackEvent]:
        if self._init is None:
            return []
        ev: list[TrackEvent] = []
        init = self._init
        for i in range(len(init.object_id)):
            oid = int(init.object_id[i])
            if oid in self._init_done or int(init.frame[i]) > frame.index:
                continue
            self._init_done.add(oid)
            obj = self.classes.get(str(init.class_name[i]))
            if obj is None:
                raise InputError(f"init.csv names unknown class {init.class_name[i]!r}")
            ukf = self._backend.filter_from_init(obj, init, i)
            tracker = self._make_tracker()
            tracker.init(frame.image, ukf.predict_measurement().z_hat)
            self._tracks[oid] = _Track(oid, obj, ukf, tracker, frame.timestamp, frame.timestamp,
                                       cam=self._cam_now)
            ev.append(TrackEvent(frame.index, oid, "started", "init.csv"))
        return ev

    # ------------------------------------------------------------------ one frame
    def step(self, frame: Frame) -> LoopFrameResult:
        """Process one frame (frames must come in increasing index and time order)."""
        if self._last_frame is not None and frame.index <= self._last_frame:
            raise ValueError(f"frames must increase: {frame.index} after {self._last_frame}")
        self._last_frame = frame.index
        cfg = self.config
        image, t, fi = frame.image, float(frame.timestamp), int(frame.index)
        times = {"detect": 0.0, "track": 0.0, "filter": 0.0}
        clock = time.perf_counter
        events: list[TrackEvent] = []
        meas: dict[int, LoopMeasurement] = {}
        status: dict[int, str] = {}
        predicted: dict[int, tuple[np.ndarray, np.ndarray]] = {}

        t0 = clock()
        self._cam_now = self._backend.camera_pose(t)
        init_events = self._start_from_init(frame)
        started_now = {ev.object_id for ev in init_events}
        events.extend(init_events)
        # drop tracks that coasted too long (never in protocol mode)
        for tr in self._tracks.values():
            if tr.ukf is not None and not cfg.protocol and t - tr.t_confirmed > cfg.lost_after_s:
                tr.ukf, tr.tracker, tr.mode = None, None, _MODE_TRACK
                tr.mirror.reset()
                events.append(TrackEvent(fi, tr.object_id, "dropped",
                                         f"no accepted box for {t - tr.t_confirmed:.2f} s"))
        # predict
        for oid, tr in self._tracks.items():
            if tr.ukf is None:
                continue
            self._predict(tr, t)
            pred = tr.ukf.predict_measurement()
            predicted[oid] = (pred.z_hat.copy(), pred.S.copy())
            status[oid] = STATUS_PREDICTED
        times["filter"] += clock() - t0

        # track + gate
        for oid, tr in self._tracks.items():
            if tr.ukf is None or tr.tracker is None or oid in started_now:
                if oid in started_now:
                    status[oid] = STATUS_TRACKING
                continue
            z_hat, S = predicted[oid]
            t1 = clock()
            res = tr.tracker.update(image, TrackPrior(z_hat, S))
            t2 = clock()
            times["track"] += t2 - t1
            box = np.asarray(res.box, float)
            if res.score < cfg.tracker_min_score:
                if tr.mode != _MODE_DETECT:
                    events.append(TrackEvent(fi, oid, "detect_mode",
                                             f"tracker score {res.score:.2f}"))
                tr.mode = _MODE_DETECT
                continue
            if cfg.partial_z is not None and looks_partial(box, z_hat, S, cfg.partial_z):
                # partly hidden: predict only, keep following the visible part
                times["filter"] += clock() - t2
                meas[oid] = LoopMeasurement(oid, tr.obj.name, box, float(res.score),
                                            SOURCE_TRACKER, OUTCOME_PARTIAL, False)
                tr.last_box = box
                continue
            handling = self._handling(res)
            partial = bool(res.partial)
            outcome, updated, g = self._apply_box(tr, box, handling, partial)
            times["filter"] += clock() - t2
            meas[oid] = LoopMeasurement(oid, tr.obj.name, box, float(res.score), SOURCE_TRACKER,
                                        outcome, updated, partial)
            tr.last_box = box
            if g is None:
                # held back: a partly hidden object is still seen (the track stays confirmed)
                if partial:
                    tr.t_confirmed = t
                continue
            if g.updated:
                status[oid] = STATUS_TRACKING
                tr.t_confirmed = t
                tr.rejections = 0
                if tr.mode == _MODE_DETECT:
                    events.append(TrackEvent(fi, oid, "recovered", "tracker box accepted"))
                tr.mode = _MODE_TRACK
            elif g.status in (GateStatus.REJECTED_OUTLIER, GateStatus.REJECTED_INVALID,
                              GateStatus.FILTER_DIVERGED):
                tr.rejections += 1
                if tr.mode != _MODE_DETECT:
                    events.append(TrackEvent(fi, oid, "detect_mode", f"gate: {g.status.value}"))
                tr.mode = _MODE_DETECT
            # near_edge: inside the gate but maybe truncated; keep tracking, no update

        # detection
        live = [tr for tr in self._tracks.values() if tr.ukf is not None]
        need = (
            any(tr.mode == _MODE_DETECT for tr in live)
            or not live
            or t - self._last_detect_t >= cfg.redetect_period_s
        )
        detections: list[Detection] = []
        detected = False
        if need and self.detector is not None and not cfg.protocol:
            detected = True
            self._last_detect_t = t
            t1 = clock()
            set_frame = getattr(self.detector, "set_frame", None)
            if callable(set_frame):
                set_frame(fi, t)
            raw = self.detector.detect(image)
            checked = check_detections(raw, self.camera, self.classes, cfg.checks).accepted
            detections = [d for d in checked if d.class_name in self._interest]
            times["detect"] += clock() - t1
            events.extend(self._use_detections(frame, detections, predicted, meas, status, times))

        # the twin-lean test (BackendConfig.mirror_window_s), on the filters predicted above
        t1 = clock()
        for oid in predicted:
            self._mirror(self._tracks[oid], t)
        # estimates
        estimates = [
            self._estimate(fi, t, tr, status.get(oid, STATUS_LOST), meas.get(oid))
            for oid, tr in sorted(self._tracks.items())
        ]
        times["filter"] += clock() - t1
        for k, v in times.items():
            self.timer.add(k, v)
        record = FrameRecord(fi, t, tuple(estimates), sum(times.values()))
        return LoopFrameResult(
            fi, t, record, tuple(meas[k] for k in sorted(meas)), tuple(detections), detected,
            predicted, tuple(events), times,
        )

    def _use_detections(
        self,
        frame: Frame,
        detections: list[Detection],
        predicted: Mapping[int, tuple[np.ndarray, np.ndarray]],
        meas: dict[int, LoopMeasurement],
        status: dict[int, str],
        times: dict[str, float],
    ) -> list[TrackEvent]:
        """Associate detections to tracks, re-start trackers, start / re-acquire objects."""
        from scipy.optimize import linear_sum_assignment

        cfg = self.config
        clock = time.perf_counter
        fi, t, image = frame.index, float(frame.timestamp), frame.image
        events: list[TrackEvent] = []
        t0 = clock()
        det_aabb = [detection_aabb(d) for d in detections]
        live = [oid for oid, tr in sorted(self._tracks.items())
                if tr.ukf is not None and oid in predicted]
        certain: list[int] = []
        uncertain: list[int] = []
        for oid in live:
            S = predicted[oid][1]
            std = math.sqrt(max(S[0, 0], S[1, 1], 0.0))
            (uncertain if std > cfg.uncertain_centre_std_px else certain).append(oid)
        big = 1e9
        assigned: dict[int, int] = {}  # object_id -> detection index
        outside_gate: set[int] = set()  # tracks matched beyond the association gate
        d2_all = np.full((len(live), len(detections)), np.inf)  # same class only
        for i, oid in enumerate(live):
            z_hat, S = predicted[oid]
            a, J = aabb_of_box(z_hat)
            sz = cfg.assoc_size_rel_std * a[2:4]
            Rd = np.diag([cfg.assoc_centre_std_px**2] * 2 + list(sz**2))
            Si = np.linalg.inv(J @ S @ J.T + Rd)
            for j, d in enumerate(detections):
                if d.class_name == self._tracks[oid].obj.name:
                    r = det_aabb[j] - a
                    d2_all[i, j] = float(r @ Si @ r)
        row = {oid: i for i, oid in enumerate(live)}
        if certain and detections:
            cost = np.array([d2_all[row[oid]] for oid in certain])
            cost = np.where(cost <= self._assoc_thr, cost, big)
            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
                if cost[i, j] < big:
                    assigned[certain[i]] = j
        taken = set(assigned.values())
        # a track in detection mode that the gate left unmatched takes the nearest remaining
        # detection of its class (smallest Mahalanobis distance, beyond the gate): the filter's
        # prediction, not the detector, is what failed; its filter restarts from the box
        for oid in certain:
            if oid in assigned or self._tracks[oid].mode != _MODE_DETECT:
                continue
            cands = [j for j in range(len(detections))
                     if j not in taken and np.isfinite(d2_all[row[oid], j])]
            if cands:
                j = min(cands, key=lambda k: d2_all[row[oid], k])
                assigned[oid] = j
                taken.add(j)
                outside_gate.add(oid)
        for oid in uncertain:  # too uncertain for the distance: highest confidence
            cands = [j for j, d in enumerate(detections)
                     if j not in taken and d.class_name == self._tracks[oid].obj.name]
            if cands:
                j = max(cands, key=lambda k: detections[k].score)
                assigned[oid] = j
                taken.add(j)
        times["detect"] += clock() - t0

        # matched tracks
        for oid, j in assigned.items():
            tr = self._tracks[oid]
            det = detections[j]
            if tr.mode == _MODE_TRACK and oid in meas and meas[oid].updated:
                # tracking fine: only correct drift
                assert tr.last_box is not None
                if _iou(_box_xyxy(tr.last_box), np.asarray(det.box_xyxy, float)) < cfg.drift_iou:
                    t1 = clock()
                    assert tr.tracker is not None
                    tr.tracker.init(image, np.asarray(det.box_xyxy, float))
                    times["track"] += clock() - t1
                    events.append(TrackEvent(fi, oid, "retracked", "drift from the detection"))
                continue
            events.extend(self._restart_on_detection(frame, tr, det, meas, status, times,
                                                     restart_filter=oid in outside_gate))

        # unmatched detections: overlap with a live track, re-acquire a lost one, or start
        for j, det in enumerate(detections):
            if j in taken or j in assigned.values():
                continue
            dxy = np.asarray(det.box_xyxy, float)
            overlap = None
            for oid in live:
                tr = self._tracks[oid]
                if tr.obj.name != det.class_name or oid in assigned:
                    continue
                if _iou(_xyxy(aabb_of_box(predicted[oid][0])[0]), dxy) > cfg.overlap_iou:
                    overlap = tr
                    break
            if overlap is not None:
                if overlap.mode == _MODE_DETECT:
                    assigned[overlap.object_id] = j
                    events.extend(
                        self._restart_on_detection(frame, overlap, det, meas, status, times)
                    )
                continue
            obj = self.classes[det.class_name]
            n_live = sum(1 for tr in self._tracks.values()
                         if tr.ukf is not None and tr.obj.name == obj.name)
            if cfg.max_tracks_per_class is not None and n_live >= cfg.max_tracks_per_class:
                continue
            lost = [tr for tr in self._tracks.values()
                    if tr.ukf is None and tr.obj.name == obj.name]
            t1 = clock()
            tracker = self._make_tracker()
            box, score, _, _ = self._first_box(tracker, image, det)
            t2 = clock()
            ukf = self._new_ukf_box(obj, box)
            times["track"] += t2 - t1
            times["filter"] += clock() - t2
            if lost:
                tr = max(lost, key=lambda x: x.t_confirmed)
                tr.ukf, tr.tracker, tr.mode, tr.rejections = ukf, tracker, _MODE_TRACK, 0
                tr.mirror.reset()
                tr.t_filter = tr.t_confirmed = t
                tr.cam = self._cam_now
                outcome, kind = OUTCOME_REINITIALISED, "reacquired"
            else:
                oid = self._next_id
                self._next_id += 1
                tr = _Track(oid, obj, ukf, tracker, t, t, cam=self._cam_now)
                self._tracks[oid] = tr
                outcome, kind = OUTCOME_INITIALISED, "started"
            tr.last_box = box
            meas[tr.object_id] = LoopMeasurement(tr.object_id, obj.name, box, score,
                                                 SOURCE_DETECTOR, outcome, True)
            status[tr.object_id] = STATUS_TRACKING
            events.append(TrackEvent(fi, tr.object_id, kind, "detection"))
        return events

    def _restart_on_detection(
        self,
        frame: Frame,
        tr: _Track,
        det: Detection,
        meas: dict[int, LoopMeasurement],
        status: dict[int, str],
        times: dict[str, float],
        restart_filter: bool = False,
    ) -> list[TrackEvent]:
        """A track in detection mode matched ``det``: re-start its tracker there and apply the
        tracker's first box (re-initialising the filter from it when ``restart_filter`` or when
        the gate keeps rejecting)."""
        clock = time.perf_counter
        fi, t = frame.index, float(frame.timestamp)
        assert tr.ukf is not None
        t1 = clock()
        tracker = tr.tracker if tr.tracker is not None else self._make_tracker()
        box, score, handling, partial = self._first_box(tracker, frame.image, det)
        tr.tracker = tracker
        t2 = clock()
        times["track"] += t2 - t1
        events = [TrackEvent(fi, tr.object_id, "retracked", "detection")]
        outcome, updated, g = self._apply_box(tr, box, handling, partial)
        if g is not None and not updated and g.status is not GateStatus.NEAR_EDGE:
            tr.rejections += 1
            n_max = max(1, self.config.max_consecutive_rejections)
            soft = (self._backend.soften(tr.ukf, tr.obj, box)
                    if not restart_filter and tr.rejections >= n_max
                    and g.status is not GateStatus.FILTER_DIVERGED else None)
            if soft is not None:
                # the estimate was over-confident, not lost (BackendConfig.soften_before_reinit)
                tr.ukf, tr.rejections = soft, 0
                outcome, updated = OUTCOME_SOFTENED, True
                events.append(TrackEvent(fi, tr.object_id, "softened",
                                         "gate kept rejecting boxes the detector confirms"))
            elif restart_filter or tr.rejections >= n_max:
                tr.ukf = self._new_ukf_box(tr.obj, box)
                tr.t_filter = t
                tr.cam = self._cam_now
                tr.rejections = 0
                outcome, updated = OUTCOME_REINITIALISED, True
                events.append(TrackEvent(fi, tr.object_id, "reinitialised",
                                         "gate kept rejecting boxes the detector confirms"))
        times["filter"] += clock() - t2
        if updated:
            tr.t_confirmed = t
            tr.rejections = 0 if outcome != OUTCOME_REINITIALISED else tr.rejections
            status[tr.object_id] = STATUS_TRACKING
        tr.mode = _MODE_TRACK
        tr.last_box = box
        meas[tr.object_id] = LoopMeasurement(tr.object_id, tr.obj.name, box, score,
                                             SOURCE_DETECTOR, outcome, updated, partial)
        return events

    def _gated_update(self, ukf: PoseUKF, box: np.ndarray) -> GateResult:
        """Gate and apply ``box`` with the truncated-box rule (see :func:`measured_box_in_view`).

        The filter's gate runs the paper's edge z-tests on the *predicted* box and ``S``. A
        ``near_edge`` outcome (inside the chi-square gate) is re-tested on the *measured* box
        with the measurement noise ``R``: when that box is fully in view by the same z
        threshold, the object is not truncated and the box updates the filter; otherwise (the
        box touches the border, so it may be cut) it does not.
        """
        g = ukf.update(box)
        if g.status is GateStatus.NEAR_EDGE and not g.updated:
            cfg = self._ukf_config
            if measured_box_in_view(box, np.asarray(ukf.obj.noise.meas_std, float), self.camera,
                                    cfg.gate.edge_z, cfg.gate.edge_margin_px):
                g = ukf.update(box, force=True)
        return g

    def _mirror(self, tr: _Track, t: float) -> None:
        """Run the back-end's twin-lean test (:meth:`BoxBackend.mirror_step`) on ``tr`` after
        this frame's update; a filter that was re-started or dropped this frame drops its twin.
        """
        be = self._backend
        if (tr.ukf is None or tr.ukf is not tr.step_ukf
                or not be.mirror_enabled(tr.ukf, tr.obj, tr.cam)):
            tr.mirror.reset()
            return
        box, res = tr.step_box if tr.step_box is not None else (None, None)
        tr.ukf = be.mirror_step(tr.mirror, tr.ukf, tr.obj, t, tr.step_dt, tr.step_cam_prev,
                                tr.cam, box, res)

    def _estimate(
        self, frame: int, t: float, tr: _Track, status: str, m: LoopMeasurement | None
    ) -> ObjectEstimate:
        outcome = None if m is None else m.outcome
        nan3, nan4 = np.full(3, np.nan), np.full(4, np.nan)
        if tr.ukf is None:
            return ObjectEstimate(frame, t, tr.object_id, tr.obj.name, STATUS_LOST, nan3, nan4,
                                  nan3, nan3, None, outcome, math.nan)
        x, P = reported_state(tr.ukf, tr.mirror)  # the twin-lean mixture's covariance
        d = np.sqrt(np.diag(P))
        return ObjectEstimate(
            frame, t, tr.object_id, tr.obj.name, status, x[0:3].copy(), x[6:10].copy(),
            d[0:3].copy(), d[6:9].copy(), None, outcome, math.nan,
        )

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
        timer = self.timer
        clock = time.perf_counter
        est: list[ObjectEstimate] = []
        rows: list[tuple[int, float, LoopMeasurement]] = []
        n_frames = detect_frames = 0
        events: dict[str, int] = {}
        start = clock()
        frames: Iterable[Frame] = source
        if progress is not None:
            frames = progress(frames)
        it = iter(frames)
        try:
            while True:
                t0 = clock()
                try:
                    frame = next(it)
                except StopIteration:
                    break
                t_read = clock() - t0
                timer.add("io", t_read)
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
                n_frames += 1
                detect_frames += int(res.detected)
                est.extend(res.record.estimates)
                rows.extend((res.frame, res.timestamp, m) for m in res.measurements)
                for ev in res.events:
                    events[ev.kind] = events.get(ev.kind, 0) + 1
        finally:
            for sink in sinks:
                sink.close()
        wall = clock() - start
        poses = _pose_table(est)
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
        skipped = tuple(getattr(source, "skipped", ()) or ())
        summary = LoopSummary(
            frames=n_frames,
            skipped=len(skipped),
            detect_frames=detect_frames,
            objects=len(self._tracks),
            rows_tracking=int(np.sum(st == STATUS_TRACKING)),
            rows_predicted=int(np.sum(st == STATUS_PREDICTED)),
            rows_lost=int(np.sum(st == STATUS_LOST)),
            measurements_tracker=int(np.sum(source_col == SOURCE_TRACKER)),
            measurements_detector=int(np.sum(source_col == SOURCE_DETECTOR)),
            events=events,
        )
        return LoopResult(
            poses=poses,
            boxes=boxes,
            box_source=source_col,
            box_outcome=np.array([r[2].outcome for r in rows], dtype=np.str_),
            summary=summary,
            timing=tuple(timer.all_stats()),
            skipped=skipped,
            wall_s=wall,
        )


def _pose_table(est: list[ObjectEstimate]) -> PoseTable:
    m = len(est)
    return PoseTable(
        frame=np.array([e.frame for e in est], dtype=np.int64),
        timestamp=np.array([e.timestamp for e in est], dtype=np.float64),
        object_id=np.array([e.object_id for e in est], dtype=np.int64),
        class_name=np.array([e.class_name for e in est], dtype=np.str_),
        position=np.array([e.position for e in est], dtype=np.float64).reshape(m, 3),
        quat_xyzw=np.array([e.quat_xyzw for e in est], dtype=np.float64).reshape(m, 4),
        status=np.array([e.status for e in est], dtype=np.str_),
        position_std=np.array([e.position_std for e in est], dtype=np.float64).reshape(m, 3),
        rotation_std=np.array([e.rotation_std for e in est], dtype=np.float64).reshape(m, 3),
    )


# -------------------------------------------------------------------------------- sinks


class PoseCsvSink:
    """poses.csv written as the run goes (flushed every frame: a killed run leaves a readable
    file of the frames done)."""

    stage = "io"

    def __init__(self, path: str | Path) -> None:
        from raptor.pipeline.writers import PoseWriter

        self.path = Path(path)
        self._writer = PoseWriter(self.path)

    @property
    def rows(self) -> int:
        return self._writer.rows

    def write(self, frame: Frame, result: LoopFrameResult) -> None:
        self._writer.write_frame(result.record)

    def close(self) -> None:
        self._writer.close()


#: Columns of the loop's boxes.csv: the contract's, plus the measurement's source, outcome and
#: the tracker's partial-occlusion flag (0 / 1).
LOOP_BOX_COLUMNS: tuple[str, ...] = (
    "frame", "timestamp", "object_id", "class", "cx", "cy", "w", "h", "angle", "score",
    "source", "outcome", "partial",
)


class BoxCsvSink:
    """OUT/boxes.csv: every measurement the loop gave a filter, with its ``source`` (detector |
    tracker), ``outcome`` and ``partial`` (0 / 1) columns after the contract's; written and
    flushed per frame."""

    stage = "io"

    def __init__(self, path: str | Path) -> None:
        from raptor.io import format_float, format_timestamp

        self._ff, self._ft = format_float, format_timestamp
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rows = 0
        self._fh: Any = open(self.path, "w", encoding="utf-8", newline="\n")
        self._fh.write(",".join(LOOP_BOX_COLUMNS) + "\n")
        self._fh.flush()

    def write(self, frame: Frame, result: LoopFrameResult) -> None:
        if self._fh is None:
            raise ValueError(f"{self.path} is closed")
        ff = self._ff
        for m in result.measurements:
            cells = [str(result.frame), self._ft(result.timestamp), str(m.object_id),
                     m.class_name, *(ff(float(v)) for v in m.box), ff(m.score), m.source,
                     m.outcome, str(int(m.partial))]
            self._fh.write(",".join(cells) + "\n")
            self.rows += 1
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class OverlaySink:
    """Draws each frame's state (projected 3D box, the measured angled box, class, uncertainty)
    into an overlay video and/or a window.

    Args:
        camera, classes: to project the objects.
        video: the overlay video path (None: no video).
        fps: its frame rate.
        show: also show a window (``q`` / Esc stops showing).
    """

    stage = "overlay"

    def __init__(
        self,
        camera: Camera,
        classes: Mapping[str, ObjectClass],
        video: str | Path | None = None,
        fps: float = 30.0,
        show: bool = False,
    ) -> None:
        from raptor.pipeline.overlay import OverlayVideoWriter

        self.camera = camera
        self.classes = dict(classes)
        self.writer = (
            OverlayVideoWriter(video, fps, (camera.width, camera.height))
            if video is not None else None
        )
        self.show = show
        self.frames = 0
        self._t_prev: float | None = None

    @property
    def path(self) -> Path | None:
        return None if self.writer is None else Path(self.writer.path)

    def items(self, result: LoopFrameResult) -> list[Any]:
        """The :class:`~raptor.pipeline.overlay.OverlayItem` list of one frame."""
        from raptor.pipeline.overlay import OverlayItem

        by_oid = {m.object_id: m for m in result.measurements}
        out = []
        for e in result.record.estimates:
            obj = self.classes.get(e.class_name)
            m = by_oid.get(e.object_id)
            pred = result.predicted.get(e.object_id)
            lost = e.status == STATUS_LOST
            cov = None if lost else np.diag(np.asarray(e.position_std, float) ** 2)
            kw: dict[str, Any] = dict(
                p_cam_obj=None if lost else e.position,
                q_cam_obj=None if lost else e.quat_xyzw,
                box=None if m is None else m.box,
                box_source=None if m is None else m.source,
                status=e.status,
                position_cov=cov,
                predicted_box=None if pred is None else pred[0],
                box_cov=None if pred is None else pred[1],
                score=None if m is None else m.score,
            )
            if obj is not None:
                out.append(OverlayItem.for_class(obj, e.object_id, **kw))
            else:
                out.append(OverlayItem(class_name=e.class_name, object_id=e.object_id, **kw))
        return out

    def write(self, frame: Frame, result: LoopFrameResult) -> None:
        from raptor.pipeline.overlay import draw_overlay
        from raptor.pipeline.overlay import show as show_window

        text = f"frame {result.frame}  t {result.timestamp:.2f} s" + (
            "  [detect]" if result.detected else ""
        )
        img = draw_overlay(frame.image, self.camera, self.items(result), text=text)
        if self.writer is not None:
            self.writer.write(img)
        if self.show:
            key = show_window(img)
            if key in (ord("q"), 27):
                self.show = False
        self.frames += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
