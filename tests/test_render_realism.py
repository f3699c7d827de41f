"""Renders that look like the world: photographic backgrounds, distractors, lighting changes,
lens blur, sensor noise, JPEG (``raptor simulate --render --realistic``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("pyrender")
pytest.importorskip("skimage")

from raptor.io import read_gt_boxes
from raptor.sim import SimConfig
from raptor.sim.appearance import apply_camera
from raptor.sim.photos import SKIMAGE, load_photos
from raptor.sim.render import RenderConfig, write_rendered_sequence
from raptor.sim.scene import SceneConfig

W, H = 160, 120


@pytest.fixture(scope="module")
def gl() -> None:
    """Skip when no headless OpenGL context can be made (no EGL / OSMesa)."""
    from raptor.sim.renderer import RenderBackendError, _pyrender

    try:
        pr = _pyrender()
        r = pr.OffscreenRenderer(8, 8)
        r.delete()
    except (RenderBackendError, Exception) as exc:  # the GL stack raises many types
        pytest.skip(f"no headless OpenGL: {exc}")


def _sim(scenario: str = "tabletop", frames: int = 3, seed: int = 3) -> SimConfig:
    return SimConfig(scenario=scenario, seed=seed, frames=frames, width=W, height=H,
                     n_objects=2 if scenario == "tabletop" else 1)


def _images(seq: Path) -> list[np.ndarray]:
    return [cv2.imread(str(p)) for p in sorted((seq / "images").iterdir())]


def _edge_density(img: np.ndarray) -> float:
    """Share of Canny edge pixels: photos are full of edges, procedural textures are smooth
    noise (or regular tiles)."""
    return float(np.mean(cv2.Canny(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), 60, 150) > 0))


def _colour_entropy(img: np.ndarray) -> float:
    """Entropy (bits) of the 8 x 8 x 8 colour histogram: photos have many colours."""
    q = (img // 32).reshape(-1, 3).astype(np.int64)
    p = np.bincount(q[:, 0] * 64 + q[:, 1] * 8 + q[:, 2], minlength=512) / len(q)
    p = p[p > 0]
    return float(-(p * np.log2(p)).sum())


def test_bundled_photos_are_offline_and_user_folder_is_read(tmp_path: Path) -> None:
    photos = load_photos(SKIMAGE)
    assert len(photos.images) >= 10 and photos.ground
    assert all(im.dtype == np.uint8 and im.ndim == 3 and max(im.shape[:2]) <= 512
               for im in photos.images)
    rng = np.random.default_rng(0)
    cv2.imwrite(str(tmp_path / "b.png"), rng.integers(0, 255, (40, 60, 3), dtype=np.uint8))
    cv2.imwrite(str(tmp_path / "a.jpg"), np.full((900, 600), 128, np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    (tmp_path / "broken.png").write_bytes(b"not a png")
    user = load_photos(str(tmp_path))
    assert len(user.images) == 2 and user.grey == (True, False)  # sorted by name: a.jpg, b.png
    assert user.images[0].shape == (512, 341, 3)  # longest side scaled to 512


def test_bad_backgrounds_folder_names_the_path(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from raptor.cli import main

    missing = tmp_path / "no_such_folder"
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "readme.txt").write_text("x")
    base = ["simulate", "--render", "--frames", "2", "--width", str(W), "--height", str(H)]
    for folder, what in ((missing, "not found"), (empty, "no readable image")):
        out = tmp_path / f"out_{folder.name}"
        assert main([*base, "--backgrounds", str(folder), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert str(folder) in err and what in err
        assert not (out / "images").exists()  # refused before anything was rendered
    assert main([*base, "--jpeg-quality", "50", "--image-format", "png",
                 "--out", str(tmp_path / "x")]) == 2
    assert "--jpeg-quality" in capsys.readouterr().err
    for bad in (["--lighting-change", "2"], ["--lens-blur", "-1"], ["--distractors", "-1"]):
        assert main([*base, *bad, "--out", str(tmp_path / "x")]) == 2
        assert bad[0] in capsys.readouterr().err


def test_camera_noise_has_the_stated_std() -> None:
    flat = np.full((200, 200, 3), 100.0, np.float32)
    out = apply_camera(flat, None, None, 0, 0.0, 4.0, np.random.default_rng(1))
    expected = 4.0 + np.sqrt(4.0 * 100.0 / 16.0)  # read noise + shot noise at level 100
    assert abs(float(out.std()) - expected) < 0.05 * expected
    assert abs(float(out.mean()) - 100.0) < 0.2


def test_photo_backgrounds_look_like_photos(gl: None, tmp_path: Path) -> None:
    """Photo walls and floor have far more edges and more colours than the procedural textures, and
    the appearance-only options leave gt_boxes.csv byte for byte as it was."""
    plain, photo, fx = tmp_path / "plain", tmp_path / "photo", tmp_path / "fx"
    sim = _sim("drone", seed=2)
    write_rendered_sequence(sim, plain, RenderConfig())
    write_rendered_sequence(sim, photo, RenderConfig(scene=SceneConfig(photos=SKIMAGE)))
    a, b = _images(plain), _images(photo)
    edges = [np.mean([_edge_density(im) for im in ims]) for ims in (a, b)]
    assert edges[1] > 1.8 * edges[0]  # measured: 0.060 vs 0.023
    # the photos' colours: more distinct colours in every frame
    assert all(_colour_entropy(pb) > _colour_entropy(pa) - 0.5 for pa, pb in zip(a, b, strict=True))
    assert max(_colour_entropy(im) for im in b) > max(_colour_entropy(im) for im in a) + 0.3
    # photos re-texture, they add no geometry: the same ground truth
    assert (plain / "gt_boxes.csv").read_bytes() == (photo / "gt_boxes.csv").read_bytes()
    cfg = RenderConfig(scene=SceneConfig(photos=SKIMAGE), motion_blur=2, sensor_noise=3.0,
                       lens_blur=0.8, lighting_change=0.3, image_format="jpg",
                       jpeg_quality=70)
    write_rendered_sequence(sim, fx, cfg)
    assert (fx / "gt_boxes.csv").read_bytes() == (photo / "gt_boxes.csv").read_bytes()
    assert sorted(p.suffix for p in (fx / "images").iterdir()) == [".jpg"] * 3
    diff = np.abs(b[1].astype(float) - _images(fx)[1].astype(float))
    assert float(np.mean(diff)) > 2.0  # the image did change


def test_jpeg_quality_sets_file_size(gl: None, tmp_path: Path) -> None:
    sizes = {}
    for q in (30, 95):
        out = tmp_path / f"q{q}"
        write_rendered_sequence(_sim(frames=2), out, RenderConfig(
            image_format="jpg", jpeg_quality=q, scene=SceneConfig(photos=SKIMAGE)))
        sizes[q] = sum(p.stat().st_size for p in (out / "images").iterdir())
    assert sizes[30] < 0.6 * sizes[95]


def test_distractors_only_hide_the_targets(gl: None, tmp_path: Path) -> None:
    """Distractors are scene geometry: every target pixel visible with them is visible without
    them, and the ground truth follows the masks."""
    from raptor.sim.render import silhouette_boxes

    without, with_ = tmp_path / "without", tmp_path / "with"
    scene = SceneConfig(photos=SKIMAGE, clutter=2, occluders=0)
    write_rendered_sequence(_sim(frames=4), without, RenderConfig(masks=True, scene=scene))
    write_rendered_sequence(_sim(frames=4), with_, RenderConfig(
        masks=True, scene=SceneConfig(photos=SKIMAGE, clutter=2, occluders=0, distractors=10)))
    g0, g1 = read_gt_boxes(without / "gt_boxes.csv"), read_gt_boxes(with_ / "gt_boxes.csv")
    assert set(zip(g1.frame, g1.object_id, strict=True)) <= set(
        zip(g0.frame, g0.object_id, strict=True))
    for k in range(len(g1.frame)):
        name = f"{g1.frame[k]:06d}_{g1.object_id[k]}.png"
        m1 = cv2.imread(str(with_ / "masks" / name), 0) > 0
        m0 = cv2.imread(str(without / "masks" / name), 0) > 0
        assert not np.any(m1 & ~m0)
        j = np.flatnonzero((g0.frame == g1.frame[k]) & (g0.object_id == g1.object_id[k]))[0]
        assert g1.visible[k] <= g0.visible[j] + 1e-4
        sb = silhouette_boxes(m1)
        assert sb is not None
        np.testing.assert_array_equal(sb.aabb, g1.aabb[k])


def test_distractors_are_placed_clear_of_camera_and_targets() -> None:
    from raptor.sim import make_scenario
    from raptor.sim.dressing import _tracks, place_distractors
    from raptor.sim.scene import build_scene

    for kind in ("drone", "tabletop"):
        scenario = make_scenario(_sim(kind, frames=120, seed=5))
        static = build_scene(scenario, SceneConfig(texture_size=32), seed=5)
        boxes = place_distractors(np.random.default_rng(0), scenario, list(static.meshes), 8)
        assert len(boxes) >= 5, kind
        tracks = _tracks(scenario)
        for d in boxes:
            assert float(d.distance(tracks.cams).min()) >= 0.3
            for c, r in zip(tracks.centres, tracks.radii, strict=True):
                assert float(d.distance(c).min()) > r
        if kind == "tabletop":
            assert any(d.kind in ("box", "sheet") for d in boxes)
        else:
            assert {d.kind for d in boxes} <= {"panel", "crate"}


def test_realistic_preset_is_deterministic(gl: None, tmp_path: Path) -> None:
    from raptor.cli import main

    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        rc = main(["simulate", "--render", "--realistic", "--scenario", "tabletop", "--seed", "4",
                   "--frames", "3", "--width", str(W), "--height", str(H), "--distractors", "4",
                   "--out", str(out), "--quiet"])
        assert rc == 0
    files = sorted(p.name for p in (outs[0] / "images").iterdir())
    assert files == ["000000.jpg", "000001.jpg", "000002.jpg"]
    for name in files:
        assert (outs[0] / "images" / name).read_bytes() == (outs[1] / "images" / name).read_bytes()
    assert (outs[0] / "gt_boxes.csv").read_bytes() == (outs[1] / "gt_boxes.csv").read_bytes()
    cfg = RenderConfig.realistic()
    assert cfg.scene.photos == SKIMAGE and cfg.scene.distractors == 8
    assert cfg.image_format == "jpg" and cfg.motion_blur > 1 and cfg.sensor_noise > 0
