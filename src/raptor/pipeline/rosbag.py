"""ROS bags in and out, with ``rosbags`` (``ros`` extra; no ROS installation needed).

* :class:`BagSource` - frames from a ROS 1 ``.bag`` or a ROS 2 bag (directory, ``.db3`` or
  ``.mcap``): ``sensor_msgs/Image`` (rgb8, bgr8, mono8, bgra8, rgba8, mono16, 8UC1, 8UC3) or
  ``sensor_msgs/CompressedImage`` (JPEG / PNG), with the intrinsics from a
  ``sensor_msgs/CameraInfo`` topic (plumb_bob) or a camera.yaml.
* :func:`write_pose_bag` - tracking output as ``geometry_msgs/PoseWithCovarianceStamped``, one
  topic per object (``/raptor/object_<id>/pose``), and the object's class as ``std_msgs/String``
  (``/raptor/object_<id>/class``); ROS 1, ROS 2 sqlite3 or MCAP (:func:`bag_format_for`).
* :func:`write_image_bag` - a bag of images and CameraInfo (tests, examples).

Timestamps: a frame's ``timestamp`` is its header stamp (float seconds), or the bag's receive
time when the stamp is zero; its ``stamp_ns`` and ``frame_id`` are the header's, exact (integer
nanoseconds), so the pose messages of a frame carry the very stamp of its image message.
Bags written here use the header stamp as the record time too.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast

import cv2
import numpy as np

from raptor.camera import Camera, camera_file, load_camera
from raptor.errors import InputError, require
from raptor.io import PoseTable
from raptor.pipeline.frames import (
    Frame,
    FrameStamp,
    SourceBase,
    decode_image,
    frame_stamp,
    seconds_to_ns,
)

__all__ = [
    "BAG_FORMATS",
    "CAMERA_INFO_TYPE",
    "COMPRESSED_IMAGE_TYPE",
    "DEFAULT_FRAME_ID",
    "IMAGE_TYPE",
    "POSE_TYPE",
    "STRING_TYPE",
    "BagFormat",
    "BagSource",
    "BagTopic",
    "bag_format_for",
    "camera_from_camera_info",
    "class_topic",
    "image_from_msg",
    "list_topics",
    "pose_stamps",
    "pose_topic",
    "write_image_bag",
    "write_pose_bag",
]

log = logging.getLogger(__name__)

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
POSE_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
STRING_TYPE = "std_msgs/msg/String"
#: Output bag formats: ROS 1 ``.bag``; ROS 2 folder (sqlite3); MCAP (ROS 2 MCAP storage).
BagFormat = Literal["ros1", "ros2", "mcap"]
BAG_FORMATS: tuple[str, ...] = ("ros1", "ros2", "mcap")
#: frame_id of output messages when neither the input nor the caller names one.
DEFAULT_FRAME_ID = "camera"
_IMAGE_TYPES = (IMAGE_TYPE, COMPRESSED_IMAGE_TYPE)
_PLUMB_BOB = ("plumb_bob", "radtan", "")


def _rosbags() -> Any:
    require("rosbags", "ros", "reading and writing ROS bags")
    import rosbags.highlevel
    import rosbags.rosbag1
    import rosbags.rosbag2
    import rosbags.typesys

    return rosbags


def _typestore(version: int) -> Any:
    rb = _rosbags()
    stores = rb.typesys.Stores
    return rb.typesys.get_typestore(stores.ROS1_NOETIC if version == 1 else stores.ROS2_HUMBLE)


def _field(msg: Any, *names: str) -> Any:
    """The first of ``names`` that ``msg`` has (ROS 1 ``K`` vs ROS 2 ``k``)."""
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    raise AttributeError(f"message has none of the fields {names}")


def _stamp_seconds(msg: Any) -> float:
    stamp = msg.header.stamp
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _header_ns(msg: Any) -> int:
    """A message's header stamp as exact integer nanoseconds."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _stamp(store: Any, ns: int) -> Any:
    """A ``builtin_interfaces/Time`` of integer nanoseconds (>= 0)."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"ROS time stamps must be >= 0, got {ns} ns")
    Time = store.types["builtin_interfaces/msg/Time"]
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# ----------------------------------------------------------------------------------- decoding


def image_from_msg(msg: Any, msgtype: str) -> tuple[np.ndarray | None, str]:
    """Decode a ``sensor_msgs/Image`` or ``CompressedImage`` to (H, W, 3) BGR uint8.

    Returns ``(image, "")`` or ``(None, reason)`` for data that does not decode (corrupt,
    truncated). An encoding this reader does not support raises :class:`ValueError`.
    """
    if msgtype == COMPRESSED_IMAGE_TYPE:
        fmt = str(msg.format).lower()
        if "compresseddepth" in fmt:
            raise ValueError(f"CompressedImage format {msg.format!r} (depth) is not supported")
        return decode_image(np.asarray(msg.data, dtype=np.uint8))
    enc = str(msg.encoding).lower()
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    channels = {
        "rgb8": 1 * 3, "bgr8": 3, "8uc3": 3, "mono8": 1, "8uc1": 1, "bgra8": 4, "rgba8": 4,
        "8uc4": 4, "mono16": 2, "16uc1": 2,
    }
    if enc not in channels:
        raise ValueError(
            f"image encoding {msg.encoding!r} is not supported (rgb8, bgr8, mono8, bgra8, rgba8, "
            "mono16)"
        )
    row = w * channels[enc]
    if h <= 0 or w <= 0 or step < row or data.size < step * (h - 1) + row:
        return None, (
            f"image data has {data.size} bytes, too few for {w}x{h} {enc} with step {step}"
        )
    if data.size < step * h:
        data = np.concatenate([data, np.zeros(step * h - data.size, np.uint8)])
    rows = data[: step * h].reshape(h, step)[:, :row]
    if enc in ("mono16", "16uc1"):
        big = bool(msg.is_bigendian)
        px = rows.reshape(h, w, 2).copy().view(">u2" if big else "<u2")[:, :, 0]
        grey = (px >> 8).astype(np.uint8)
        return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), ""
    if enc in ("mono8", "8uc1"):
        return cv2.cvtColor(np.ascontiguousarray(rows), cv2.COLOR_GRAY2BGR), ""
    img = rows.reshape(h, w, channels[enc])
    if enc == "rgb8":
        return cv2.cvtColor(img, cv2.COLOR_RGB2BGR), ""
    if enc == "rgba8":
        return cv2.cvtColor(img, cv2.COLOR_RGBA2BGR), ""
    if enc in ("bgra8", "8uc4"):
        return cv2.cvtColor(img, cv2.COLOR_BGRA2BGR), ""
    return np.ascontiguousarray(img), ""


def camera_from_camera_info(msg: Any, where: str = "CameraInfo") -> Camera:
    """A :class:`Camera` from a ``sensor_msgs/CameraInfo`` (ROS 1 ``K``/``D`` or ROS 2
    ``k``/``d``; plumb_bob or no distortion). Raises :class:`InputError` naming ``where``."""
    K = np.asarray(_field(msg, "k", "K"), dtype=np.float64).reshape(-1)
    D = np.asarray(_field(msg, "d", "D"), dtype=np.float64).reshape(-1)
    model = str(msg.distortion_model).strip().lower()
    if K.size != 9 or not np.any(K):
        raise InputError(f"{where}: the camera matrix K is missing or zero (uncalibrated camera)")
    if model not in _PLUMB_BOB and np.any(D):
        raise InputError(f"{where}: distortion model {model!r} is not supported (plumb_bob only)")
    if D.size not in (0, 4, 5):
        if D.size > 5 and not np.any(D[5:]):
            D = D[:5]
        else:
            raise InputError(
                f"{where}: {D.size} distortion coefficients; plumb_bob has 5 [k1, k2, p1, p2, k3]"
            )
    dist = np.zeros(5)
    dist[: D.size] = D
    try:
        return Camera(K=K.reshape(3, 3), dist=dist, width=int(msg.width), height=int(msg.height))
    except ValueError as exc:
        raise InputError(f"{where}: {exc}") from exc


# ----------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class BagTopic:
    """A topic of a bag: name, message type (``sensor_msgs/msg/Image``), message count."""

    name: str
    msgtype: str
    count: int


def _open_reader(path: Path) -> Any:
    rb = _rosbags()
    if not path.exists():
        raise InputError("bag not found", path)
    is1 = path.suffix == ".bag"
    try:
        return rb.highlevel.AnyReader(
            [path], default_typestore=None if is1 else _typestore(2)
        )
    except Exception as exc:
        raise InputError(f"cannot open the bag: {exc}", path) from exc


def list_topics(path: str | Path) -> list[BagTopic]:
    """The topics of a bag, sorted by name."""
    reader = _open_reader(Path(path))
    try:
        with reader:
            return _topics(reader)
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"cannot read the bag: {exc}", path) from exc


def _topics(reader: Any) -> list[BagTopic]:
    out: dict[tuple[str, str], int] = {}
    for c in reader.connections:
        key = (c.topic, c.msgtype)
        out[key] = out.get(key, 0) + int(c.msgcount)
    return [BagTopic(t, m, n) for (t, m), n in sorted(out.items())]


def _topic_list(topics: list[BagTopic], types: tuple[str, ...] | None = None) -> str:
    sel = [t for t in topics if types is None or t.msgtype in types]
    if not sel:
        return "none"
    return ", ".join(f"{t.name} ({t.msgtype}, {t.count} messages)" for t in sel)


def _pick_topic(
    topics: list[BagTopic], wanted: str | None, types: tuple[str, ...], what: str, path: Path,
    flag: str,
) -> BagTopic:
    if wanted is None:
        cands = [t for t in topics if t.msgtype in types]
        if len(cands) == 1:
            log.info("using %s topic %s of %s", what, cands[0].name, path)
            return cands[0]
        raise InputError(
            f"choose the {what} topic with {flag}; the bag has "
            f"{len(cands)} candidates: {_topic_list(topics, types)}. All topics: "
            f"{_topic_list(topics)}",
            path,
        )
    named = [t for t in topics if t.name == wanted]
    if not named:
        raise InputError(
            f"the bag has no topic {wanted!r}; {what} topics: {_topic_list(topics, types)}. "
            f"All topics: {_topic_list(topics)}",
            path,
        )
    ok = [t for t in named if t.msgtype in types]
    if not ok:
        raise InputError(
            f"topic {wanted!r} carries {named[0].msgtype}, not {' or '.join(types)}", path
        )
    return ok[0]


class BagSource(SourceBase):
    """Frames of an image topic of a ROS 1 or ROS 2 bag.

    Args:
        path: a ``.bag`` file (ROS 1), a ROS 2 bag directory, or a ``.db3`` / ``.mcap`` file.
        image_topic: the ``sensor_msgs/Image`` or ``CompressedImage`` topic; None picks the only
            image topic (an error lists the candidates when there are several).
        camera_info_topic: a ``sensor_msgs/CameraInfo`` topic for the intrinsics (its first
            message). Without it ``camera_yaml`` is used; without either, the bag's only
            CameraInfo topic.
        camera_yaml: calibration file used when no CameraInfo topic is given.

    Messages that do not decode are skipped with a warning (``skipped``). Frame indices are
    0, 1, 2, ... in message order. Each frame's ``stamp_ns`` and ``frame_id`` are its message's
    header stamp (exact integer ns; the receive time when the stamp is zero) and frame id; a
    ``timestamp`` that does not increase is moved 1 ns past the previous one, ``stamp_ns`` is
    left as the message has it.
    """

    def __init__(
        self,
        path: str | Path,
        image_topic: str | None = None,
        camera_info_topic: str | None = None,
        camera_yaml: str | Path | None = None,
    ) -> None:
        self.path = Path(path)
        reader = _open_reader(self.path)
        try:
            with reader:
                topics = _topics(reader)
                img = _pick_topic(
                    topics, image_topic, _IMAGE_TYPES, "image", self.path, "--image-topic"
                )
                camera: Camera
                origin: str | Path
                if camera_info_topic is None and camera_yaml is not None:
                    origin = Path(camera_yaml)
                    if not camera_file(origin).is_file():
                        raise InputError("camera file not found", origin)
                    camera = load_camera(origin)
                else:
                    info = _pick_topic(
                        topics, camera_info_topic, (CAMERA_INFO_TYPE,), "camera info",
                        self.path, "--camera-info-topic (or give --camera camera.yaml)",
                    )
                    where = f"{self.path} topic {info.name}"
                    camera = self._read_camera_info(reader, info.name, where)
                    origin = where
        except InputError:
            raise
        except Exception as exc:
            problem = f"cannot read the bag: {type(exc).__name__}: {exc}"
            raise InputError(problem, self.path) from exc
        super().__init__(camera, origin, f"bag {self.path} topic {img.name}")
        self.image_topic = img.name
        self.msgtype = img.msgtype
        self._length = img.count
        self.topics = topics

    @staticmethod
    def _read_camera_info(reader: Any, topic: str, where: str) -> Camera:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            return camera_from_camera_info(msg, where)
        raise InputError(f"{where}: the topic has no messages")

    @property
    def length(self) -> int:
        return self._length

    def __iter__(self) -> Iterator[Frame]:
        reader = _open_reader(self.path)
        with reader:
            conns = [c for c in reader.connections if c.topic == self.image_topic]
            last_t = -np.inf
            for index, (conn, t_ns, raw) in enumerate(reader.messages(connections=conns)):
                where = f"message {index} of {self.image_topic} in {self.path}"
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except Exception as exc:
                    self._skip(index, where, f"cannot deserialize: {exc}")
                    continue
                try:
                    image, reason = image_from_msg(msg, conn.msgtype)
                except ValueError as exc:
                    raise InputError(f"{self.image_topic}: {exc}", self.path) from exc
                if image is None:
                    self._skip(index, where, reason)
                    continue
                self._check(image, where)
                t, stamp_ns = _stamp_seconds(msg), _header_ns(msg)
                if stamp_ns == 0:
                    t, stamp_ns = t_ns * 1e-9, int(t_ns)
                if t <= last_t:
                    log.warning(
                        "%s: time stamp %.9f does not increase; using the previous + 1 ns", where, t
                    )
                    t = last_t + 1e-9
                last_t = t
                frame_id = str(msg.header.frame_id) or None
                yield Frame(index, t, image, stamp_ns=stamp_ns, frame_id=frame_id)


# ----------------------------------------------------------------------------------- writing


def bag_format_for(path: str | Path, bag_format: str | None = None) -> BagFormat:
    """The format of an output bag at ``path``: ``bag_format`` (``ros1`` | ``ros2`` | ``mcap``)
    when given, else by the path: ``x.bag`` -> ros1; ``x.mcap`` -> mcap (one MCAP file); any
    other path -> ros2 (a ROS 2 bag folder, sqlite3 storage). ``mcap`` with a path that is not
    ``.mcap`` is a ROS 2 bag folder with MCAP storage.

    Raises:
        InputError: an unknown format, a ``.db3`` path (a sqlite3 bag is a folder), or a format
            that contradicts the ``.bag`` / ``.mcap`` suffix.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if bag_format is not None and bag_format not in BAG_FORMATS:
        raise InputError(f"bag format {bag_format!r} is not one of {', '.join(BAG_FORMATS)}")
    if suffix == ".db3":
        raise InputError("a ROS 2 sqlite3 bag is a folder: name the folder (no .db3), or use "
                         ".bag (ROS 1) or .mcap", p)
    by_path: BagFormat | None = (
        "ros1" if suffix == ".bag" else "mcap" if suffix == ".mcap" else None
    )
    if bag_format is None:
        return by_path or "ros2"
    if by_path is not None and by_path != bag_format:
        raise InputError(f"bag format {bag_format} contradicts the {suffix} suffix (which is "
                         f"{by_path}): change one", p)
    return cast(BagFormat, bag_format)


def _version(bag_format: BagFormat) -> int:
    return 1 if bag_format == "ros1" else 2


@contextmanager
def _writer(path: Path, bag_format: BagFormat) -> Iterator[Any]:
    """A rosbags writer for a new bag at ``path``: ROS 1, a ROS 2 folder (sqlite3, or MCAP
    storage), or for ``mcap`` with a ``.mcap`` path that single MCAP file."""
    rb = _rosbags()
    if path.exists():
        raise InputError("the output bag already exists (not overwriting)", path)
    if bag_format == "ros1":
        with rb.rosbag1.Writer(path) as w1:
            yield w1
        return
    plugin = rb.rosbag2.StoragePlugin
    storage = plugin.MCAP if bag_format == "mcap" else plugin.SQLITE3
    if bag_format != "mcap" or path.suffix.lower() != ".mcap":
        with rb.rosbag2.Writer(path, version=9, storage_plugin=storage) as w2:
            yield w2
        return
    # one .mcap file: the ROS 2 writer makes a folder; keep its MCAP file (self-contained)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.stem}.", dir=path.parent))
    try:
        with rb.rosbag2.Writer(tmp / "bag", version=9, storage_plugin=storage) as w3:
            yield w3
        (inner,) = (tmp / "bag").glob("*.mcap")
        os.replace(inner, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _serialize(store: Any, msg: Any, msgtype: str, version: int) -> bytes | memoryview:
    if version == 1:
        out: bytes | memoryview = store.serialize_ros1(msg, msgtype)
    else:
        out = store.serialize_cdr(msg, msgtype)
    return out


def _header(store: Any, stamp_ns: int, frame_id: str, seq: int, version: int) -> Any:
    """A ``std_msgs/Header`` stamped ``stamp_ns`` (integer nanoseconds, exact)."""
    Header = store.types["std_msgs/msg/Header"]
    if version == 1:
        return Header(seq=seq, stamp=_stamp(store, stamp_ns), frame_id=frame_id)
    return Header(stamp=_stamp(store, stamp_ns), frame_id=frame_id)


def write_image_bag(
    path: str | Path,
    frames: Iterable[Frame],
    camera: Camera,
    topic: str | None = None,
    *,
    camera_info_topic: str | None = "/camera/camera_info",
    compressed: bool = False,
    image_format: Literal["png", "jpeg"] = "png",
    encoding: Literal["bgr8", "rgb8", "mono8", "bgra8", "rgba8"] = "bgr8",
    version: Literal[1, 2] = 1,
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    frame_id: str = "camera",
) -> Path:
    """Write frames as a bag of images plus one CameraInfo per frame.

    Args:
        path: ``x.bag`` for ROS 1; for ROS 2 a new folder (``storage`` sqlite3 or mcap), or an
            ``x.mcap`` file (storage mcap).
        frames: the frames (BGR uint8); each message is stamped with the frame's
            :func:`~raptor.pipeline.frames.frame_stamp` (its ``stamp_ns`` when set, else its
            timestamp in ns; >= 0) and its ``frame_id`` when set, else ``frame_id``.
        camera: written as CameraInfo (plumb_bob, K, D, width, height, R = I, P = [K | 0]).
        topic: image topic (default ``/camera/image_raw``, ``.../compressed`` when compressed).
        camera_info_topic: None writes no CameraInfo.
        compressed: CompressedImage (``image_format`` png is lossless, jpeg is not) instead of
            Image (raw, ``encoding``).

    Returns:
        The bag's path.
    """
    p = Path(path)
    store = _typestore(version)
    img_type = COMPRESSED_IMAGE_TYPE if compressed else IMAGE_TYPE
    topic = topic or ("/camera/image_raw/compressed" if compressed else "/camera/image_raw")
    fmt: BagFormat = "ros1" if version == 1 else "mcap" if storage == "mcap" else "ros2"
    with _writer(p, fmt) as writer:
        img_conn = writer.add_connection(topic, img_type, typestore=store)
        info_conn = (
            writer.add_connection(camera_info_topic, CAMERA_INFO_TYPE, typestore=store)
            if camera_info_topic is not None
            else None
        )
        for seq, frame in enumerate(frames):
            stamp = frame_stamp(frame)
            fid = stamp.frame_id or frame_id
            hdr = _header(store, stamp.ns, fid, seq, version)
            if compressed:
                msg = _compressed_image_msg(store, frame, hdr, image_format)
            else:
                msg = _image_msg(store, frame, hdr, encoding)
            writer.write(img_conn, stamp.ns, _serialize(store, msg, img_type, version))
            if info_conn is not None:
                info = _camera_info_msg(
                    store, camera, _header(store, stamp.ns, fid, seq, version), version
                )
                writer.write(info_conn, stamp.ns,
                             _serialize(store, info, CAMERA_INFO_TYPE, version))
    return p


def _compressed_image_msg(store: Any, frame: Frame, hdr: Any, image_format: str) -> Any:
    """A ``sensor_msgs/CompressedImage`` of the frame (png or jpeg)."""
    ext = ".png" if image_format == "png" else ".jpg"
    ok, buf = cv2.imencode(ext, np.asarray(frame.image))
    if not ok:
        raise ValueError(f"cannot encode frame {frame.index} as {image_format}")
    return store.types[COMPRESSED_IMAGE_TYPE](header=hdr, format=image_format, data=buf.reshape(-1))


def _image_msg(store: Any, frame: Frame, hdr: Any, encoding: str) -> Any:
    """A raw ``sensor_msgs/Image`` of the frame (BGR converted to ``encoding``)."""
    conv = {
        "bgr8": None, "rgb8": cv2.COLOR_BGR2RGB, "mono8": cv2.COLOR_BGR2GRAY,
        "bgra8": cv2.COLOR_BGR2BGRA, "rgba8": cv2.COLOR_BGR2RGBA,
    }[encoding]
    image = np.asarray(frame.image)
    data = image if conv is None else cv2.cvtColor(image, conv)
    data = np.ascontiguousarray(data)
    h, w = data.shape[:2]
    step = data.strides[0]
    return store.types[IMAGE_TYPE](
        header=hdr, height=h, width=w, encoding=encoding, is_bigendian=0,
        step=step, data=data.reshape(-1),
    )


def _camera_info_msg(store: Any, camera: Camera, hdr: Any, version: int) -> Any:
    """A ``sensor_msgs/CameraInfo`` of the camera (plumb_bob, K, D, R = I, P = [K | 0])."""
    K = camera.K.reshape(-1).astype(np.float64)
    P = np.hstack([camera.K, np.zeros((3, 1))]).reshape(-1)
    R = np.eye(3).reshape(-1)
    Roi = store.types["sensor_msgs/msg/RegionOfInterest"]
    kw: dict[str, Any] = {
        "header": hdr,
        "height": camera.height,
        "width": camera.width,
        "distortion_model": "plumb_bob",
        "binning_x": 0,
        "binning_y": 0,
        "roi": Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    }
    names = ("D", "K", "R", "P") if version == 1 else ("d", "k", "r", "p")
    for n, v in zip(names, (camera.dist.copy(), K, R, P), strict=True):
        kw[n] = np.asarray(v, dtype=np.float64)
    return store.types[CAMERA_INFO_TYPE](**kw)


def pose_topic(object_id: int, prefix: str = "/raptor") -> str:
    """The pose topic of an object: ``/raptor/object_<id>/pose``."""
    return f"{prefix}/object_{int(object_id)}/pose"


def class_topic(object_id: int, prefix: str = "/raptor") -> str:
    """The class topic of an object: ``/raptor/object_<id>/class`` (``std_msgs/String``)."""
    return f"{prefix}/object_{int(object_id)}/class"


def pose_covariance(position_std: np.ndarray, rotation_std: np.ndarray) -> np.ndarray:
    """(m, 36) row-major 6x6 covariances, diagonal ``[std_x^2 .. std_rz^2]`` (x y z rot_x rot_y
    rot_z), from ``position_std (m, 3)`` m and ``rotation_std (m, 3)`` rad."""
    std = np.concatenate([np.asarray(position_std), np.asarray(rotation_std)], axis=-1)
    m = std.shape[0]
    cov = np.zeros((m, 6, 6))
    idx = np.arange(6)
    cov[:, idx, idx] = std**2
    return cov.reshape(m, 36)


def pose_stamps(
    poses: PoseTable, stamps: Mapping[int, FrameStamp] | None = None, frame_id: str | None = None
) -> tuple[np.ndarray, list[str]]:
    """The stamp (int64 ns) and frame id of each row of ``poses``: the row's frame's entry of
    ``stamps`` (frame index -> :class:`~raptor.pipeline.frames.FrameStamp`, exact), else the
    row's timestamp converted once to ns; ``frame_id`` when given, else the stamp's frame id,
    else ``camera``."""
    stamps = stamps or {}
    ns = np.empty(len(poses.frame), dtype=np.int64)
    fids: list[str] = []
    for i, (f, t) in enumerate(zip(poses.frame.tolist(), poses.timestamp.tolist(), strict=True)):
        st = stamps.get(int(f))
        ns[i] = st.ns if st is not None else seconds_to_ns(t)
        fids.append(frame_id or (st.frame_id if st is not None else None) or DEFAULT_FRAME_ID)
    return ns, fids


def _covariances(table: PoseTable) -> np.ndarray:
    if table.position_std is not None and table.rotation_std is not None:
        cov = pose_covariance(table.position_std, table.rotation_std)
        return np.where(np.isfinite(cov), cov, 0.0)
    return np.zeros((len(table), 36))


def _pose_msg(store: Any, table: PoseTable, i: int, cov: np.ndarray, header: Any) -> Any:
    T = store.types
    px, py, pz = (float(v) for v in table.position[i])
    qx, qy, qz, qw = (float(v) for v in table.quat_xyzw[i])
    return T[POSE_TYPE](
        header=header,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=px, y=py, z=pz),
                orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
            covariance=np.ascontiguousarray(cov, dtype=np.float64),
        ),
    )


def write_pose_bag(
    path: str | Path,
    poses: PoseTable,
    frame_id: str | None = None,
    *,
    bag_format: BagFormat | None = None,
    stamps: Mapping[int, FrameStamp] | None = None,
    topic_prefix: str = "/raptor",
) -> dict[int, str]:
    """Write tracking output as ``geometry_msgs/PoseWithCovarianceStamped``, one topic per object
    (:func:`pose_topic`), one message per row that has a pose (``lost`` rows are left out), and
    with each a ``std_msgs/String`` of the object's class on :func:`class_topic` (same time).

    The pose is T_cam_obj in the camera frame; the covariance is the 6x6 row-major diagonal of
    the squared std columns (x, y, z in m^2; rotation about x, y, z in rad^2, the filter's
    rotation-vector perturbation), or all zeros where the table has no std columns. Stamps and
    frame ids are :func:`pose_stamps` (``stamps``: frame index -> the input frame's exact stamp);
    the bag's record time of a message is its header stamp.

    Args:
        bag_format: ``ros1`` | ``ros2`` | ``mcap``; None: by the path (:func:`bag_format_for`).

    Returns:
        ``{object_id: pose topic}`` of the topics written.
    """
    p = Path(path)
    fmt = bag_format_for(p, bag_format)
    version = _version(fmt)
    store = _typestore(version)
    table = poses.take(poses.has_pose & np.isfinite(poses.timestamp))
    ns, fids = pose_stamps(table, stamps, frame_id)
    if np.any(ns < 0):
        raise ValueError("ROS time stamps must be >= 0; shift the timestamps first")
    cov = _covariances(table)
    String = store.types[STRING_TYPE]
    topics: dict[int, str] = {}
    with _writer(p, fmt) as writer:
        conns: dict[int, tuple[Any, Any]] = {}
        seqs: dict[int, int] = {}
        for oid in np.unique(table.object_id).tolist():
            topics[oid] = pose_topic(oid, topic_prefix)
            conns[oid] = (writer.add_connection(topics[oid], POSE_TYPE, typestore=store),
                          writer.add_connection(class_topic(oid, topic_prefix), STRING_TYPE,
                                                typestore=store))
            seqs[oid] = 0
        for i in np.lexsort((table.object_id, ns)).tolist():
            oid, t = int(table.object_id[i]), int(ns[i])
            header = _header(store, t, fids[i], seqs[oid], version)
            seqs[oid] += 1
            msg = _pose_msg(store, table, i, cov[i], header)
            writer.write(conns[oid][0], t, _serialize(store, msg, POSE_TYPE, version))
            label = String(data=str(table.class_name[i]))
            writer.write(conns[oid][1], t, _serialize(store, label, STRING_TYPE, version))
    return topics
