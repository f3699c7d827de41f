"""Tests of the box-measurement simulator (raptor.sim) and `raptor simulate`."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from raptor.cli import main
from raptor.errors import InputError
from raptor.geometry import (
    box_residual,
    canonical_box,
    matrix_from_quat,
    min_area_rect,
    quat_angle_between,
    quat_multiply,
    quat_rotate,
)
from raptor.io import load_sequence
from raptor.sim import (
    TABLETOP_CLASSES,
    BoxNoise,
    Scenario,
    SimConfig,
    exact_boxes,
    fully_in_view,
    make_scenario,
    perturb_boxes,
    projected_points,
    sim_rng,
    simulate_boxes,
    write_simulated_sequence,
)

SEEDS = range(8)


@pytest.fixture(scope="module")
def drones() -> list[Scenario]:
    return [make_scenario(SimConfig(scenario="drone", seed=s)) for s in SEEDS]


@pytest.fixture(scope="module")
def tabletops() -> list[Scenario]:
    return [
        make_scenario(SimConfig(scenario="tabletop", seed=s, n_objects=1 + s % 3)) for s in SEEDS
    ]


def _cv2_points_px(scn: Scenario, obj_index: int, frame: int) -> np.ndarray:
    """Oracle projection of an object's class points with cv2.projectPoints: (n, 2)."""
    obj = scn.objects[obj_index]
    p, q = scn.poses_cam_obj(obj_index)
    rvec, _ = cv2.Rodrigues(matrix_from_quat(q[frame]))
    pts = np.asarray(scn.classes[obj.class_name].points, dtype=np.float64)
    uv, _ = cv2.projectPoints(pts, rvec, p[frame], scn.camera.K, scn.camera.dist)
    return uv.reshape(-1, 2)


# ---------------------------------------------------------------------- determinism


@pytest.mark.parametrize("scenario", ["drone", "tabletop"])
def test_two_runs_give_byte_identical_files(tmp_path: Path, scenario: str) -> None:
    config = SimConfig(scenario=scenario, seed=11, frames=120, n_objects=2 if scenario == "tabletop"
                       else 1)
    write_simulated_sequence(config, tmp_path / "a")
    write_simulated_sequence(config, tmp_path / "b")
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert {"camera.yaml", "objects.yaml", "frames.csv", "gt.csv", "init.csv", "boxes.csv",
            "camera_poses.txt"} <= set(names)
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    write_simulated_sequence(dataclasses.replace(config, seed=12), tmp_path / "c")
    assert (tmp_path / "a" / "gt.csv").read_bytes() != (tmp_path / "c" / "gt.csv").read_bytes()


def test_noise_settings_do_not_change_the_trajectory() -> None:
    a = make_scenario(SimConfig(scenario="drone", seed=5))
    b = make_scenario(SimConfig(scenario="drone", seed=5, noise=BoxNoise.none(), init_noise_m=0.1))
    np.testing.assert_array_equal(a.timestamps, b.timestamps)
    np.testing.assert_array_equal(a.p_world_cam, b.p_world_cam)
    np.testing.assert_array_equal(a.objects[0].q_world_obj, b.objects[0].q_world_obj)
    # Naming the class the seed would have drawn keeps the same tabletop scene.
    t = make_scenario(SimConfig(scenario="tabletop", seed=5))
    t2 = make_scenario(SimConfig(scenario="tabletop", seed=5, class_name=t.objects[0].class_name))
    np.testing.assert_array_equal(t.p_world_cam, t2.p_world_cam)


def test_named_streams_are_independent() -> None:
    a = sim_rng(3, "boxes").uniform(size=4)
    assert np.array_equal(a, sim_rng(3, "boxes").uniform(size=4))
    assert not np.array_equal(a, sim_rng(3, "init").uniform(size=4))
    assert not np.array_equal(a, sim_rng(4, "boxes").uniform(size=4))
    with pytest.raises(ValueError):
        sim_rng(3, "nope")


# ---------------------------------------------------------------------- scenario geometry


def test_timestamps_strictly_increase_with_jitter(drones: list[Scenario]) -> None:
    for scn in drones:
        dt = np.diff(scn.timestamps)
        assert scn.timestamps[0] == 0.0 and np.all(dt > 0)
        assert abs(dt.mean() - 1 / 30) < 1e-3
        assert dt.std() > 1e-4  # dt varies


def test_poses_cam_obj_compose_back_to_world(drones: list[Scenario]) -> None:
    scn = drones[0]
    p, q = scn.poses_cam_obj(0)
    p_world = scn.p_world_cam + quat_rotate(scn.q_world_cam, p)
    q_world = quat_multiply(scn.q_world_cam, q)
    np.testing.assert_allclose(p_world, scn.objects[0].p_world_obj, atol=1e-9)
    assert np.max(quat_angle_between(q_world, scn.objects[0].q_world_obj)) < 1e-6
    # quaternions are kept sign-continuous
    assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0)


def test_drone_range_room_and_level_camera(drones: list[Scenario]) -> None:
    for scn in drones:
        r = scn.ranges(0)
        assert r.min() >= 1.5 and r.max() <= 9.0, (scn.seed, r.min(), r.max())
        assert r.max() - r.min() > 1.0  # the range really varies
        assert scn.room_size is not None and scn.table_size is None
        half = np.array([scn.room_size[0] / 2, scn.room_size[1] / 2])
        for pos in (scn.objects[0].p_world_obj, scn.p_world_cam):
            assert np.all(np.abs(pos[:, :2]) < half - 0.3)
            assert np.all(pos[:, 2] > 0.3) and np.all(pos[:, 2] < scn.room_size[2] - 0.3)
        # camera y axis (down in the image) stays near world -z
        y_cam_world = matrix_from_quat(scn.q_world_cam)[:, :, 1]
        tilt = np.degrees(np.arccos(np.clip(-y_cam_world[:, 2], -1, 1)))
        assert tilt.max() < 8.0
        # the ego camera moves, slowly
        speed = np.linalg.norm(np.diff(scn.p_world_cam, axis=0), axis=1) / np.diff(scn.timestamps)
        assert 0.01 < speed.max() < 1.0


def test_quadrotor_is_upright_tilted_along_its_acceleration(drones: list[Scenario]) -> None:
    yaws = []
    for scn in drones:
        obj = scn.objects[0]
        assert obj.class_name == "quadrotor"
        R = matrix_from_quat(obj.q_world_obj)
        tilt = np.degrees(np.arccos(np.clip(R[:, 2, 2], -1, 1)))
        assert tilt.max() <= 20.0 + 1e-6
        assert tilt.max() > 3.0  # it does roll and pitch
        # the body z axis leans the way the drone accelerates (thrust = m (a + g))
        t, p = scn.timestamps, obj.p_world_obj
        acc = np.gradient(np.gradient(p, t, axis=0), t, axis=0)[5:-5]
        z_b = R[5:-5, :, 2]
        strong = np.linalg.norm(acc[:, :2], axis=1) > 0.3
        if strong.any():
            cos = np.einsum("ij,ij->i", z_b[strong, :2], acc[strong, :2]) / (
                np.linalg.norm(z_b[strong, :2], axis=1) * np.linalg.norm(acc[strong, :2], axis=1)
            )
            assert np.median(cos) > 0.9
        yaws.append(math.atan2(R[0, 1, 0], R[0, 0, 0]))
    assert np.ptp(yaws) > math.pi / 2  # any yaw


def test_drone_leaves_and_reenters_the_view(drones: list[Scenario]) -> None:
    for scn in drones:
        vis = fully_in_view(scn, 0)
        assert vis.mean() > 0.6, (scn.seed, vis.mean())
        first_in = np.argmax(vis)
        gone = np.flatnonzero(~vis[first_in:])
        assert gone.size > 0, scn.seed
        assert vis[first_in + gone[0]:].any(), f"seed {scn.seed}: never comes back"


def test_tabletop_objects_upright_static_apart_and_in_range(tabletops: list[Scenario]) -> None:
    for scn in tabletops:
        assert scn.table_size is not None and scn.room_size is None
        centres = []
        for i, obj in enumerate(scn.objects):
            cls = scn.classes[obj.class_name]
            assert obj.class_name in TABLETOP_CLASSES
            assert np.all(obj.p_world_obj == obj.p_world_obj[0])
            R = matrix_from_quat(obj.q_world_obj[0])
            np.testing.assert_allclose(R @ cls.up_axis, [0, 0, 1], atol=1e-9)
            pts_world = cls.points @ R.T + obj.p_world_obj[0]
            assert abs(pts_world[:, 2].min()) < 1e-9  # resting on the table top z = 0
            centres.append((pts_world[:, :2], obj.p_world_obj[0, :2]))
            r = scn.ranges(i)
            assert r.min() >= 0.4 and r.max() <= 1.2, (scn.seed, r.min(), r.max())
        # footprints do not overlap: each object's points stay outside the others' footprint disks
        for a in range(len(centres)):
            for b in range(a + 1, len(centres)):
                pa, ca = centres[a]
                pb, cb = centres[b]
                rad_a = np.linalg.norm(pa - ca, axis=1).max()
                rad_b = np.linalg.norm(pb - cb, axis=1).max()
                assert np.linalg.norm(ca - cb) > rad_a + rad_b
        # the camera orbits 90 to 270 deg, 15 to 60 deg above the objects, looking at them
        look = np.mean([o.p_world_obj[0] for o in scn.objects], axis=0)
        rel = scn.p_world_cam - look
        sweep = np.degrees(abs(np.ptp(np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))[[0, -1]])))
        assert 80.0 <= sweep <= 290.0, (scn.seed, sweep)
        elev = np.degrees(np.arctan2(rel[:, 2], np.linalg.norm(rel[:, :2], axis=1)))
        assert elev.min() > 12.0 and elev.max() < 63.0
        p0, _ = scn.poses_cam_obj(0)
        off_axis = np.degrees(np.arctan2(np.linalg.norm(p0[:, :2], axis=1), p0[:, 2]))
        assert off_axis.max() < 25.0
        assert fully_in_view(scn, 0).mean() > 0.8


def test_tabletop_class_choice() -> None:
    drawn = {make_scenario(SimConfig(scenario="tabletop", seed=s, frames=5)).objects[0].class_name
             for s in range(24)}
    assert len(drawn) >= 4 and drawn <= set(TABLETOP_CLASSES)
    scn = make_scenario(SimConfig(scenario="tabletop", seed=0, frames=5, class_name="laptop"))
    assert scn.objects[0].class_name == "laptop"
    with pytest.raises(InputError, match="unknown class"):
        make_scenario(SimConfig(scenario="tabletop", class_name="unicorn"))


@pytest.mark.parametrize(
    "kwargs",
    [{"scenario": "space"}, {"frames": 1}, {"fps": 0.0}, {"timestamp_jitter_s": 0.02},
     {"n_objects": 4, "scenario": "tabletop"}, {"n_objects": 2}, {"init_noise_m": -1.0}],
)
def test_bad_config_is_an_input_error(kwargs: dict[str, object]) -> None:
    with pytest.raises(InputError):
        SimConfig(**kwargs)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- boxes


@pytest.mark.parametrize("dist", [(0.0, 0.0, 0.0, 0.0, 0.0), (-0.25, 0.08, 0.001, -0.0005, 0.0)])
def test_noise_free_boxes_equal_min_area_rect_of_cv2_projection(dist: tuple[float, ...]) -> None:
    for scenario in ("drone", "tabletop"):
        scn = make_scenario(SimConfig(scenario=scenario, seed=2, frames=150, distortion=dist))
        table = simulate_boxes(scn, BoxNoise.none(), np.random.default_rng(0))
        vis = fully_in_view(scn, 0)
        np.testing.assert_array_equal(table.frame, np.flatnonzero(vis))
        assert np.all(table.score == 1.0)
        for row in range(0, len(table), 7):
            uv = _cv2_points_px(scn, 0, int(table.frame[row]))
            (cx, cy), (w, h), deg = cv2.minAreaRect(uv.astype(np.float32))
            ref = np.array([cx, cy, w, h, math.radians(deg)])
            res = box_residual(table.box[row], ref)
            assert np.all(np.abs(res[:4]) < 2e-3) and abs(res[4]) < 1e-3, (row, res)
        np.testing.assert_allclose(table.box, canonical_box(table.box))  # no shuffle


def test_no_box_when_not_fully_in_view(drones: list[Scenario]) -> None:
    scn = drones[1]
    table = simulate_boxes(scn, BoxNoise(), np.random.default_rng(1))
    with_box = set(table.frame.tolist())
    W, H = scn.camera.width, scn.camera.height
    p, _ = scn.poses_cam_obj(0)
    missing = 0
    for f in range(scn.n_frames):
        uv = _cv2_points_px(scn, 0, f)
        inside = bool(np.all((uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0)
                             & (uv[:, 1] <= H - 1)) and p[f, 2] > 0)
        assert inside == (f in with_box), f
        missing += not inside
    assert missing > 5


def test_partly_visible_object_has_no_box() -> None:
    scn = make_scenario(SimConfig(scenario="drone", seed=4))
    uv, vis = projected_points(scn, 0)
    inside = scn.camera.in_image(uv)
    partial = inside.any(axis=1) & ~inside.all(axis=1)
    assert partial.any()  # the target crosses the image edge when leaving
    assert not vis[partial].any()
    assert np.all(np.isnan(exact_boxes(scn, 0)[partial]))


def test_noise_statistics_match_the_config() -> None:
    rng = np.random.default_rng(7)
    k = 40000
    exact = np.column_stack([
        rng.uniform(50, 600, k), rng.uniform(50, 400, k), rng.uniform(30, 120, k),
        rng.uniform(30, 120, k), rng.uniform(-math.pi / 4, math.pi / 4, k),
    ])
    noise = BoxNoise(center_std_px=1.5, size_std_px=2.0, angle_std_rad=math.radians(1.5),
                     outlier_rate=0.05)
    noisy, score, outlier = perturb_boxes(exact, noise, np.random.default_rng(8))
    assert abs(outlier.mean() - 0.05) < 0.005
    res = box_residual(noisy, exact)[~outlier]
    std = res.std(axis=0)
    np.testing.assert_allclose(std, [1.5, 1.5, 2.0, 2.0, math.radians(1.5)], rtol=0.05)
    np.testing.assert_allclose(res.mean(axis=0), 0.0, atol=0.05)
    # outliers are gross: shifted 20-100 px and/or scaled 0.5-1.5
    gross = box_residual(noisy, exact)[outlier]
    shift = np.linalg.norm(gross[:, :2], axis=1)
    size_off = np.abs(gross[:, 2:4] / exact[outlier, 2:4]).max(axis=1)
    assert np.all((shift > 12) | (size_off > 0.12))
    assert size_off.max() < 0.75
    assert shift.max() < 110
    # scores: inliers 0.8-1, outliers 0.3-0.7
    assert score[~outlier].min() >= 0.8 and score[outlier].max() <= 0.7
    # equivalent representations appear about equally often
    swapped = np.abs(noisy[:, 2] - exact[:, 2]) > np.abs(noisy[:, 2] - exact[:, 3]) + 10
    flipped = ~swapped & (np.abs(noisy[:, 4] - exact[:, 4]) > 2.0)
    assert 0.25 < swapped[~outlier].mean() < 0.4 and 0.25 < flipped[~outlier].mean() < 0.4
    assert np.all(noisy[:, 2:4] >= 1.0) and np.all(np.abs(noisy[:, 4]) <= math.pi)


def test_noise_stream_is_stable_across_settings() -> None:
    exact = np.tile([[320.0, 240.0, 60.0, 40.0, 0.1]], (500, 1))
    a, _, out_a = perturb_boxes(exact, BoxNoise(outlier_rate=0.0), np.random.default_rng(3))
    b, _, out_b = perturb_boxes(exact, BoxNoise(outlier_rate=0.5), np.random.default_rng(3))
    assert not out_a.any() and out_b.mean() > 0.4
    np.testing.assert_array_equal(a[~out_b], b[~out_b])


# ---------------------------------------------------------------------- written sequence


def test_written_sequence_loads_and_is_consistent(tmp_path: Path) -> None:
    config = SimConfig(scenario="tabletop", seed=3, n_objects=3, frames=80, init_noise_m=0.03)
    summary = write_simulated_sequence(config, tmp_path / "seq")
    seq = load_sequence(tmp_path / "seq")
    scn = make_scenario(config)
    assert seq.boxes is not None and seq.gt is not None and seq.init is not None
    assert len(seq.frames) == 80 and len(seq.gt) == 80 * 3
    np.testing.assert_allclose(seq.frames.timestamp, scn.timestamps, atol=1e-6)
    assert set(seq.classes) == set(summary.class_names) and len(summary.class_names) == 3
    assert summary.box_rows == len(seq.boxes)
    assert 0.4 <= summary.range_min_m <= summary.range_max_m <= 1.2
    text = (tmp_path / "seq" / "objects.yaml").read_text()
    assert "base:" not in text
    for i, obj in enumerate(scn.objects):
        p, q = scn.poses_cam_obj(i)
        gt = seq.gt.take(seq.gt.object_id == obj.object_id)
        np.testing.assert_allclose(gt.position, p, atol=1e-5)
        init = seq.init.take(seq.init.object_id == obj.object_id)
        assert len(init) == 1
        f = int(init.frame[0])
        assert f == int(np.argmax(fully_in_view(scn, i)))
        offset = init.position[0] - p[f]
        assert np.all(np.abs(offset) <= 0.03 + 1e-6) and np.linalg.norm(offset) > 1e-4
        assert quat_angle_between(init.quat_xyzw[0], q[f]) < 1e-4
    # ego trajectory, TUM: timestamp tx ty tz qx qy qz qw
    tum = np.loadtxt(tmp_path / "seq" / "camera_poses.txt", comments="#")
    assert tum.shape == (80, 8)
    np.testing.assert_allclose(tum[:, 1:4], scn.p_world_cam, atol=1e-5)


def test_drone_sequence_boxes_match_noise_free_geometry(tmp_path: Path) -> None:
    config = SimConfig(scenario="drone", seed=6, noise=BoxNoise(outlier_rate=0.0))
    write_simulated_sequence(config, tmp_path / "seq")
    seq = load_sequence(tmp_path / "seq")
    scn = make_scenario(config)
    assert seq.boxes is not None
    exact = exact_boxes(scn, 0)[seq.boxes.frame]
    res = box_residual(seq.boxes.box, exact)
    assert np.all(np.abs(res[:, :4]) < 10.0) and np.all(np.abs(res[:, 4]) < math.radians(8))
    assert 1.0 < np.std(res[:, 0]) < 2.0


# ---------------------------------------------------------------------- CLI


def test_cli_writes_sequence_and_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "seq"
    rc = main(["simulate", "--scenario", "tabletop", "--seed", "2", "--class", "mug", "--frames",
               "40", "--width", "320", "--height", "240", "--fps", "15", "--objects", "2",
               "--center-noise", "0", "--size-noise", "0", "--angle-noise", "0",
               "--outlier-rate", "0", "--init-noise", "0.01", "--no-shuffle", "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "40 frames" in text and str(out) in text and "range" in text
    seq = load_sequence(out)
    assert seq.camera.width == 320 and seq.camera.height == 240
    assert seq.boxes is not None and set(seq.boxes.class_name.tolist()) <= set(seq.classes)
    assert "mug" in seq.classes
    np.testing.assert_allclose(np.diff(seq.frames.timestamp).mean(), 1 / 15, atol=1e-3)
    scn = make_scenario(SimConfig(scenario="tabletop", seed=2, class_name="mug", frames=40,
                                  width=320, height=240, fps=15, n_objects=2))
    rows = seq.boxes.take(seq.boxes.object_id == scn.objects[0].object_id)
    np.testing.assert_allclose(rows.box, exact_boxes(scn, 0)[rows.frame], atol=1e-4)


def test_cli_can_withhold_the_camera_poses(tmp_path: Path) -> None:
    with_poses, without = tmp_path / "a", tmp_path / "b"
    base = ["simulate", "--scenario", "tabletop", "--seed", "3", "--frames", "20"]
    assert main([*base, "--out", str(with_poses)]) == 0
    assert main([*base, "--no-camera-poses", "--out", str(without)]) == 0
    assert (with_poses / "camera_poses.txt").exists()
    assert not (without / "camera_poses.txt").exists()
    # everything else is the same sequence
    for name in ("boxes.csv", "gt.csv", "init.csv", "frames.csv"):
        assert (with_poses / name).read_bytes() == (without / name).read_bytes()
    # a second run over the folder without poses removes the stale file
    assert main([*base, "--no-camera-poses", "--out", str(with_poses)]) == 0
    assert not (with_poses / "camera_poses.txt").exists()


def test_cli_reports_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["simulate", "--scenario", "tabletop", "--class", "unicorn", "--out",
               str(tmp_path / "x")])
    assert rc == 2
    assert "unknown class" in capsys.readouterr().err
    rc = main(["simulate", "--outlier-rate", "2", "--out", str(tmp_path / "y")])
    assert rc == 2
    assert not (tmp_path / "y").exists()


def test_min_area_rect_is_what_boxes_use() -> None:
    scn = make_scenario(SimConfig(scenario="drone", seed=0, frames=60))
    uv, vis = projected_points(scn, 0)
    np.testing.assert_allclose(exact_boxes(scn, 0)[vis], min_area_rect(uv[vis]))
