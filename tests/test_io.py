"""Tests of raptor.io: typed tables, CSV/TUM readers and writers, load/write_sequence."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest

from raptor.errors import InputError
from raptor.io import (
    BOXES_COLUMNS,
    GT_BOXES_COLUMNS,
    POSE_STD_COLUMNS,
    BoxTable,
    FrameTable,
    GtBoxTable,
    PoseTable,
    format_float,
    format_timestamp,
    load_sequence,
    read_boxes,
    read_frames,
    read_gt_boxes,
    read_poses,
    read_tum,
    write_boxes,
    write_frames,
    write_gt_boxes,
    write_poses,
    write_sequence,
    write_tum,
)


def _random_quats(rng: np.random.Generator, m: int) -> np.ndarray:
    q = rng.normal(size=(m, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _random_boxes(rng: np.random.Generator, m: int, n_frames: int = 1000) -> BoxTable:
    frame = np.repeat(np.arange(n_frames), m // n_frames + 1)[:m]
    object_id = np.tile(np.arange(m // n_frames + 1), n_frames)[:m]
    box = np.column_stack([
        rng.uniform(0, 640, m), rng.uniform(0, 480, m), rng.uniform(1, 300, m),
        rng.uniform(1, 300, m), rng.uniform(-10, 10, m),
    ])
    return BoxTable(frame, frame / 30.0, object_id, np.where(object_id % 2, "mug", "can"), box,
                    rng.uniform(0, 1, m))


def _random_poses(rng: np.random.Generator, m: int, *, status: bool = True) -> PoseTable:
    frame = np.arange(m)
    st = rng.choice(["tracking", "predicted", "lost"], size=m) if status else None
    pos = rng.normal(size=(m, 3)) * [1, 1, 3]
    quat = _random_quats(rng, m)
    pstd = np.abs(rng.normal(size=(m, 3))) * 0.01
    rstd = np.abs(rng.normal(size=(m, 3))) * 0.02
    if st is not None:
        lost = st == "lost"
        for a in (pos, quat, pstd, rstd):
            a[lost] = np.nan
    return PoseTable(frame, frame * 0.1 + 1e9, np.full(m, 7), np.full(m, "drone"), pos, quat,
                     st, pstd if status else None, rstd if status else None)


# ----------------------------------------------------------------------------- tables

def test_tables_construct_select_and_concat() -> None:
    boxes = BoxTable.from_rows([
        (0, 0.0, 1, "mug", 10, 20, 5, 6, 0.1, 0.9),
        (0, 0.0, 2, "can", 11, 21, 5, 6, 0.2, 0.8),
        (1, 0.1, 1, "mug", 12, 22, 5, 6, 0.3, 0.7),
        (3, 0.3, 2, "can", 13, 23, 5, 6, 0.4, 0.6),
    ])
    assert len(boxes) == 4
    assert boxes.box.shape == (4, 5) and boxes.frame.dtype == np.int64
    np.testing.assert_array_equal(boxes.object_ids(), [1, 2])
    np.testing.assert_array_equal(boxes.frames_present(), [0, 1, 3])
    at0 = boxes.rows_at(0)
    np.testing.assert_array_equal(at0.object_id, [1, 2])
    np.testing.assert_allclose(at0.box[:, 0], [10, 11])
    assert len(boxes.rows_at(2)) == 0
    mug = boxes.for_object(1)
    np.testing.assert_array_equal(mug.frame, [0, 1])
    assert set(mug.class_name.tolist()) == {"mug"}
    both = BoxTable.concat([boxes, mug])
    assert len(both) == 6
    np.testing.assert_array_equal(both.rows_at(1).object_id, [1, 1])
    assert len(BoxTable.empty()) == 0 and BoxTable.from_rows([]).box.shape == (0, 5)
    with pytest.raises(ValueError):
        BoxTable(np.arange(2), np.zeros(2), np.arange(2), ["a", "b"], np.zeros((2, 4)), np.ones(2))
    with pytest.raises(ValueError):
        BoxTable(np.arange(2), np.zeros(3), np.arange(2), ["a", "b"], np.zeros((2, 5)), np.ones(2))


def test_rows_at_unsorted_keeps_file_order() -> None:
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 20, 200)
    t = BoxTable(frame, frame * 0.1, np.arange(200), np.full(200, "x"), np.ones((200, 5)),
                 np.ones(200))
    for f in range(21):
        np.testing.assert_array_equal(t.rows_at(f).object_id, np.flatnonzero(frame == f))


def test_pose_table_rows_and_has_pose() -> None:
    nan = float("nan")
    poses = PoseTable.from_rows([
        (0, 0.0, 3, "drone", 1, 2, 3, 0, 0, 0, 1, "tracking"),
        (1, 0.1, 3, "drone", nan, nan, nan, nan, nan, nan, nan, "lost"),
    ])
    assert poses.status is not None and poses.status.tolist() == ["tracking", "lost"]
    np.testing.assert_array_equal(poses.has_pose, [True, False])
    gt = PoseTable.from_rows([(0, 0.0, 3, "drone", 1, 2, 3, 0, 0, 0, 1)])
    assert gt.status is None and gt.position_std is None
    with pytest.raises(ValueError):
        PoseTable.concat([poses, gt])  # status only in one of them
    with pytest.raises(ValueError):
        PoseTable.from_rows([(0, 0.0, 3, "drone", 1, 2, 3)])


def test_frame_table() -> None:
    ft = FrameTable.uniform(5, 10.0, t0=2.0)
    np.testing.assert_array_equal(ft.frame, np.arange(5))
    np.testing.assert_allclose(ft.timestamp_of(np.array([0, 4])), [2.0, 2.4])
    with pytest.raises(IndexError):
        ft.timestamp_of(5)


# ----------------------------------------------------------------------------- formats

def test_float_and_timestamp_formats() -> None:
    assert format_timestamp(0.1) == "0.1"
    assert format_timestamp(2.0) == "2"
    assert format_timestamp(1700000000.123456789) == "1700000000.123456717"  # ns resolution
    assert float(format_timestamp(1 / 3)) == pytest.approx(1 / 3, abs=1e-9)
    rng = np.random.default_rng(1)
    x = rng.normal(size=1000) * 10.0 ** rng.integers(-6, 6, 1000)
    back = np.array([float(format_float(v)) for v in x])
    assert np.max(np.abs(back - x) / np.abs(x)) < 1e-9


def test_boxes_round_trip_byte_identical(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    boxes = _random_boxes(rng, 500, n_frames=200)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    write_boxes(a, boxes)
    back = read_boxes(a)
    np.testing.assert_array_equal(back.frame, boxes.frame)
    np.testing.assert_array_equal(back.object_id, boxes.object_id)
    np.testing.assert_array_equal(back.class_name, boxes.class_name)
    np.testing.assert_allclose(back.box, boxes.box, rtol=1e-9)
    np.testing.assert_allclose(back.score, boxes.score, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(back.timestamp, boxes.timestamp, atol=1e-9)
    write_boxes(b, back)
    assert a.read_bytes() == b.read_bytes()
    write_boxes(b, boxes)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_text().splitlines()[0] == ",".join(BOXES_COLUMNS)


def test_boxes_reader_matches_numpy_loadtxt(tmp_path: Path) -> None:
    """Oracle: an independent parser of the same file."""
    rng = np.random.default_rng(3)
    boxes = _random_boxes(rng, 300, n_frames=100)
    path = tmp_path / "boxes.csv"
    write_boxes(path, boxes)
    raw = np.loadtxt(path, delimiter=",", skiprows=1, usecols=(0, 1, 2, 4, 5, 6, 7, 8, 9))
    back = read_boxes(path)
    np.testing.assert_array_equal(back.frame, raw[:, 0])
    np.testing.assert_array_equal(back.timestamp, raw[:, 1])
    np.testing.assert_array_equal(back.object_id, raw[:, 2])
    np.testing.assert_array_equal(back.box, raw[:, 3:8])
    np.testing.assert_array_equal(back.score, raw[:, 8])


def test_poses_round_trip_with_lost_rows_and_std(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    poses = _random_poses(rng, 60)
    assert poses.status is not None
    lost = poses.status == "lost"
    assert lost.any() and (~lost).any()
    a, b = tmp_path / "poses.csv", tmp_path / "again.csv"
    write_poses(a, poses)
    lines = a.read_text().splitlines()
    assert lines[0].endswith(",status,std_tx,std_ty,std_tz,std_rx,std_ry,std_rz")
    lost_line = lines[1 + int(np.flatnonzero(lost)[0])]
    fields = lost_line.split(",")
    assert fields[4:11] == [""] * 7 and fields[11] == "lost" and fields[12:] == [""] * 6
    back = read_poses(a)
    assert back.status is not None and back.position_std is not None
    np.testing.assert_array_equal(back.status, poses.status)
    assert np.isnan(back.position[lost]).all() and np.isnan(back.quat_xyzw[lost]).all()
    assert np.isnan(back.position_std[lost]).all()
    np.testing.assert_allclose(back.position[~lost], poses.position[~lost], rtol=1e-9)
    np.testing.assert_allclose(back.quat_xyzw[~lost], poses.quat_xyzw[~lost], rtol=1e-9,
                               atol=1e-10)
    np.testing.assert_allclose(back.timestamp, poses.timestamp, atol=1e-9)
    write_poses(b, back)
    assert a.read_bytes() == b.read_bytes()


def test_poses_without_std_and_gt_and_init(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    poses = _random_poses(rng, 10, status=False)
    write_poses(tmp_path / "gt.csv", poses)  # kind inferred: gt
    assert (tmp_path / "gt.csv").read_text().startswith(
        "frame,timestamp,object_id,class,tx,ty,tz,qx,qy,qz,qw\n"
    )
    gt = read_poses(tmp_path / "gt.csv")
    assert gt.status is None
    np.testing.assert_allclose(gt.position, poses.position, rtol=1e-9)

    init = poses.take(np.array([0]))
    write_poses(tmp_path / "init.csv", init, kind="init")
    text = (tmp_path / "init.csv").read_text().splitlines()
    assert text[0] == "object_id,class,frame,tx,ty,tz,qx,qy,qz,qw"
    assert text[1].startswith("7,drone,0,")
    back = read_poses(tmp_path / "init.csv")
    assert np.isnan(back.timestamp).all()
    frames = FrameTable.from_timestamps([5.0, 6.0])
    back = read_poses(tmp_path / "init.csv", frames=frames)
    np.testing.assert_array_equal(back.timestamp, [5.0])

    # init.csv may state the initial pose's uncertainty in poses.csv's std columns
    stated = dataclasses.replace(init, position_std=np.array([[0.01, 0.02, 0.03]]),
                                 rotation_std=np.array([[0.0, 0.0, 0.05]]))
    write_poses(tmp_path / "init_std.csv", stated, kind="init")
    head = (tmp_path / "init_std.csv").read_text().splitlines()[0]
    assert head == "object_id,class,frame,tx,ty,tz,qx,qy,qz,qw," + ",".join(POSE_STD_COLUMNS)
    back = read_poses(tmp_path / "init_std.csv")
    assert back.position_std is not None and back.rotation_std is not None
    np.testing.assert_allclose(back.position_std, [[0.01, 0.02, 0.03]])
    np.testing.assert_allclose(back.rotation_std, [[0.0, 0.0, 0.05]])
    bad = (tmp_path / "init_std.csv").read_text().replace(",0.05", ",-0.05")
    (tmp_path / "init_bad.csv").write_text(bad)
    with pytest.raises(InputError, match=r"init_bad.csv.*line 2.*std columns must be >= 0"):
        read_poses(tmp_path / "init_bad.csv")

    st = PoseTable.from_rows([(0, 0.0, 1, "mug", 1, 2, 3, 0, 0, 0, 1, "predicted")])
    write_poses(tmp_path / "p.csv", st)
    assert (tmp_path / "p.csv").read_text().splitlines()[0].endswith(",qw,status")
    assert read_poses(tmp_path / "p.csv").position_std is None


def test_quaternion_renormalised_within_tolerance(tmp_path: Path) -> None:
    path = tmp_path / "gt.csv"
    path.write_text(
        "frame,timestamp,object_id,class,tx,ty,tz,qx,qy,qz,qw\n"
        "0,0,1,mug,0,0,1,0,0,0,1.0009\n"
        "1,0.1,1,mug,0,0,1,0.6,0,0,0.8\n"
    )
    gt = read_poses(path)
    np.testing.assert_allclose(np.linalg.norm(gt.quat_xyzw, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(gt.quat_xyzw[0], [0, 0, 0, 1])
    np.testing.assert_allclose(gt.quat_xyzw[1], [0.6, 0, 0, 0.8])


def test_extra_columns_reordered_columns_and_blank_lines(tmp_path: Path) -> None:
    path = tmp_path / "boxes.csv"
    path.write_text(
        "\ufeffobject_id, frame,timestamp,class,score,cx,cy,w,h,angle,note\n"
        "4,0,0.0,mug,0.5,1,2,3,4,0.25,hello\n"
        "\n"
        '5,0,0.0,"big, mug",1,1,2,3,4,-7,x\n'
    )
    b = read_boxes(path)
    np.testing.assert_array_equal(b.object_id, [4, 5])
    np.testing.assert_array_equal(b.class_name, ["mug", "big, mug"])
    np.testing.assert_allclose(b.box, [[1, 2, 3, 4, 0.25], [1, 2, 3, 4, -7]])
    out = tmp_path / "out.csv"
    write_boxes(out, b)
    assert '"big, mug"' in out.read_text()
    np.testing.assert_array_equal(read_boxes(out).class_name, b.class_name)


def test_frames_round_trip(tmp_path: Path) -> None:
    ft = FrameTable.from_timestamps(1.6e9 + np.cumsum(np.full(50, 1 / 30)))
    write_frames(tmp_path / "frames.csv", ft)
    back = read_frames(tmp_path / "frames.csv")
    np.testing.assert_array_equal(back.frame, np.arange(50))
    np.testing.assert_allclose(back.timestamp, ft.timestamp, rtol=0, atol=1e-9)


def test_gt_boxes_round_trip(tmp_path: Path) -> None:
    rows = [
        (0, 1, "mug", 1.0, 10, 20, 50, 60, 30, 40, 41, 39, 0.1, 30.5, 40.5, 45, 42, 0.12),
        (1, 1, "mug", 0.25, 0, 20, 10, 60, 5, 40, 10, 40, 0.0, 3, 40, 30, 42, 0.0),
    ]
    t = GtBoxTable.from_rows(rows)
    path = tmp_path / "gt_boxes.csv"
    write_gt_boxes(path, t)
    assert path.read_text().splitlines()[0] == ",".join(GT_BOXES_COLUMNS)
    back = read_gt_boxes(path)
    np.testing.assert_allclose(back.visible, [1.0, 0.25])
    np.testing.assert_allclose(back.aabb[1], [0, 20, 10, 60])
    np.testing.assert_allclose(back.box[0], [30, 40, 41, 39, 0.1])
    np.testing.assert_allclose(back.points_box[0], [30.5, 40.5, 45, 42, 0.12])
    assert len(back.for_object(1)) == 2
    # the renderer leaves the points box empty when a point is behind the camera
    path.write_text(
        ",".join(GT_BOXES_COLUMNS) + "\n"
        "3,2,mug,0.5000,0,10,20,30,10.0000,20.0000,20.0000,20.0000,0.0000,,,,,\n"
    )
    empty = read_gt_boxes(path)
    assert np.isnan(empty.points_box).all() and np.isfinite(empty.box).all()
    write_gt_boxes(tmp_path / "again.csv", empty)
    assert (tmp_path / "again.csv").read_text().splitlines()[1].endswith(",0,,,,,")
    path.write_text(
        ",".join(GT_BOXES_COLUMNS) + "\n3,2,mug,0.5,0,10,20,30,10,20,20,20,0,1,,,,\n"
    )
    with pytest.raises(InputError, match=r"line 2.*empty value in column 'pcy'"):
        read_gt_boxes(path)


def test_tum_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(6)
    ts = 1.7e9 + np.arange(20) * 0.05
    pos = rng.normal(size=(20, 3))
    q = _random_quats(rng, 20)
    pos[3] = np.nan  # lost: skipped
    path = tmp_path / "traj.txt"
    assert write_tum(path, ts, pos, q) == 19
    lines = path.read_text().splitlines()
    assert lines[0].startswith("#") and len(lines) == 20
    assert len(lines[1].split(" ")) == 8
    back = read_tum(path)
    keep = np.arange(20) != 3
    np.testing.assert_allclose(back.timestamp, ts[keep], atol=1e-9, rtol=0)
    np.testing.assert_allclose(back.position, pos[keep], rtol=1e-9)
    np.testing.assert_allclose(back.quat_xyzw, q[keep], rtol=1e-8, atol=1e-10)
    # comments and tabs are accepted
    path.write_text("# a comment\n\n1.5\t1 2 3  0 0 0 1\n")
    t = read_tum(path)
    assert len(t) == 1 and t.timestamp[0] == 1.5


# ----------------------------------------------------------------------------- sequences

def test_load_tiny_sequence(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence(n_frames=6)
    seq = load_sequence(root)
    assert seq.root == root and seq.n_frames == 6
    assert seq.camera.width == 640 and seq.camera.fx == pytest.approx(500.0)
    assert set(seq.classes) == {"block"}
    assert seq.image_paths is None and seq.gt_boxes is None
    assert seq.boxes is not None and seq.gt is not None and seq.init is not None
    np.testing.assert_allclose(seq.frames.timestamp, np.arange(6) / 10.0)
    for k in range(6):
        p, q = tiny_sequence.pose(k)
        np.testing.assert_allclose(seq.gt.rows_at(k).position[0], p)
        np.testing.assert_allclose(seq.gt.rows_at(k).quat_xyzw[0], q, atol=1e-15)
        np.testing.assert_allclose(seq.boxes.rows_at(k).box[0], tiny_sequence.box(k))
    assert seq.init.frame.tolist() == [0] and seq.init.timestamp.tolist() == [0.0]


def test_load_sequence_images(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence(n_frames=3, images=True)
    seq = load_sequence(root, require_images=True)
    assert seq.image_paths == [root / "images" / f"{k:06d}.png" for k in range(3)]
    (root / "images" / "000001.png").rename(root / "images" / "000001.jpg")
    assert load_sequence(root).image_paths[1].name == "000001.jpg"  # type: ignore[index]
    (root / "images" / "000007.png").write_bytes(b"")
    with pytest.warns(UserWarning, match="000007.png"):
        load_sequence(root)
    plain = tiny_sequence("plain", n_frames=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_sequence(plain).image_paths is None


def test_write_sequence_round_trip(tiny_sequence, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    seq = load_sequence(tiny_sequence(n_frames=4))
    out = tmp_path / "copy"
    gt_boxes = GtBoxTable.from_rows(
        [(0, 0, "block", 1.0, 10, 20, 50, 60, 30, 40, 41, 39, 0.1, 30.5, 40.5, 45, 42, 0.12)]
    )
    write_sequence(out, seq.camera, seq.classes, seq.frames, boxes=seq.boxes, init=seq.init,
                   gt=seq.gt, gt_boxes=gt_boxes)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["boxes.csv", "camera.yaml", "frames.csv", "gt.csv", "gt_boxes.csv",
                     "init.csv", "objects.yaml"]
    again = load_sequence(out)
    assert again.camera == seq.camera
    np.testing.assert_allclose(again.classes["block"].points, seq.classes["block"].points)
    assert again.boxes is not None and seq.boxes is not None
    np.testing.assert_allclose(again.boxes.box, seq.boxes.box, rtol=1e-9)
    assert again.gt is not None and seq.gt is not None
    np.testing.assert_allclose(again.gt.position, seq.gt.position, rtol=1e-9)
    assert again.gt_boxes is not None and len(again.gt_boxes) == 1
    # deterministic: writing the re-read sequence gives the same bytes
    out2 = tmp_path / "copy2"
    write_sequence(out2, again.camera, again.classes, again.frames, boxes=again.boxes,
                   init=again.init, gt=again.gt, gt_boxes=again.gt_boxes)
    for name in names:
        assert (out / name).read_bytes() == (out2 / name).read_bytes(), name


def test_read_100k_boxes_round_trip(tmp_path: Path) -> None:
    # Speed is measured in benchmarks/bench_io.py; this checks a large file reads back exactly.
    rng = np.random.default_rng(7)
    boxes = _random_boxes(rng, 100_000, n_frames=20_000)
    path = tmp_path / "boxes.csv"
    write_boxes(path, boxes)
    frames = FrameTable.from_timestamps(np.arange(20_000) / 30.0)
    back = read_boxes(path, frames=frames, classes=["mug", "can"])
    assert len(back) == 100_000
    np.testing.assert_array_equal(back.frame, boxes.frame)
    np.testing.assert_array_equal(back.object_id, boxes.object_id)
    np.testing.assert_allclose(back.box, boxes.box, rtol=1e-9, atol=1e-9)


def test_format_md_examples_are_valid(tmp_path: Path) -> None:
    """The example files in docs/FORMAT.md load without error."""
    import re

    doc = (Path(__file__).resolve().parents[1] / "docs" / "FORMAT.md").read_text()

    def example(after: str) -> str:
        block = re.findall(r"\n((?:    .*\n)+)", doc.split(after, 1)[1])
        block = [b for b in block if b.count("\n") > 1]
        return "\n".join(line[4:] for line in block[0].splitlines()) + "\n"

    (tmp_path / "camera.yaml").write_text(example("as OpenCV calibration produces them. Example:"))
    (tmp_path / "objects.yaml").write_text(
        "classes:\n  drone:\n    base: quadrotor\n  mug:\n    base: mug\n"
    )
    for name in ("frames.csv", "boxes.csv", "init.csv", "gt.csv", "gt_boxes.csv"):
        (tmp_path / name).write_text(example(f"### {name}"))
    seq = load_sequence(tmp_path)
    assert seq.boxes is not None and len(seq.boxes) == 3 and seq.gt_boxes is not None
    (tmp_path / "poses.csv").write_text(example("### poses.csv"))
    poses = read_poses(tmp_path / "poses.csv", frames=seq.frames, classes=seq.classes)
    assert poses.status is not None and poses.status.tolist() == ["tracking", "predicted", "lost"]
    (tmp_path / "t.txt").write_text(example("### TUM"))
    assert len(read_tum(tmp_path / "t.txt")) == 2


def test_crlf_line_ends_and_line_numbers_with_quotes(tmp_path: Path) -> None:
    path = tmp_path / "frames.csv"
    path.write_bytes(b"frame,timestamp\r\n0,0.0\r\n\r\n1,0.5\r\n2,0.4\r\n")
    with pytest.raises(InputError) as info:
        read_frames(path)
    assert info.value.line == 5  # the blank line counts, as in an editor
    path.write_bytes(b"frame,timestamp\r\n0,0.0\r\n1,0.5\r\n")
    np.testing.assert_array_equal(read_frames(path).timestamp, [0.0, 0.5])
    boxes = tmp_path / "boxes.csv"
    boxes.write_text(
        ",".join(BOXES_COLUMNS) + "\n"
        '0,0,1,"mug",1,2,3,4,0,0.5\n'
        "\n"
        '1,0.5,1,"mug",1,2,0,4,0,0.5\n'
    )
    with pytest.raises(InputError) as info:
        read_boxes(boxes)
    assert info.value.line == 4 and "box w must be > 0" in str(info.value)
