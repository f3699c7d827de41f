"""On-manifold UKF pose tracker from angled boxes (MSL-RAPTOR back-end).

Public API:

* :class:`PoseUKF` (one object) and its configuration :class:`UKFConfig`, made of
  :class:`SigmaPoints`, :class:`GateConfig`, :class:`ProgressiveUpdate`, :class:`CovarianceCaps`,
  :class:`FadingConfig` and :class:`BoxInitConfig`;
* :class:`GateStatus`, :class:`GateResult`, :class:`MeasurementPrediction`, :class:`PoseStd`;
* :func:`chi2_threshold`, :func:`edge_z_scores` (the gate's tests);
* dynamics registry: :func:`register_dynamics`, :func:`get_dynamics`, :class:`DynamicsModel`;
* initialisation: :func:`init_pose_from_box`, :func:`init_from_box`, :func:`init_from_pose`.

Design notes: docs/FILTER.md.
"""

from __future__ import annotations

import numpy as np

from raptor.camera import Camera
from raptor.objects import ObjectClass

from .config import (
    BoxInitConfig,
    CovarianceCaps,
    FadingConfig,
    GateConfig,
    ProgressiveUpdate,
    SigmaPoints,
    UKFConfig,
)
from .dynamics import (
    ConstantVelocity,
    DynamicsModel,
    Heading,
    Quadrotor,
    Static,
    available_dynamics,
    get_dynamics,
    register_dynamics,
    white_noise_q,
)
from .gating import GateResult, GateStatus, chi2_threshold, edge_z_scores
from .init import init_pose_from_box, upright_quaternion
from .measurement import MeasurementPrediction
from .ukf import PoseStd, PoseUKF, numba_available

__all__ = [
    "BoxInitConfig",
    "ConstantVelocity",
    "CovarianceCaps",
    "DynamicsModel",
    "FadingConfig",
    "GateConfig",
    "GateResult",
    "GateStatus",
    "Heading",
    "MeasurementPrediction",
    "PoseStd",
    "PoseUKF",
    "ProgressiveUpdate",
    "Quadrotor",
    "SigmaPoints",
    "Static",
    "UKFConfig",
    "available_dynamics",
    "chi2_threshold",
    "edge_z_scores",
    "get_dynamics",
    "init_from_box",
    "init_from_pose",
    "init_pose_from_box",
    "numba_available",
    "register_dynamics",
    "upright_quaternion",
    "white_noise_q",
]


def init_from_box(
    obj: ObjectClass, camera: Camera, box: np.ndarray, config: UKFConfig | None = None
) -> PoseUKF:
    """A filter started from a single box (:meth:`PoseUKF.from_box`)."""
    return PoseUKF.from_box(obj, camera, box, config=config)


def init_from_pose(
    obj: ObjectClass,
    camera: Camera,
    p_cam_obj: np.ndarray,
    q_cam_obj: np.ndarray,
    config: UKFConfig | None = None,
    pos_std: float | np.ndarray | None = None,
    rot_std: float | np.ndarray | None = None,
) -> PoseUKF:
    """A filter started from a given pose (:meth:`PoseUKF.from_pose`)."""
    return PoseUKF.from_pose(
        obj, camera, p_cam_obj, q_cam_obj, config=config, pos_std=pos_std, rot_std=rot_std
    )
