"""Matching detections to tracks in the image loop, and the box geometry it needs.

:func:`associate` is pure: it takes each live track's predicted box and the frame's detections
and says which detection each track takes (:class:`Association`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from raptor.filter import chi2_threshold
from raptor.frontend.detect import Detection
from raptor.frontend.detect.boxops import box_iou
from raptor.geometry import box_corners
from raptor.pipeline.config import AssociationConfig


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


def xyxy_of_aabb(aabb: np.ndarray) -> np.ndarray:
    """``[x0, y0, x1, y1] (4,)`` of an axis-aligned extent ``[cx, cy, W, H] (4,)``."""
    cx, cy, w, h = aabb
    return np.array([cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h])


def iou_xyxy(a_xyxy: np.ndarray, b_xyxy: np.ndarray) -> float:
    """Intersection over union of two ``[x0, y0, x1, y1]`` boxes (continuous coordinates;
    0 when the union is empty): :func:`raptor.frontend.detect.boxops.box_iou` of one pair."""
    return float(box_iou(a_xyxy, b_xyxy)[0, 0])


def xyxy_of_box(box: np.ndarray) -> np.ndarray:
    """``[x0, y0, x1, y1] (4,)``: the axis-aligned extent of an angled box ``(5,)``."""
    c = box_corners(np.asarray(box, float))
    return np.array([c[:, 0].min(), c[:, 1].min(), c[:, 0].max(), c[:, 1].max()])


@dataclass(frozen=True)
class AssocTrack:
    """A live track as the association sees it: its class, predicted box ``z_hat (5,)`` with
    innovation covariance ``S (5, 5)``, and whether it is in detection mode."""

    object_id: int
    class_name: str
    z_hat: np.ndarray
    S: np.ndarray
    detect_mode: bool


@dataclass(frozen=True)
class Association:
    """Which detection each track took.

    Attributes:
        assigned: object_id -> detection index, in the order the matches were made.
        outside_gate: tracks in detection mode matched beyond the association gate (the
            prediction, not the detector, failed: their filter re-starts from the box).
    """

    assigned: dict[int, int]
    outside_gate: frozenset[int]


def association_d2(tracks: Sequence[AssocTrack], detections: Sequence[Detection],
                   cfg: AssociationConfig) -> np.ndarray:
    """``(len(tracks), len(detections))`` squared Mahalanobis distances between each track's
    predicted axis-aligned extent and each detection's box (inf across classes)."""
    det_aabb = [detection_aabb(d) for d in detections]
    d2 = np.full((len(tracks), len(detections)), np.inf)
    for i, tr in enumerate(tracks):
        a, J = aabb_of_box(tr.z_hat)
        sz = cfg.size_rel_std * a[2:4]
        Rd = np.diag([cfg.centre_std_px**2] * 2 + list(sz**2))
        Si = np.linalg.inv(J @ tr.S @ J.T + Rd)
        for j, d in enumerate(detections):
            if d.class_name == tr.class_name:
                r = det_aabb[j] - a
                d2[i, j] = float(r @ Si @ r)
    return d2


def associate(tracks: Sequence[AssocTrack], detections: Sequence[Detection],
              cfg: AssociationConfig) -> Association:
    """Match detections to live tracks of their class (module docstring): an optimal
    assignment within the chi-square gate for the certain tracks, then the nearest remaining
    detection for a certain track in detection mode, then the most confident remaining one for
    each uncertain track."""
    from scipy.optimize import linear_sum_assignment

    threshold, big = chi2_threshold(cfg.gate_probability, 4), 1e9
    certain: list[int] = []
    uncertain: list[int] = []
    for i, tr in enumerate(tracks):
        std = math.sqrt(max(tr.S[0, 0], tr.S[1, 1], 0.0))
        (uncertain if std > cfg.uncertain_centre_std_px else certain).append(i)
    d2 = association_d2(tracks, detections, cfg)
    assigned: dict[int, int] = {}
    if certain and detections:
        cost = d2[certain]
        cost = np.where(cost <= threshold, cost, big)
        rows, cols = linear_sum_assignment(cost)
        for r, j in zip(rows.tolist(), cols.tolist(), strict=True):
            if cost[r, j] < big:
                assigned[tracks[certain[r]].object_id] = j
    taken = set(assigned.values())
    outside: set[int] = set()
    for i in certain:
        oid = tracks[i].object_id
        if oid in assigned or not tracks[i].detect_mode:
            continue
        cands = [j for j in range(len(detections)) if j not in taken and np.isfinite(d2[i, j])]
        if cands:
            assigned[oid] = j = min(cands, key=lambda k: d2[i, k])
            taken.add(j)
            outside.add(oid)
    for i in uncertain:
        cands = [j for j, d in enumerate(detections)
                 if j not in taken and d.class_name == tracks[i].class_name]
        if cands:
            assigned[tracks[i].object_id] = j = max(cands, key=lambda k: detections[k].score)
            taken.add(j)
    return Association(assigned, frozenset(outside))
