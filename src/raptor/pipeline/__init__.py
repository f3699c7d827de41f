"""Runners that turn measurements into poses.

* :func:`track_boxes` / :class:`BoxBackend`: the boxes-only back-end (one UKF per object).
* :class:`PoseWriter`, :func:`write_tum_files`: incremental poses.csv and TUM trajectories.
"""

from raptor.pipeline.backend import (
    OUTCOME_IGNORED,
    OUTCOME_INITIALISED,
    OUTCOME_REINITIALISED,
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
from raptor.pipeline.writers import POSE_COLUMNS, STD_COLUMNS, PoseWriter, write_tum_files

__all__ = [
    "OUTCOME_IGNORED",
    "OUTCOME_INITIALISED",
    "OUTCOME_REINITIALISED",
    "POSE_COLUMNS",
    "STATUS_LOST",
    "STATUS_PREDICTED",
    "STATUS_TRACKING",
    "STD_COLUMNS",
    "BackendConfig",
    "BoxBackend",
    "FrameRecord",
    "GateLog",
    "Measurement",
    "ObjectEstimate",
    "PoseWriter",
    "TrackingResult",
    "TrackingSummary",
    "TrackingTiming",
    "group_boxes",
    "iter_frames",
    "make_backend",
    "track_boxes",
    "write_tum_files",
]
