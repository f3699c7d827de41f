"""Settings of the two runners: :class:`BackendConfig` (the per-object filter and its life
cycle, shared by both) and :class:`LoopConfig` (the image loop around it).

Each concept has one owner: the life cycle (``lost_after_s``, ``max_consecutive_rejections``)
and the ego poses are the back-end's, and the image loop reads them from
``LoopConfig.backend``. Invalid values raise :class:`~raptor.errors.InputError` when the
config is built.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from raptor.errors import InputError
from raptor.filter import GateConfig, UKFConfig
from raptor.frontend.detect.checks import DetectionCheckConfig
from raptor.objects import CameraAttitude


def _check_non_negative(owner: object, *names: str) -> None:
    for name in names:
        v = getattr(owner, name)
        if not (math.isfinite(v) and v >= 0.0):
            raise InputError(f"{type(owner).__name__}.{name} must be a finite number >= 0, "
                             f"not {v}")


@dataclass(frozen=True)
class CameraNoise:
    """The camera's own motion when its poses are unknown, added in quadrature to every
    class's noise (the apparent motion of an object is its own plus the camera's).

    Attributes:
        accel_std: white-noise acceleration density (m/s^2/sqrt(Hz)), added to ``accel_std``.
        ang_accel_std: the same for the angular acceleration (rad/s^2/sqrt(Hz)).
        vel_std: typical speed of the camera (m/s), added to the initial velocity std-dev (a
            track starts with zero apparent velocity, but a moving camera gives a static
            object one).
        angvel_std: typical angular rate of the camera (rad/s), added to the initial
            angular-rate std-dev.
    """

    accel_std: float = 1.0
    ang_accel_std: float = 0.3
    vel_std: float = 0.3
    angvel_std: float = 0.3

    def __post_init__(self) -> None:
        _check_non_negative(self, *(f.name for f in fields(self)))


@dataclass(frozen=True)
class UprightPrior:
    """The upright prior applied once per frame to every class with an ``up`` axis
    (:meth:`PoseUKF.update_upright`).

    Attributes:
        std: its std-dev (rad); ``inf`` disables it.
        world_up: (3,) the world frame's up direction (with ego poses; z up by default).
        camera: without ego poses, what is assumed about the camera's attitude
            (:class:`~raptor.objects.CameraAttitude`): ``level`` (the world's up is camera
            ``-y``: a hovering drone's camera), ``no_roll`` (the world's up is in the camera's
            y-z plane, at an unknown pitch: a camera looking down at a table), ``free``
            (no prior); None: each class's ``camera_attitude`` (objects.yaml).
        no_roll_std: the std-dev (rad) of the ``no_roll`` prior on the up axis's component
            along camera x: how far a hand-held camera rolls, for an object standing upright.
    """

    std: float = 0.3
    world_up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    camera: CameraAttitude | None = None
    no_roll_std: float = 0.05

    def __post_init__(self) -> None:
        for name in ("std", "no_roll_std"):
            if not getattr(self, name) > 0:
                raise InputError(f"UprightPrior.{name} must be > 0 (inf disables it), "
                                 f"not {getattr(self, name)}")
        if self.camera is not None:
            try:
                object.__setattr__(self, "camera", CameraAttitude(self.camera))
            except ValueError:
                raise InputError(
                    f"UprightPrior.camera must be one of {', '.join(CameraAttitude)} or None, "
                    f"not {self.camera!r}") from None


@dataclass(frozen=True)
class MirrorTest:
    """The mirrored-lean test (:mod:`raptor.pipeline.track`) for classes whose dynamics couples
    the lean to the motion (``quadrotor``) and whose up is known.

    Attributes:
        window_s: how long (s) a twin with the lean mirrored in the line of sight runs beside
            the filter before the two are compared (closed on the first frame with a box
            after that); 0 disables the test.
        margin: the log-likelihood margin (natural log) by which the twin must explain the
            window's boxes better to replace the filter.
        min_separation: a twin is started only when it is at least this far (rad) from the
            filter's lean (twice the lean along the line of sight).
        twin_vel_std: std-dev (m/s) added to the twin's velocity along the line of sight when
            it starts (the filter's velocity is what its own lean implied); 0 keeps it.
    """

    window_s: float = 0.5
    margin: float = 3.0
    min_separation: float = 0.1
    twin_vel_std: float = 1.0

    def __post_init__(self) -> None:
        _check_non_negative(self, *(f.name for f in fields(self)))


@dataclass(frozen=True)
class BackendConfig:
    """Settings of the per-object filter and its life cycle (:mod:`raptor.pipeline.backend`).

    Attributes:
        ukf: the filter's settings.
        lost_after_s: an object with no accepted box for longer than this (seconds) is reported
            ``lost`` and its next box re-initialises it; ``inf`` never drops an object.
        use_init: start objects from init.csv rows: True (required), False (ignore init.csv,
            start every object from its first box), None (when the sequence has one).
        reacquire: re-initialise a lost object from its next box (otherwise it stays lost).
        max_consecutive_rejections: after this many boxes of an object in a row that do not
            update the filter, the filter (not the boxes) is taken to be wrong: it is softened
            or re-initialised from the last box; 0 disables the rule.
        soften_before_reinit: on such a run, first add the class's initial uncertainty back to
            the filter and try the box again (outcome ``softened``); only when that fails too
            is the filter re-initialised from the box.
        init_min_pos_std, init_min_rot_std: floors (m, rad) on the uncertainty that init.csv's
            ``std_*`` columns state for an initial pose (the filter's box model only
            approximates the object).
        dynamics: a dynamics-registry name used for every object instead of its class's own.
        record_covariance: keep the (12, 12) covariance of every row in the result (for NEES).
        ego_poses: camera poses ``T_world_cam`` (TUM file): the filter then tracks each object's
            motion in the world; None: the camera's motion is unknown (see ``camera_noise``).
        camera_noise: without ego poses, the camera's own motion (:class:`CameraNoise`); a
            ``static`` class then moves with ``constant_velocity``.
        upright: the upright prior (:class:`UprightPrior`).
        mirror: the mirrored-lean test (:class:`MirrorTest`).
    """

    ukf: UKFConfig = field(default_factory=UKFConfig)
    lost_after_s: float = 1.0
    use_init: bool | None = None
    reacquire: bool = True
    max_consecutive_rejections: int = 5
    soften_before_reinit: bool = True
    init_min_pos_std: float = 0.001
    init_min_rot_std: float = 0.01
    dynamics: str | None = None
    record_covariance: bool = True
    ego_poses: Path | None = None
    camera_noise: CameraNoise = field(default_factory=CameraNoise)
    upright: UprightPrior = field(default_factory=UprightPrior)
    mirror: MirrorTest = field(default_factory=MirrorTest)

    def __post_init__(self) -> None:
        if not self.lost_after_s > 0:
            raise InputError(f"lost_after_s must be > 0 seconds, not {self.lost_after_s}")
        if self.max_consecutive_rejections < 0:
            raise InputError("max_consecutive_rejections must be >= 0 (0 disables the rule), "
                             f"not {self.max_consecutive_rejections}")
        _check_non_negative(self, "init_min_pos_std", "init_min_rot_std")


def _image_backend() -> BackendConfig:
    # an image front-end may return boxes cut by the border, and its boxes there are unreliable
    # (docs/FILTER.md, "Boxes cut by the border"): do not update with them
    return BackendConfig(ukf=UKFConfig(gate=GateConfig(update_near_edge=False,
                                                       partial_near_edge=False)))


@dataclass(frozen=True)
class AssociationConfig:
    """How detections are matched to tracks (:func:`raptor.pipeline.associate.associate`).

    Attributes:
        gate_probability: chi-square (4 dof) gate on the Mahalanobis distance between a
            detection's axis-aligned box and the track's predicted extent.
        centre_std_px, size_rel_std: the detection's axis-aligned box noise: centre std (px)
            and side std as a share of the side.
        uncertain_centre_std_px: a track whose predicted box centre has a larger std (px) takes
            the highest-confidence detection of its class instead of the nearest.
        overlap_iou: an unmatched detection overlapping a live track of its class by more than
            this IoU does not start a new object.
        drift_iou: at a periodic re-detection, a tracking track whose box overlaps its matched
            detection by less than this IoU re-starts its tracker on the detection.
    """

    gate_probability: float = 0.999
    centre_std_px: float = 4.0
    size_rel_std: float = 0.15
    uncertain_centre_std_px: float = 40.0
    overlap_iou: float = 0.3
    drift_iou: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.gate_probability < 1.0:
            raise InputError("association gate_probability must be in (0, 1), not "
                             f"{self.gate_probability}")
        _check_non_negative(self, "centre_std_px", "size_rel_std", "uncertain_centre_std_px")
        for name in ("overlap_iou", "drift_iou"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise InputError(f"association {name} must be in [0, 1], not "
                                 f"{getattr(self, name)}")


@dataclass(frozen=True)
class LoopConfig:
    """Settings of the image loop (:mod:`raptor.pipeline.loop`).

    Attributes:
        backend: the per-object filter and its life cycle (``lost_after_s``,
            ``max_consecutive_rejections``, ``ego_poses``, ...). The default does not update
            with ``near_edge`` boxes unless the measured box is fully in view.
        tracker: tracker registry name (:func:`raptor.frontend.track.make_tracker`).
        tracker_config: the tracker's options.
        checks: detection checks (confidence, aspect ratio, edge margin).
        association: matching detections to tracks (:class:`AssociationConfig`).
        redetect_period_s: periodic re-detection (seconds); ``inf`` only detects when needed.
        tracker_min_score: a tracker box with a lower score is not used and the track goes to
            detection mode.
        protocol: NOCS / 6-PACK protocol mode: start from init.csv, no detection, never drop.
        classes_of_interest: only detections of these classes are used (None: every class).
        max_tracks_per_class: at most this many simultaneous objects per class (None: no limit).
    """

    backend: BackendConfig = field(default_factory=_image_backend)
    tracker: str = "flow"
    tracker_config: Mapping[str, Any] = field(default_factory=dict)
    checks: DetectionCheckConfig = field(default_factory=DetectionCheckConfig)
    association: AssociationConfig = field(default_factory=AssociationConfig)
    redetect_period_s: float = 5.0
    tracker_min_score: float = 0.3
    protocol: bool = False
    classes_of_interest: tuple[str, ...] | None = None
    max_tracks_per_class: int | None = None

    def __post_init__(self) -> None:
        if not self.redetect_period_s > 0:
            raise InputError(f"redetect_period_s must be > 0 seconds, not "
                             f"{self.redetect_period_s}")
        if not 0.0 <= self.tracker_min_score <= 1.0:
            raise InputError(f"tracker_min_score must be in [0, 1], not {self.tracker_min_score}")
        if self.max_tracks_per_class is not None and self.max_tracks_per_class < 1:
            raise InputError(f"max_tracks_per_class must be >= 1, not "
                             f"{self.max_tracks_per_class}")
