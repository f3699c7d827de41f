"""What the image loop (:mod:`raptor.pipeline.loop`) reports: each frame's
:class:`LoopFrameResult` (its measurements, detections, events), a run's :class:`LoopResult` and
:class:`LoopSummary`, and the :class:`LoopSink` protocol of what receives the frames' results."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

import numpy as np

from raptor.frontend.detect import Detection
from raptor.io import BoxTable, PoseTable
from raptor.pipeline.backend import FrameRecord
from raptor.pipeline.frames import Frame, SkippedFrame
from raptor.pipeline.timing import StageStats
from raptor.pipeline.track import ObjectEstimate, Outcome, Status, pose_table

__all__ = ["LoopFrameResult", "LoopMeasurement", "LoopResult", "LoopSink", "LoopSummary", "Mode",
           "RunLog", "Source", "TrackEvent"]


class Source(StrEnum):
    """Where a measurement came from (boxes.csv ``source`` column)."""

    DETECTOR = "detector"  #: a detection: the tracker was (re-)started on it
    TRACKER = "tracker"  #: the tracker's box on a running track
    RECORDED = "recorded"  #: a recorded box (boxes mode), drawn on an overlay
    INIT_BOX = "init_box"  #: an init box (``--init-box``): the tracker and filter started on it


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
    measurements_init_box: int = 0
    reacquired_by_tracker: int = 0

    def text(self) -> str:
        """A few human-readable lines."""
        ev = ", ".join(f"{k} {v}" for k, v in sorted(self.events.items())) or "none"
        return "\n".join([
            f"frames: {self.frames} ({self.skipped} unreadable skipped), detection ran on "
            f"{self.detect_frames}; objects: {self.objects}",
            f"rows: {self.rows_tracking} tracking, {self.rows_predicted} predicted, "
            f"{self.rows_lost} lost",
            f"boxes used: {self.measurements_tracker} from the tracker, "
            f"{self.measurements_detector} from the detector"
            + (f", {self.measurements_init_box} init box(es) (objects started without the "
               f"detector; re-acquired by their own tracker {self.reacquired_by_tracker} "
               "time(s))" if self.measurements_init_box else ""),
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


@dataclass
class RunLog:
    """Everything a run produced so far (the loop adds each frame's result)."""

    frames: int = 0
    detect_frames: int = 0
    estimates: list[ObjectEstimate] = field(default_factory=list)
    rows: list[tuple[int, float, LoopMeasurement]] = field(default_factory=list)
    events: dict[str, int] = field(default_factory=dict)
    tracker_reacquired: int = 0

    def add(self, res: LoopFrameResult) -> None:
        self.frames += 1
        self.detect_frames += int(res.detected)
        self.estimates.extend(res.record.estimates)
        self.rows.extend((res.frame, res.timestamp, m) for m in res.measurements)
        for ev in res.events:
            self.events[ev.kind] = self.events.get(ev.kind, 0) + 1
            self.tracker_reacquired += int(ev.kind == "reacquired" and ev.reason == "tracker")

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
            measurements_init_box=int(np.sum(source_col == Source.INIT_BOX)),
            reacquired_by_tracker=self.tracker_reacquired,
        )
        return LoopResult(
            poses=poses, boxes=boxes, box_source=source_col,
            box_outcome=np.array([r[2].outcome for r in rows], dtype=np.str_),
            summary=summary, timing=timing, skipped=skipped, wall_s=wall,
        )
