"""Rendered sequences: silhouettes agree with raptor's projection, ground truth is consistent."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("pyrender")

from raptor.camera import Camera
from raptor.geometry import matrix_from_quat, min_area_rect, quat_from_rotvec
from raptor.io import read_gt_boxes
from raptor.objects import ObjectClass, builtin_classes
from raptor.sim.meshes import PROCEDURAL_CLASSES, class_mesh
from raptor.sim.render import (
    GT_BOX_COLUMNS,
    FrameRenderer,
    RenderConfig,
    render_sequence,
    silhouette_boxes,
)
from raptor.sim.scene import SceneConfig, StaticScene, quad_mesh

W, H = 160, 120


def _camera(dist: tuple[float, ...] | None = None) -> Camera:
    return Camera.from_intrinsics(130.0, 128.0, 81.3, 57.6, W, H, dist=dist)


def _box_class() -> ObjectClass:
    return ObjectClass.from_size("crate", (0.30, 0.20, 0.12), symmetry=None)


def _pose(rotvec: tuple[float, float, float], p: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat(quat_from_rotvec(np.asarray(rotvec, float)))
    T[:3, 3] = p
    return T


def _empty_scene(meshes: tuple = ()) -> StaticScene:  # type: ignore[type-arg]
    return StaticScene(meshes=meshes, gains=np.ones((1, 3), np.float32))


def _hull_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance between the convex hulls of two point sets (pixels)."""
    ha = cv2.convexHull(a.astype(np.float32))
    hb = cv2.convexHull(b.astype(np.float32))
    d1 = max(abs(cv2.pointPolygonTest(hb, tuple(map(float, p[0])), True)) for p in ha)
    d2 = max(abs(cv2.pointPolygonTest(ha, tuple(map(float, p[0])), True)) for p in hb)
    return float(max(d1, d2))


def _inside_box(box: np.ndarray, pts: np.ndarray, tol: float) -> bool:
    """Whether every point (n, 2) lies inside the angled box (5,), to within ``tol`` px."""
    a = box[4]
    d = pts - box[:2]
    s = np.abs(d @ np.array([np.cos(a), np.sin(a)]))
    t = np.abs(d @ np.array([-np.sin(a), np.cos(a)]))
    return bool(np.all(s <= box[2] / 2 + tol) and np.all(t <= box[3] / 2 + tol))


def _mask_corners(mask: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(mask)
    pts = np.stack([u, v], 1).astype(float)
    off = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    return (pts[:, None] + off[None]).reshape(-1, 2)


POSES = [
    ((0.3, -0.5, 0.2), (0.05, -0.02, 1.1)),
    ((1.2, 0.4, -0.7), (-0.10, 0.06, 1.4)),
    ((-0.6, 2.0, 0.9), (0.12, 0.05, 0.9)),
]


@pytest.mark.parametrize("dist", [None, (-0.12, 0.03, 0.001, -0.0005, 0.0)])
def test_silhouette_hull_matches_projected_points(dist: tuple[float, ...] | None) -> None:
    """The mesh of a box class is exactly the hull of its points: the rendered mask's hull and
    the projected points' hull agree to within 1 px, with and without lens distortion."""
    cam = _camera(dist)
    cls = _box_class()
    mesh = class_mesh(cls)
    np.testing.assert_allclose(mesh.bounds, [cls.points.min(0), cls.points.max(0)], atol=1e-12)
    with FrameRenderer(cam, [mesh], _empty_scene()) as r:
        for rv, p in POSES:
            T = _pose(rv, p)
            fr = r.render(np.eye(4), T[None])
            mask = fr.masks[0]
            assert mask.shape == (H, W)
            uv = cam.project(cls.points @ T[:3, :3].T + T[:3, 3])
            assert cam.in_image(uv).all()
            assert _hull_distance(_mask_corners(mask), uv) <= 1.0
            # the projected centre lies inside the mask
            c = cam.project(T[:3, 3])
            assert mask[round(float(c[1])), round(float(c[0]))]
            assert fr.visible[0] == pytest.approx(1.0)
            # gt boxes: silhouette min-area box matches the projected points' box
            sb = silhouette_boxes(mask)
            assert sb is not None
            pbox = min_area_rect(uv)
            np.testing.assert_allclose(sb.box[:2], pbox[:2], atol=0.75)
            sides = np.sort(sb.box[2:4])
            np.testing.assert_allclose(sides, np.sort(pbox[2:4]), atol=1.5)
            v, u = np.nonzero(mask)
            assert list(sb.aabb) == [u.min(), v.min(), u.max(), v.max()]


def test_visibility_under_occlusion_and_clipping() -> None:
    cam = _camera()
    cls = _box_class()
    mesh = class_mesh(cls)
    T = _pose((0.0, 0.0, 0.0), (0.0, 0.0, 1.2))  # box faces the camera, centred
    uv = cam.project(cls.points @ T[:3, :3].T + T[:3, 3])
    u_mid = float(uv[:, 0].mean())
    # a wall at z = 0.8 covering everything left of the object's centre (in the image)
    z = 0.8
    x_edge = (u_mid - cam.cx) / cam.fx * z
    wall = quad_mesh(
        origin=np.array([x_edge - 2.0, -1.0, z]), edge_u=np.array([0.0, 2.0, 0.0]),
        edge_v=np.array([2.0, 0.0, 0.0]), texture=None, lights=(), ambient=np.full(3, 0.5),
    )
    Tc = _pose((0.0, 0.0, 0.0), ((W - 1 - cam.cx) / cam.fx * 1.2, 0.0, 1.2))
    with FrameRenderer(cam, [mesh], _empty_scene()) as r0:
        alone = r0.render(np.eye(4), T[None])
    # one GL context at a time (closing one releases the EGL display)
    big = Camera.from_intrinsics(cam.fx, cam.fy, cam.cx + W / 2, cam.cy + H / 2, 2 * W, 2 * H)
    with FrameRenderer(big, [mesh], _empty_scene()) as rb:
        whole = rb.render(np.eye(4), Tc[None])
    with FrameRenderer(cam, [mesh], _empty_scene((wall,))) as r:
        fr = r.render(np.eye(4), T[None])
        assert fr.full_area_px[0] == pytest.approx(alone.full_area_px[0], rel=1e-6)
        assert fr.visible[0] == pytest.approx(0.5, abs=0.04)
        _, u = np.nonzero(fr.masks[0])
        assert u.min() >= u_mid - 1.0
        # half out of the image on the right: the full silhouette still counts the clipped part
        clipped = r.render(np.eye(4), Tc[None])
        assert whole.visible[0] == pytest.approx(1.0)
        area = float(whole.masks[0].sum())
        assert clipped.full_area_px[0] == pytest.approx(area, rel=0.02)
        assert clipped.visible[0] == pytest.approx(clipped.masks[0].sum() / area, rel=0.02)
        assert 0.4 < clipped.visible[0] < 0.6
        # entirely behind the wall
        Tb = _pose((0.0, 0.0, 0.0), (-0.3, 0.0, 1.5))
        hidden = r.render(np.eye(4), Tb[None])
        assert hidden.visible[0] == 0.0
        assert not hidden.masks[0].any()


def test_two_targets_occluding_each_other() -> None:
    cam = _camera()
    cls = _box_class()
    meshes = [class_mesh(cls), class_mesh(cls, seed=1)]
    front = _pose((0.0, 0.0, 0.0), (-0.15, 0.0, 1.0))
    back = _pose((0.0, 0.0, 0.0), (0.0, 0.0, 1.6))
    with FrameRenderer(cam, meshes, _empty_scene()) as r:
        fr = r.render(np.eye(4), np.stack([front, back]))
        ref = r.render(np.eye(4), np.stack([front, _pose((0.0, 0.0, 0.0), (0.0, 0.0, 40.0))]))
    assert fr.visible[0] == pytest.approx(1.0)
    assert 0.05 < fr.visible[1] < 0.95
    assert not np.any(fr.masks[0] & fr.masks[1])
    np.testing.assert_array_equal(fr.masks[0], ref.masks[0])


@pytest.mark.parametrize("name", PROCEDURAL_CLASSES)
def test_mesh_sizes_match_classes(name: str) -> None:
    cls = builtin_classes()[name]
    mesh = class_mesh(cls)
    np.testing.assert_allclose(mesh.bounds[1] - mesh.bounds[0], cls.size, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mesh.bounds, [cls.points.min(0), cls.points.max(0)], atol=1e-12)
    assert len(mesh.faces) < 2000  # low-poly
    assert np.all((mesh.colors >= 0) & (mesh.colors <= 1))


def test_mesh_file_is_loaded(tmp_path: Path) -> None:
    import trimesh

    path = tmp_path / "thing.ply"
    trimesh.creation.icosphere(subdivisions=1, radius=0.05).export(path)
    cls = ObjectClass.from_size("thing", (0.1, 0.1, 0.1), symmetry=None, mesh=str(path))
    mesh = class_mesh(cls)
    np.testing.assert_allclose(mesh.bounds[1] - mesh.bounds[0], [0.1, 0.1, 0.1], atol=0.01)


def _small_sim(scenario: str, frames: int = 6, seed: int = 2):  # type: ignore[no-untyped-def]
    from raptor.sim import SimConfig

    n = 2 if scenario == "tabletop" else 1
    return SimConfig(scenario=scenario, seed=seed, frames=frames, width=W, height=H,
                     n_objects=n)


def test_rendered_sequence_files_and_determinism(tmp_path: Path) -> None:
    from raptor.io import load_sequence
    from raptor.sim.render import write_rendered_sequence

    cfg = RenderConfig(masks=True, sensor_noise=2.0, motion_blur=2,
                       scene=SceneConfig(clutter=3, texture_size=64))
    a, b = tmp_path / "a", tmp_path / "b"
    sa = write_rendered_sequence(_small_sim("tabletop"), a, cfg)
    write_rendered_sequence(_small_sim("tabletop"), b, cfg, boxes=True)
    seq = load_sequence(a, require_images=True)
    assert seq.image_paths is not None and len(seq.image_paths) == 6
    assert not (a / "boxes.csv").exists() and (b / "boxes.csv").exists()
    for f in sorted((a / "images").iterdir()):
        assert f.read_bytes() == (b / "images" / f.name).read_bytes()
    assert (a / "gt_boxes.csv").read_bytes() == (b / "gt_boxes.csv").read_bytes()
    with open(a / "gt_boxes.csv") as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == GT_BOX_COLUMNS
    gt = read_gt_boxes(a / "gt_boxes.csv")
    assert len(gt.frame) == sa.gt_rows > 0
    img = cv2.imread(str(a / "images" / "000000.png"))
    assert img.shape == (H, W, 3)
    # masks agree with the gt boxes
    for k in range(len(gt.frame)):
        mask = cv2.imread(str(a / "masks" / f"{gt.frame[k]:06d}_{gt.object_id[k]}.png"), 0) > 0
        sb = silhouette_boxes(mask)
        assert sb is not None
        np.testing.assert_array_equal(sb.aabb, gt.aabb[k])
        if gt.visible[k] < 1.0:  # partly visible: the mask's estimate
            np.testing.assert_allclose(sb.box, gt.box[k], atol=1e-3)
        else:  # wholly visible: the exact outline's box holds every mask pixel centre, and
            # the mask's estimate has about its area (not its angle: a near-square outline has
            # min-area boxes of nearly equal area at quite different angles)
            v, u = np.nonzero(mask)
            assert _inside_box(gt.box[k], np.stack([u, v], 1).astype(float), tol=0.05)
            perimeter = 2.0 * gt.box[k, 2:4].sum()
            assert abs(sb.box[2] * sb.box[3] - gt.box[k, 2] * gt.box[k, 3]) <= 0.6 * perimeter
        assert 0.0 < gt.visible[k] <= 1.0


def test_drone_sequence_has_occlusions(tmp_path: Path) -> None:
    from raptor.sim import make_scenario

    scenario = make_scenario(_small_sim("drone", frames=300, seed=0))
    # render only frames around an occluder to keep the test fast
    from raptor.sim.scene import build_scene

    static = build_scene(scenario, SceneConfig(texture_size=64), seed=0)
    assert static.occluder_frames, "no occluder placed on the line of sight"
    k = static.occluder_frames[0]
    from raptor.sim.render import _pose_matrix

    T_wc = _pose_matrix(scenario.p_world_cam, scenario.q_world_cam)
    T_wo = _pose_matrix(scenario.objects[0].p_world_obj, scenario.objects[0].q_world_obj)
    cls = scenario.classes[scenario.objects[0].class_name]
    with FrameRenderer(scenario.camera, [class_mesh(cls)], static) as r:
        vis = [r.render(T_wc[f], T_wo[f][None]).visible[0]
               for f in range(max(0, k - 40), min(300, k + 40), 4)]
    assert min(vis) < 0.7
    assert max(vis) > 0.9


def test_render_sequence_summary(tmp_path: Path) -> None:
    from raptor.sim import make_scenario

    scenario = make_scenario(_small_sim("drone", frames=4))
    s = render_sequence(scenario, tmp_path, RenderConfig(scene=SceneConfig(texture_size=64)))
    assert s.frames == 4
    assert len(list((tmp_path / "images").iterdir())) == 4


def test_jpeg_images_match_png_and_load(tmp_path: Path) -> None:
    from raptor.io import load_sequence
    from raptor.sim.render import write_rendered_sequence

    scene = SceneConfig(texture_size=64)
    write_rendered_sequence(_small_sim("drone", frames=3), tmp_path / "png",
                            RenderConfig(scene=scene))
    write_rendered_sequence(_small_sim("drone", frames=3), tmp_path / "jpg",
                            RenderConfig(scene=scene, image_format="jpg", jpeg_quality=95))
    seq = load_sequence(tmp_path / "jpg", require_images=True)
    assert seq.image_paths is not None
    assert [p.suffix for p in seq.image_paths] == [".jpg"] * 3
    a = cv2.imread(str(tmp_path / "png" / "images" / "000001.png")).astype(float)
    b = cv2.imread(str(seq.image_paths[1])).astype(float)
    assert np.mean(np.abs(a - b)) < 3.0  # same render, only JPEG loss
    assert ((tmp_path / "png" / "gt_boxes.csv").read_bytes()
            == (tmp_path / "jpg" / "gt_boxes.csv").read_bytes())
    with pytest.raises(ValueError, match="image_format"):
        RenderConfig(image_format="bmp")


def test_yolo_dataset(tmp_path: Path) -> None:
    import yaml

    from raptor.sim.dataset import YOLO_CLASSES, DatasetConfig, write_yolo_dataset

    cfg = DatasetConfig(val_fraction=0.5, frames_per_scene=2,
                        scene=SceneConfig(clutter=2, texture_size=32))
    s = write_yolo_dataset(tmp_path / "ds", 8, seed=3, width=W, height=H, config=cfg)
    assert s.train_images + s.val_images == 8
    data = yaml.safe_load((tmp_path / "ds" / "data.yaml").read_text())
    assert data["names"] == dict(enumerate(YOLO_CLASSES)) and data["nc"] == 7
    n_labels = 0
    for split in ("train", "val"):
        imgs = sorted((tmp_path / "ds" / "images" / split).glob("*.png"))
        for img in imgs:
            lab = tmp_path / "ds" / "labels" / split / (img.stem + ".txt")
            for line in lab.read_text().splitlines():
                cls, *box = line.split()
                assert 0 <= int(cls) < 7
                cx, cy, w, h = map(float, box)
                assert 0 < w <= 1 and 0 < h <= 1 and 0 <= cx <= 1 and 0 <= cy <= 1
                n_labels += 1
    assert n_labels == sum(s.labels.values()) > 0


def test_cli_render(tmp_path: Path) -> None:
    from raptor.cli import main

    out = tmp_path / "seq"
    rc = main(["simulate", "--render", "--scenario", "tabletop", "--seed", "1", "--frames", "3",
               "--width", str(W), "--height", str(H), "--boxes", "--masks", "--sensor-noise", "1",
               "--out", str(out)])
    assert rc == 0
    assert (out / "boxes.csv").exists() and (out / "gt_boxes.csv").exists()
    assert len(list((out / "images").glob("*.png"))) == 3
    assert main(["simulate", "--dataset", "yolo", "--out", str(tmp_path / "x")]) == 2


def _random_poses(cls: ObjectClass, cam: Camera, n: int, seed: int) -> list[np.ndarray]:
    """n random orientations, each at a distance where the points' box is 40 to 80 px long."""
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    while len(out) < n:
        rv = rng.normal(size=3)
        rv *= rng.uniform(0.0, np.pi) / np.linalg.norm(rv)
        T = _pose(tuple(rv), (0.0, 0.0, 1.0))  # type: ignore[arg-type]
        long_px = min_area_rect(cam.project(cls.points @ T[:3, :3].T + T[:3, 3]))[2:4].max()
        z = long_px / rng.uniform(40.0, 80.0)
        T[:3, 3] = (rng.uniform(-0.1, 0.1) * z, rng.uniform(-0.1, 0.1) * z, z)
        if cam.in_image(cam.project(class_mesh(cls).vertices_obj @ T[:3, :3].T + T[:3, 3]),
                        margin=2.0).all():
            out.append(T)
    return out


@pytest.mark.parametrize("name", PROCEDURAL_CLASSES)
def test_rendered_outline_matches_class_points(name: str) -> None:
    """Meshes vs class points, and the mask's half-pixel convention: over random views with the
    object 40 to 80 px long, the median ratio of the rendered silhouette's min-area box sides to
    the projected points' box sides (w/pw, h/ph) is 1 to within 3 %, and that of the mesh's exact
    outline to within 1 %.

    Tolerances: the mask samples the outline at pixel centres, so its box is uncertain by about
    +-0.5 px per side (1.2 to 2.5 % of 40 to 80 px; the median over views halves the spread but not
    the bias of the convention, which is about +0.3 px); the meshes' outlines differ from the
    points' by at most 0.5 % (the camera's lens, the laptop's lid thickness). The earlier meshes
    failed this: the camera's outline was 10 % and the bottle's 6 to 8 % smaller than its points'.
    """
    cam = _camera()
    cls = builtin_classes()[name]
    mesh = class_mesh(cls)
    ratios_mask, ratios_exact = [], []
    with FrameRenderer(cam, [mesh], _empty_scene()) as r:
        for T in _random_poses(cls, cam, 8, seed=PROCEDURAL_CLASSES.index(name)):
            pbox = min_area_rect(cam.project(cls.points @ T[:3, :3].T + T[:3, 3]))
            exact = min_area_rect(cam.project(mesh.vertices_obj @ T[:3, :3].T + T[:3, 3]))
            sb = silhouette_boxes(r.render(np.eye(4), T[None]).masks[0])
            assert sb is not None
            ratios_mask.append(np.sort(sb.box[2:4]) / np.sort(pbox[2:4]))
            ratios_exact.append(np.sort(exact[2:4]) / np.sort(pbox[2:4]))
    med_mask = np.median(ratios_mask, axis=0)
    med_exact = np.median(ratios_exact, axis=0)
    np.testing.assert_allclose(med_mask, 1.0, atol=0.03, err_msg=f"mask {med_mask}")
    np.testing.assert_allclose(med_exact, 1.0, atol=0.01, err_msg=f"exact {med_exact}")
    # the mesh's outline lies within the points' hull (meshes built on the rings and corners)
    assert np.all(np.asarray(ratios_exact) <= 1.0 + 0.02)


@pytest.mark.parametrize("name", ["quadrotor", "bottle", "can"])
def test_symmetric_meshes_are_the_points_cylinder(name: str) -> None:
    """A symmetric class's mesh is built on the points' 16-point rings: its outline is the
    cylinder's at every view (the min-area boxes of the projected mesh hull and points agree)."""
    cls = builtin_classes()[name]
    mesh = class_mesh(cls)
    rng = np.random.default_rng(3)
    rot = matrix_from_quat(quat_from_rotvec(rng.normal(size=(50, 3))))
    p = np.array([0.0, 0.0, 1.0])
    uv_m = (mesh.vertices_obj @ rot.transpose(0, 2, 1) + p)
    uv_p = (cls.points @ rot.transpose(0, 2, 1) + p)
    bm = min_area_rect(uv_m[..., :2] / uv_m[..., 2:] * 500.0)
    bp = min_area_rect(uv_p[..., :2] / uv_p[..., 2:] * 500.0)
    np.testing.assert_allclose(bm[:, 2] * bm[:, 3], bp[:, 2] * bp[:, 3], rtol=2e-3)


def test_init_frame_shows_the_whole_object(tmp_path: Path) -> None:
    """init.csv starts where the object is in view AND unhidden (drone seed 6 starts behind a
    pillar: the first frame with every point in the image has no visible silhouette)."""
    from raptor.io import read_poses
    from raptor.sim import fully_in_view, make_scenario
    from raptor.sim.render import write_rendered_sequence

    cfg = _small_sim("drone", frames=150, seed=6)
    write_rendered_sequence(cfg, tmp_path, RenderConfig(scene=SceneConfig(texture_size=32)))
    init = read_poses(tmp_path / "init.csv")
    gt = read_gt_boxes(tmp_path / "gt_boxes.csv")
    first_in_view = int(np.flatnonzero(fully_in_view(make_scenario(cfg), 0))[0])
    assert not np.any((gt.frame == first_in_view) & (gt.visible >= 0.99))
    f = int(init.frame[0])
    assert f > first_in_view
    assert np.any((gt.frame == f) & (gt.visible >= 0.99))
