"""Runners that turn measurements into poses.

* :func:`track_boxes` / :class:`BoxBackend`: the boxes-only back-end (one UKF per object).
* :class:`PoseWriter`, :func:`write_tum_files`: incremental poses.csv and TUM trajectories.
* :class:`ImageLoop` / :class:`LoopConfig`: the whole image loop (detect, track, gate, re-detect);
  sinks :class:`PoseCsvSink`, :class:`BoxCsvSink`, :class:`OverlaySink`.
* frame sources (:func:`open_source`, :class:`SequenceSource`, :class:`FolderSource`,
  :class:`VideoSource`, :class:`CameraSource`; ``BagSource``, ``write_image_bag``,
  ``write_pose_bag`` load rosbags lazily), overlays and the :class:`StageTimer`.
"""

from typing import Any

from raptor.pipeline.backend import (
    OUTCOME_IGNORED,
    OUTCOME_INITIALISED,
    OUTCOME_REINITIALISED,
    OUTCOME_SOFTENED,
    STATUS_LOST,
    STATUS_PREDICTED,
    STATUS_TRACKING,
    BackendConfig,
    BoxBackend,
    FrameRecord,
    GateLog,
    Measurement,
    ObjectEstimate,
    TrackingResult,
    TrackingSummary,
    TrackingTiming,
    group_boxes,
    iter_frames,
    make_backend,
    track_boxes,
)
from raptor.pipeline.loop import (
    SOURCE_DETECTOR,
    SOURCE_TRACKER,
    BoxCsvSink,
    ImageLoop,
    LoopConfig,
    LoopFrameResult,
    LoopMeasurement,
    LoopResult,
    LoopSink,
    LoopSummary,
    OverlaySink,
    PoseCsvSink,
    TrackEvent,
)
from raptor.pipeline.oracle import OracleDetector, oracle_detector
from raptor.pipeline.overlay import OverlayItem, OverlayVideoWriter, draw_overlay, show
from raptor.pipeline.sources import (
    CameraSource,
    FolderSource,
    Frame,
    FrameSource,
    SequenceSource,
    SkippedFrame,
    VideoSource,
    open_source,
)
from raptor.pipeline.timing import StageStats, StageTimer
from raptor.pipeline.writers import POSE_COLUMNS, STD_COLUMNS, PoseWriter, write_tum_files

_LAZY_ROS = ("BagSource", "write_image_bag", "write_pose_bag", "list_topics")


def __getattr__(name: str) -> Any:
    """The ROS bag names, imported on first use (rosbags is an optional extra)."""
    if name in _LAZY_ROS:
        from raptor.pipeline import rosbag

        return getattr(rosbag, name)
    raise AttributeError(f"module 'raptor.pipeline' has no attribute {name!r}")


__all__ = [
    "OUTCOME_IGNORED",
    "OUTCOME_INITIALISED",
    "OUTCOME_REINITIALISED",
    "OUTCOME_SOFTENED",
    "POSE_COLUMNS",
    "SOURCE_DETECTOR",
    "SOURCE_TRACKER",
    "STATUS_LOST",
    "STATUS_PREDICTED",
    "STATUS_TRACKING",
    "STD_COLUMNS",
    "BackendConfig",
    "BagSource",
    "BoxBackend",
    "BoxCsvSink",
    "CameraSource",
    "FolderSource",
    "Frame",
    "FrameRecord",
    "FrameSource",
    "GateLog",
    "ImageLoop",
    "LoopConfig",
    "LoopFrameResult",
    "LoopMeasurement",
    "LoopResult",
    "LoopSink",
    "LoopSummary",
    "Measurement",
    "ObjectEstimate",
    "OracleDetector",
    "OverlayItem",
    "OverlaySink",
    "OverlayVideoWriter",
    "PoseCsvSink",
    "PoseWriter",
    "SequenceSource",
    "SkippedFrame",
    "StageStats",
    "StageTimer",
    "TrackEvent",
    "TrackingResult",
    "TrackingSummary",
    "TrackingTiming",
    "VideoSource",
    "draw_overlay",
    "group_boxes",
    "iter_frames",
    "list_topics",
    "make_backend",
    "open_source",
    "oracle_detector",
    "show",
    "track_boxes",
    "write_image_bag",
    "write_pose_bag",
    "write_tum_files",
]
