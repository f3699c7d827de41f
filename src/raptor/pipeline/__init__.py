"""Runners that turn measurements into poses.

* :class:`ObjectTrack` (:mod:`raptor.pipeline.track`): one object's filter and its life cycle,
  shared by both runners; :class:`BackendConfig` / :class:`LoopConfig` (:mod:`.config`).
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
    BoxBackend,
    FrameRecord,
    GateLog,
    Measurement,
    TrackingResult,
    TrackingSummary,
    TrackingTiming,
    group_boxes,
    iter_frames,
    make_backend,
    track_boxes,
)
from raptor.pipeline.config import (
    AssociationConfig,
    BackendConfig,
    CameraNoise,
    LoopConfig,
    MirrorTest,
    UprightPrior,
)
from raptor.pipeline.ego import load_ego_trajectory, resolve_ego_poses
from raptor.pipeline.loop import (
    ImageLoop,
    LoopFrameResult,
    LoopMeasurement,
    LoopResult,
    LoopSink,
    LoopSummary,
    Mode,
    Source,
    TrackEvent,
)
from raptor.pipeline.oracle import OracleDetector, oracle_detector
from raptor.pipeline.overlay import OverlayItem, OverlayVideoWriter, draw_overlay, show
from raptor.pipeline.sinks import BoxCsvSink, OverlaySink, PoseCsvSink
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
from raptor.pipeline.track import FilterSetup, ObjectEstimate, ObjectTrack, Outcome, Status
from raptor.pipeline.writers import POSE_COLUMNS, STD_COLUMNS, PoseWriter, write_tum_files

_LAZY_ROS = ("BagSource", "write_image_bag", "write_pose_bag", "list_topics")


def __getattr__(name: str) -> Any:
    """The ROS bag names, imported on first use (rosbags is an optional extra)."""
    if name in _LAZY_ROS:
        from raptor.pipeline import rosbag

        return getattr(rosbag, name)
    raise AttributeError(f"module 'raptor.pipeline' has no attribute {name!r}")


__all__ = [
    "POSE_COLUMNS",
    "STD_COLUMNS",
    "AssociationConfig",
    "BackendConfig",
    "BagSource",
    "BoxBackend",
    "BoxCsvSink",
    "CameraNoise",
    "CameraSource",
    "FilterSetup",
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
    "MirrorTest",
    "Mode",
    "ObjectEstimate",
    "ObjectTrack",
    "OracleDetector",
    "Outcome",
    "OverlayItem",
    "OverlaySink",
    "OverlayVideoWriter",
    "PoseCsvSink",
    "PoseWriter",
    "SequenceSource",
    "SkippedFrame",
    "Source",
    "StageStats",
    "StageTimer",
    "Status",
    "TrackEvent",
    "TrackingResult",
    "TrackingSummary",
    "TrackingTiming",
    "UprightPrior",
    "VideoSource",
    "draw_overlay",
    "group_boxes",
    "iter_frames",
    "list_topics",
    "load_ego_trajectory",
    "make_backend",
    "open_source",
    "oracle_detector",
    "resolve_ego_poses",
    "show",
    "track_boxes",
    "write_image_bag",
    "write_pose_bag",
    "write_tum_files",
]
