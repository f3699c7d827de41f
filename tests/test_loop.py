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
from raptor.pipeline.loop import (
    BoxCsvSink,
    ImageLoop,
    LoopConfig,
    LoopFrameResult,
    PoseCsvSink,
    _reexpress,
)
from raptor.pipeline.oracle import OracleDetector, oracle_detector
from raptor.pipeline.sources import FolderSource, Frame, SequenceSource, VideoSource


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


def test_reexpress_moves_state_into_the_new_camera_frame() -> None:
    from raptor.camera import Camera
    from raptor.objects import builtin_classes

    cam = Camera(np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]]), np.zeros(5), 320, 240)
    obj = builtin_classes()["mug"]
    rng = np.random.default_rng(1)
    q = quat_from_rotvec(rng.normal(size=3) * 0.3)
    A = rng.normal(size=(12, 12))
    P = A @ A.T * 1e-3 + np.eye(12) * 1e-4
    ukf = PoseUKF(obj, cam, np.array([0.1, -0.05, 1.0]), q, P, v=np.array([0.1, 0, 0]),
                  w=np.array([0, 0.2, 0]))
    R = matrix_from_quat(quat_from_rotvec(np.array([0.05, -0.1, 0.02])))
    t = np.array([0.02, 0.01, -0.1])
    new = _reexpress(ukf, R, t)
    np.testing.assert_allclose(new.position, R @ ukf.position + t, atol=1e-12)
    np.testing.assert_allclose(new.velocity, R @ ukf.velocity, atol=1e-12)
    np.testing.assert_allclose(new.angular_velocity, R @ ukf.angular_velocity, atol=1e-12)
    np.testing.assert_allclose(matrix_from_quat(new.quaternion),
                               R @ matrix_from_quat(ukf.quaternion), atol=1e-9)
    np.testing.assert_allclose(new.covariance[0:3, 0:3], R @ P[0:3, 0:3] @ R.T, atol=1e-12)
    # the total uncertainty is unchanged by a rotation
    np.testing.assert_allclose(np.trace(new.covariance), np.trace(P), rtol=1e-9)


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
