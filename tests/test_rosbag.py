"""ROS bags: image bag round trips (ROS 1 / ROS 2, Image / CompressedImage), CameraInfo,
topic errors, corrupt messages, pose bags read back with rosbags (exact integer-ns stamps, the
input's frame_id, the class topic, the format by path or flag), and ``raptor track --bag-out``
on a bag input end to end."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_typestore

from raptor.camera import Camera, save_camera
from raptor.errors import InputError
from raptor.io import PoseTable
from raptor.pipeline.frames import FrameStamp, frame_stamp
from raptor.pipeline.rosbag import (
    BagSource,
    bag_format_for,
    camera_from_camera_info,
    class_topic,
    image_from_msg,
    list_topics,
    pose_topic,
    write_image_bag,
    write_pose_bag,
)
from raptor.pipeline.sources import Frame, open_source

W, H = 40, 30
CAMERA = Camera.from_intrinsics(45.0, 46.0, 19.5, 14.5, W, H,
                                dist=[0.1, -0.02, 0.001, -0.002, 0.003])


def _frames(n: int = 4, seed: int = 1) -> list[Frame]:
    rng = np.random.default_rng(seed)
    return [Frame(i, 100.0 + 0.05 * i, rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
            for i in range(n)]


@pytest.mark.parametrize(
    ("version", "compressed", "storage", "name"),
    [(1, False, "sqlite3", "a.bag"), (1, True, "sqlite3", "b.bag"), (2, False, "sqlite3", "c"),
     (2, True, "sqlite3", "d"), (2, False, "mcap", "e")],
)
def test_image_bag_round_trip(
    tmp_path: Path, version: int, compressed: bool, storage: str, name: str
) -> None:
    frames = _frames()
    path = write_image_bag(tmp_path / name, frames, CAMERA, compressed=compressed,
                           version=version, storage=storage)  # type: ignore[arg-type]
    src = BagSource(path, camera_info_topic="/camera/camera_info")
    assert src.camera == CAMERA  # K, D, width, height from CameraInfo
    assert src.length == len(frames)
    got = list(src)
    assert [f.index for f in got] == [0, 1, 2, 3]
    np.testing.assert_allclose([f.timestamp for f in got], [f.timestamp for f in frames],
                               atol=1e-9)
    for a, b in zip(got, frames, strict=True):
        assert a.image.shape == (H, W, 3) and a.image.dtype == np.uint8
        assert np.array_equal(a.image, b.image)  # raw and PNG are lossless
    # open_source recognises the bag (file, ROS 2 directory and its storage file)
    assert isinstance(open_source(path), BagSource)
    if version == 2:
        storage_file = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
        again = list(open_source(storage_file))
        assert all(np.array_equal(a.image, b.image) for a, b in zip(again, frames, strict=True))


@pytest.mark.parametrize("encoding", ["rgb8", "mono8", "bgra8", "rgba8"])
def test_raw_encodings(tmp_path: Path, encoding: str) -> None:
    frames = _frames(2)
    path = write_image_bag(tmp_path / "x.bag", frames, CAMERA,
                           encoding=encoding)  # type: ignore[arg-type]
    got = list(BagSource(path))
    for a, b in zip(got, frames, strict=True):
        want = b.image
        if encoding == "mono8":
            want = cv2.cvtColor(cv2.cvtColor(b.image, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
        assert np.array_equal(a.image, want)


def test_jpeg_bag_is_close(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    smooth = [Frame(i, float(i), cv2.GaussianBlur(
        rng.integers(0, 256, (H, W, 3), dtype=np.uint8), (9, 9), 3)) for i in range(2)]
    path = write_image_bag(tmp_path / "j", smooth, CAMERA, compressed=True,
                           image_format="jpeg", version=2)
    got = list(BagSource(path))
    for a, b in zip(got, smooth, strict=True):
        assert np.mean(np.abs(a.image.astype(int) - b.image.astype(int))) < 6.0


def test_topic_errors_list_available_topics(tmp_path: Path) -> None:
    path = write_image_bag(tmp_path / "a.bag", _frames(1), CAMERA)
    with pytest.raises(InputError) as e:
        BagSource(path, image_topic="/nope")
    msg = str(e.value)
    assert "/nope" in msg and "/camera/image_raw" in msg and "/camera/camera_info" in msg
    assert e.value.path == path
    with pytest.raises(InputError, match="carries sensor_msgs/msg/CameraInfo"):
        BagSource(path, image_topic="/camera/camera_info")
    with pytest.raises(InputError, match="no topic '/info'"):
        BagSource(path, camera_info_topic="/info")
    topics = {t.name: t for t in list_topics(path)}
    assert topics["/camera/image_raw"].count == 1
    assert topics["/camera/camera_info"].msgtype == "sensor_msgs/msg/CameraInfo"


def test_camera_yaml_instead_of_camera_info(tmp_path: Path) -> None:
    path = write_image_bag(tmp_path / "a.bag", _frames(2), CAMERA, camera_info_topic=None)
    with pytest.raises(InputError, match="camera info"):
        BagSource(path)
    save_camera(CAMERA, tmp_path / "camera.yaml")
    src = BagSource(path, "/camera/image_raw", camera_yaml=tmp_path / "camera.yaml")
    assert src.camera == CAMERA and len(list(src)) == 2
    wrong = Camera.from_intrinsics(45.0, 46.0, 19.5, 14.5, 2 * W, H)
    save_camera(wrong, tmp_path / "wrong.yaml")
    with pytest.raises(InputError, match=f"{2 * W}x{H}.*{W}x{H}") as e:
        list(BagSource(path, camera_yaml=tmp_path / "wrong.yaml"))
    assert e.value.path == tmp_path / "wrong.yaml"


def test_corrupt_compressed_message_is_skipped(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    store = get_typestore(Stores.ROS1_NOETIC)
    Img = store.types["sensor_msgs/msg/CompressedImage"]
    Hdr = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    frames = _frames(3)
    path = tmp_path / "c.bag"
    with Writer1(path) as w:
        conn = w.add_connection("/img", "sensor_msgs/msg/CompressedImage", typestore=store)
        for f in frames:
            data = cv2.imencode(".png", f.image)[1].reshape(-1)
            if f.index == 1:
                data = data[: data.size // 2]
            msg = Img(header=Hdr(seq=f.index, stamp=Time(sec=int(f.timestamp), nanosec=0),
                                 frame_id="cam"), format="png", data=data)
            w.write(conn, int(f.timestamp * 1e9), store.serialize_ros1(msg, Img.__msgtype__))
    save_camera(CAMERA, tmp_path / "camera.yaml")
    src = BagSource(path, "/img", camera_yaml=tmp_path / "camera.yaml")
    with caplog.at_level(logging.WARNING):
        got = list(src)
    assert [f.index for f in got] == [0, 2]
    assert np.array_equal(got[1].image, frames[2].image)
    assert [s.index for s in src.skipped] == [1]
    assert any("skipping frame 1" in r.getMessage() for r in caplog.records)


def test_image_from_msg_step_padding_and_mono16() -> None:
    img = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    padded = np.zeros((2, 12), np.uint8)
    padded[:, :9] = img.reshape(2, 9)
    msg = SimpleNamespace(encoding="bgr8", height=2, width=3, step=12, is_bigendian=0,
                          data=padded.reshape(-1))
    out, reason = image_from_msg(msg, "sensor_msgs/msg/Image")
    assert reason == "" and out is not None and np.array_equal(out, img)
    v = np.array([[0x1234, 0xFF00]], dtype=">u2")
    msg16 = SimpleNamespace(encoding="mono16", height=1, width=2, step=4, is_bigendian=1,
                            data=np.frombuffer(v.tobytes(), np.uint8))
    out, _ = image_from_msg(msg16, "sensor_msgs/msg/Image")
    assert out is not None and out[0, :, 0].tolist() == [0x12, 0xFF]
    short = SimpleNamespace(encoding="rgb8", height=2, width=3, step=9, is_bigendian=0,
                            data=np.zeros(10, np.uint8))
    out, reason = image_from_msg(short, "sensor_msgs/msg/Image")
    assert out is None and "too few" in reason
    with pytest.raises(ValueError, match="bayer"):
        image_from_msg(SimpleNamespace(encoding="bayer_rggb8", height=1, width=1, step=1,
                                       is_bigendian=0, data=np.zeros(1, np.uint8)),
                       "sensor_msgs/msg/Image")


def test_camera_from_camera_info_checks() -> None:
    base = {"width": W, "height": H, "distortion_model": "plumb_bob",
            "K": CAMERA.K.reshape(-1), "D": CAMERA.dist}
    assert camera_from_camera_info(SimpleNamespace(**base)) == CAMERA
    assert camera_from_camera_info(SimpleNamespace(**{**base, "D": np.zeros(0)})).dist.sum() == 0
    with pytest.raises(InputError, match="uncalibrated"):
        camera_from_camera_info(SimpleNamespace(**{**base, "K": np.zeros(9)}))
    with pytest.raises(InputError, match="not supported"):
        camera_from_camera_info(SimpleNamespace(**{**base, "distortion_model": "equidistant",
                                                   "D": np.ones(4)}))


def _pose_table() -> PoseTable:
    rows = []
    for f in range(3):
        t = 10.0 + 0.1 * f
        for oid, cls in ((3, "quadrotor"), (7, "mug")):
            q = np.array([0.0, 0.0, np.sin(0.1 * f), np.cos(0.1 * f)])
            status = "lost" if (oid == 7 and f == 1) else "tracking"
            pos = [np.nan] * 3 if status == "lost" else [0.1 * oid, -0.2, 2.0 + f]
            quat = [np.nan] * 4 if status == "lost" else q.tolist()
            std = [np.nan] * 6 if status == "lost" else [0.01 * (k + 1) * (f + 1)
                                                        for k in range(6)]
            rows.append([f, t, oid, cls, *pos, *quat, status, *std])
    return PoseTable.from_rows(rows)


def _read_bag(path: Path) -> dict[str, list[tuple[int, object]]]:
    """``{topic: [(record time ns, message), ...]}`` of a bag, read with rosbags."""
    got: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, t_ns, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    return got


def _msgtypes(path: Path) -> dict[str, str]:
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def _ns(msg: object) -> int:
    stamp = msg.header.stamp  # type: ignore[attr-defined]
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _storage(path: Path) -> str:
    """What is on disk: ``ros1`` (a #ROSBAG file), ``mcap`` (an MCAP file), or a ROS 2 folder
    (``ros2-sqlite3`` / ``ros2-mcap``)."""
    if path.is_dir():
        assert (path / "metadata.yaml").is_file()
        kinds = {q.suffix for q in path.iterdir()} & {".db3", ".mcap"}
        assert len(kinds) == 1, kinds
        return "ros2-sqlite3" if kinds == {".db3"} else "ros2-mcap"
    head = path.read_bytes()[:16]
    if head.startswith(b"#ROSBAG V2.0"):
        return "ros1"
    assert head.startswith(b"\x89MCAP0\r\n"), head
    return "mcap"


@pytest.mark.parametrize(("fmt", "name", "storage"),
                         [("ros1", "p.bag", "ros1"), (None, "p2", "ros2-sqlite3"),
                          (None, "p3.mcap", "mcap")])
def test_pose_bag_round_trip(tmp_path: Path, fmt: str | None, name: str, storage: str) -> None:
    poses = _pose_table()
    topics = write_pose_bag(tmp_path / name, poses, frame_id="cam0",
                            bag_format=fmt)  # type: ignore[arg-type]
    assert topics == {3: "/raptor/object_3/pose", 7: "/raptor/object_7/pose"}
    assert pose_topic(3) == topics[3]
    assert _storage(tmp_path / name) == storage
    types = _msgtypes(tmp_path / name)
    for oid in topics:
        assert types[pose_topic(oid)] == "geometry_msgs/msg/PoseWithCovarianceStamped"
        assert types[class_topic(oid)] == "std_msgs/msg/String"
    got = _read_bag(tmp_path / name)
    assert len(got[topics[3]]) == 3 and len(got[topics[7]]) == 2  # the lost row is left out
    for oid, topic in topics.items():
        sel = poses.take((poses.object_id == oid) & poses.has_pose)
        labels = got[class_topic(oid)]
        assert [m.data for _, m in labels] == list(sel.class_name)  # type: ignore[attr-defined]
        for i, (t_ns, msg) in enumerate(got[topic]):
            m = msg  # type: ignore[assignment]
            assert t_ns == _ns(m) == round(sel.timestamp[i] * 1e9) == labels[i][0]
            assert m.header.frame_id == "cam0"  # type: ignore[attr-defined]
            p = m.pose.pose.position  # type: ignore[attr-defined]
            o = m.pose.pose.orientation  # type: ignore[attr-defined]
            np.testing.assert_allclose([p.x, p.y, p.z], sel.position[i])
            np.testing.assert_allclose([o.x, o.y, o.z, o.w], sel.quat_xyzw[i])
            cov = np.asarray(m.pose.covariance).reshape(6, 6)  # type: ignore[attr-defined]
            assert sel.position_std is not None and sel.rotation_std is not None
            std = np.concatenate([sel.position_std[i], sel.rotation_std[i]])
            np.testing.assert_allclose(cov, np.diag(std**2))


def test_pose_bag_refuses_to_overwrite(tmp_path: Path) -> None:
    (tmp_path / "x.bag").write_text("")
    with pytest.raises(InputError, match="already exists"):
        write_pose_bag(tmp_path / "x.bag", _pose_table())


# ---------------------------------------------------------------- exact stamps and frame_id

#: Epoch stamps (ns) that float seconds cannot hold: most differ after a float round trip.
T0_NS = 1_734_567_890_123_456_789
DT_NS = 33_366_667


def _stamped_frames(n: int, seed: int = 1) -> list[Frame]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        ns = T0_NS + i * DT_NS + (i % 3)
        out.append(Frame(i, ns * 1e-9, rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
                         stamp_ns=ns, frame_id="cam_optical_frame"))
    return out


def test_float_seconds_do_lose_these_stamps() -> None:
    """The premise of the exact-stamp tests: float seconds change these stamps."""
    ns = [f.stamp_ns for f in _stamped_frames(20)]
    assert sum(round((n * 1e-9) * 1e9) != n for n in ns if n is not None) >= 10


@pytest.mark.parametrize(("version", "storage", "name"),
                         [(1, "sqlite3", "a.bag"), (2, "sqlite3", "b"), (2, "mcap", "c.mcap")])
def test_bag_source_carries_the_header_stamp_and_frame_id(
    tmp_path: Path, version: int, storage: str, name: str
) -> None:
    frames = _stamped_frames(6)
    path = write_image_bag(tmp_path / name, frames, CAMERA, version=version,
                           storage=storage)  # type: ignore[arg-type]
    got = list(BagSource(path))
    assert [f.stamp_ns for f in got] == [f.stamp_ns for f in frames]  # exact ints
    assert all(isinstance(f.stamp_ns, int) for f in got)
    assert [f.frame_id for f in got] == ["cam_optical_frame"] * 6
    # the float timestamp is what it was (header seconds)
    np.testing.assert_allclose([f.timestamp for f in got], [f.timestamp for f in frames],
                               rtol=0, atol=1e-6)
    assert frame_stamp(got[2]) == FrameStamp(T0_NS + 2 * DT_NS + 2, "cam_optical_frame")


def test_frame_stamp_without_an_input_stamp() -> None:
    f = Frame(0, 0.033735687, np.zeros((1, 1, 3), np.uint8))
    assert f.stamp_ns is None and f.frame_id is None
    assert frame_stamp(f) == FrameStamp(33_735_687, None)


def test_pose_bag_uses_the_frames_exact_stamps(tmp_path: Path) -> None:
    poses = _pose_table()
    stamps = {f: FrameStamp(T0_NS + f * DT_NS + 1, "cam_optical_frame") for f in range(3)}
    write_pose_bag(tmp_path / "s.bag", poses, stamps=stamps)
    got = _read_bag(tmp_path / "s.bag")
    for oid in (3, 7):
        sel = poses.take((poses.object_id == oid) & poses.has_pose)
        want = [stamps[int(f)].ns for f in sel.frame]
        assert [_ns(m) for _, m in got[pose_topic(oid)]] == want
        assert [t for t, _ in got[pose_topic(oid)]] == want
        assert {m.header.frame_id for _, m in got[pose_topic(oid)]} == {  # type: ignore[attr-defined]
            "cam_optical_frame"}
    # an explicit frame_id wins over the input's
    write_pose_bag(tmp_path / "o.bag", poses, "base_camera", stamps=stamps)
    got = _read_bag(tmp_path / "o.bag")
    assert {m.header.frame_id for _, m in got[pose_topic(3)]} == {  # type: ignore[attr-defined]
        "base_camera"}


@pytest.mark.parametrize(("name", "flag", "want"), [
    ("x.bag", None, "ros1"), ("x.mcap", None, "mcap"), ("x", None, "ros2"),
    ("x.d", None, "ros2"), ("x", "ros1", "ros1"), ("x", "mcap", "mcap"),
    ("x.bag", "ros1", "ros1"), ("x.MCAP", "mcap", "mcap"),
])
def test_bag_format_for(name: str, flag: str | None, want: str) -> None:
    assert bag_format_for(Path(name), flag) == want


@pytest.mark.parametrize(("name", "flag", "match"), [
    ("x.bag", "ros2", "contradicts"), ("x.mcap", "ros1", "contradicts"),
    ("x.db3", None, "folder"), ("x", "ros3", "not one of"),
])
def test_bag_format_for_refuses(name: str, flag: str | None, match: str) -> None:
    with pytest.raises(InputError, match=match):
        bag_format_for(Path(name), flag)


@pytest.mark.parametrize(("name", "flag", "storage"),
                         [("x", "mcap", "ros2-mcap"), ("y", "ros1", "ros1")])
def test_pose_bag_format_by_flag(tmp_path: Path, name: str, flag: str, storage: str) -> None:
    path = tmp_path / name
    write_pose_bag(path, _pose_table(), bag_format=flag)  # type: ignore[arg-type]
    assert _storage(path) == storage
    if storage == "ros1":  # rosbags' AnyReader tells ROS 1 by the .bag suffix
        path = Path(shutil.copy(path, tmp_path / "copy.bag"))
    assert set(_read_bag(path)) == {pose_topic(3), pose_topic(7), class_topic(3),
                                    class_topic(7)}


# ---------------------------------------------------------------- raptor track --bag-out


@pytest.fixture(scope="module")
def stamped_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A rendered drone clip as a ROS 1 image bag with epoch stamps that float seconds cannot
    hold and frame_id ``cam_optical_frame``; the bag lies in the rendered sequence's folder, so
    ``--detector oracle`` finds its gt_boxes.csv."""
    pytest.importorskip("pyrender")
    from raptor.pipeline.sources import SequenceSource
    from raptor.sim import SimConfig
    from raptor.sim.render import write_rendered_sequence

    root = tmp_path_factory.mktemp("bagcli") / "drone"
    try:
        write_rendered_sequence(SimConfig(scenario="drone", seed=1, frames=12, width=160,
                                          height=120), root)
    except Exception as exc:  # no headless GL here
        if "render" in type(exc).__name__.lower() or "GL" in str(exc):
            pytest.skip(f"cannot render: {exc}")
        raise
    # written with rosbags directly (not raptor's writer): bgr8 images, CameraInfo
    src = SequenceSource(root)
    store = get_typestore(Stores.ROS1_NOETIC)
    T = store.types
    cam = src.camera
    path = root / "clip.bag"
    with Writer1(path) as w:
        img_conn = w.add_connection("/camera/image_raw", "sensor_msgs/msg/Image", typestore=store)
        info_conn = w.add_connection("/camera/camera_info", "sensor_msgs/msg/CameraInfo",
                                     typestore=store)
        for f in src:
            ns = T0_NS + f.index * DT_NS + f.index % 3
            hdr = T["std_msgs/msg/Header"](
                seq=f.index, frame_id="cam_optical_frame",
                stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9))
            img = T["sensor_msgs/msg/Image"](header=hdr, height=cam.height, width=cam.width,
                                             encoding="bgr8", is_bigendian=0, step=3 * cam.width,
                                             data=np.ascontiguousarray(f.image).reshape(-1))
            info = T["sensor_msgs/msg/CameraInfo"](
                header=hdr, height=cam.height, width=cam.width, distortion_model="plumb_bob",
                D=cam.dist.astype(float), K=cam.K.reshape(-1).astype(float),
                R=np.eye(3).reshape(-1), P=np.hstack([cam.K, np.zeros((3, 1))]).reshape(-1),
                binning_x=0, binning_y=0,
                roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0,
                                                          width=0, do_rectify=False))
            w.write(img_conn, ns, store.serialize_ros1(img, "sensor_msgs/msg/Image"))
            w.write(info_conn, ns, store.serialize_ros1(info, "sensor_msgs/msg/CameraInfo"))
    return path


def _image_stamps(bag: Path) -> list[int]:
    return [_ns(m) for _, m in _read_bag(bag)["/camera/image_raw"]]


@pytest.mark.parametrize(("name", "flag", "storage"), [
    ("poses.bag", None, "ros1"), ("poses.mcap", None, "mcap"), ("poses", None, "ros2-sqlite3"),
    ("poses", "mcap", "ros2-mcap"),
])
def test_cli_bag_out_copies_the_input_stamps_exactly(
    stamped_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str,
    flag: str | None, storage: str,
) -> None:
    from raptor.cli import main
    from raptor.io import read_poses

    out, bag = tmp_path / "out", tmp_path / name
    argv = ["track", str(stamped_bag), "--out", str(out), "--detector", "oracle", "--no-eval",
            "--bag-out", str(bag)] + (["--bag-format", flag] if flag else [])
    rc = main(argv)
    assert rc == 0, capsys.readouterr()
    assert _storage(bag) == storage
    inputs = _image_stamps(stamped_bag)
    poses = read_poses(out / "poses.csv")
    keep = poses.has_pose
    assert np.sum(keep) >= 8
    got = _read_bag(bag)
    msgs = got[pose_topic(0)]
    assert len(msgs) == int(np.sum(keep))
    # every pose message carries its image message's header stamp, to the nanosecond
    assert [_ns(m) for _, m in msgs] == [inputs[int(f)] for f in poses.frame[keep]]
    assert [t for t, _ in msgs] == [_ns(m) for _, m in msgs]
    assert {m.header.frame_id for _, m in msgs} == {"cam_optical_frame"}  # type: ignore[attr-defined]
    labels = got[class_topic(0)]
    assert {m.data for _, m in labels} == {"quadrotor"}  # type: ignore[attr-defined]
    assert [t for t, _ in labels] == [t for t, _ in msgs]


def test_cli_frame_id_flag_and_overwrite(stamped_bag: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    from raptor.cli import main

    bag = tmp_path / "poses"
    base = ["track", str(stamped_bag), "--detector", "oracle", "--no-eval", "--bag-out",
            str(bag)]
    assert main([*base, "--out", str(tmp_path / "o1")]) == 0
    # a ROS 2 bag folder is replaced only with --overwrite
    assert main([*base, "--out", str(tmp_path / "o2"), "--frame-id", "base_cam"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main([*base, "--out", str(tmp_path / "o2"), "--frame-id", "base_cam",
                 "--overwrite"]) == 0
    msgs = _read_bag(bag)[pose_topic(0)]
    assert msgs and {m.header.frame_id for _, m in msgs} == {  # type: ignore[attr-defined]
        "base_cam"}
    assert not any(p.name.startswith("poses.partial") for p in tmp_path.iterdir())


def test_cli_bag_out_refusals(tiny_sequence, tmp_path: Path,  # type: ignore[no-untyped-def]
                              capsys: pytest.CaptureFixture[str]) -> None:
    from raptor.cli import main

    seq = tiny_sequence()
    out = ["track", str(seq), "--out", str(tmp_path / "o"), "--no-eval"]
    assert main([*out, "--bag-out", str(tmp_path / "x.bag"), "--bag-format", "ros2"]) == 2
    assert "contradicts" in capsys.readouterr().err
    assert main([*out, "--frame-id", "cam"]) == 2
    assert "--bag-out" in capsys.readouterr().err
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "keep.txt").write_text("mine")
    assert main([*out, "--bag-out", str(tmp_path / "folder"), "--overwrite"]) == 2
    assert "not a ROS 2 bag" in capsys.readouterr().err
    assert (tmp_path / "folder" / "keep.txt").read_text() == "mine"
    assert not (tmp_path / "o").exists()


def test_cli_boxes_mode_bag_out(tiny_sequence, tmp_path: Path,  # type: ignore[no-untyped-def]
                                capsys: pytest.CaptureFixture[str]) -> None:
    """Boxes mode has no image messages: the stamps are frames.csv's timestamps converted once
    to ns, the frame_id --frame-id's (else camera), the class the object's."""
    from raptor.cli import main
    from raptor.io import read_poses

    seq = tiny_sequence()
    bag = tmp_path / "p.mcap"
    rc = main(["track", str(seq), "--out", str(tmp_path / "o"), "--no-eval", "--bag-out",
               str(bag), "--frame-id", "cam0"])
    assert rc == 0, capsys.readouterr()
    poses = read_poses(tmp_path / "o" / "poses.csv")
    sel = poses.take(poses.has_pose)
    got = _read_bag(bag)
    msgs = got[pose_topic(0)]
    assert [_ns(m) for _, m in msgs] == [round(t * 1e9) for t in sel.timestamp]
    assert {m.header.frame_id for _, m in msgs} == {"cam0"}  # type: ignore[attr-defined]
    assert {m.data for _, m in got[class_topic(0)]} == {"block"}  # type: ignore[attr-defined]
