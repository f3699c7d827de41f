"""Runner-level tests of the boxes-only back-end (raptor.pipeline) and `raptor track`."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from raptor.cli import main as cli_main
from raptor.errors import InputError
from raptor.eval import EvalConfig, evaluate
from raptor.filter.manifold import boxminus
from raptor.geometry import matrix_from_quat, min_area_rect, transform_points
from raptor.io import Sequence, load_sequence, read_poses, read_tum
from raptor.pipeline import (
    POSE_COLUMNS,
    STD_COLUMNS,
    BackendConfig,
    MirrorTest,
    Outcome,
    PoseWriter,
    TrackingResult,
    iter_frames,
    make_backend,
    track_boxes,
)
from raptor.pipeline.track import reported_state
from raptor.sim import BoxNoise, SimConfig, write_simulated_sequence


def _sim(tmp: Path, name: str, **kw: object) -> Sequence:
    out = tmp / name
    write_simulated_sequence(SimConfig(**kw), out)  # type: ignore[arg-type]
    return load_sequence(out)


@pytest.fixture(scope="module")
def tabletop2(tmp_path_factory: pytest.TempPathFactory) -> Sequence:
    """Two static objects (mug, can), camera orbiting, 150 frames, default noise."""
    return _sim(
        tmp_path_factory.mktemp("tt2"), "seq", scenario="tabletop", seed=11, frames=150,
        n_objects=2, class_name="can",
    )


@pytest.fixture(scope="module")
def tabletop1(tmp_path_factory: pytest.TempPathFactory) -> Sequence:
    return _sim(
        tmp_path_factory.mktemp("tt1"), "seq", scenario="tabletop", seed=12, frames=240,
        class_name="camera",
    )


def _errors(seq: Sequence, poses: object, frames: np.ndarray | None = None) -> tuple[float, float]:
    rep = evaluate(seq, poses, EvalConfig())  # type: ignore[arg-type]
    e = rep.errors
    sel = e.has_estimate if frames is None else e.has_estimate & np.isin(e.frame, frames)
    return float(np.median(e.translation_m[sel])), float(np.median(e.rotation_deg[sel]))


def test_two_objects_one_appearing_late(tabletop2: Sequence) -> None:
    seq = tabletop2
    assert seq.boxes is not None and seq.init is not None
    late = 40
    keep = ~((seq.boxes.object_id == 1) & (seq.boxes.frame < late))
    boxes = seq.boxes.take(keep)
    # object 0 starts from init.csv, object 1 (no init row) from its first box at frame >= 40
    seq = dataclasses.replace(seq, init=seq.init.take(seq.init.object_id == 0))
    res = track_boxes(seq, boxes, BackendConfig())
    p = res.poses
    first = {oid: int(p.frame[p.object_id == oid].min()) for oid in (0, 1)}
    assert first[0] == 0
    first_box_1 = int(boxes.frame[boxes.object_id == 1].min())
    assert first[1] == first_box_1 >= late
    # one row per frame for every started object, sorted by (frame, object_id)
    assert int(np.sum(p.object_id == 0)) == len(seq.frames)
    assert int(np.sum(p.object_id == 1)) == len(seq.frames) - first_box_1
    order = np.lexsort((p.object_id, p.frame))
    assert np.array_equal(order, np.arange(len(p.frame)))
    assert res.summary.objects == 2
    assert res.summary.initialised == 1  # object 1
    g = res.gate
    assert g.outcome[(g.object_id == 1)][0] == Outcome.INITIALISED
    # both objects are tracked to a sensible accuracy (late one from a single box start)
    for oid in (0, 1):
        t_med, _ = _errors(seq, p.take(p.object_id == oid))
        assert t_med < 0.10, (oid, t_med)
    # the per-frame counts add up to the boxes received
    per = g.per_frame(seq.frames.frame)
    assert sum(int(v.sum()) for v in per.values()) == len(boxes.frame)


def _gap(seq: Sequence, t0: float, t1: float) -> tuple[object, np.ndarray]:
    assert seq.boxes is not None
    ts = seq.frames.timestamp[seq.boxes.frame]
    keep = ~((ts >= t0) & (ts < t1))
    return seq.boxes.take(keep), seq.frames.frame[(seq.frames.timestamp >= t0)
                                                  & (seq.frames.timestamp < t1)]


def test_gap_of_two_seconds_goes_lost_and_recovers(tabletop1: Sequence) -> None:
    seq = tabletop1
    boxes, gap_frames = _gap(seq, 2.0, 4.0)
    res = track_boxes(seq, boxes, BackendConfig(lost_after_s=1.0))  # type: ignore[arg-type]
    p = res.poses
    st = dict(zip(p.frame.tolist(), p.status.tolist(), strict=True))
    ts = seq.frames.timestamp
    in_gap = [int(f) for f in gap_frames]
    # predicted for up to 1 s after the last box, then lost with empty poses
    assert all(st[f] in ("predicted", "lost") for f in in_gap)
    lost = [f for f in in_gap if st[f] == "lost"]
    assert lost and all(ts[f] - 2.0 > 0.9 for f in lost)
    assert np.all(np.isnan(p.position[p.status == "lost"]))
    assert any(st[f] == "predicted" for f in in_gap)
    # the first box after the gap re-initialises it, and it is tracked again
    after = int(gap_frames.max()) + 1
    g = res.gate
    assert g.outcome[(g.frame == after) & (g.object_id == 0)][0] == Outcome.REINITIALISED
    assert st[after] == "tracking"
    later = seq.frames.frame[ts > 5.0]
    t_med, _ = _errors(seq, p, later)
    assert t_med < 0.10
    assert res.summary.rows_lost == len(lost)


def test_gap_within_lost_after_keeps_predicting(tabletop1: Sequence) -> None:
    seq = tabletop1
    boxes, gap_frames = _gap(seq, 2.0, 4.0)
    res = track_boxes(seq, boxes, BackendConfig(lost_after_s=5.0))  # type: ignore[arg-type]
    p = res.poses
    assert res.summary.rows_lost == 0 and res.summary.reinitialised == 0
    assert set(p.status[np.isin(p.frame, gap_frames)].tolist()) == {"predicted"}
    # the position std grows while predicting through the gap
    s = np.linalg.norm(p.position_std, axis=1)
    i0, i1 = int(gap_frames.min()), int(gap_frames.max())
    assert s[i1] > 2 * s[i0]
    # the boxes after the gap are gated against the coasted prediction and accepted again
    g = res.gate
    after = g.frame > i1
    assert np.mean(g.updated[after]) > 0.9
    assert p.status[-1] == "tracking"
    later = seq.frames.frame[seq.frames.timestamp > 5.0]
    t_med, _ = _errors(seq, p, later)
    assert t_med < 0.25  # coasting 2 s costs accuracy: the default lost_after_s=1 re-initialises


def test_equivalent_representations_give_identical_poses(tabletop1: Sequence) -> None:
    seq = tabletop1
    assert seq.boxes is not None
    rng = np.random.default_rng(5)
    b = seq.boxes.box.copy()
    k = rng.integers(0, 4, len(b))
    swap = k % 2 == 1
    alt = b.copy()
    alt[swap, 2], alt[swap, 3] = b[swap, 3], b[swap, 2]
    alt[:, 4] = b[:, 4] + k * (math.pi / 2) + rng.integers(-2, 3, len(b)) * 2 * math.pi
    boxes2 = dataclasses.replace(seq.boxes, box=alt)
    r1 = track_boxes(seq, seq.boxes, BackendConfig())
    r2 = track_boxes(seq, boxes2, BackendConfig())
    assert np.array_equal(r1.poses.status, r2.poses.status)
    # identical up to rounding: multiples of 2 pi on the angle change the last bits of the
    # residual, and 240 nonlinear filter steps carry them to at most a few micrometres
    np.testing.assert_allclose(r1.poses.position, r2.poses.position, atol=2e-5, rtol=0)
    np.testing.assert_allclose(r1.poses.quat_xyzw, r2.poses.quat_xyzw, atol=2e-5, rtol=0)
    assert np.array_equal(r1.gate.outcome, r2.gate.outcome)


def test_outlier_is_rejected_and_does_not_update(tmp_path: Path) -> None:
    seq = _sim(tmp_path, "clean", scenario="tabletop", seed=3, frames=60, class_name="mug",
               noise=BoxNoise.none())
    assert seq.boxes is not None
    bad_frame = 30
    box = seq.boxes.box.copy()
    i = int(np.flatnonzero(seq.boxes.frame == bad_frame)[0])
    box[i, 0] += 60.0  # a 60 px jump of the centre
    res = track_boxes(seq, dataclasses.replace(seq.boxes, box=box), BackendConfig())
    # reference: the same sequence without that box (predict only at that frame)
    ref = track_boxes(seq, seq.boxes.take(np.arange(len(box)) != i), BackendConfig())
    g = res.gate
    assert g.outcome[g.frame == bad_frame][0] == "rejected_outlier"
    p = res.poses
    assert p.status[p.frame == bad_frame][0] == "predicted"
    assert res.summary.rejected >= 1
    # a rejected box leaves the filter as if there had been no box at all
    np.testing.assert_allclose(p.position, ref.poses.position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.quat_xyzw, ref.poses.quat_xyzw, rtol=0, atol=1e-12)
    assert np.array_equal(p.status, ref.poses.status)


def test_pose_writer_is_readable_before_close(tabletop1: Sequence, tmp_path: Path) -> None:
    backend = make_backend(tabletop1, BackendConfig())
    path = tmp_path / "poses.csv"
    writer = PoseWriter(path)
    for k, record in enumerate(iter_frames(backend, tabletop1.frames, tabletop1.boxes)):
        writer.write_frame(record)
        if k == 20:
            break
    # not closed ("killed half-way"): every finished frame is in the file and readable
    partial = read_poses(path, classes=tabletop1.classes)
    assert len(partial.frame) == 21 and int(partial.frame[-1]) == 20
    assert partial.position_std is not None
    res = backend.result()
    np.testing.assert_allclose(partial.position, res.poses.position, rtol=1e-9, atol=1e-12)
    writer.close()


def _write_csv_nan(seq_dir: Path, line_no: int) -> None:
    path = seq_dir / "boxes.csv"
    lines = path.read_text().splitlines()
    cells = lines[line_no - 1].split(",")
    cells[5] = "nan"  # cy
    lines[line_no - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def test_cli_nan_in_boxes_names_file_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    seq_dir = tmp_path / "seq"
    write_simulated_sequence(SimConfig(scenario="tabletop", seed=4, frames=30), seq_dir)
    _write_csv_nan(seq_dir, 7)
    rc = cli_main(["track", str(seq_dir), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "boxes.csv" in err and "line 7" in err
    assert "Traceback" not in err
    # the same through --boxes FILE
    other = tmp_path / "mine.csv"
    other.write_text((seq_dir / "boxes.csv").read_text())
    write_simulated_sequence(SimConfig(scenario="tabletop", seed=4, frames=30), tmp_path / "s2")
    rc = cli_main(["track", str(tmp_path / "s2"), "--out", str(tmp_path / "o2"),
                   "--boxes", str(other)])
    err = capsys.readouterr().err
    assert rc == 2 and "mine.csv" in err and "line 7" in err


def test_cli_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq_dir = tmp_path / "seq"
    write_simulated_sequence(SimConfig(scenario="drone", seed=5, frames=200), seq_dir)
    out = tmp_path / "out"
    rc = cli_main(["track", str(seq_dir), "--out", str(out), "--symmetric", "quadrotor=z"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "frames: 200" in text and "accepted" in text and "step time" in text
    assert "overall" in text  # the evaluation table (gt.csv present)
    header = (out / "poses.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == POSE_COLUMNS + STD_COLUMNS
    assert header[:12] == [
        "frame", "timestamp", "object_id", "class", "tx", "ty", "tz", "qx", "qy", "qz", "qw",
        "status",
    ]
    seq = load_sequence(seq_dir)
    poses = read_poses(out / "poses.csv", classes=seq.classes)
    assert poses.status is not None
    assert set(poses.status.tolist()) <= {"tracking", "predicted", "lost"}
    assert len(poses.frame) == len(seq.frames) - int(seq.boxes.frame.min())  # type: ignore[union-attr]
    tum = read_tum(out / "tum" / "0.txt")
    assert len(tum) == int(poses.has_pose.sum())
    np.testing.assert_allclose(tum.position, poses.position[poses.has_pose], rtol=1e-8)
    assert (out / "metrics.json").exists()
    # --no-init on a tabletop sequence starts from the first box instead of init.csv
    tt = tmp_path / "tt"
    write_simulated_sequence(SimConfig(scenario="tabletop", seed=6, frames=40), tt)
    assert cli_main(["track", str(tt), "--out", str(tmp_path / "o3"), "--no-init",
                     "--gate-prob", "0.99", "--no-eval"]) == 0
    assert "initialised" in capsys.readouterr().out


def test_noise_free_sequence_is_tracked_accurately(tmp_path: Path) -> None:
    seq = _sim(tmp_path, "exact", scenario="tabletop", seed=9, frames=150, class_name="laptop",
               noise=BoxNoise.none(), init_noise_m=0.0)
    res = track_boxes(seq, config=BackendConfig())
    # every box is consistent with the model: all used, all rows tracking
    assert res.summary.rejected == 0
    assert res.summary.accepted == len(seq.frames)
    assert res.summary.rows_tracking == len(seq.frames)
    t_med, r_med = _errors(seq, res.poses)
    assert t_med < 0.03 and r_med < 12.0
    # the model's own boxes at the estimate match the input closely
    obj = seq.classes["laptop"]
    pts = transform_points(res.poses.position, res.poses.quat_xyzw, obj.points)
    pred = min_area_rect(seq.camera.project(pts))
    assert seq.boxes is not None
    assert np.median(np.abs(pred[:, :2] - seq.boxes.box[:, :2])) < 2.0


def test_noise_free_with_ego_poses_stays_on_the_truth(tmp_path: Path) -> None:
    # exact boxes, exact init, camera poses: the static object is exactly the model, so the
    # estimate must stay on the truth (errors ~0) and every box is accepted
    seq = _sim(tmp_path, "exact_ego", scenario="tabletop", seed=2, frames=150,
               class_name="camera", noise=BoxNoise.none(), init_noise_m=0.0)
    cfg = BackendConfig(ego_poses=seq.root / "camera_poses.txt")
    res = track_boxes(seq, config=cfg)
    assert res.summary.rejected == 0
    t_med, r_med = _errors(seq, res.poses)
    assert t_med < 0.001 and r_med < 0.3


def test_camera_attitude_prior_applies_only_without_ego_poses(tmp_path: Path) -> None:
    from raptor.objects import CameraAttitude
    from raptor.pipeline import UprightPrior

    seq = _sim(tmp_path, "att", scenario="tabletop", seed=4, frames=120, class_name="laptop")
    ego = seq.root / "camera_poses.txt"
    runs = {
        (att, e): track_boxes(seq, config=BackendConfig(
            ego_poses=ego if e else None, upright=UprightPrior(camera=att)))
        for att in (None, CameraAttitude.NO_ROLL, CameraAttitude.FREE) for e in (False, True)
    }
    # with camera poses the world's up is known: the camera attitude changes nothing
    for att in (CameraAttitude.NO_ROLL, CameraAttitude.FREE):
        np.testing.assert_array_equal(runs[(att, True)].poses.quat_xyzw,
                                      runs[(None, True)].poses.quat_xyzw)
    # without them the class's attitude (no roll for the laptop) is the default, and it holds
    # the up axis near the camera's y-z plane
    np.testing.assert_array_equal(runs[(None, False)].poses.quat_xyzw,
                                  runs[(CameraAttitude.NO_ROLL, False)].poses.quat_xyzw)
    up = np.asarray(seq.classes["laptop"].up_axis)

    def roll_of_up(res: TrackingResult) -> float:
        u = np.einsum("nij,j->ni", matrix_from_quat(res.poses.quat_xyzw), up)
        return float(np.median(np.abs(u[:, 0])))

    assert roll_of_up(runs[(None, False)]) < 0.5 * roll_of_up(runs[(CameraAttitude.FREE, False)])
    assert _errors(seq, runs[(None, False)].poses)[1] < _errors(
        seq, runs[(CameraAttitude.FREE, False)].poses)[1]
    # `raptor track --camera-attitude free` is the library's UprightPrior(camera=FREE)
    out = tmp_path / "cli_free"
    assert cli_main(["track", str(seq.root), "--out", str(out), "--camera-attitude", "free",
                     "--no-eval", "-q"]) == 0
    poses = read_poses(out / "poses.csv", classes=seq.classes)
    np.testing.assert_allclose(poses.position, runs[(CameraAttitude.FREE, False)].poses.position,
                               atol=1e-6)


def test_cli_ego_in_boxes_mode(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # `raptor track --ego auto|FILE` on boxes.csv: the CLI result equals the library run with
    # BackendConfig(ego_poses=...), and differs from the run without ego poses
    seq_dir = tmp_path / "tt"
    write_simulated_sequence(SimConfig(scenario="tabletop", seed=3, frames=60), seq_dir)
    seq = load_sequence(seq_dir)
    ref = track_boxes(seq, config=BackendConfig(ego_poses=seq_dir / "camera_poses.txt"))
    no_ego = track_boxes(seq, config=BackendConfig())
    for i, ego in enumerate(("auto", str(seq_dir / "camera_poses.txt"))):
        out = tmp_path / f"o{i}"
        rc = cli_main(["track", str(seq_dir), "--out", str(out), "--ego", ego, "--no-eval"])
        assert rc == 0
        assert "ego poses" in capsys.readouterr().out
        poses = read_poses(out / "poses.csv", classes=seq.classes)
        np.testing.assert_allclose(poses.position, ref.poses.position, atol=1e-6)
    assert np.max(np.abs(no_ego.poses.position - ref.poses.position)) > 1e-5
    # --ego auto without camera_poses.txt, and a missing file, are input errors
    (seq_dir / "camera_poses.txt").unlink()
    for ego in ("auto", str(tmp_path / "nope.txt")):
        rc = cli_main(["track", str(seq_dir), "--out", str(tmp_path / "bad"), "--ego", ego])
        err = capsys.readouterr().err
        assert rc == 2 and ("camera_poses" in err or "nope.txt" in err)


@pytest.fixture(scope="module")
def drone_ego(tmp_path_factory: pytest.TempPathFactory) -> Sequence:
    return _sim(tmp_path_factory.mktemp("drone"), "seq", scenario="drone", seed=7, frames=150)


def _drone_run(seq: Sequence, **kw: object) -> tuple[list[int], list[bool], object]:
    """Step the drone sequence with ego poses; per frame: the track's flip count and whether a
    twin hypothesis is running."""
    cfg = BackendConfig(ego_poses=seq.root / "camera_poses.txt",
                        mirror=MirrorTest(**kw))  # type: ignore[arg-type]
    backend = make_backend(seq, cfg)
    flips, twins = [], []
    for _ in iter_frames(backend, seq.frames, seq.boxes):
        tr = backend.tracks.get(0)
        flips.append(0 if tr is None else tr.mirror.flips)
        twins.append(tr is not None and tr.mirror.twin is not None)
    return flips, twins, backend.result()


def test_mirror_twin_only_runs_when_distinct(drone_ego: Sequence) -> None:
    # with an unreachable minimum separation no twin is ever started (and the run equals the
    # one with the test disabled); with the default one twins run for part of the sequence
    _, twins_never, res_never = _drone_run(drone_ego, min_separation=4.0)
    _, _, res_off = _drone_run(drone_ego, window_s=0.0)
    assert not any(twins_never)
    np.testing.assert_allclose(res_never.poses.position, res_off.poses.position)  # type: ignore[attr-defined]
    _, twins, _ = _drone_run(drone_ego)
    assert 0.1 < np.mean(twins) < 1.0


def test_reported_covariance_covers_the_mirrored_lean(drone_ego: Sequence) -> None:
    # while a twin runs, the reported covariance is the mixture's second moment about the
    # filter's mean, (1 - p) P + p (P_twin + d d^T); without a twin it is the filter's own
    cfg = BackendConfig(ego_poses=drone_ego.root / "camera_poses.txt")
    backend = make_backend(drone_ego, cfg)
    checked = 0
    for rec in iter_frames(backend, drone_ego.frames, drone_ego.boxes):
        tr = backend.tracks.get(0)
        if tr is None or tr.ukf is None:
            continue
        x, P = reported_state(tr.ukf, tr.mirror)
        est = rec.estimates[0]
        np.testing.assert_allclose(x[0:3], est.position)
        np.testing.assert_allclose(np.sqrt(np.diag(P))[6:9], est.rotation_std)
        P_filter = tr.ukf.covariance
        twin = tr.mirror.twin
        if twin is None:
            np.testing.assert_array_equal(P, P_filter)
            continue
        p = 1.0 / (1.0 + math.exp(min(tr.mirror.llr, 700.0)))
        d = boxminus(twin.state, tr.ukf.state)
        np.testing.assert_allclose(
            P, (1 - p) * P_filter + p * (twin.covariance + np.outer(d, d)), atol=1e-15
        )
        # the variance along the twin's offset is at least p |d|^2: the lean that the boxes
        # have not ruled out is inside the reported uncertainty
        u = d / np.linalg.norm(d)
        assert float(u @ P @ u) >= p * float(d @ d) * (1 - 1e-9)
        checked += 1
    assert checked > 10


def test_a_run_of_rejections_softens_the_filter_before_reinitialising(tmp_path: Path) -> None:
    # an init.csv pose 1.5 cm off with a class that claims 1 mm / 0.1 deg initial certainty:
    # every box fails the gate; after max_consecutive_rejections the runner adds the initial
    # uncertainty back and the box passes ("softened"), instead of re-initialising from a box
    # (which cannot tell the yaw of a tabletop object)
    seq = _sim(tmp_path, "tt", scenario="tabletop", seed=4, frames=60, class_name="camera",
               noise=BoxNoise.none(), init_noise_m=0.0)
    assert seq.init is not None
    init = dataclasses.replace(seq.init, position=seq.init.position + np.array([0.012, 0, 0.009]),
                               position_std=None, rotation_std=None)  # the class's std-devs
    cls = seq.classes["camera"]
    tight = dataclasses.replace(cls.noise, init_pos_std=1e-3, init_rot_std=2e-3)
    classes = {"camera": dataclasses.replace(cls, noise=tight)}
    seq = dataclasses.replace(seq, init=init, classes=classes)
    from raptor.filter import FadingConfig, UKFConfig

    ukf = UKFConfig(fading=FadingConfig(window=0))  # the softening alone
    ego = seq.root / "camera_poses.txt"
    soft = track_boxes(seq, config=BackendConfig(ukf=ukf, ego_poses=ego))
    hard = track_boxes(seq, config=BackendConfig(ukf=ukf, ego_poses=ego,
                                                 soften_before_reinit=False))
    assert soft.gate.counts().get("softened", 0) >= 1
    assert "softened" not in hard.gate.counts()
    assert soft.summary.reinitialised == 0
    t_soft, r_soft = _errors(seq, soft.poses, seq.frames.frame[30:])
    _, r_hard = _errors(seq, hard.poses, seq.frames.frame[30:])
    assert t_soft < 0.005
    assert r_soft < 1.0 < r_hard  # 0.01 deg against a box re-initialisation's 179 deg


def test_init_csv_stated_uncertainty_sets_the_starting_covariance(tmp_path: Path) -> None:
    # the simulator's init.csv states its noise (uniform +-2 cm: std 1.15 cm; rotation exact):
    # the filter starts with it (rotation floored at init_min_rot_std), not the class's 3 cm /
    # 0.1 rad, and without the columns it falls back to the class's
    seq = _sim(tmp_path, "tt", scenario="tabletop", seed=3, frames=30, class_name="mug")
    assert seq.init is not None and seq.init.position_std is not None
    np.testing.assert_allclose(seq.init.position_std, 0.02 / math.sqrt(3.0))
    np.testing.assert_array_equal(seq.init.rotation_std, 0.0)
    cfg = BackendConfig(record_covariance=True, ego_poses=seq.root / "camera_poses.txt")
    backend = make_backend(seq, cfg)
    pos_std, rot_std = backend.setup.init_pose_std(seq.init, 0)
    assert pos_std is not None and rot_std is not None
    np.testing.assert_allclose(pos_std, 0.02 / math.sqrt(3.0))
    np.testing.assert_allclose(rot_std, cfg.init_min_rot_std)
    obj = seq.classes["mug"]
    P = backend.setup.from_init(obj, seq.init, 0).covariance
    np.testing.assert_allclose(np.sqrt(np.diag(P)[0:3]), 0.02 / math.sqrt(3.0))
    np.testing.assert_allclose(np.sqrt(np.diag(P)[6:9]), 0.01)

    stated = track_boxes(seq, config=cfg)
    plain = track_boxes(
        dataclasses.replace(
            seq, init=dataclasses.replace(seq.init, position_std=None, rotation_std=None)
        ),
        config=cfg,
    )
    # the first estimate (init pose + first box) is more certain with the stated uncertainty
    s_rot = stated.poses.rotation_std[0]
    p_rot = plain.poses.rotation_std[0]
    assert np.all(s_rot < 0.0101) and np.all(p_rot > 0.02)
    # and a stated exact rotation is kept better than a 0.1 rad prior lets it
    _, r_stated = _errors(seq, stated.poses)
    _, r_plain = _errors(seq, plain.poses)
    assert r_stated < r_plain


def test_mirror_twin_starts_with_more_velocity_uncertainty_along_the_line_of_sight(
    drone_ego: Sequence,
) -> None:
    # when a twin starts it is the filter with the lean reflected (the velocity block is not
    # touched by the reflection) plus mirror_twin_vel_std^2 on the velocity along the line of
    # sight, and nothing else
    for sv in (1.0, 0.0):
        cfg = BackendConfig(ego_poses=drone_ego.root / "camera_poses.txt",
                            mirror=MirrorTest(twin_vel_std=sv))
        backend = make_backend(drone_ego, cfg)
        started = 0
        for rec in iter_frames(backend, drone_ego.frames, drone_ego.boxes):
            tr = backend.tracks.get(0)
            if tr is None or tr.ukf is None or tr.mirror.twin is None:
                continue
            if tr.mirror.t_twin != rec.timestamp:
                continue  # started in an earlier frame: it has been predicted and updated since
            started += 1
            los = tr.ukf.position / np.linalg.norm(tr.ukf.position)
            Pv, Pv_twin = tr.ukf.covariance[3:6, 3:6], tr.mirror.twin.covariance[3:6, 3:6]
            np.testing.assert_allclose(Pv_twin - Pv, sv * sv * np.outer(los, los), atol=1e-12)
            np.testing.assert_allclose(tr.mirror.twin.state[3:6], tr.ukf.state[3:6])
        assert started >= 2
    with pytest.raises(InputError, match="twin_vel_std"):
        MirrorTest(twin_vel_std=-1.0)


def test_mirror_window_stays_open_while_the_object_coasts(drone_ego: Sequence) -> None:
    # a twin running when the boxes stop is neither judged nor replaced until a box comes back:
    # through the gap the two hypotheses' predictions drift apart (their leans push opposite
    # ways) and the reported mixture keeps that spread; the first box after the gap decides
    cfg = BackendConfig(ego_poses=drone_ego.root / "camera_poses.txt", lost_after_s=5.0)
    timestamps = dict(zip(drone_ego.frames.frame.tolist(), drone_ego.frames.timestamp.tolist(),
                          strict=True))
    # find a frame where a twin runs, with room for a 1 s gap after it
    backend = make_backend(drone_ego, cfg)
    start = None
    for rec in iter_frames(backend, drone_ego.frames, drone_ego.boxes):
        tr = backend.tracks.get(0)
        if (rec.frame > 20 and tr is not None and tr.mirror.twin is not None
                and tr.mirror.t_twin < rec.timestamp and rec.frame + 40 < len(timestamps)):
            start = rec.frame
            break
    assert start is not None
    gap = [f for f in timestamps if start < f and timestamps[f] - timestamps[start] <= 1.0]
    assert timestamps[gap[-1]] - timestamps[start] > cfg.mirror.window_s
    keep = ~np.isin(drone_ego.boxes.frame, gap)
    backend = make_backend(drone_ego, cfg)
    seen: list[tuple[int, float, int, float]] = []
    for rec in iter_frames(backend, drone_ego.frames, drone_ego.boxes.take(np.flatnonzero(keep))):
        tr = backend.tracks[0]
        if rec.frame >= start and tr.mirror.twin is not None:
            _, P = reported_state(tr.ukf, tr.mirror)
            spread = float(np.trace(P[:3, :3]))
            seen.append((rec.frame, tr.mirror.t_twin, tr.mirror.flips, spread))
        if rec.frame > gap[-1]:
            break
    during = [s for s in seen if s[0] in gap]
    assert len(during) == len(gap)  # the twin ran through the whole gap ...
    assert len({s[1] for s in during}) == 1  # ... as the same twin (not restarted)
    assert len({s[2] for s in during}) == 1  # and no switch was made without a box
    # the two predictions drift apart: the reported position spread grows through the gap
    assert during[-1][3] > 2.0 * during[0][3]
