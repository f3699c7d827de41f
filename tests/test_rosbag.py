"""ROS bags: image bag round trips (ROS 1 / ROS 2, Image / CompressedImage), CameraInfo,
topic errors, corrupt messages, pose bags read back with rosbags."""

from __future__ import annotations

import logging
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
from raptor.pipeline.rosbag import (
    BagSource,
    camera_from_camera_info,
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


@pytest.mark.parametrize(("version", "name"), [(1, "p.bag"), (2, "p2")])
def test_pose_bag_round_trip(tmp_path: Path, version: int, name: str) -> None:
    poses = _pose_table()
    topics = write_pose_bag(tmp_path / name, poses, frame_id="cam0",
                            version=version)  # type: ignore[arg-type]
    assert topics == {3: "/raptor/object_3/pose", 7: "/raptor/object_7/pose"}
    assert pose_topic(3) == topics[3]
    got: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([tmp_path / name],
                   default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn in reader.connections:
            assert conn.msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped"
        for conn, t_ns, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    assert len(got[topics[3]]) == 3 and len(got[topics[7]]) == 2  # the lost row is left out
    for oid, topic in topics.items():
        sel = poses.take((poses.object_id == oid) & poses.has_pose)
        for i, (t_ns, msg) in enumerate(got[topic]):
            m = msg  # type: ignore[assignment]
            assert t_ns == round(sel.timestamp[i] * 1e9)
            stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec  # type: ignore[attr-defined]
            assert stamp == pytest.approx(sel.timestamp[i], abs=1e-9)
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
