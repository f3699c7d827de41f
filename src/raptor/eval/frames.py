"""Per-frame errors of estimated poses against ground truth (see :mod:`raptor.eval`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from raptor.errors import InputError
from raptor.eval.config import AXES, DEFAULT_CONFIG, EvalConfig
from raptor.eval.matching import Matching, match_estimates

if TYPE_CHECKING:
    from raptor.io import PoseTable, Sequence


@dataclass(frozen=True)
class FrameErrors:
    """Per-frame errors, one entry per ground-truth row (NaN where there is no estimate).

    Attributes:
        frame: (k,) int64 frame index.
        object_id: (k,) int64.
        class_name: (k,) str, the ground-truth class.
        has_estimate: (k,) bool.
        translation_m: (k,) ``|p_est - p_gt|``.
        rotation_deg: (k,) rotation error (symmetry-aware, see the module docstring).
        inplane_m: (k,) translation error perpendicular to the camera ray through ``p_gt``.
        depth_m: (k,) signed translation error along that ray (positive = estimate too far).
        estimate_frame: (k,) int64, the frame number of the matched estimated row (differs from
            ``frame`` when matched by timestamp), -1 without an estimate; None if not known.
    """

    frame: np.ndarray
    object_id: np.ndarray
    class_name: np.ndarray
    has_estimate: np.ndarray
    translation_m: np.ndarray
    rotation_deg: np.ndarray
    inplane_m: np.ndarray
    depth_m: np.ndarray
    estimate_frame: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def select(self, mask: np.ndarray) -> FrameErrors:
        """The rows where the (k,) boolean ``mask`` is true."""
        return FrameErrors(
            frame=self.frame[mask],
            object_id=self.object_id[mask],
            class_name=self.class_name[mask],
            has_estimate=self.has_estimate[mask],
            translation_m=self.translation_m[mask],
            rotation_deg=self.rotation_deg[mask],
            inplane_m=self.inplane_m[mask],
            depth_m=self.depth_m[mask],
            estimate_frame=None if self.estimate_frame is None else self.estimate_frame[mask],
        )


# --------------------------------------------------------------------------------------------
# per-frame errors (vectorised)


def rotation_errors_deg(
    q_gt: np.ndarray, q_est: np.ndarray, symmetry_axis: np.ndarray | None = None
) -> np.ndarray:
    """Rotation error in degrees between (k, 4) xyzw quaternions ``q_gt`` and ``q_est``.

    ``symmetry_axis``: None for the geodesic angle (``q`` and ``-q`` equal), a (3,) unit axis in the
    object frame shared by all rows, or a (k, 3) array of per-row axes where a row of NaN (or zeros)
    means "no symmetry" for that row. With an axis ``a`` the error is the angle between ``R_gt a``
    and ``R_est a``.
    """
    from raptor.geometry import matrix_from_quat, quat_angle_between

    q_gt = np.asarray(q_gt, dtype=np.float64)
    q_est = np.asarray(q_est, dtype=np.float64)
    geodesic = np.asarray(quat_angle_between(q_gt, q_est), dtype=np.float64)
    if symmetry_axis is None:
        return np.degrees(geodesic)
    axes = np.broadcast_to(np.asarray(symmetry_axis, dtype=np.float64), (*q_gt.shape[:-1], 3))
    finite_axes = np.nan_to_num(axes)
    symmetric = np.all(np.isfinite(axes), axis=-1) & (np.linalg.norm(finite_axes, axis=-1) > 0)
    safe_axes = np.where(symmetric[..., None], finite_axes, 0.0)
    a_gt = np.einsum("...ij,...j->...i", matrix_from_quat(q_gt), safe_axes)
    a_est = np.einsum("...ij,...j->...i", matrix_from_quat(q_est), safe_axes)
    axis_angle = np.arctan2(
        np.linalg.norm(np.cross(a_gt, a_est), axis=-1), np.einsum("...i,...i->...", a_gt, a_est)
    )
    return np.degrees(np.where(symmetric, axis_angle, geodesic))


def translation_errors(
    p_gt: np.ndarray, p_est: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Translation errors of (k, 3) camera-frame positions.

    Returns ``(total_m, inplane_m, depth_m)``, each (k,): the norm of ``e = p_est - p_gt``; the norm
    of its component perpendicular to the camera ray ``r = p_gt / |p_gt|``; and the signed component
    ``e . r`` along it (positive = estimate farther away).
    """
    p_gt = np.asarray(p_gt, dtype=np.float64)
    e = np.asarray(p_est, dtype=np.float64) - p_gt
    norm_gt = np.linalg.norm(p_gt, axis=-1, keepdims=True)
    ray = p_gt / np.where(norm_gt > 0, norm_gt, 1.0)
    ray = np.where(norm_gt > 0, ray, np.array([0.0, 0.0, 1.0]))  # degenerate: use the optical axis
    depth = np.einsum("...i,...i->...", e, ray)
    inplane = np.linalg.norm(e - depth[..., None] * ray, axis=-1)
    return np.linalg.norm(e, axis=-1), inplane, depth


def _symmetry_axes(
    class_name: np.ndarray, sequence: Sequence, config: EvalConfig
) -> np.ndarray:
    """(k, 3) symmetry axis per ground-truth row (NaN rows: not symmetric)."""
    axes = np.full((class_name.shape[0], 3), np.nan)
    for name in np.unique(class_name):
        name = str(name)
        override = config.symmetric_classes.get(name)
        axis: np.ndarray | None
        if override is not None:
            axis = None if override == "none" else AXES[override]
        else:
            cls = sequence.classes.get(name)
            if cls is None:
                raise InputError(
                    f"ground truth has class {name!r}, which objects.yaml does not define",
                    sequence.root / "gt.csv",
                )
            axis = None if cls.symmetry_axis is None else np.asarray(cls.symmetry_axis, float)
        if axis is not None:
            axes[class_name == name] = axis / np.linalg.norm(axis)
    return axes


def frame_errors(
    sequence: Sequence, poses: PoseTable, config: EvalConfig = DEFAULT_CONFIG
) -> tuple[FrameErrors, int]:
    """Per-frame errors of ``poses`` against ``sequence.gt``; also the unmatched estimate count."""
    errors, matching = matched_frame_errors(sequence, poses, config)
    return errors, matching.unmatched


def matched_frame_errors(
    sequence: Sequence, poses: PoseTable, config: EvalConfig = DEFAULT_CONFIG
) -> tuple[FrameErrors, Matching]:
    """Per-frame errors of ``poses`` against ``sequence.gt``, and how the rows were matched
    (:func:`raptor.eval.match_estimates` with ``config.timestamp_tolerance_s``)."""
    gt = sequence.gt
    if gt is None:
        raise InputError(
            "the sequence has no ground truth to evaluate against", sequence.root / "gt.csv"
        )
    matching = match_estimates(gt, poses, config.timestamp_tolerance_s)
    match = matching.estimate_index
    has = match >= 0
    k = match.shape[0]
    class_name = np.asarray(gt.class_name).astype(str)
    translation = np.full(k, np.nan)
    inplane = np.full(k, np.nan)
    depth = np.full(k, np.nan)
    rotation = np.full(k, np.nan)
    estimate_frame = np.full(k, -1, dtype=np.int64)
    if np.any(has):
        idx = match[has]
        estimate_frame[has] = np.asarray(poses.frame, np.int64)[idx]
        t, ip, d = translation_errors(gt.position[has], poses.position[idx])
        translation[has], inplane[has], depth[has] = t, ip, d
        axes = _symmetry_axes(class_name[has], sequence, config)
        rotation[has] = rotation_errors_deg(gt.quat_xyzw[has], poses.quat_xyzw[idx], axes)
    errors = FrameErrors(
        frame=np.asarray(gt.frame, np.int64),
        object_id=np.asarray(gt.object_id, np.int64),
        class_name=class_name,
        has_estimate=has,
        translation_m=translation,
        rotation_deg=rotation,
        inplane_m=inplane,
        depth_m=depth,
        estimate_frame=estimate_frame,
    )
    return errors, matching

def empty_errors() -> FrameErrors:
    z = np.zeros(0)
    return FrameErrors(
        frame=np.zeros(0, np.int64),
        object_id=np.zeros(0, np.int64),
        class_name=np.zeros(0, dtype=str),
        has_estimate=np.zeros(0, bool),
        translation_m=z,
        rotation_deg=z,
        inplane_m=z,
        depth_m=z,
        estimate_frame=np.zeros(0, np.int64),
    )

