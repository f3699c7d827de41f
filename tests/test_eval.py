"""Tests of raptor.eval and ``raptor evaluate`` on a tiny hand-written sequence.

Sequence: 4 frames, two objects.
  object 1, class ``crate`` (box, not symmetric), ground truth p = (0, 0, 2), identity rotation.
  object 2, class ``can`` (symmetric about object y), ground truth p = (0, 0.6, 0.8) (unit distance,
  so the camera ray is r = (0, 0.6, 0.8)), rotation 30 deg about camera x.
Estimates (errors computed by hand):
  object 1: f0 +0.1 m along the ray (pure depth); f1 +0.04 m along x (pure in-plane);
            f2 10 deg about y (rotation 10 deg: the crate is not symmetric);
            f3 lost -> coverage 0.75.
  object 2: f0 +0.1 m along the ray, 10 deg about its symmetry axis (rotation error 0);
            f1 +0.03 m along x, 20 deg about object x (its y axis tilts 20 deg);
            f2 exact position, quaternion -q_gt (same rotation: 0 error);
            f3 +0.02 m along x and -0.02 m along the ray, 3 deg about object z.
  plus one row for an object (3) that has no ground truth (ignored, counted as unmatched).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from raptor.errors import InputError
from raptor.eval import (
    ERRORS_FILE,
    METRICS_FILE,
    PLOT_INPLANE_DEPTH,
    PLOT_ROTATION,
    PLOT_TRANSLATION,
    EvalConfig,
    evaluate,
    format_table,
    median_ratio_ci,
    pooled_median_ci,
    rotation_errors_deg,
    translation_errors,
    write_report,
)

CAMERA_YAML = """\
image_width: 640
image_height: 480
camera_matrix: {rows: 3, cols: 3, data: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0]}
distortion_coefficients: {rows: 1, cols: 5, data: [0.0, 0.0, 0.0, 0.0, 0.0]}
"""

OBJECTS_YAML = """\
classes:
  crate:
    size: [0.30, 0.20, 0.10]
    symmetry: none
  can:
    size: [0.07, 0.12, 0.07]
    symmetry: y
    up: y
"""

FRAMES_CSV = """\
frame,timestamp
0,0.0
1,0.1
2,0.2
3,0.3
"""

S15, C15 = math.sin(math.radians(15.0)), math.cos(math.radians(15.0))
Q2 = f"{S15:.12f},0.0,0.0,{C15:.12f}"  # 30 deg about x
GT_CSV = f"""\
frame,timestamp,object_id,class,tx,ty,tz,qx,qy,qz,qw
0,0.0,1,crate,0.0,0.0,2.0,0.0,0.0,0.0,1.0
0,0.0,2,can,0.0,0.6,0.8,{Q2}
1,0.1,1,crate,0.0,0.0,2.0,0.0,0.0,0.0,1.0
1,0.1,2,can,0.0,0.6,0.8,{Q2}
2,0.2,1,crate,0.0,0.0,2.0,0.0,0.0,0.0,1.0
2,0.2,2,can,0.0,0.6,0.8,{Q2}
3,0.3,1,crate,0.0,0.0,2.0,0.0,0.0,0.0,1.0
3,0.3,2,can,0.0,0.6,0.8,{Q2}
"""

R_GT2 = Rotation.from_quat([S15, 0.0, 0.0, C15])


def _q(rotation: Rotation) -> str:
    return ",".join(f"{v:.12f}" for v in rotation.as_quat())


Z3 = Rotation.from_euler("z", 3, degrees=True)
S5, C5 = math.sin(math.radians(5.0)), math.cos(math.radians(5.0))
POSES_CSV = f"""\
frame,timestamp,object_id,class,tx,ty,tz,qx,qy,qz,qw,status
0,0.0,1,crate,0.0,0.0,2.1,0.0,0.0,0.0,1.0,tracking
0,0.0,2,can,0.0,0.66,0.88,{_q(R_GT2 * Rotation.from_euler("y", 10, degrees=True))},tracking
0,0.0,3,crate,1.0,0.0,3.0,0.0,0.0,0.0,1.0,tracking
1,0.1,1,crate,0.04,0.0,2.0,0.0,0.0,0.0,1.0,tracking
1,0.1,2,can,0.03,0.6,0.8,{_q(R_GT2 * Rotation.from_euler("x", 20, degrees=True))},predicted
2,0.2,1,crate,0.0,0.0,2.0,0.0,{S5:.12f},0.0,{C5:.12f},tracking
2,0.2,2,can,0.0,0.6,0.8,{-S15:.12f},0.0,0.0,{-C15:.12f},tracking
3,0.3,1,crate,,,,,,,,lost
3,0.3,2,can,0.02,{0.6 - 0.012},{0.8 - 0.016},{_q(R_GT2 * Z3)},tracking
"""

ALL_LOST_CSV = """\
frame,timestamp,object_id,class,tx,ty,tz,qx,qy,qz,qw,status
0,0.0,1,crate,,,,,,,,lost
1,0.0,2,can,,,,,,,,lost
"""

M_KEYS = {"frames", "coverage", "translation_m", "rotation_deg", "inplane_m", "depth_m",
          "within_5deg_5cm"}
T23 = math.hypot(0.02, 0.02)  # object 2, frame 3 translation error


@pytest.fixture()
def seq_dir(tmp_path: Path) -> Path:
    root = tmp_path / "seq"
    root.mkdir()
    (root / "camera.yaml").write_text(CAMERA_YAML)
    (root / "objects.yaml").write_text(OBJECTS_YAML)
    (root / "frames.csv").write_text(FRAMES_CSV)
    (root / "gt.csv").write_text(GT_CSV)
    (root / "poses.csv").write_text(POSES_CSV)
    (root / "lost.csv").write_text(ALL_LOST_CSV)
    return root


def _load(seq_dir: Path, poses: str = "poses.csv"):  # type: ignore[no-untyped-def]
    from raptor.io import load_sequence, read_poses

    sequence = load_sequence(seq_dir)
    return sequence, read_poses(seq_dir / poses, classes=sequence.classes)


def _approx(x: float) -> object:
    return pytest.approx(x, abs=1e-9)


# --------------------------------------------------------------------------------------------


def test_per_frame_errors_hand_computed(seq_dir: Path) -> None:
    sequence, poses = _load(seq_dir)
    report = evaluate(sequence, poses)
    e = report.errors
    order = np.lexsort((e.frame, e.object_id))  # object 1 frames 0..3, then object 2
    nan = float("nan")
    np.testing.assert_array_equal(e.has_estimate[order], [1, 1, 1, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(
        e.translation_m[order], [0.1, 0.04, 0, nan, 0.1, 0.03, 0, T23], atol=1e-9
    )
    np.testing.assert_allclose(e.inplane_m[order], [0, 0.04, 0, nan, 0, 0.03, 0, 0.02], atol=1e-9)
    np.testing.assert_allclose(e.depth_m[order], [0.1, 0, 0, nan, 0.1, 0, 0, -0.02], atol=1e-9)
    np.testing.assert_allclose(e.rotation_deg[order], [0, 0, 10, nan, 0, 20, 0, 3], atol=1e-6)
    assert report.unmatched_estimates == 1


def test_object_and_class_metrics_hand_computed(seq_dir: Path) -> None:
    sequence, poses = _load(seq_dir)
    report = evaluate(sequence, poses)
    assert set(report.objects) == {1, 2}
    assert report.object_classes == {1: "crate", 2: "can"}
    m1 = report.objects[1]
    assert (m1.frames, m1.estimates) == (4, 3)
    assert m1.coverage == 0.75
    assert m1.translation_mean_m == _approx(0.14 / 3)
    assert m1.translation_median_m == _approx(0.04)
    assert m1.rotation_mean_deg == pytest.approx(10 / 3, abs=1e-6)
    assert m1.rotation_median_deg == pytest.approx(0.0, abs=1e-6)
    assert m1.inplane_median_m == _approx(0.0)
    assert m1.inplane_mean_m == _approx(0.04 / 3)
    assert m1.depth_median_m == _approx(0.0)
    assert m1.depth_mean_m == _approx(0.1 / 3)
    assert m1.within_5deg_5cm == 0.25  # only frame 1, out of 4 gt frames
    assert m1.within_5deg_5cm_of_estimates == pytest.approx(1 / 3)

    m2 = report.objects[2]
    assert (m2.frames, m2.estimates, m2.coverage) == (4, 4, 1.0)
    assert m2.translation_mean_m == _approx((0.1 + 0.03 + T23) / 4)
    assert m2.translation_median_m == _approx((0.03 + T23) / 2)
    assert m2.rotation_mean_deg == pytest.approx(23 / 4, abs=1e-6)
    assert m2.rotation_median_deg == pytest.approx(1.5, abs=1e-6)
    assert m2.inplane_median_m == _approx(0.01)
    assert m2.depth_median_m == _approx(0.01)
    assert m2.depth_mean_m == _approx(0.12 / 4)
    assert m2.within_5deg_5cm == 0.5  # frames 2 and 3

    assert report.classes["crate"] == m1
    assert report.classes["can"] == m2
    assert list(report.classes) == ["can", "crate"]


def test_pooled_overall(seq_dir: Path) -> None:
    sequence, poses = _load(seq_dir)
    report = evaluate(sequence, poses)
    o = report.overall
    assert report.protocol == "pooled"
    assert (o.frames, o.estimates, o.coverage) == (8, 7, 0.875)
    assert o.translation_median_m == _approx(0.03)
    assert o.translation_mean_m == _approx((0.14 + 0.13 + T23) / 7)
    assert o.rotation_median_deg == pytest.approx(0.0, abs=1e-6)
    assert o.rotation_mean_deg == pytest.approx(33 / 7, abs=1e-6)
    assert o.within_5deg_5cm == 3 / 8


def test_nocs_protocol_averages_classes(seq_dir: Path) -> None:
    sequence, poses = _load(seq_dir)
    report = evaluate(sequence, poses, EvalConfig(protocol="nocs"))
    o = report.overall
    assert report.protocol == "nocs"
    assert o.frames == 8
    assert o.coverage == 0.875
    assert o.translation_mean_m == _approx((0.14 / 3 + (0.13 + T23) / 4) / 2)
    assert o.translation_median_m == _approx((0.04 + (0.03 + T23) / 2) / 2)
    assert o.rotation_median_deg == pytest.approx(0.75, abs=1e-6)  # pooled would be 0
    assert o.rotation_mean_deg == pytest.approx((10 / 3 + 23 / 4) / 2, abs=1e-6)
    assert o.within_5deg_5cm == pytest.approx((0.25 + 0.5) / 2)
    assert report.to_json_dict()["protocol"] == "nocs"
    # per-class and per-object blocks do not depend on the protocol
    pooled = evaluate(sequence, poses)
    assert report.classes == pooled.classes and report.objects == pooled.objects


def test_symmetry_override_for_evaluation(seq_dir: Path) -> None:
    sequence, poses = _load(seq_dir)
    # the can treated as not symmetric: the 10 deg turn about its axis now counts
    r = evaluate(sequence, poses, EvalConfig(symmetric_classes={"can": "none"}))
    order = np.argsort(r.errors.frame[r.errors.object_id == 2])
    rot2 = r.errors.rotation_deg[r.errors.object_id == 2][order]
    np.testing.assert_allclose(rot2, [10, 20, 0, 3], atol=1e-6)
    assert r.objects[2].rotation_median_deg == pytest.approx(6.5, abs=1e-6)
    # the crate treated as symmetric about y: its 10 deg turn about y is no error
    r = evaluate(sequence, poses, EvalConfig(symmetric_classes={"crate": "y"}))
    assert r.objects[1].rotation_mean_deg == pytest.approx(0.0, abs=1e-6)
    # ... but symmetric about x it is
    r = evaluate(sequence, poses, EvalConfig(symmetric_classes={"crate": "x"}))
    assert r.objects[1].rotation_mean_deg == pytest.approx(10 / 3, abs=1e-6)
    with pytest.raises(InputError):
        EvalConfig(symmetric_classes={"crate": "w"})
    with pytest.raises(InputError):
        EvalConfig(protocol="bogus")  # type: ignore[arg-type]


def test_metrics_json_layout(seq_dir: Path, tmp_path: Path) -> None:
    sequence, poses = _load(seq_dir)
    report = evaluate(sequence, poses)
    paths = write_report(report, tmp_path / "out")
    assert {p.name for p in paths} == {
        METRICS_FILE, ERRORS_FILE, PLOT_TRANSLATION, PLOT_ROTATION, PLOT_INPLANE_DEPTH
    }

    def no_nan(token: str) -> float:
        raise AssertionError(f"non-JSON constant {token}")

    data = json.loads((tmp_path / "out" / METRICS_FILE).read_text(), parse_constant=no_nan)
    assert {"overall", "classes", "objects"} <= set(data)
    assert set(data["classes"]) == {"crate", "can"}
    assert set(data["objects"]) == {"1", "2"}
    for block in [data["overall"], *data["classes"].values(), *data["objects"].values()]:
        assert M_KEYS <= set(block)
        assert isinstance(block["frames"], int)
        assert {"mean", "median"} <= set(block["translation_m"])
        assert {"mean", "median"} <= set(block["rotation_deg"])
        assert "median" in block["inplane_m"] and "median" in block["depth_m"]
    o = data["overall"]
    assert o["frames"] == 8 and o["coverage"] == 0.875
    assert o["translation_m"]["median"] == _approx(0.03)
    assert o["within_5deg_5cm"] == 0.375
    assert data["objects"]["2"]["rotation_deg"]["median"] == pytest.approx(1.5, abs=1e-6)
    assert data["objects"]["1"]["class"] == "crate"
    # per-frame errors file: one row per gt row, empty cells for the lost frame
    rows = (tmp_path / "out" / ERRORS_FILE).read_text().splitlines()
    assert len(rows) == 9
    assert "3,1,crate,,,,," in rows  # no errors and no estimate_frame for the lost frame
    assert rows[0].endswith(",estimate_frame") and rows[1].endswith(",0")
    for name in (PLOT_TRANSLATION, PLOT_ROTATION, PLOT_INPLANE_DEPTH):
        assert (tmp_path / "out" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_no_estimates_gives_nulls(seq_dir: Path, tmp_path: Path) -> None:
    sequence, poses = _load(seq_dir, "lost.csv")
    report = evaluate(sequence, poses)
    assert report.overall.coverage == 0.0 and report.overall.within_5deg_5cm == 0.0
    assert report.overall.translation_median_m is None
    write_report(report, tmp_path)
    data = json.loads((tmp_path / METRICS_FILE).read_text())
    assert set(data["overall"]["translation_m"].values()) == {None}
    assert {"mean", "median"} <= set(data["overall"]["translation_m"])
    assert data["overall"]["rotation_deg"]["median"] is None
    assert data["overall"]["frames"] == 8
    assert "-" in format_table(report)


def test_format_table_rows(seq_dir: Path) -> None:
    sequence, poses = _load(seq_dir)
    table = format_table(evaluate(sequence, poses))
    lines = table.splitlines()
    assert len(lines) == 2 + 1 + 2 + 2 + 1  # header, rule, overall, 2 classes, 2 objects, matching
    assert lines[-1].startswith("matched 7 of 8 estimated rows") and "1 unmatched" in lines[-1]
    lines = lines[:-1]
    assert lines[2].startswith("overall (pooled)")
    assert any(line.startswith("class can") for line in lines)
    assert any(line.startswith("object 1 (crate)") for line in lines)
    assert len({len(line) for line in lines}) == 1  # aligned
    assert "87.5" in lines[2] and "37.5" in lines[2]


def test_missing_ground_truth_is_an_input_error(seq_dir: Path) -> None:
    from raptor.io import load_sequence

    _, poses = _load(seq_dir)
    (seq_dir / "gt.csv").unlink()
    with pytest.raises(InputError, match="ground truth"):
        evaluate(load_sequence(seq_dir), poses)


# ------------------------------------------------------------------------- oracle tests


def test_rotation_errors_match_scipy() -> None:
    rng = np.random.default_rng(0)
    r1 = Rotation.random(200, random_state=rng)
    r2 = Rotation.random(200, random_state=rng)
    q1, q2 = r1.as_quat(), r2.as_quat()
    q2[::2] *= -1.0  # sign flips do not matter
    expected = np.degrees((r1.inv() * r2).magnitude())
    np.testing.assert_allclose(rotation_errors_deg(q1, q2), expected, atol=1e-6)
    # symmetric about z: angle between the rotated z axes
    z1, z2 = r1.apply([0.0, 0.0, 1.0]), r2.apply([0.0, 0.0, 1.0])
    expected_z = np.degrees(np.arccos(np.clip(np.sum(z1 * z2, axis=1), -1.0, 1.0)))
    np.testing.assert_allclose(
        rotation_errors_deg(q1, q2, np.array([0.0, 0.0, 1.0])), expected_z, atol=1e-5
    )
    # the symmetric error never exceeds the geodesic one; turning about the axis costs nothing
    assert np.all(rotation_errors_deg(q1, q2, np.array([0.0, 0.0, 1.0])) <= expected + 1e-6)
    spun = (r1 * Rotation.from_rotvec(np.outer(rng.uniform(-3, 3, 200), [0, 0, 1]))).as_quat()
    np.testing.assert_allclose(rotation_errors_deg(q1, spun, np.array([0, 0, 1.0])), 0, atol=1e-5)


def test_translation_split_is_orthogonal() -> None:
    rng = np.random.default_rng(1)
    p_gt = rng.uniform([-1, -1, 0.5], [1, 1, 5], size=(100, 3))
    p_est = p_gt + rng.normal(scale=0.2, size=(100, 3))
    total, inplane, depth = translation_errors(p_gt, p_est)
    np.testing.assert_allclose(total, np.linalg.norm(p_est - p_gt, axis=1))
    np.testing.assert_allclose(inplane**2 + depth**2, total**2, rtol=1e-9)
    # the depth component is the change of distance to first order; sign: farther is positive
    farther = p_gt * 1.1
    _, ip, d = translation_errors(p_gt, farther)
    np.testing.assert_allclose(ip, 0.0, atol=1e-12)
    np.testing.assert_allclose(d, 0.1 * np.linalg.norm(p_gt, axis=1))


# ------------------------------------------------------------------------------------- CLI


def test_cli_evaluate_prints_and_writes(
    seq_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from raptor.cli import main

    out = tmp_path / "report"
    rc = main(["evaluate", str(seq_dir), str(seq_dir / "poses.csv"), "--out", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "overall (pooled)" in printed and "object 2 (can)" in printed
    for name in (METRICS_FILE, PLOT_TRANSLATION, PLOT_ROTATION, PLOT_INPLANE_DEPTH):
        assert (out / name).stat().st_size > 0
    assert json.loads((out / METRICS_FILE).read_text())["overall"]["coverage"] == 0.875

    rc = main(["evaluate", str(seq_dir), str(seq_dir / "poses.csv"), "--protocol", "nocs",
               "--symmetric", "can=none"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "overall (nocs)" in printed


def test_cli_errors_exit_2(seq_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from raptor.cli import main

    rc = main(["evaluate", str(seq_dir), str(seq_dir / "poses.csv"), "--symmetric", "can"])
    assert rc == 2
    assert "--symmetric" in capsys.readouterr().err
    rc = main(["evaluate", str(seq_dir), str(seq_dir / "missing.csv")])
    assert rc == 2
    assert "missing.csv" in capsys.readouterr().err


def test_matching_is_by_key_not_row_order(seq_dir: Path) -> None:
    sequence, poses = _load(seq_dir)
    perm = np.random.default_rng(3).permutation(len(poses))
    shuffled = evaluate(sequence, poses.take(perm))
    assert shuffled.objects == evaluate(sequence, poses).objects
    # a duplicated (frame, object_id) row is an input error, not a silent pick
    doubled = poses.take(np.concatenate([np.arange(len(poses)), [0]]))
    with pytest.raises(InputError, match="more than one row for frame 0, object 1"):
        evaluate(sequence, doubled)


# ------------------------------------------------------------------ pooled medians over sequences


def test_pooled_median_ci_resamples_sequences_not_frames() -> None:
    # ten sequences whose errors sit at 1, 2, ..., 10 (100 frames each): the pooled median is
    # 5.5, and a draw of ten sequences moves it by whole sequences, so the interval is wide.
    # Resampling the 1000 frames instead would pin it to within a fraction of one step.
    seqs = [np.full(100, float(k)) for k in range(1, 11)]
    ci = pooled_median_ci(seqs, level=0.95, n_boot=500, seed=1)
    assert ci.value == pytest.approx(5.5)
    assert ci.sequences == 10
    assert ci.low <= 4.0 and ci.high >= 7.0
    assert 1.0 <= ci.low <= ci.value <= ci.high <= 10.0


def test_pooled_median_ci_identical_sequences_and_edge_cases() -> None:
    rng = np.random.default_rng(0)
    one = rng.uniform(0.0, 1.0, 50)
    ci = pooled_median_ci([one.copy() for _ in range(6)], n_boot=200)
    assert ci.low == pytest.approx(float(np.median(one)))
    assert ci.high == pytest.approx(float(np.median(one)))
    # empty sequences are left out; one sequence has no interval; none has no value
    single = pooled_median_ci([one, np.zeros(0)])
    assert single.sequences == 1 and single.value == pytest.approx(float(np.median(one)))
    assert np.isnan(single.low) and np.isnan(single.high)
    assert np.isnan(pooled_median_ci([]).value)
    # reproducible with the same seed
    seqs = [rng.uniform(0.0, k, 30) for k in range(1, 8)]
    assert pooled_median_ci(seqs, seed=3) == pooled_median_ci(seqs, seed=3)
    with pytest.raises(ValueError, match="level"):
        pooled_median_ci(seqs, level=1.5)


def test_median_ratio_ci_draws_the_same_sequences_for_both() -> None:
    # tracker B's errors are exactly twice A's on every sequence, and the sequences differ
    # widely in difficulty: the ratio is 0.5 in every resample, so the interval is a point.
    # Drawing the sequences of A and B independently would spread it widely.
    rng = np.random.default_rng(2)
    a = [rng.uniform(0.0, 1.0, 40) * scale for scale in (0.1, 1.0, 10.0, 3.0, 0.5)]
    b = [2.0 * x for x in a]
    ci = median_ratio_ci(a, b, n_boot=300)
    assert ci.value == pytest.approx(0.5)
    assert ci.low == pytest.approx(0.5) and ci.high == pytest.approx(0.5)
    assert ci.sequences == 5
    with pytest.raises(ValueError, match="sequences"):
        median_ratio_ci(a, b[:3])
    with pytest.raises(ValueError, match="only one"):
        median_ratio_ci([a[0], np.zeros(0)], [b[0], b[1]])
