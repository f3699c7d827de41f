"""Boxes cut by the image border: the partial update with the sides in view (issue 18, item 7).

docs/FILTER.md "Boxes cut by the border". The scene (``_edge_sim.cut_scene``): a laptop at close
range that runs past the left and right borders; its boxes are the min-area rectangles of the
outline clipped to the image.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from _edge_sim import MODES, cut_scene, run_filter
from raptor.camera import Camera
from raptor.errors import InputError
from raptor.filter import GateStatus, PoseUKF, UKFConfig, numba_available
from raptor.filter import edge as fedge
from raptor.filter.config import GateConfig, ProgressiveUpdate
from raptor.geometry import min_area_rect, transform_points
from raptor.objects import builtin_classes
from raptor.pipeline.config import BackendConfig
from raptor.pipeline.track import FilterSetup, ObjectTrack, Outcome

LAPTOP = builtin_classes()["laptop"]
CAM = Camera.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
#: a pose whose outline leaves the image on the left only (by 50 px)
P_TRUE = np.array([-0.2, 0.0, 0.7])
Q_TRUE = np.array([0.3, 0.1, 0.05, 1.0]) / np.linalg.norm([0.3, 0.1, 0.05, 1.0])


@pytest.fixture(scope="module")
def scenes() -> list:
    return [cut_scene(LAPTOP, CAM, radius=0.6, seed=s) for s in range(3)]


def test_scene_is_cut_and_clipped(scenes: list) -> None:
    sc = scenes[0]
    assert sc.cut.sum() > 150  # of 240 frames: the object leaves the image on most of them
    # the truncated boxes are clipped: their AABB stays (about) in the image while the full
    # outline's does not
    cut_w = np.abs(sc.boxes[sc.cut, 2] - sc.full[sc.cut, 2]) + np.abs(
        sc.boxes[sc.cut, 3] - sc.full[sc.cut, 3])
    assert np.median(cut_w) > 20.0


def test_partial_update_beats_dropping_and_whole_box(scenes: list) -> None:
    """On the frames whose outline leaves the image, the partial update is clearly more
    accurate than setting the box aside (the old image-loop rule) and than updating with the
    whole, biased box (the old boxes.csv rule), on every seed and in the median."""
    res = {m: [] for m in MODES}
    for seed, sc in enumerate(scenes):
        stats = {}
        for mode in MODES:
            et, er, stats[mode] = run_filter(LAPTOP, CAM, sc, mode, seed=seed)
            res[mode].append((np.median(et[sc.cut]), np.median(er[sc.cut])))
        assert stats["partial"].get("near_edge_partial", 0) > 150
        assert "near_edge_partial" not in stats["whole"]
        p, w, d = res["partial"][-1], res["whole"][-1], res["drop"][-1]
        assert p[0] < w[0] and p[0] < d[0] and p[1] < w[1] and p[1] < d[1], (seed, res)
    med = {m: np.median(np.array(v), axis=0) for m, v in res.items()}
    # measured (seeds 0-2): partial 0.25 mm / 0.04 deg, whole 1.66 mm / 0.27 deg,
    # drop 14.6 mm / 6.7 deg
    assert med["partial"][0] < 0.5 * med["whole"][0]
    assert med["partial"][0] < 0.1 * med["drop"][0]
    assert med["partial"][1] < 0.6 * med["whole"][1]
    assert med["partial"][1] < 0.1 * med["drop"][1]
    assert med["partial"][0] < 1e-3 and med["partial"][1] < 0.5


def test_boxes_in_view_are_unaffected() -> None:
    """Far enough that the object never leaves the image (its outline comes within 9 px of the
    border), panned so that its predicted box comes near the borders (``near_edge``): with and
    without the partial update the runs are identical, bit for bit."""
    sc = cut_scene(LAPTOP, CAM, radius=1.3, pan_rad=0.31, duration=5.0, seed=4)
    assert not sc.cut.any()
    a = run_filter(LAPTOP, CAM, sc, "partial", seed=4)
    b = run_filter(LAPTOP, CAM, sc, "whole", seed=4)
    assert a[2].get("near_edge", 0) >= 5  # the edge test fired, and the boxes were used whole
    assert "near_edge_partial" not in a[2]
    assert a[2] == b[2]
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def _left_cut_case(backend: str = "numba", max_steps: int = 8,
                   **gate: object) -> tuple[PoseUKF, np.ndarray]:
    """A filter near the truth and the axis-aligned box of a pose whose outline leaves the
    image on the left only: the outline's axis-aligned bounding box clipped to the image."""
    p, q = P_TRUE, Q_TRUE
    uv = CAM.project(transform_points(p[None], q[None], LAPTOP.points))[0]
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    assert lo[0] < -30 and lo[1] > 50 and hi[0] < 600 and hi[1] < 450  # cut on the left only
    u0, v0, u1, v1 = 0.0, lo[1], hi[0], hi[1]
    box = np.array([0.5 * (u0 + u1), 0.5 * (v0 + v1), u1 - u0, v1 - v0, 0.0])
    cfg = UKFConfig(gate=GateConfig(**gate), backend=backend,  # type: ignore[arg-type]
                    progressive=ProgressiveUpdate(max_steps=max_steps))
    rng = np.random.default_rng(3)
    ukf = PoseUKF.from_pose(LAPTOP, CAM, p + rng.normal(0, 0.004, 3), q, config=cfg,
                            pos_std=0.01, rot_std=0.05)
    return ukf, box


def test_cut_side_is_not_used() -> None:
    """Two boxes that differ only in the cut (left) side give the same update; without the
    partial update they do not."""
    ukf, box = _left_cut_case()
    box2 = box.copy()
    box2[0] -= 20.0
    box2[2] += 40.0  # the left side 40 px farther out, the others where they were
    a, b = ukf.copy(), ukf.copy()
    ga, gb = a.update(box), b.update(box2)
    for g in (ga, gb):
        assert g.status is GateStatus.NEAR_EDGE_PARTIAL and g.updated
        np.testing.assert_array_equal(g.sides, [False, True, True, True])
        assert g.threshold == pytest.approx(16.27, abs=0.01)  # chi2(0.999, 3 dof)
    np.testing.assert_allclose(a.state, b.state, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=0, atol=1e-15)
    whole, _ = _left_cut_case(partial_near_edge=False)
    w1, w2 = whole.copy(), whole.copy()
    r1, r2 = w1.update(box, force=True), w2.update(box2, force=True)
    assert r1.sides is None and r1.updated and r2.updated
    assert np.linalg.norm(w1.position - w2.position) > 1e-3


def test_covariance_shrinks_only_in_the_measured_directions() -> None:
    """A left-cut box measures 3 sides: the covariance loses rank 3 (5 for a whole box),
    directions the 3 sides do not see keep their variance, and the left side's predicted
    variance falls only by what the other sides say about it (conditioning, first order). One
    update step (no progressive steps: each re-linearises)."""
    ukf, box = _left_cut_case(max_steps=1)
    P0 = ukf.covariance
    m = ukf._model
    dirs = fedge.side_directions(box)
    E0, _, L0 = ukf._sigma_sides(dirs)
    before = fedge.support_moments(E0, L0, m.gamma, m.wm, m.wc, np.zeros((4, 4)))
    a = ukf.copy()
    assert a.update(box).status is GateStatus.NEAR_EDGE_PARTIAL
    drop = P0 - a.covariance
    sv = np.linalg.svd(drop, compute_uv=False)
    assert sv[2] > 1e-3 * sv[0] and sv[3] < 1e-9 * sv[0]  # rank 3
    # directions orthogonal to the kept sides' cross covariance keep their variance
    _, _, vt = np.linalg.svd(before.P_xs[:, 1:].T)
    null = vt[3:]  # (9, 12)
    np.testing.assert_allclose(null @ a.covariance @ null.T, null @ P0 @ null.T,
                               atol=1e-9 * np.abs(P0).max())
    # the left side: its variance after = before - what the kept sides explain
    R_s = fedge.support_noise(box, ukf._R_base)[1:, 1:]
    S_k = before.S[1:, 1:] + R_s
    c_lk = before.S[0, 1:]
    expected = before.S[0, 0] - c_lk @ np.linalg.solve(S_k, c_lk)
    E1, _, L1 = a._sigma_sides(dirs)
    after = fedge.support_moments(E1, L1, m.gamma, m.wm, m.wc, np.zeros((4, 4)))
    assert after.S[0, 0] == pytest.approx(expected, rel=0.1)
    # a whole box (the complete outline's, as if the image were larger) measures the left side
    # itself and shrinks its variance much more
    w, _ = _left_cut_case(max_steps=1, partial_near_edge=False)
    full = min_area_rect(CAM.project(transform_points(P_TRUE[None], Q_TRUE[None],
                                                      LAPTOP.points)))[0]
    assert w.update(full, force=True).updated
    Ew, _, Lw = w._sigma_sides(dirs)
    whole = fedge.support_moments(Ew, Lw, m.gamma, m.wm, m.wc, np.zeros((4, 4)))
    assert whole.S[0, 0] < 0.5 * after.S[0, 0]
    assert np.linalg.svd(P0 - w.covariance, compute_uv=False)[4] > 1e-6 * sv[0]  # rank 5


def test_too_few_sides_do_not_update() -> None:
    ukf, box = _left_cut_case(partial_min_sides=4)
    x0 = ukf.state
    g = ukf.update(box)
    assert not g.updated and g.status is GateStatus.NEAR_EDGE
    np.testing.assert_array_equal(g.sides, [False, True, True, True])
    np.testing.assert_array_equal(ukf.state, x0)
    with pytest.raises(InputError, match="partial_min_sides"):
        GateConfig(partial_min_sides=0)


def test_partial_gate_rejects_a_wrong_side() -> None:
    """The kept sides are gated (chi-square, 3 dof): a right side 60 px off is an outlier."""
    ukf, box = _left_cut_case()
    bad = box.copy()
    bad[0] += 30.0
    bad[2] += 60.0  # the left side stays at the border, the right one moves out by 60 px
    x0 = ukf.state
    g = ukf.update(bad)
    assert g.status is GateStatus.REJECTED_OUTLIER and not g.updated
    assert g.sides is not None and g.d2 > g.threshold
    np.testing.assert_array_equal(ukf.state, x0)


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_backends_agree_on_partial_updates(scenes: list) -> None:
    sc = dataclasses.replace(scenes[1], t=scenes[1].t[:60])
    a = run_filter(LAPTOP, CAM, sc, "partial", seed=1, backend="numba")
    b = run_filter(LAPTOP, CAM, sc, "partial", seed=1, backend="numpy")
    assert a[2] == b[2] and a[2].get("near_edge_partial", 0) > 30
    np.testing.assert_allclose(a[0], b[0], atol=1e-8)
    np.testing.assert_allclose(a[1], b[1], atol=1e-6)


@pytest.mark.parametrize("image_loop", [False, True])
def test_track_uses_the_partial_update(image_loop: bool) -> None:
    """Both runners: the back-end (boxes.csv, ``update_near_edge`` True) and the image loop
    (``update_near_edge`` False, the measured-box test) update with the sides in view; the
    outcome is ``near_edge_partial``. Without it the image loop sets the box aside."""
    for partial in (True, False):
        gate = GateConfig(update_near_edge=not image_loop, partial_near_edge=partial)
        cfg = BackendConfig(ukf=UKFConfig(gate=gate))
        setup = FilterSetup(CAM, cfg, None, truncation_test=image_loop)
        ukf, box = _left_cut_case(update_near_edge=not image_loop, partial_near_edge=partial)
        tr = ObjectTrack(0, LAPTOP, setup, ukf, 0.0, 0.0)
        g = tr.update(box)
        if partial:
            assert Outcome.of(g) is Outcome.NEAR_EDGE_PARTIAL and g.updated
        else:  # the whole box: 50 px short, it fails the gate (before: set aside or rejected)
            assert g.sides is None and not g.updated


def test_cut_sides_rules() -> None:
    R = np.diag(np.asarray(LAPTOP.noise.meas_std, float) ** 2)
    inside = np.array([320.0, 240.0, 200.0, 100.0, 0.0])
    assert not fedge.cut_sides(inside, R, 640, 480, 2.33).any()
    at_left = np.array([100.0, 240.0, 200.0, 100.0, 0.0])  # left side at x = 0
    # without the prediction, the top and bottom sides, which end at the left border, may be
    # cut too (the outline's topmost point may lie beyond the border)
    np.testing.assert_array_equal(fedge.cut_sides(at_left, R, 640, 480, 2.33),
                                  [True, True, False, True])
    in_view = np.tile(np.array([[100.0, 240.0]]), (25, 4, 1))  # predicted contact points
    np.testing.assert_array_equal(fedge.cut_sides(at_left, R, 640, 480, 2.33, contacts=in_view),
                                  [True, False, False, False])
    out = in_view.copy()
    out[7, 1] = [-3.0, 190.0]  # one sigma point's top contact at the left border
    np.testing.assert_array_equal(fedge.cut_sides(at_left, R, 640, 480, 2.33, contacts=out),
                                  [True, True, False, False])
    # an angled box whose corner sticks out of the top: the sides that reach the top are cut
    # unless the prediction puts their contact points inside the image
    angled = np.array([320.0, 120.0, 200.0, 200.0, 0.6])
    conservative = fedge.cut_sides(angled, R, 640, 480, 2.33)
    assert conservative.sum() == 2
    inside_pts = np.tile(np.array([[320.0, 120.0]]), (25, 4, 1))
    assert not fedge.cut_sides(angled, R, 640, 480, 2.33, contacts=inside_pts).any()
    # the support values of a box are its sides
    np.testing.assert_allclose(fedge.side_supports(inside), [-220.0, -190.0, 420.0, 290.0])
    pts = np.array([[[10.0, 20.0], [50.0, 80.0], [30.0, 5.0]]])
    b = min_area_rect(pts)[0]
    s = (pts[0] @ fedge.side_directions(b).T).max(axis=0)
    np.testing.assert_allclose(fedge.side_supports(b), s, atol=1e-6)


@pytest.mark.parametrize(
    ("flag", "image_loop", "partial", "whole"),
    [
        (None, False, True, True),     # recorded boxes: the sides in view
        (None, True, False, False),    # the image loop: set aside (the tracker's cut boxes)
        ("sides", True, True, False),
        ("whole", False, False, True),
        ("aside", False, False, False),
    ],
)
def test_cut_boxes_option_sets_the_gate(
    tmp_path: Path, flag: str | None, image_loop: bool, partial: bool, whole: bool
) -> None:
    from raptor.cli import build_parser
    from raptor.cli.track import backend_from_args

    argv = ["track", str(tmp_path), "--out", str(tmp_path / "o")]
    if flag is not None:
        argv += ["--cut-boxes", flag]
    gate = backend_from_args(build_parser().parse_args(argv), image_loop=image_loop).ukf.gate
    assert gate.partial_near_edge is partial
    assert gate.update_near_edge is (whole or (partial and not image_loop))
