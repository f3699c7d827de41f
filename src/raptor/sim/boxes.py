"""Box measurements and ground-truth files of a simulated :class:`~raptor.sim.scenario.Scenario`.

The measurement of an object in a frame is the minimum-area rectangle
(:func:`raptor.geometry.min_area_rect`) of its class points projected by the camera
(:meth:`raptor.camera.Camera.project`, distortion included), plus :class:`BoxNoise`: Gaussian
noise on the centre, size and angle, occasional gross outliers, and a random choice among the
box's equivalent representations. There is no box when the object is not fully in view.

:func:`write_simulated_sequence` writes a whole box-only sequence directory (the format in
docs/FORMAT.md): camera.yaml, objects.yaml, frames.csv, gt.csv, init.csv, boxes.csv, plus the ego
trajectory camera_poses.txt (TUM, ``T_world_cam``). :func:`write_ground_truth` writes everything
but boxes.csv, for reuse by the renderer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from raptor.geometry import min_area_rect, transform_points, wrap_angle
from raptor.io import BoxTable, FrameTable, PoseTable, write_boxes, write_sequence, write_tum
from raptor.sim.scenario import BoxNoise, Scenario, SimConfig, make_scenario, sim_rng

__all__ = [
    "SimSummary",
    "exact_boxes",
    "fully_in_view",
    "ground_truth_table",
    "init_table",
    "perturb_boxes",
    "projected_points",
    "simulate_boxes",
    "write_ground_truth",
    "write_simulated_sequence",
]


# ---------------------------------------------------------------------- projection


def projected_points(scenario: Scenario, object_index: int) -> tuple[np.ndarray, np.ndarray]:
    """The class points of one object in every frame, projected to raw pixels.

    Returns:
        ``uv (m, n, 2)`` pixels (NaN for points on or behind the camera plane) and
        ``in_view (m,)`` bool: every point is in front of the camera and projects inside
        ``[0, W-1] x [0, H-1]``.

    A point far outside the field of view can fold back into the image under strong lens
    distortion; such points are not counted as in view (their undistorted projection must lie
    within twice the image extent around it).
    """
    obj = scenario.objects[object_index]
    cam = scenario.camera
    points_obj = np.asarray(scenario.classes[obj.class_name].points, dtype=np.float64)
    p_cam_obj, q_cam_obj = scenario.poses_cam_obj(object_index)
    points_cam = transform_points(p_cam_obj, q_cam_obj, points_obj)  # (m, n, 3)
    uv = cam.project(points_cam)
    z = points_cam[..., 2]
    front = z > 1e-6
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = points_cam[..., :2] / np.where(front, z, 1.0)[..., None]
    ideal_u = cam.fx * xy[..., 0] + cam.cx
    ideal_v = cam.fy * xy[..., 1] + cam.cy
    w, h = cam.width, cam.height
    sane = (np.abs(ideal_u - (w - 1) / 2.0) <= w) & (np.abs(ideal_v - (h - 1) / 2.0) <= h)
    inside = cam.in_image(uv)
    in_view = np.all(front & sane & inside, axis=-1)
    return uv, in_view


def fully_in_view(scenario: Scenario, object_index: int) -> np.ndarray:
    """(m,) bool: the object's points are all in front of the camera and inside the image."""
    return projected_points(scenario, object_index)[1]


def exact_boxes(scenario: Scenario, object_index: int) -> np.ndarray:
    """(m, 5) noise-free boxes (min-area rectangle of the projected points, canonical form);
    rows where the object is not fully in view are NaN."""
    uv, in_view = projected_points(scenario, object_index)
    boxes = np.full((uv.shape[0], 5), np.nan)
    if np.any(in_view):
        boxes[in_view] = min_area_rect(uv[in_view])
    return boxes


# ---------------------------------------------------------------------- noise


def perturb_boxes(
    boxes: np.ndarray, noise: BoxNoise, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply ``noise`` to exact boxes.

    The same amount of random numbers is drawn whatever the noise settings, so changing one
    setting (say the outlier rate) leaves the other perturbations as they were.

    Args:
        boxes: (k, 5) exact boxes ``[cx, cy, w, h, angle]``.
        noise: the noise model.
        rng: random generator (consumed).

    Returns:
        ``boxes (k, 5)`` noisy boxes (w, h >= 1 px, angle wrapped to [-pi, pi)),
        ``scores (k,)`` in [0, 1] and ``outlier (k,)`` bool.
    """
    z = np.array(boxes, dtype=np.float64).reshape(-1, 5)
    k = z.shape[0]
    gauss = rng.standard_normal((k, 5))
    is_outlier = rng.uniform(size=k) < noise.outlier_rate
    outlier_kind = rng.integers(0, 3, size=k)  # 0: shift, 1: scale, 2: both
    shift_dir = rng.uniform(-math.pi, math.pi, size=k)
    shift_len = rng.uniform(*noise.outlier_shift_px, size=k)
    # Outlier scale per axis: shrink into [lo, 1 - 0.6 (1 - lo)] or grow into
    # [1 + 0.4 (hi - 1), hi], so that a scaled outlier is always grossly wrong.
    lo, hi = noise.outlier_scale
    grow = rng.uniform(size=(k, 2)) < 0.5
    magnitude = rng.uniform(0.4, 1.0, size=(k, 2))
    scale = np.where(grow, 1.0 + magnitude * max(hi - 1.0, 0.0),
                     1.0 - magnitude * max(1.0 - lo, 0.0))
    score_u = rng.uniform(size=k)
    representation = rng.integers(0, 3, size=k)

    z[:, 0:2] += noise.center_std_px * gauss[:, 0:2]
    z[:, 2:4] += noise.size_std_px * gauss[:, 2:4]
    z[:, 4] += noise.angle_std_rad * gauss[:, 4]

    shifted = is_outlier & (outlier_kind != 1)
    scaled = is_outlier & (outlier_kind != 0)
    direction = np.stack([np.cos(shift_dir), np.sin(shift_dir)], axis=-1)
    z[:, 0:2] += np.where(shifted[:, None], shift_len[:, None] * direction, 0.0)
    z[:, 2:4] *= np.where(scaled[:, None], scale, 1.0)
    z[:, 2:4] = np.maximum(z[:, 2:4], 1.0)

    if noise.shuffle:
        swap = representation == 1
        flip = representation == 2
        w = z[:, 2].copy()
        z[:, 2] = np.where(swap, z[:, 3], w)
        z[:, 3] = np.where(swap, w, z[:, 3])
        z[:, 4] += np.where(swap, 0.5 * math.pi, 0.0) + np.where(flip, math.pi, 0.0)
    z[:, 4] = wrap_angle(z[:, 4])

    lo_in, hi_in = noise.inlier_score
    lo_out, hi_out = noise.outlier_score
    scores = np.where(
        is_outlier, lo_out + (hi_out - lo_out) * score_u, lo_in + (hi_in - lo_in) * score_u
    )
    return z, np.clip(scores, 0.0, 1.0), is_outlier


def simulate_boxes(scenario: Scenario, noise: BoxNoise, rng: np.random.Generator) -> BoxTable:
    """Box measurements of every object in every frame where it is fully in view.

    Rows are ordered by frame, then object id; timestamps come from the scenario.
    """
    return _simulate_boxes(scenario, noise, rng)[0]


def _simulate_boxes(
    scenario: Scenario, noise: BoxNoise, rng: np.random.Generator
) -> tuple[BoxTable, np.ndarray]:
    """:func:`simulate_boxes` plus the (rows,) bool outlier flag of each row."""
    frames_l: list[np.ndarray] = [np.zeros(0, dtype=np.int64)]
    ids_l: list[np.ndarray] = [np.zeros(0, dtype=np.int64)]
    classes_l: list[np.ndarray] = [np.zeros(0, dtype=object)]
    boxes_l: list[np.ndarray] = [np.zeros((0, 5))]
    scores_l: list[np.ndarray] = [np.zeros(0)]
    outlier_l: list[np.ndarray] = [np.zeros(0, dtype=bool)]
    for i, obj in enumerate(scenario.objects):
        exact = exact_boxes(scenario, i)
        frames = np.flatnonzero(np.isfinite(exact[:, 0]))
        noisy, scores, is_outlier = perturb_boxes(exact[frames], noise, rng)
        frames_l.append(frames.astype(np.int64))
        ids_l.append(np.full(frames.shape[0], obj.object_id, dtype=np.int64))
        classes_l.append(np.full(frames.shape[0], obj.class_name, dtype=object))
        boxes_l.append(noisy)
        scores_l.append(scores)
        outlier_l.append(is_outlier)
    order, keys = _by_frame_then_object(scenario, frames_l, ids_l, classes_l)
    table = BoxTable(
        **keys,
        box=np.concatenate(boxes_l)[order],
        score=np.concatenate(scores_l)[order],
    )
    return table, np.concatenate(outlier_l)[order]


def _by_frame_then_object(
    scenario: Scenario, frames: list[np.ndarray], ids: list[np.ndarray], names: list[np.ndarray]
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per-object row blocks in one table ordered by frame, then object id: the row order (of
    the concatenated blocks) and the ``frame``, ``timestamp``, ``object_id`` and ``class_name``
    columns."""
    frame = np.concatenate(frames)
    object_id = np.concatenate(ids)
    order = np.lexsort((object_id, frame))
    return order, {
        "frame": frame[order],
        "timestamp": scenario.timestamps[frame[order]],
        "object_id": object_id[order],
        "class_name": np.concatenate(names)[order],
    }


# ---------------------------------------------------------------------- ground truth


def ground_truth_table(scenario: Scenario) -> PoseTable:
    """gt.csv content: every object in every frame (in view or not), ``T_cam_obj``, ordered by
    frame then object id. The scenario moves the classes' centres; the table is in each class's
    user frame (:meth:`~raptor.objects.ObjectClass.from_centre`, the identity for centred
    classes)."""
    m = scenario.n_frames
    rows_p, rows_q, ids, names, frames = [], [], [], [], []
    for i, obj in enumerate(scenario.objects):
        p, q = scenario.poses_cam_obj(i)
        cls = scenario.classes[obj.class_name]
        if not cls.is_centred:
            p = cls.from_centre(p, q)
        rows_p.append(p)
        rows_q.append(q)
        ids.append(np.full(m, obj.object_id, dtype=np.int64))
        names.append(np.full(m, obj.class_name, dtype=object))
        frames.append(np.arange(m, dtype=np.int64))
    order, keys = _by_frame_then_object(scenario, frames, ids, names)
    return PoseTable(
        **keys,
        position=np.concatenate(rows_p)[order],
        quat_xyzw=np.concatenate(rows_q)[order],
        status=None,
        position_std=None,
        rotation_std=None,
    )


def init_table(
    scenario: Scenario,
    noise_m: float,
    rng: np.random.Generator,
    unoccluded: Sequence[np.ndarray] | None = None,
) -> PoseTable:
    """init.csv content (6-PACK protocol): per object, the ground truth at the first frame where
    it is fully in view, its position perturbed by uniform noise in ``[-noise_m, noise_m]`` per
    camera axis. An object that is never fully in view gets no row. Poses in the classes' user
    frames, as in :func:`ground_truth_table`.

    The table states that uncertainty (init.csv's ``std_*`` columns): position std-dev
    ``noise_m / sqrt(3)`` per axis (the uniform distribution's), rotation 0 (exact).

    ``unoccluded`` (one ``(m,)`` bool array per object, e.g. from a renderer's visibility) also
    requires the object to be unhidden at the start frame, so that a front-end started from
    init.csv sees the whole object.
    """
    frames, ids, names, pos, quat = [], [], [], [], []
    for i, obj in enumerate(scenario.objects):
        offset = rng.uniform(-noise_m, noise_m, size=3)  # drawn even when unused: stable streams
        usable = fully_in_view(scenario, i)
        if unoccluded is not None:
            usable = usable & np.asarray(unoccluded[i], dtype=bool)
        visible = np.flatnonzero(usable)
        if visible.size == 0:
            continue
        f = int(visible[0])
        p, q = scenario.poses_cam_obj(i)
        frames.append(f)
        ids.append(obj.object_id)
        names.append(obj.class_name)
        cls = scenario.classes[obj.class_name]
        pos.append(p[f] + offset if cls.is_centred else cls.from_centre(p[f] + offset, q[f]))
        quat.append(q[f])
    frame = np.asarray(frames, dtype=np.int64)
    return PoseTable(
        frame=frame,
        timestamp=scenario.timestamps[frame],
        object_id=np.asarray(ids, dtype=np.int64),
        class_name=np.asarray(names, dtype=object),
        position=np.asarray(pos, dtype=np.float64).reshape(-1, 3),
        quat_xyzw=np.asarray(quat, dtype=np.float64).reshape(-1, 4),
        status=None,
        position_std=np.full((len(frames), 3), noise_m / math.sqrt(3.0)),
        rotation_std=np.zeros((len(frames), 3)),
    )


def write_ground_truth(
    scenario: Scenario,
    out: Path,
    init_noise_m: float,
    unoccluded: Sequence[np.ndarray] | None = None,
    camera_poses: bool = True,
) -> None:
    """Write everything of a sequence but its measurements: camera.yaml, objects.yaml
    (self-contained), frames.csv, gt.csv, init.csv and camera_poses.txt (TUM, ``T_world_cam``;
    with ``camera_poses=False`` not written, and a stale one removed).

    init.csv uses the scenario seed's ``"init"`` random stream; ``unoccluded`` as in
    :func:`init_table`.
    """
    out = Path(out)
    m = scenario.n_frames
    write_sequence(
        out,
        scenario.camera,
        scenario.classes,
        FrameTable(frame=np.arange(m, dtype=np.int64), timestamp=scenario.timestamps),
        init=init_table(scenario, init_noise_m, sim_rng(scenario.seed, "init"), unoccluded),
        gt=ground_truth_table(scenario),
    )
    poses = out / "camera_poses.txt"
    if camera_poses:
        write_tum(poses, scenario.timestamps, scenario.p_world_cam, scenario.q_world_cam)
    elif poses.exists():
        poses.unlink()


# ---------------------------------------------------------------------- whole sequence


@dataclass(frozen=True)
class SimSummary:
    """What :func:`write_simulated_sequence` wrote.

    Attributes:
        path: the sequence directory.
        scenario: scenario name.
        seed: the seed.
        frames: number of frames.
        duration_s: last timestamp.
        class_names: class of each object, in object-id order.
        box_rows: rows in boxes.csv.
        box_share: box rows / (frames x objects): share of object-frames with a measurement.
        outliers: boxes that are gross outliers.
        range_min_m, range_max_m: camera-to-object distance over all frames and objects.
    """

    path: Path
    scenario: str
    seed: int
    frames: int
    duration_s: float
    class_names: tuple[str, ...]
    box_rows: int
    box_share: float
    outliers: int
    range_min_m: float
    range_max_m: float


def write_simulated_sequence(config: SimConfig, out: Path) -> SimSummary:
    """Simulate ``config`` and write a complete box-only sequence directory to ``out``.

    Deterministic: the same config gives byte-identical files.
    """
    out = Path(out)
    scenario = make_scenario(config)
    rng = sim_rng(config.seed, "boxes")
    boxes, is_outlier = _simulate_boxes(scenario, config.noise, rng)
    write_ground_truth(scenario, out, config.init_noise_m, camera_poses=config.camera_poses)
    write_boxes(out / "boxes.csv", boxes)
    ranges = np.stack([scenario.ranges(i) for i in range(len(scenario.objects))])
    n_obj = len(scenario.objects)
    return SimSummary(
        path=out,
        scenario=scenario.name,
        seed=scenario.seed,
        frames=scenario.n_frames,
        duration_s=float(scenario.timestamps[-1]),
        class_names=tuple(o.class_name for o in scenario.objects),
        box_rows=int(boxes.frame.shape[0]),
        box_share=float(boxes.frame.shape[0]) / float(scenario.n_frames * n_obj),
        outliers=int(is_outlier.sum()),
        range_min_m=float(ranges.min()),
        range_max_m=float(ranges.max()),
    )
