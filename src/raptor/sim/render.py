"""Rendered synthetic sequences with exact ground truth (render extra: pyrender + trimesh).

Per frame, :class:`~raptor.sim.renderer.FrameRenderer` (pyrender offscreen, CPU-only; see
:mod:`raptor.sim.renderer` for the camera model, lens distortion, masks and visibility) draws the
image and the visible silhouette of every target; :func:`render_sequence` turns those into
images/, gt_boxes.csv (the silhouettes' axis-aligned and angled boxes, the visible share) and
optional masks/, and :func:`write_rendered_sequence` adds the box simulator's files.
"""

from __future__ import annotations

import csv
import shutil
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from raptor.geometry import canonical_box, matrix_from_quat, min_area_rect
from raptor.io import GT_BOXES_COLUMNS as GT_BOX_COLUMNS
from raptor.io import read_gt_boxes
from raptor.sim.appearance import apply_camera, lighting_changes
from raptor.sim.meshes import ColoredMesh, class_mesh
from raptor.sim.renderer import FrameRenderer, RenderBackendError, RenderedFrame
from raptor.sim.scene import SceneConfig, build_scene

__all__ = [
    "GT_BOX_COLUMNS",
    "HALF_PIXEL",
    "REALISTIC",
    "FrameRenderer",
    "RenderBackendError",
    "RenderConfig",
    "RenderSummary",
    "RenderedFrame",
    "SilhouetteBoxes",
    "outline_hull_obj",
    "read_gt_boxes",
    "render_sequence",
    "silhouette_boxes",
    "write_rendered_sequence",
]


# --------------------------------------------------------------------------------------------
# configuration and results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RenderConfig:
    """How to render a sequence.

    Attributes:
        motion_blur: sub-frames averaged per image (0 or 1: no blur); they span ``shutter`` of the
            interval before each frame.
        shutter: share of the frame interval the shutter is open (motion blur).
        sensor_noise: standard deviation of Gaussian read noise, in 8-bit digital numbers; shot
            noise of ``sqrt(sensor_noise * value / 16)`` is added on top (0: none).
        masks: also write masks/<frame>_<object_id>.png (visible silhouettes).
        png_compression: cv2 PNG compression level 0..9 for images.
        image_format: ``"png"`` (lossless, the default) or ``"jpg"`` (quality ``jpeg_quality``;
            several times faster to write, for long sequences and detector datasets).
        jpeg_quality: JPEG quality 0..100 when ``image_format == "jpg"``.
        antialias: 4x multisampled colour pass (smoother edges, slower on a CPU rasteriser).
        lens_blur: Gaussian blur of the image, sigma in pixels (optical softness; 0: none).
        lighting_change: strength S of the lighting changes (:mod:`raptor.sim.appearance`): the
            scene's brightness drift gets amplitude S (instead of ``scene.light_variation``) and
            exposure jumps and a moving light gradient of strength S are added; None: the
            drift of ``scene.light_variation`` only.
        scene: the static scene options (photographic backgrounds and distractors:
            ``scene.photos``, ``scene.distractors``).

    :meth:`realistic` gives the ``--realistic`` preset.
    """

    motion_blur: int = 0
    shutter: float = 0.5
    sensor_noise: float = 0.0
    masks: bool = False
    png_compression: int = 1
    image_format: str = "png"
    jpeg_quality: int = 95
    antialias: bool = True
    lens_blur: float = 0.0
    lighting_change: float | None = None
    scene: SceneConfig = field(default_factory=SceneConfig)

    def __post_init__(self) -> None:
        if self.motion_blur < 0:
            raise ValueError(f"motion_blur must be >= 0, got {self.motion_blur}")
        if not 0.0 < self.shutter <= 1.0:
            raise ValueError(f"shutter must be in (0, 1], got {self.shutter}")
        if self.sensor_noise < 0.0:
            raise ValueError(f"sensor_noise must be >= 0, got {self.sensor_noise}")
        if self.image_format not in ("png", "jpg"):
            raise ValueError(f"image_format must be 'png' or 'jpg', got {self.image_format!r}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {self.jpeg_quality}")
        if not self.lens_blur >= 0.0:
            raise ValueError(f"lens_blur must be >= 0, got {self.lens_blur}")
        if self.lighting_change is not None and not 0.0 <= self.lighting_change <= 1.0:
            raise ValueError(f"lighting_change must be in [0, 1], got {self.lighting_change}")
        if self.scene.distractors < 0:
            raise ValueError(f"distractors must be >= 0, got {self.scene.distractors}")

    @staticmethod
    def realistic(**changes: Any) -> RenderConfig:
        """The ``--realistic`` preset: :data:`REALISTIC` (photo walls and floor from
        scikit-image's photos, 8 distractors, motion blur, lens blur, sensor noise, lighting
        changes, JPEG), with ``changes`` (RenderConfig fields; ``photos`` and ``distractors``
        go to the scene) on top."""
        values = {k: v for k, v in REALISTIC.items() if k not in ("photos", "distractors")}
        scene_values = {k: REALISTIC[k] for k in ("photos", "distractors")}
        for k in ("photos", "distractors"):
            if k in changes:
                scene_values[k] = changes.pop(k)
        scene = changes.pop("scene", SceneConfig())
        values.update(changes)
        return RenderConfig(scene=replace(scene, **scene_values), **values)


#: The ``--realistic`` preset (:meth:`RenderConfig.realistic`): photographic backgrounds and
#: distractors, 3 motion-blur sub-frames, lens blur sigma 0.6 px, sensor noise 3 DN, lighting
#: changes of strength 0.3, JPEG quality 80.
REALISTIC: dict[str, Any] = {
    "photos": "skimage",
    "distractors": 8,
    "motion_blur": 3,
    "lens_blur": 0.6,
    "sensor_noise": 3.0,
    "lighting_change": 0.3,
    "image_format": "jpg",
    "jpeg_quality": 80,
}


@dataclass(frozen=True)
class SilhouetteBoxes:
    """Boxes of one visible silhouette: aabb (4,) [x0, y0, x1, y1] inclusive pixels and box (5,)
    min-area angled box [cx, cy, w, h, angle] (canonical) of the silhouette's continuous outline,
    estimated from the mask (see :func:`silhouette_boxes`)."""

    aabb: np.ndarray
    box: np.ndarray


#: How far (px) the outline of a silhouette lies, on average, beyond the centres of its boundary
#: pixels: a pixel is in the mask when its centre is inside the shape, so an edge along a pixel
#: row or column lies half a pixel out from the last centres.
HALF_PIXEL = 0.5


def silhouette_boxes(mask: np.ndarray) -> SilhouetteBoxes | None:
    """Axis-aligned and min-area boxes of a (H, W) bool mask; None when the mask is empty.

    The angled box estimates the min-area box of the continuous outline whose pixel-centre
    samples the mask holds: ``cv2.minAreaRect`` of the boundary pixels' centres, each side moved
    out by :data:`HALF_PIXEL` (w + 1, h + 1; the contour expanded by half a pixel). A rasteriser
    covers a pixel when its centre is inside the shape, so the centres' box is about 1 px short of
    the outline's (exactly on average for edges along the pixel grid; tilted edges and corners
    leave the extreme centres nearer the outline, so the estimate is up to ~0.5 px long there).
    The axis-aligned box is the inclusive range of mask pixel indices.
    """
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float32)
    x0, y0 = pts.min(axis=0)
    x1, y1 = pts.max(axis=0)
    (cx, cy), (w, h), deg = cv2.minAreaRect(pts)
    pad = 2.0 * HALF_PIXEL
    box = canonical_box(np.array([cx, cy, w + pad, h + pad, np.deg2rad(deg)]))
    return SilhouetteBoxes(np.array([x0, y0, x1, y1], dtype=np.int64), box)


def outline_hull_obj(mesh: ColoredMesh) -> np.ndarray:
    """(n, 3) vertices of the convex hull of a mesh (object frame): the projection of their hull
    is the hull of the mesh's projected outline (every point in front of the camera)."""
    from scipy.spatial import ConvexHull

    v = np.unique(np.asarray(mesh.vertices_obj, float), axis=0)
    try:
        out: np.ndarray = v[ConvexHull(v).vertices]
    except Exception:  # degenerate (flat) mesh: keep every vertex
        out = v
    return out


def _pose_matrix(p: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """(..., 3), (..., 4) -> (..., 4, 4) homogeneous transforms."""
    p = np.asarray(p, float)
    T = np.zeros((*p.shape[:-1], 4, 4))
    T[..., :3, :3] = matrix_from_quat(np.asarray(q_xyzw, float))
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


# --------------------------------------------------------------------------------------------
# sequences
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RenderSummary:
    """What :func:`render_sequence` wrote.

    Attributes:
        frames: images written.
        gt_rows: rows of gt_boxes.csv.
        occluded_frames: per object id, frames where it is partly visible (0 < visible < 0.99)
            while fully inside the image.
        min_visible: per object id, the smallest visible share over frames where it is visible.
        occluder_frames: frames at which the scene placed an occluder on a line of sight.
    """

    frames: int
    gt_rows: int
    occluded_frames: dict[int, int]
    min_visible: dict[int, float]
    occluder_frames: tuple[int, ...]


def _blur_poses(scenario: Any, frame: int, samples: int, shutter: float,
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Sub-frame poses over ``shutter`` of the interval before ``frame`` (linear position,
    normalised-linear quaternion interpolation between the two frames)."""
    if samples <= 1 or frame == 0:
        return []
    out = []

    def lerp(p: np.ndarray, q: np.ndarray, a: float) -> tuple[np.ndarray, np.ndarray]:
        pp = (1 - a) * p[frame] + a * p[frame - 1]
        q0, q1 = q[frame], q[frame - 1]
        q1 = q1 if float(np.dot(q0, q1)) >= 0 else -q1
        qq = (1 - a) * q0 + a * q1
        return pp, qq / np.linalg.norm(qq)

    for j in range(1, samples):
        a = shutter * j / samples  # 0 < a < shutter: how far back towards the previous frame
        Tc = _pose_matrix(*lerp(scenario.p_world_cam, scenario.q_world_cam, a))
        To = np.stack([_pose_matrix(*lerp(o.p_world_obj, o.q_world_obj, a))
                       for o in scenario.objects])
        out.append((Tc, To))
    return out


def render_sequence(
    scenario: Any,
    out: str | Path,
    config: RenderConfig = RenderConfig(),
    progress: Callable[[Iterable[int], int], Iterable[int]] | None = None,
) -> RenderSummary:
    """Render every frame of ``scenario`` into the sequence directory ``out``.

    Writes images/000000.png (or .jpg) ..., gt_boxes.csv (:data:`GT_BOX_COLUMNS`; one row per
    frame and object that is at least partly visible) and, with ``config.masks``,
    masks/<frame>_<id>.png. The angled box ``cx..angle`` of a silhouette that is wholly visible
    (``visible == 1`` and its outline inside the image) is the exact min-area box of the mesh's
    projected outline (the hull of its projected vertices); of a partly visible one, the mask's
    estimate (:func:`silhouette_boxes`: boundary pixel centres expanded by half a pixel). The
    other sequence files (camera.yaml, gt.csv, ...) are written by
    :func:`write_rendered_sequence`. Deterministic for the scenario's seed.
    """
    out = Path(out)
    img_dir, mask_dir = _fresh_output_dirs(out, config.masks)
    seed = int(scenario.seed)
    scene_cfg = config.scene
    lighting = None
    if config.lighting_change is not None:
        scene_cfg = replace(scene_cfg, light_variation=config.lighting_change)
        lighting = lighting_changes(scenario.timestamps, config.lighting_change, seed)
    camera_fx = lighting is not None or config.lens_blur > 0
    static = build_scene(scenario, scene_cfg, seed=seed)
    meshes = [
        class_mesh(scenario.classes[o.class_name], seed=int(scenario.seed) * 31 + o.object_id)
        for o in scenario.objects
    ]
    m = scenario.n_frames
    T_wc = _pose_matrix(scenario.p_world_cam, scenario.q_world_cam)
    T_wo = np.stack([_pose_matrix(o.p_world_obj, o.q_world_obj) for o in scenario.objects], 1)
    rng = np.random.default_rng([int(scenario.seed), 9127])
    gt = _GtBoxRows(scenario, meshes)
    frames: Iterable[int] = range(m)
    if progress is not None:
        frames = progress(range(m), m)
    png = [cv2.IMWRITE_PNG_COMPRESSION, int(config.png_compression)]
    ext = config.image_format
    img_params = png if ext == "png" else [cv2.IMWRITE_JPEG_QUALITY, int(config.jpeg_quality)]
    with FrameRenderer(scenario.camera, meshes, static, antialias=config.antialias) as renderer, \
            ThreadPoolExecutor(max_workers=1) as pool:
        writer = _ImageWriter(pool)
        for f in frames:
            fr = renderer.render(
                T_wc[f], T_wo[f],
                blur_poses=_blur_poses(scenario, f, config.motion_blur, config.shutter),
                gain=None if camera_fx else static.gains[f],
                noise_std=0.0 if camera_fx else config.sensor_noise, rng=rng,
            )
            image = fr.image if not camera_fx else apply_camera(
                fr.image, static.gains[f], lighting, f, config.lens_blur, config.sensor_noise, rng)
            writer.write(img_dir / f"{f:06d}.{ext}", np.ascontiguousarray(image[..., ::-1]),
                         img_params)
            for i in gt.add_frame(f, fr):
                if config.masks:
                    oid = scenario.objects[i].object_id
                    writer.write(mask_dir / f"{f:06d}_{oid}.png",
                                 fr.masks[i].astype(np.uint8) * 255)
        writer.wait()
    with open(out / "gt_boxes.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(GT_BOX_COLUMNS)
        w.writerows(gt.rows)
    return RenderSummary(m, len(gt.rows), gt.occluded, gt.min_visible, static.occluder_frames)


def _fresh_output_dirs(out: Path, masks: bool) -> tuple[Path, Path]:
    """Empty ``out/images`` (created) and ``out/masks`` (created only with ``masks``)."""
    img_dir = out / "images"
    if img_dir.exists():
        shutil.rmtree(img_dir)
    img_dir.mkdir(parents=True)
    mask_dir = out / "masks"
    if mask_dir.exists():
        shutil.rmtree(mask_dir)
    if masks:
        mask_dir.mkdir()
    return img_dir, mask_dir


class _ImageWriter:
    """``cv2.imwrite`` in a writer thread (cv2 releases the GIL), overlapping the rendering; at
    most 8 images wait to be written."""

    def __init__(self, pool: ThreadPoolExecutor) -> None:
        self._pool = pool
        self._pending: deque[Future[bool]] = deque()

    def write(self, path: Path, img: np.ndarray, params: list[int] | None = None) -> None:
        while len(self._pending) >= 8:
            self._pending.popleft().result()
        self._pending.append(self._pool.submit(cv2.imwrite, str(path), img, params or []))

    def wait(self) -> None:
        """Wait for every image submitted (raising a writer's error)."""
        for fut in self._pending:
            fut.result()


class _GtBoxRows:
    """The gt_boxes.csv rows of a sequence being rendered, frame by frame, with the visibility
    summary of :class:`RenderSummary` (``occluded``, ``min_visible``)."""

    def __init__(self, scenario: Any, meshes: list[ColoredMesh]) -> None:
        self.camera = scenario.camera
        self.objects = scenario.objects
        self.rows: list[list[object]] = []
        self.occluded: dict[int, int] = {o.object_id: 0 for o in scenario.objects}
        self.min_visible: dict[int, float] = {}
        # per object (m, n, 2): the class's points and the mesh's outline hull, projected (NaN
        # behind the camera)
        self.uv_points: list[np.ndarray] = []
        self.uv_outline: list[np.ndarray] = []
        for i, o in enumerate(scenario.objects):
            p, q = scenario.poses_cam_obj(i)
            R = matrix_from_quat(q)
            pts = np.asarray(scenario.classes[o.class_name].points, float)
            self.uv_points.append(self.camera.project(np.einsum("mij,nj->mni", R, pts)
                                                      + p[:, None, :]))
            hull = outline_hull_obj(meshes[i])
            self.uv_outline.append(self.camera.project(np.einsum("mij,nj->mni", R, hull)
                                                       + p[:, None, :]))

    def add_frame(self, f: int, fr: RenderedFrame) -> list[int]:
        """Add the rows of frame ``f``; returns the indices of the objects that got one."""
        cam = self.camera
        added: list[int] = []
        for i, o in enumerate(self.objects):
            sb = silhouette_boxes(fr.masks[i]) if fr.visible[i] > 0 else None
            if sb is None:
                continue
            box = sb.box
            outline = self.uv_outline[i][f]
            if fr.visible[i] >= 1.0 and cam.in_image(outline).all():
                # the whole silhouette is visible: the box of its exact outline
                box = canonical_box(min_area_rect(outline))
            uv = self.uv_points[i][f]
            if np.all(np.isfinite(uv)):
                pbox = min_area_rect(uv)
            else:
                pbox = np.full(5, np.nan)
            vis = float(fr.visible[i])
            self.rows.append([f, o.object_id, o.class_name, f"{vis:.4f}",
                              *(int(x) for x in sb.aabb), *(_fmt(x) for x in box),
                              *(_fmt(x) for x in pbox)])
            self.min_visible[o.object_id] = min(self.min_visible.get(o.object_id, 1.0), vis)
            if vis < 0.99 and cam.in_image(uv).all():
                self.occluded[o.object_id] += 1
            added.append(i)
        return added


def _fmt(x: float) -> str:
    return "" if not np.isfinite(x) else f"{float(x):.4f}"


def write_rendered_sequence(
    sim_config: Any,
    out: str | Path,
    config: RenderConfig = RenderConfig(),
    boxes: bool = False,
    progress: Callable[[Iterable[int], int], Iterable[int]] | None = None,
) -> RenderSummary:
    """Simulate and render a complete sequence directory.

    Writes the box simulator's files (camera.yaml, objects.yaml, frames.csv, gt.csv, init.csv,
    camera_poses.txt; boxes.csv only with ``boxes=True``: ground-truth boxes with the simulator's
    noise) and the rendered images, gt_boxes.csv and optional masks.

    Args:
        sim_config: a :class:`raptor.sim.SimConfig`.
        out: sequence directory.
        config: render options.
        boxes: also write boxes.csv.
    """
    from raptor.sim import make_scenario, write_ground_truth, write_simulated_sequence

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if boxes:
        write_simulated_sequence(sim_config, out)
    else:
        write_ground_truth(make_scenario(sim_config), out, sim_config.init_noise_m,
                           camera_poses=sim_config.camera_poses)
        stale = out / "boxes.csv"
        if stale.exists():
            stale.unlink()
    scenario = make_scenario(sim_config)
    summary = render_sequence(scenario, out, config, progress)
    # init.csv (the protocol's start) must show the whole object: re-pick the start frames
    # among those where the object is also unhidden (visible >= 0.99 in gt_boxes.csv).
    gt = read_gt_boxes(out / "gt_boxes.csv")
    unoccluded = []
    for obj in scenario.objects:
        mask = np.zeros(scenario.n_frames, dtype=bool)
        rows = (gt.object_id == obj.object_id) & (gt.visible >= 0.99)
        mask[gt.frame[rows]] = True
        unoccluded.append(mask)
    write_ground_truth(scenario, out, sim_config.init_noise_m, unoccluded,
                       camera_poses=sim_config.camera_poses)
    return summary
