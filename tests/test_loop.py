"""The image loop (raptor.pipeline.loop) on short rendered clips, its sources/sinks and the CLI."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyrender")

from raptor.errors import InputError
from raptor.filter import PoseUKF
from raptor.frontend.detect import Detection
from raptor.geometry import matrix_from_quat, quat_from_rotvec
from raptor.io import read_gt_boxes, read_poses
from raptor.pipeline.config import BackendConfig, LoopConfig, MirrorTest, UprightPrior
from raptor.pipeline.loop import ImageLoop, LoopFrameResult
from raptor.pipeline.oracle import OracleDetector, oracle_detector
from raptor.pipeline.sinks import BoxCsvSink, PoseCsvSink
from raptor.pipeline.sources import FolderSource, Frame, SequenceSource, VideoSource
from raptor.pipeline.track import FilterSetup, ObjectTrack, measured_box_in_view, reported_state


def _render(out: Path, **kw: object) -> Path:
    try:
        from raptor.sim import SimConfig
        from raptor.sim.render import write_rendered_sequence

        write_rendered_sequence(SimConfig(**kw), out)  # type: ignore[arg-type]
    except Exception as exc:  # no headless GL here
        if "render" in type(exc).__name__.lower() or "GL" in str(exc):
            pytest.skip(f"cannot render: {exc}")
        raise
    return out


@pytest.fixture(scope="module")
def drone_seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # drone seed 1 at this size: fully in view in frames 0-12 and 24-39, out of view between
    return _render(tmp_path_factory.mktemp("loop") / "drone", scenario="drone", seed=1,
                   frames=40, width=320, height=240)


@pytest.fixture(scope="module")
def two_class_seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _render(tmp_path_factory.mktemp("loop") / "table", scenario="tabletop", seed=3,
                   frames=20, width=320, height=240, n_objects=2)


def _run(root: Path, source: object = None, detector: object = None,
         config: LoopConfig | None = None) -> tuple[ImageLoop, object]:
    src = SequenceSource(root)
    seq = src.sequence
    det = oracle_detector(root) if detector is None else detector
    loop = ImageLoop(seq.camera, seq.classes, config or LoopConfig(), det)  # type: ignore[arg-type]
    return loop, loop.run(src if source is None else source)  # type: ignore[arg-type]


def _errors(root: Path, poses: object) -> np.ndarray:
    seq = SequenceSource(root).sequence
    assert seq.gt is not None
    gt = {(int(f), int(o)): p for f, o, p in zip(seq.gt.frame, seq.gt.object_id, seq.gt.position,
                                                  strict=True)}
    out = []
    for f, o, p in zip(poses.frame, poses.object_id, poses.position, strict=True):  # type: ignore[attr-defined]
        out.append(np.linalg.norm(p - gt[(int(f), int(o))]) if np.all(np.isfinite(p)) else np.nan)
    return np.array(out)


# ------------------------------------------------------------------------------ unit pieces


def _cam320() -> object:
    from raptor.camera import Camera

    return Camera(np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]]), np.zeros(5), 320, 240)


def test_ego_motion_is_the_filters_transform_frame() -> None:
    """The loop's per-frame prediction re-expresses the state with PoseUKF.transform_frame
    (T_cam_now_cam_prev from the camera poses), exactly as the back-end does."""
    from raptor.objects import builtin_classes

    cam = _cam320()
    obj = builtin_classes()["mug"]
    rng = np.random.default_rng(1)
    q = quat_from_rotvec(rng.normal(size=3) * 0.3)
    A = rng.normal(size=(12, 12))
    P = A @ A.T * 1e-3 + np.eye(12) * 1e-4
    ukf = PoseUKF(obj, cam, np.array([0.1, -0.05, 1.0]), q, P, v=np.array([0.1, 0, 0]),
                  w=np.array([0, 0.2, 0]))
    ref = PoseUKF(obj, cam, np.array([0.1, -0.05, 1.0]), q, P, v=np.array([0.1, 0, 0]),
                  w=np.array([0, 0.2, 0]))
    R0 = matrix_from_quat(quat_from_rotvec(np.array([0.3, 0.1, -0.2])))
    p0 = np.array([1.0, 2.0, 0.5])
    R1 = matrix_from_quat(quat_from_rotvec(np.array([0.35, 0.0, -0.1])))
    p1 = np.array([1.05, 1.98, 0.52])
    setup = FilterSetup(cam, BackendConfig(upright=UprightPrior(std=float("inf"))), None)  # type: ignore[arg-type]
    tr = ObjectTrack(0, obj, setup, ukf, 0.0, 0.0, cam=(R0, p0))
    tr.predict(0.0, (R1, p1))  # dt = 0: only the frame change
    R, t = R1.T @ R0, R1.T @ (p0 - p1)
    np.testing.assert_allclose(ukf.position, R @ ref.position + t, atol=1e-12)
    np.testing.assert_allclose(ukf.velocity, R @ ref.velocity, atol=1e-12)
    np.testing.assert_allclose(matrix_from_quat(ukf.quaternion),
                               R @ matrix_from_quat(ref.quaternion), atol=1e-9)
    ref.transform_frame(R, t)  # the filter's own frame change: identical state and covariance
    np.testing.assert_allclose(ukf.covariance, ref.covariance, atol=1e-12)
    np.testing.assert_allclose(ukf.quaternion, ref.quaternion, atol=1e-12)
    assert tr.cam is not None and tr.cam[1] is p1
    np.testing.assert_allclose(np.trace(ukf.covariance), np.trace(P), rtol=1e-9)


def test_measured_box_in_view_is_the_edge_z_test_on_the_measured_box() -> None:
    cam = _cam320()
    std = np.array([1.5, 1.5, 2.0, 2.0, 0.03])
    # axis-aligned box: z_left = (cx - w/2 - margin) / sqrt(s_cx^2 + s_w^2 / 4)
    s = float(np.sqrt(1.5**2 + 2.0**2 / 4))
    for gap in (0.0, 1.0, 3.0, 4.0, 5.0, 20.0):
        box = np.array([gap + 20.0, 120.0, 40.0, 30.0, 0.0])  # left edge `gap` px from u = 0
        assert measured_box_in_view(box, std, cam, 2.33) == (gap / s >= 2.33), gap  # type: ignore[arg-type]
    assert measured_box_in_view(np.array([160.0, 120, 40, 30, 0.3]), std, cam, 2.33)  # type: ignore[arg-type]
    # touching the bottom border: may be truncated
    assert not measured_box_in_view(np.array([160.0, 224.5, 40, 30, 0.0]), std, cam, 2.33)  # type: ignore[arg-type]
    # the margin counts as border
    assert not measured_box_in_view(np.array([30.0, 120, 40, 30, 0]), std, cam, 2.33, 15.0)  # type: ignore[arg-type]
    assert measured_box_in_view(np.array([30.0, 120, 40, 30, 0]), std, cam, 2.33, 0.0)  # type: ignore[arg-type]


def test_truncated_box_rule_uncertain_prediction_complete_box_updates() -> None:
    """An uncertain filter's predicted box reaches the border (near_edge) with the object in
    the middle: a complete measured box updates it; a box cut by the border does not."""
    from raptor.filter import GateResult, GateStatus
    from raptor.objects import builtin_classes

    cam = _cam320()
    obj = builtin_classes()["mug"]
    setup = FilterSetup(cam, LoopConfig().backend, None, truncation_test=True)  # type: ignore[arg-type]

    def gated_update(f: PoseUKF, box: np.ndarray) -> GateResult:
        return ObjectTrack(0, obj, setup, f, 0.0, 0.0).update(box)

    def uncertain() -> PoseUKF:
        P = np.diag([0.2**2, 0.2**2, 0.1**2] + [0.01] * 3 + [0.05**2] * 3 + [0.01] * 3)
        return PoseUKF(obj, cam, np.array([0.0, 0.0, 0.8]), np.array([0, 0, 0, 1.0]), P)

    f = uncertain()
    z_hat = f.predict_measurement().z_hat.copy()
    assert f.gate(z_hat).status is GateStatus.NEAR_EDGE  # the wide S reaches the border
    assert measured_box_in_view(z_hat, np.asarray(obj.noise.meas_std), cam, 2.33)  # type: ignore[arg-type]
    g = gated_update(f, z_hat)
    assert g.status is GateStatus.NEAR_EDGE and g.updated
    assert np.trace(f.covariance[:3, :3]) < np.trace(uncertain().covariance[:3, :3])
    # the same filter with a box clipped at the right border: it updates with the sides in
    # view only (docs/FILTER.md "Boxes cut by the border"; the cut right side is not used) ...
    cut = z_hat.copy()
    right = 319.0
    cut[2] = (right - (cut[0] - 0.5 * z_hat[2]))  # from the left edge to the border
    cut[0] = right - 0.5 * cut[2]
    g_part = gated_update(uncertain(), cut)
    assert g_part.status is GateStatus.NEAR_EDGE_PARTIAL and g_part.updated
    assert g_part.sides is not None and not g_part.sides[2]
    # ... and, without the partial update (the image loop's default), is held back
    backend = LoopConfig().backend
    assert not backend.ukf.gate.partial_near_edge
    gate = dataclasses.replace(backend.ukf.gate, partial_near_edge=False)
    whole_only = dataclasses.replace(backend, ukf=dataclasses.replace(backend.ukf, gate=gate))
    setup = FilterSetup(cam, whole_only, None, truncation_test=True)
    f2 = PoseUKF(obj, cam, np.array([0.0, 0.0, 0.8]), np.array([0, 0, 0, 1.0]),
                 uncertain().covariance, config=whole_only.ukf)
    g2 = f2.gate(cut)
    if g2.status is GateStatus.NEAR_EDGE:
        before = f2.covariance.copy()
        g2 = gated_update(f2, cut)
        assert not g2.updated
        np.testing.assert_array_equal(f2.covariance, before)
    else:  # outside the chi-square gate: not used either
        assert not gated_update(f2, cut).updated


def test_oracle_detector_needs_a_frame_and_returns_visible_boxes(drone_seq: Path) -> None:
    det = oracle_detector(drone_seq, min_visible=0.0)
    with pytest.raises(RuntimeError):
        det.detect(np.zeros((240, 320, 3), np.uint8))
    gtb = read_gt_boxes(drone_seq / "gt_boxes.csv")
    det.set_frame(int(gtb.frame[3]))
    (d,) = det.detect(np.zeros((240, 320, 3), np.uint8))
    np.testing.assert_array_equal(d.box_xyxy, gtb.aabb[3])
    assert d.score == 1.0 and d.class_name == "quadrotor"
    from raptor.frontend.detect import make_detector

    with pytest.raises(InputError, match="gt_boxes"):
        make_detector("oracle")


# ------------------------------------------------------------------------------ the loop


def _visible_frames(root: Path) -> np.ndarray:
    g = read_gt_boxes(root / "gt_boxes.csv")
    return np.sort(g.frame[g.visible >= 0.99])


def test_detection_mode_tracks_the_drone_through_leaving_the_view(drone_seq: Path) -> None:
    loop, res = _run(drone_seq)
    poses = res.poses  # type: ignore[attr-defined]
    assert set(poses.object_id.tolist()) == {0}  # one object, no duplicate tracks
    st = dict(zip(poses.frame.tolist(), poses.status.tolist(), strict=True))
    vis = _visible_frames(drone_seq)
    gap_end = int(vis[np.flatnonzero(np.diff(vis) > 1)[0] + 1])  # first frame back in view
    assert gap_end >= 20
    # coverage of fully visible frames, allowing re-acquisition within 10 frames
    tracked = [st.get(int(f)) == "tracking" for f in vis]
    assert np.mean(tracked) > 0.75
    assert any(st[f] == "tracking" for f in range(gap_end, gap_end + 10))
    assert all(st[f] == "tracking" for f in range(gap_end + 10, 40))
    err = _errors(drone_seq, poses)
    seq = SequenceSource(drone_seq).sequence
    rng = float(np.mean(np.linalg.norm(seq.gt.position, axis=1)))  # type: ignore[union-attr]
    # the first box comes from the detector, later ones mostly from the tracker
    assert res.box_source[0] == "detector"  # type: ignore[attr-defined]
    assert np.mean(res.box_source == "tracker") > 0.6  # type: ignore[attr-defined]
    # (the rendered quadrotor is wider than its class model, which biases the depth)
    sel = np.isin(poses.frame, vis) & (poses.status == "tracking")
    assert np.nanmedian(err[sel]) < 0.25 * rng
    assert {"detect", "track", "filter", "io", "frame"} <= set(loop.timer.names)


class _Occlude:
    """A source that paints the object's silhouette box grey in ``frames``."""

    def __init__(self, root: Path, frames: range) -> None:
        self.src = SequenceSource(root)
        self.frames = frames
        g = read_gt_boxes(root / "gt_boxes.csv")
        self.aabb = {int(f): b for f, b in zip(g.frame, g.aabb, strict=True)}

    def __iter__(self) -> Iterator[Frame]:
        for fr in self.src:
            if fr.index in self.frames:
                img = fr.image.copy()
                x0, y0, x1, y1 = (int(v) for v in self.aabb[fr.index])
                img[max(0, y0 - 6): y1 + 7, max(0, x0 - 6): x1 + 7] = 128
                fr = Frame(fr.index, fr.timestamp, img)
            yield fr


class _BlindOracle(OracleDetector):
    """The oracle, blind during an occlusion (a real detector sees nothing there)."""

    def __init__(self, path: Path, blind: range) -> None:
        super().__init__(path)
        self.blind = blind

    def detect(self, image: np.ndarray) -> list[Detection]:
        return [] if self._frame in self.blind else super().detect(image)


def test_occlusion_then_recovery(drone_seq: Path) -> None:
    blind = range(28, 32)
    det = _BlindOracle(drone_seq / "gt_boxes.csv", blind)
    _loop, res = _run(drone_seq, source=_Occlude(drone_seq, blind), detector=det)
    poses = res.poses  # type: ignore[attr-defined]
    st = dict(zip(poses.frame.tolist(), poses.status.tolist(), strict=True))
    # while occluded no box is accepted (the filter predicts) ...
    assert sum(st[f] == "tracking" for f in blind) <= 1
    assert all(st[f] in ("tracking", "predicted") for f in blind)  # not dropped (< 1 s)
    # ... and within a few frames of the end of the occlusion it is tracked again, same id
    after = [st[f] for f in range(blind.stop, blind.stop + 4)]
    assert "tracking" in after
    assert all(s == "tracking" for s in (st[f] for f in range(blind.stop + 4, 40)))
    assert set(poses.object_id.tolist()) == {0}
    err = _errors(drone_seq, poses)
    _, clean = _run(drone_seq)
    err_clean = _errors(drone_seq, clean.poses)  # type: ignore[attr-defined]
    tail = poses.frame >= blind.stop + 4
    assert np.nanmedian(err[tail]) < np.nanmedian(err_clean[tail]) + 0.15


def test_two_objects_of_different_classes(two_class_seq: Path) -> None:
    seq = SequenceSource(two_class_seq).sequence
    assert seq.gt is not None
    classes_gt = sorted(set(seq.gt.class_name.tolist()))
    assert len(classes_gt) == 2
    cfg = LoopConfig(backend=dataclasses.replace(LoopConfig().backend, dynamics="static"))
    _, res = _run(two_class_seq, config=cfg)
    poses = res.poses  # type: ignore[attr-defined]
    by_class = {}
    for c in classes_gt:
        ids = set(poses.object_id[poses.class_name == c].tolist())
        assert len(ids) == 1, (c, ids)  # one track per object
        by_class[c] = ids.pop()
    assert len(set(by_class.values())) == 2
    # each track sits on the ground-truth object of its class
    for c, oid in by_class.items():
        sel = (poses.object_id == oid) & (poses.status == "tracking")
        assert np.sum(sel) >= 0.6 * len(seq.frames.frame)
        gsel = seq.gt.class_name == c
        gt = dict(zip(seq.gt.frame[gsel].tolist(), seq.gt.position[gsel], strict=True))
        e = [np.linalg.norm(p - gt[int(f)]) for f, p in
             zip(poses.frame[sel], poses.position[sel], strict=True)]
        depth = float(np.mean([np.linalg.norm(gt[int(f)]) for f in poses.frame[sel]]))
        assert np.median(e) < 0.25 * depth, c


def _same_poses(a: object, b: object, atol: float = 1e-9) -> None:
    pa, pb = a.poses, b.poses  # type: ignore[attr-defined]
    np.testing.assert_array_equal(pa.frame, pb.frame)
    np.testing.assert_array_equal(pa.status, pb.status)
    np.testing.assert_allclose(pa.position, pb.position, atol=atol)
    np.testing.assert_allclose(pa.quat_xyzw, pb.quat_xyzw, atol=atol)


class _Restamp:
    """Frames of ``source`` with the sequence's timestamps (a video has none of its own)."""

    def __init__(self, source: object, timestamps: np.ndarray) -> None:
        self.source, self.ts = source, timestamps

    def __iter__(self) -> Iterator[Frame]:
        for fr in self.source:  # type: ignore[attr-defined]
            yield Frame(fr.index, float(self.ts[fr.index]), fr.image)


def test_video_folder_and_sequence_inputs_give_identical_poses(
    drone_seq: Path, tmp_path: Path
) -> None:
    from raptor.pipeline.video import write_video

    n = 15
    seq_src = SequenceSource(drone_seq)
    images = [fr.image for fr, _ in zip(seq_src, range(n), strict=False)]
    frames = list(SequenceSource(drone_seq))[:n]
    _, ref = _run(drone_seq, source=frames)
    # folder: the images plus the sequence's camera.yaml and frames.csv timestamps
    folder = tmp_path / "imgs"
    folder.mkdir()
    import shutil

    for i in range(n):
        shutil.copy(drone_seq / "images" / f"{i:06d}.png", folder / f"{i:06d}.png")
    ts = tmp_path / "ts.txt"
    ts.write_text("\n".join(repr(float(t)) for t in SequenceSource(drone_seq).sequence.frames
                            .timestamp[:n]) + "\n")
    fsrc = FolderSource(folder, drone_seq / "camera.yaml", timestamps=ts)
    _, from_folder = _run(drone_seq, source=fsrc)
    _same_poses(ref, from_folder)
    # video: lossless FFV1
    video = tmp_path / "clip.mkv"
    write_video(video, images, 30.0, lossless=True)
    vsrc = VideoSource(video, drone_seq / "camera.yaml")
    stamps = SequenceSource(drone_seq).sequence.frames.timestamp
    _, from_video = _run(drone_seq, source=_Restamp(vsrc, stamps))
    _same_poses(ref, from_video)


def test_bag_round_trip(drone_seq: Path, tmp_path: Path) -> None:
    pytest.importorskip("rosbags")
    from raptor.pipeline.rosbag import BagSource, write_image_bag

    frames = list(SequenceSource(drone_seq))[:12]
    cam = SequenceSource(drone_seq).camera
    bag = write_image_bag(tmp_path / "clip.bag", frames, cam)
    src = BagSource(bag)
    assert src.camera.width == cam.width
    _, ref = _run(drone_seq, source=frames)
    _, from_bag = _run(drone_seq, source=src)
    # stamps go through integer nanoseconds
    _same_poses(ref, from_bag, atol=1e-6)


def test_sinks_leave_readable_files_when_killed_half_way(drone_seq: Path, tmp_path: Path) -> None:
    class Boom:
        stage = "io"

        def write(self, frame: Frame, result: LoopFrameResult) -> None:
            if frame.index == 9:
                raise KeyboardInterrupt

        def close(self) -> None:
            pass

    src = SequenceSource(drone_seq)
    loop = ImageLoop(src.camera, src.sequence.classes, LoopConfig(), oracle_detector(drone_seq))
    sinks = [PoseCsvSink(tmp_path / "poses.csv"), BoxCsvSink(tmp_path / "boxes.csv"), Boom()]
    with pytest.raises(KeyboardInterrupt):
        loop.run(src, sinks)  # type: ignore[arg-type]
    poses = read_poses(tmp_path / "poses.csv")
    assert poses.frame.tolist() == list(range(10))
    lines = (tmp_path / "boxes.csv").read_text().splitlines()
    assert lines[0].endswith(",source,outcome") and len(lines) == 11
    assert lines[1].split(",")[10] == "detector"


# ------------------------------------------------------------------------------ CLI


def test_cli_mode_choice_and_outputs(drone_seq: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    from raptor.cli import main

    out = tmp_path / "out"
    rc = main(["track", str(drone_seq), "--out", str(out), "--detector", "oracle", "--no-init",
               "--ego", "auto", "--video", str(tmp_path / "o.mp4")])
    text = capsys.readouterr().out
    assert rc == 0
    assert "mode images" in text and "ORACLE" in text
    assert "frames/s" in text and "detect" in text and "filter" in text
    for name in ("poses.csv", "boxes.csv", "metrics.json", "tum/0.txt"):
        assert (out / name).is_file(), name
    assert any(p.suffix in (".mp4", ".avi") for p in tmp_path.iterdir())
    assert f"wrote the overlay video {tmp_path / 'o.mp4'} (H.264, libx264)" in text
    # boxes.csv present -> back-end on boxes, unless --front-end images
    (drone_seq / "boxes.csv").write_text(
        "frame,timestamp,object_id,class,cx,cy,w,h,angle,score\n")
    try:
        main(["track", str(drone_seq), "--out", str(tmp_path / "b"), "--no-eval"])
        assert "mode boxes" in capsys.readouterr().out
        rc = main(["track", str(drone_seq), "--out", str(tmp_path / "c"), "--front-end",
                   "images", "--detector", "oracle", "--no-eval"])
        assert "mode images" in capsys.readouterr().out and rc == 0
    finally:
        (drone_seq / "boxes.csv").unlink()


def test_cli_camera_size_mismatch_is_a_clear_error(drone_seq: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from raptor.cli import main

    cam = tmp_path / "camera.yaml"
    text = (drone_seq / "camera.yaml").read_text().replace("image_width: 320",
                                                            "image_width: 640")
    assert "640" in text
    cam.write_text(text)
    rc = main(["track", str(drone_seq / "images"), "--camera", str(cam), "--out",
               str(tmp_path / "o"), "--detector", "oracle"])
    err = capsys.readouterr()
    assert rc != 0
    assert "camera.yaml" in err.err + err.out


def test_cli_bag_out_round_trip_through_rosbags(drone_seq: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """`raptor track ... --bag-out` writes the loop's poses as PoseWithCovarianceStamped; reading
    the bag back with rosbags gives poses.csv's rows that have a pose."""
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    from raptor.cli import main

    out, bag = tmp_path / "out", tmp_path / "poses.bag"
    rc = main(["track", str(drone_seq), "--out", str(out), "--detector", "oracle", "--no-init",
               "--no-eval", "--bag-out", str(bag)])
    assert rc == 0 and bag.is_file(), capsys.readouterr().out
    poses = read_poses(out / "poses.csv")
    keep = np.all(np.isfinite(poses.position), axis=1)
    assert np.sum(keep) >= 20
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.msgtype.endswith("PoseWithCovarianceStamped")]
        assert [c.topic for c in conns] == ["/raptor/object_0/pose"]
        msgs = [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages(conns)]
    assert len(msgs) == int(np.sum(keep))
    ts = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in msgs])
    np.testing.assert_allclose(ts, poses.timestamp[keep], atol=1e-6)
    pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]
                    for _, m in msgs])
    np.testing.assert_allclose(pos, poses.position[keep], atol=1e-6)
    quat = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                      m.pose.pose.orientation.z, m.pose.pose.orientation.w] for _, m in msgs])
    np.testing.assert_allclose(np.abs(np.sum(quat * poses.quat_xyzw[keep], axis=1)), 1.0,
                               atol=1e-6)
    cov = np.array([np.asarray(m.pose.covariance).reshape(6, 6) for _, m in msgs])
    assert poses.position_std is not None
    np.testing.assert_allclose(np.sqrt(cov[:, [0, 1, 2], [0, 1, 2]]),
                               poses.position_std[keep], rtol=1e-5, atol=1e-9)


def test_cli_detector_auto_probes_the_default_model(drone_seq: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """`--detector auto` uses the default model only when it finds the rendered objects, and
    otherwise announces the oracle fallback loudly."""
    from raptor.cli import main
    from raptor.frontend.detect import default_model_path, make_detector
    from raptor.pipeline.oracle import probe_detector

    if not default_model_path().is_file():
        pytest.skip("no default model installed")
    probe = probe_detector(make_detector("default"), drone_seq)
    assert probe.frames == 20 and 0 <= probe.found <= 20
    # the oracle finds every fully visible object
    assert probe_detector(oracle_detector(drone_seq), drone_seq).recall == 1.0  # type: ignore[arg-type]
    rc = main(["track", str(drone_seq), "--out", str(tmp_path / "o"), "--detector", "auto",
               "--no-init", "--no-eval"])
    text = capsys.readouterr().out
    assert rc == 0
    if probe.recall >= 0.5:
        assert "default model (auto" in text and "FALLING BACK" not in text
    else:
        assert "FALLING BACK TO THE ORACLE DETECTOR" in text and "ORACLE fallback" in text


def test_loop_runs_the_twin_lean_test_and_reports_the_mixture(drone_seq: Path) -> None:
    # with ego poses the quadrotor's up is known: the loop runs the back-end's twin hypothesis
    # (MirrorState) and reports the mixture's standard deviations; with the test off it never
    # starts a twin and reports the filter's own
    src = SequenceSource(drone_seq)
    seq = src.sequence

    def run(window: float) -> tuple[list[bool], int]:
        backend = BackendConfig(mirror=MirrorTest(window_s=window),
                                ego_poses=drone_seq / "camera_poses.txt")
        cfg = LoopConfig(backend=backend)
        loop = ImageLoop(seq.camera, seq.classes, cfg, oracle_detector(drone_seq))
        twins, checked = [], 0
        for frame in src:
            r = loop.step(frame)
            tr = loop.object_tracks.get(0)
            running = tr is not None and tr.ukf is not None and tr.mirror.twin is not None
            twins.append(running)
            if tr is not None and tr.ukf is not None:
                x, P = reported_state(tr.ukf, tr.mirror)
                est = r.record.estimates[0]
                np.testing.assert_allclose(np.sqrt(np.diag(P))[6:9], est.rotation_std)
                np.testing.assert_allclose(x[0:3], est.position)
                if running:
                    checked += int(not np.allclose(P, tr.ukf.covariance))
                else:
                    np.testing.assert_array_equal(P, tr.ukf.covariance)
        return twins, checked

    twins_on, checked = run(0.5)
    twins_off, _ = run(0.0)
    assert any(twins_on) and checked > 0
    assert not any(twins_off)
