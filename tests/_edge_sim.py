"""A close-range scene whose object is often cut by the image border, with truncated boxes.

The camera orbits an upright object (:func:`_filter_sim.tabletop_orbit`) close enough that the
object nearly fills the frame, and pans left and right, so the object runs past the left and
the right border. A box is what a front-end measures: the min-area rectangle of the object's
projected outline (the convex hull of its points) *clipped to the image*, i.e. a truncated box
whose cut sides lie on the border.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from _filter_sim import rotation_error_deg, tabletop_orbit
from raptor.camera import Camera
from raptor.filter import GateStatus, PoseUKF, UKFConfig
from raptor.filter.config import GateConfig
from raptor.geometry import (
    matrix_from_quat,
    min_area_rect,
    quat_from_matrix,
    quat_from_rotvec,
    quat_multiply,
    transform_points,
)
from raptor.objects import ObjectClass
from raptor.pipeline.track import measured_box_in_view


@dataclass(frozen=True)
class CutScene:
    """``t (m,)``, ground truth ``p (m, 3)``, ``q (m, 4)``, the truncated boxes ``(m, 5)``, the
    complete (unclipped) boxes ``(m, 5)`` and ``cut (m,)``: whether the outline left the image."""

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    boxes: np.ndarray
    full: np.ndarray
    cut: np.ndarray


def convex_hull(pts: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull ``(k, 2)`` of ``pts (n, 2)`` (monotone chain)."""
    p = sorted(map(tuple, np.asarray(pts, float)))

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for q in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(q)
        return out

    lower, upper = half(p), half(p[::-1])
    return np.array(lower[:-1] + upper[:-1])


def clip_to_image(poly: np.ndarray, width: int, height: int) -> np.ndarray:
    """Sutherland-Hodgman clip of the convex polygon ``poly (k, 2)`` to the pixel-centre
    rectangle ``[0, width - 1] x [0, height - 1]``."""
    out = [np.asarray(v, float) for v in poly]
    for axis, bound, keep_below in ((0, 0.0, False), (0, width - 1.0, True),
                                    (1, 0.0, False), (1, height - 1.0, True)):
        src, out = out, []
        for i, cur in enumerate(src):
            prev = src[i - 1]
            cin = cur[axis] <= bound if keep_below else cur[axis] >= bound
            pin = prev[axis] <= bound if keep_below else prev[axis] >= bound
            if cin != pin:
                s = (bound - prev[axis]) / (cur[axis] - prev[axis])
                out.append(prev + s * (cur - prev))
            if cin:
                out.append(cur)
    return np.array(out)


def cut_scene(obj: ObjectClass, cam: Camera, *, radius: float = 0.55, pan_rad: float = 0.45,
              pan_period_s: float = 4.0, duration: float = 8.0, fps: float = 30.0,
              noise_px: float = 0.5, seed: int = 0) -> CutScene:
    """The scene (see the module docstring): an orbit at ``radius`` m, the camera panned about
    its own y axis by ``pan_rad sin(2 pi t / pan_period_s)``, outline vertices with Gaussian
    noise of ``noise_px``."""
    orb = tabletop_orbit(obj, cam, radius=radius, duration=duration, fps=fps, rate=0.3)
    ang = pan_rad * np.sin(2.0 * np.pi * orb.t / pan_period_s)
    c, s = np.cos(ang), np.sin(ang)
    R = np.zeros((len(ang), 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1.0, -s, c
    p = np.einsum("mij,mj->mi", R, orb.p)
    q = quat_multiply(quat_from_matrix(R), orb.q)
    rng = np.random.default_rng(seed)
    uv = cam.project(transform_points(p, q, obj.points))  # (m, n, 2)
    full = min_area_rect(uv)
    boxes, cut = np.empty_like(full), np.zeros(len(p), bool)
    for k in range(len(p)):
        hull = convex_hull(uv[k])
        clipped = clip_to_image(hull, cam.width, cam.height)
        clipped = clipped + rng.normal(0.0, noise_px, clipped.shape)
        boxes[k] = min_area_rect(clipped)
        lo, hi = uv[k].min(axis=0), uv[k].max(axis=0)
        cut[k] = bool(lo[0] < 0 or lo[1] < 0 or hi[0] > cam.width - 1 or hi[1] > cam.height - 1)
    assert np.allclose(np.linalg.det(matrix_from_quat(q)), 1.0)
    return CutScene(orb.t, p, q, boxes, full, cut)


#: how the filter treats a box cut by the border: the partial update, the whole box (the old
#: boxes.csv rule), or set aside (the old image-loop rule)
MODES = ("partial", "whole", "drop")


def run_filter(obj: ObjectClass, cam: Camera, sc: CutScene, mode: str, *, seed: int = 0,
               backend: str = "numba", min_sides: int = 1, init_pos: float = 0.03,
               init_rot: float = 0.1) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """Track ``sc`` with a bare :class:`PoseUKF` (camera motion known: ``transform_frame``),
    started from the truth perturbed by ``init_pos`` m (uniform per axis) and ``init_rot`` rad
    (Gaussian rotation vector) per ``seed``. ``mode``: see :data:`MODES` (``drop`` runs the
    image loop's rule: a near-edge box updates only when the measured box is fully in view).
    Returns the translation (m) and rotation (deg) errors per frame and the gate statuses."""
    gate = {"partial": GateConfig(partial_min_sides=min_sides),
            "whole": GateConfig(partial_near_edge=False),
            "drop": GateConfig(update_near_edge=False, partial_near_edge=False)}[mode]
    cfg = UKFConfig(gate=gate, backend=backend)
    rng = np.random.default_rng(1000 + seed)
    p0 = sc.p[0] + rng.uniform(-init_pos, init_pos, 3)
    q0 = quat_multiply(quat_from_rotvec(rng.normal(0.0, init_rot, 3)), sc.q[0])
    ukf = PoseUKF.from_pose(obj, cam, p0, q0, config=cfg)
    meas_std = np.asarray(obj.noise.meas_std, float)
    et, er, stats = np.empty(len(sc.t)), np.empty(len(sc.t)), {}
    for k in range(len(sc.t)):
        if k:
            ukf.predict(float(sc.t[k] - sc.t[k - 1]))
            Rr = matrix_from_quat(sc.q[k]) @ matrix_from_quat(sc.q[k - 1]).T
            ukf.transform_frame(Rr, sc.p[k] - Rr @ sc.p[k - 1])
        g = ukf.update(sc.boxes[k])
        if (mode == "drop" and g.status is GateStatus.NEAR_EDGE and not g.updated
                and measured_box_in_view(sc.boxes[k], meas_std, cam, gate.edge_z)):
            g = ukf.update(sc.boxes[k], force=True)
        stats[g.status.value] = stats.get(g.status.value, 0) + 1
        et[k] = np.linalg.norm(ukf.position - sc.p[k])
        er[k] = rotation_error_deg(ukf.quaternion, sc.q[k])
    return et, er, stats
