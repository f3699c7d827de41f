"""Object frames users have (issue 17): vertices in a CAD model's own frame (origin not at the
bounding-box centre) are accepted; poses are read and written in that frame, the filter works
about the centre. Also: error messages show plain numbers, not numpy 2's ``np.float64(...)``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from raptor import errors
from raptor.errors import InputError
from raptor.eval import frame_errors
from raptor.filter.manifold import boxplus
from raptor.geometry import matrix_from_quat
from raptor.io import load_sequence, read_boxes, write_boxes
from raptor.objects import ObjectClass, builtin_classes, load_objects, save_objects
from raptor.pipeline import track
from raptor.pipeline.backend import track_boxes
from raptor.pipeline.config import BackendConfig
from raptor.sim.boxes import _simulate_boxes, write_ground_truth
from raptor.sim.scenario import SimConfig, make_scenario, sim_rng

#: ViSP's teabox: origin at a corner, so the bounding-box centre is (0.0825, 0.034, -0.04).
TEABOX = """\
classes:
  teabox:
    vertices:
      - [0, 0, 0]
      - [0, 0, -0.08]
      - [0.165, 0, -0.08]
      - [0.165, 0, 0]
      - [0.165, 0.068, 0]
      - [0.165, 0.068, -0.08]
      - [0, 0.068, -0.08]
      - [0, 0.068, 0]
    symmetry: none
"""


def test_cad_frame_vertices_accepted(tmp_path: Path) -> None:
    p = tmp_path / "objects.yaml"
    p.write_text(TEABOX, encoding="utf-8")
    tea = load_objects(p)["teabox"]
    np.testing.assert_allclose(tea.centre, [0.0825, 0.034, -0.04], atol=1e-15)
    np.testing.assert_allclose(tea.size, [0.165, 0.068, 0.08], atol=1e-15)
    # the filter's points are centred, the user-frame vertices are the file's
    lo, hi = tea.points.min(axis=0), tea.points.max(axis=0)
    np.testing.assert_allclose(lo + hi, 0.0, atol=1e-15)
    np.testing.assert_allclose(tea.vertices[0], [0.0, 0.0, 0.0], atol=1e-15)
    assert not tea.is_centred
    # saved in the user frame and read back to the same class
    save_objects([tea], tmp_path / "back.yaml")
    back = load_objects(tmp_path / "back.yaml")["teabox"]
    np.testing.assert_allclose(back.vertices, tea.vertices, atol=1e-15)
    assert back.centre == pytest.approx(tea.centre, abs=1e-15)


def test_pose_conversion_round_trip() -> None:
    shift = np.array([0.1, -0.2, 0.3])
    tea = ObjectClass.from_vertices("teabox", builtin_classes()["mug"].points + shift)
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    p_user = rng.normal(size=(5, 3))
    p_c = tea.to_centre(p_user, q)
    R = matrix_from_quat(q)
    np.testing.assert_allclose(p_c, p_user + R @ np.asarray(tea.centre), atol=1e-14)
    np.testing.assert_allclose(tea.from_centre(p_c, q), p_user, atol=1e-14)
    # the centre in the user frame is where the centred points' origin goes
    np.testing.assert_allclose(
        p_user[0] + tea.vertices @ R[0].T, p_c[0] + tea.points @ R[0].T, atol=1e-14
    )


def test_centred_classes_are_untouched() -> None:
    for cls in builtin_classes().values():
        assert cls.is_centred and cls.vertices is cls.points


def test_user_frame_covariance_is_the_lever_arm() -> None:
    """``P_user = J P J^T``, checked against sampling the error state."""
    rng = np.random.default_rng(1)
    shift = np.array([1.0, 0.0, -0.5])
    obj = ObjectClass.from_vertices("box", builtin_classes()["mug"].points + shift)
    x = np.zeros(13)
    x[0:3] = [0.1, 0.2, 2.0]
    q = rng.normal(size=4)
    x[6:10] = q / np.linalg.norm(q)
    A = rng.normal(size=(12, 12)) * 0.01
    P = A @ A.T
    _, P_user = track.user_frame_state(obj, x, P)

    dx = rng.multivariate_normal(np.zeros(12), P, size=20000)
    xs = boxplus(x, dx)
    p_user = obj.from_centre(xs[:, 0:3], xs[:, 6:10])
    sample = np.cov(p_user.T)
    np.testing.assert_allclose(sample, P_user[0:3, 0:3], rtol=0.03, atol=3e-5)
    assert np.abs(sample - P[0:3, 0:3]).max() > 5 * np.abs(sample - P_user[0:3, 0:3]).max()


@pytest.fixture(scope="module")
def two_sequences(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, np.ndarray]:
    """The same simulated tabletop sequence twice: its class centred, and the class's vertices
    shifted by a known offset (gt.csv and init.csv then in the shifted frame)."""
    root = tmp_path_factory.mktemp("frames")
    config = SimConfig(scenario="tabletop", seed=3, frames=60, class_name="mug", n_objects=1)
    scenario = make_scenario(config)
    boxes, _ = _simulate_boxes(scenario, config.noise, sim_rng(config.seed, "boxes"))
    offset = np.array([0.0825, 0.034, -0.04])
    mug = scenario.classes["mug"]
    shifted_cls = ObjectClass.from_vertices(
        "mug", mug.points + offset, symmetry=mug.symmetry, up=mug.up, dynamics=mug.dynamics,
        noise=mug.noise, aspect_ratio=mug.aspect_ratio,
    )
    shifted = dataclasses.replace(scenario, classes={"mug": shifted_cls})
    out = []
    for name, sc in (("centred", scenario), ("shifted", shifted)):
        d = root / name
        write_ground_truth(sc, d, config.init_noise_m)
        write_boxes(d / "boxes.csv", boxes)
        out.append(d)
    return out[0], out[1], offset


def test_shifted_frame_tracks_like_the_centred_one(
    two_sequences: tuple[Path, Path, np.ndarray],
) -> None:
    d_c, d_s, offset = two_sequences
    seq_c, seq_s = load_sequence(d_c), load_sequence(d_s)
    np.testing.assert_allclose(seq_s.classes["mug"].centre, offset, atol=1e-12)
    # gt.csv / init.csv of the shifted sequence are in the shifted (user) frame
    R_gt = matrix_from_quat(seq_c.gt.quat_xyzw)
    np.testing.assert_allclose(seq_s.gt.position, seq_c.gt.position - R_gt @ offset, atol=1e-9)
    cfg = BackendConfig(use_init=True)
    res_c = track_boxes(seq_c, config=cfg).poses
    res_s = track_boxes(seq_s, config=cfg).poses
    ok = np.all(np.isfinite(res_c.position), axis=1)
    assert ok.sum() > 30
    np.testing.assert_array_equal(ok, np.all(np.isfinite(res_s.position), axis=1))
    np.testing.assert_allclose(res_s.quat_xyzw[ok], res_c.quat_xyzw[ok], atol=1e-8)
    # the output is in the user frame: the centre is offset by R c from it
    R = matrix_from_quat(res_s.quat_xyzw[ok])
    np.testing.assert_allclose(res_s.position[ok], res_c.position[ok] - R @ offset, atol=1e-8)
    assert np.max(np.abs(res_s.position[ok] - res_c.position[ok])) > 0.03
    # the same errors: rotation as is, translation of the centres (each in its frame's origin)
    err_c, _ = frame_errors(seq_c, res_c)
    err_s, _ = frame_errors(seq_s, res_s)
    np.testing.assert_allclose(err_s.rotation_deg, err_c.rotation_deg, atol=1e-6)
    np.testing.assert_array_equal(np.isfinite(err_s.translation_m),
                                  np.isfinite(err_c.translation_m))
    # position std-devs: the centre's covariance carried to the corner (the lever arm)
    full_c = track_boxes(seq_c, config=dataclasses.replace(cfg, record_covariance=True))
    np.testing.assert_array_equal(full_c.poses.position, res_c.position)
    for i in np.flatnonzero(ok):
        x = np.zeros(13)
        x[0:3], x[6:10] = res_c.position[i], res_c.quat_xyzw[i]
        _, P_user = track.user_frame_state(seq_s.classes["mug"], x, full_c.covariance[i])
        np.testing.assert_allclose(res_s.position_std[i], np.sqrt(np.diag(P_user))[0:3],
                                   rtol=1e-6)
    assert not np.allclose(res_s.position_std[ok], res_c.position_std[ok], rtol=1e-3)
    np.testing.assert_allclose(res_s.rotation_std[ok], res_c.rotation_std[ok], rtol=1e-6)


def test_error_numbers_are_plain_floats(tmp_path: Path) -> None:
    header = "frame,timestamp,object_id,class,cx,cy,w,h,angle,score\n"
    (tmp_path / "boxes.csv").write_text(header + "0,0.0,1,mug,10,10,5,5,0,1.1\n")
    with pytest.raises(InputError) as e:
        read_boxes(tmp_path / "boxes.csv")
    assert "1.1" in str(e.value) and "np.float64" not in str(e.value)
    with pytest.raises(ValueError) as e2:
        ObjectClass(name="x", points=np.eye(3), size=(np.float64(0.1), 1.0, -1.0))
    assert "0.1" in str(e2.value) and "np.float64" not in str(e2.value)
    assert errors.num(np.float64(0.1)) == "0.1"
    assert errors.nums(np.array([0.1, 2.0])) == "[0.1, 2.0]" and errors.num(np.int64(3)) == "3"
