"""Each bad input gives an InputError naming the file, the line (where there is one) and the
problem; nothing else escapes load_sequence."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from raptor.errors import InputError
from raptor.io import load_sequence, read_gt_boxes, read_poses, read_tum


def _error(root: Path, **kw: bool) -> InputError:
    with pytest.raises(InputError) as info:
        load_sequence(root, **kw)
    return info.value


def _assert_error(err: InputError, file: str, line: int | None, *words: str) -> None:
    msg = str(err)
    assert err.path is not None and err.path.name == file, msg
    assert file in msg
    assert err.line == line, msg
    if line is not None:
        assert f"line {line}" in msg
    for w in words:
        assert w.lower() in msg.lower(), msg


def _edit(path: Path, line: int, new: str) -> None:
    """Replace 1-based ``line`` of ``path``."""
    lines = path.read_text().splitlines()
    lines[line - 1] = new
    path.write_text("\n".join(lines) + "\n")


def _field(path: Path, line: int, column: str, value: str) -> None:
    """Set one CSV field of 1-based ``line`` (the header is line 1)."""
    lines = path.read_text().splitlines()
    j = lines[0].split(",").index(column)
    fields = lines[line - 1].split(",")
    fields[j] = value
    lines[line - 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------- missing files

@pytest.mark.parametrize("name", ["camera.yaml", "objects.yaml", "frames.csv"])
def test_missing_required_file(tiny_sequence, name: str) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    (root / name).unlink()
    _assert_error(_error(root), name, None, "missing", name)


def test_missing_sequence_directory(tmp_path: Path) -> None:
    _assert_error(_error(tmp_path / "nope"), "nope", None, "not found")


# ----------------------------------------------------------------------------- malformed

def test_malformed_camera_yaml(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    (root / "camera.yaml").write_text("image_width: 640\nimage_height: [480\ncamera_matrix: {}\n")
    err = _error(root)
    assert err.path is not None and err.path.name == "camera.yaml"
    assert err.line is not None and "yaml" in str(err).lower()


def test_malformed_objects_yaml(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    (root / "objects.yaml").write_text("classes:\n  block:\n    size: [0.3, 0.2\n  - x\n")
    err = _error(root)
    assert err.path is not None and err.path.name == "objects.yaml"
    assert err.line is not None and "yaml" in str(err).lower()


def test_csv_row_with_wrong_number_of_fields(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _edit(root / "boxes.csv", 3, "1,0.1,0,block,1,2,3")
    _assert_error(_error(root), "boxes.csv", 3, "7 fields", "header has 10")


def test_csv_unparsable_number(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "gt.csv", 4, "ty", "1.2.3")
    _assert_error(_error(root), "gt.csv", 4, "'ty'", "number", "1.2.3")


def test_csv_empty_value(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "boxes.csv", 2, "w", "")
    _assert_error(_error(root), "boxes.csv", 2, "empty", "'w'")


def test_csv_empty_file(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    (root / "frames.csv").write_text("")
    _assert_error(_error(root), "frames.csv", 1, "empty", "frame,timestamp")


def test_frames_csv_header_only(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    (root / "frames.csv").write_text("frame,timestamp\n")
    _assert_error(_error(root), "frames.csv", 1, "no frames")


def test_csv_unterminated_quote(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "boxes.csv", 2, "class", '"block')
    err = _error(root)
    assert err.path is not None and err.path.name == "boxes.csv"


# ----------------------------------------------------------------------------- columns

def test_missing_columns_are_named(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    path = root / "boxes.csv"
    lines = path.read_text().splitlines()
    lines = [",".join(line.split(",")[:8]) for line in lines]  # drop angle, score
    path.write_text("\n".join(lines) + "\n")
    _assert_error(_error(root), "boxes.csv", 1, "missing column(s) angle, score")


def test_wrong_column_name(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _edit(root / "frames.csv", 1, "frame,time")
    _assert_error(_error(root), "frames.csv", 1, "missing column(s) timestamp", "got: frame,time")


def test_duplicate_column(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    path = root / "frames.csv"
    lines = [line + "," + line.split(",")[1] for line in path.read_text().splitlines()]
    path.write_text("\n".join(lines) + "\n")
    _assert_error(_error(root), "frames.csv", 1, "duplicate column 'timestamp'")


# ----------------------------------------------------------------------------- non-finite

@pytest.mark.parametrize(
    ("file", "line", "column", "value"),
    [
        ("boxes.csv", 3, "cx", "nan"),
        ("boxes.csv", 2, "angle", "inf"),
        ("gt.csv", 5, "tz", "-inf"),
        ("init.csv", 2, "qw", "NaN"),
        ("frames.csv", 4, "timestamp", "nan"),
    ],
)
def test_non_finite_numbers(tiny_sequence, file: str, line: int, column: str,  # type: ignore[no-untyped-def]
                            value: str) -> None:
    root = tiny_sequence()
    _field(root / file, line, column, value)
    _assert_error(_error(root), file, line, "non-finite", f"'{column}'")


# ----------------------------------------------------------------------------- frames

def test_timestamps_not_increasing(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "frames.csv", 4, "timestamp", "0.1")  # equal to frame 1's
    _assert_error(_error(root), "frames.csv", 4, "strictly increase", "line 3")


def test_timestamps_decreasing(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "frames.csv", 3, "timestamp", "-1")
    _assert_error(_error(root), "frames.csv", 3, "strictly increase")


def test_frame_indices_not_consecutive(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "frames.csv", 4, "frame", "5")
    _assert_error(_error(root), "frames.csv", 4, "0, 1, 2", "expected 2, got 5")


def test_row_frame_not_in_frames_csv(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "boxes.csv", 6, "frame", "99")
    _assert_error(_error(root), "boxes.csv", 6, "frame 99", "not in frames.csv")


def test_negative_frame(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "init.csv", 2, "frame", "-1")
    _assert_error(_error(root), "init.csv", 2, "frame must be >= 0")


def test_timestamp_disagrees_with_frames_csv(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "gt.csv", 3, "timestamp", "0.15")
    _assert_error(_error(root), "gt.csv", 3, "does not match frames.csv")


# ----------------------------------------------------------------------------- classes, ids

@pytest.mark.parametrize(("file", "line"), [("boxes.csv", 2), ("gt.csv", 3), ("init.csv", 2)])
def test_unknown_class(tiny_sequence, file: str, line: int) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / file, line, "class", "blok")
    _assert_error(_error(root), file, line, "unknown class 'blok'", "block")


@pytest.mark.parametrize("value", ["1.5", "one", ""])
def test_object_id_not_integer(tiny_sequence, value: str) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "boxes.csv", 4, "object_id", value)
    err = _error(root)
    _assert_error(err, "boxes.csv", 4, "object_id", "integer")


def test_duplicate_frame_object_rows(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    path = root / "boxes.csv"
    lines = path.read_text().splitlines()
    lines.append(lines[2])  # frame 1 again, as line 7
    path.write_text("\n".join(lines) + "\n")
    _assert_error(_error(root), "boxes.csv", 7, "duplicate", "(1, 0)", "line 3")


def test_duplicate_init_object(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    path = root / "init.csv"
    lines = path.read_text().splitlines()
    lines.append(lines[1])
    path.write_text("\n".join(lines) + "\n")
    _assert_error(_error(root), "init.csv", 3, "duplicate", "object_id")


def test_object_changes_class(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    (root / "objects.yaml").write_text(
        "classes:\n  block:\n    size: [0.3, 0.2, 0.1]\n    symmetry: none\n"
        "  can:\n    size: [0.07, 0.07, 0.12]\n    symmetry: z\n"
    )
    _field(root / "gt.csv", 4, "class", "can")
    _assert_error(_error(root), "gt.csv", 4, "object_id 0", "'can'", "'block'")


# ----------------------------------------------------------------------------- sizes, boxes

@pytest.mark.parametrize("size", ["[0.3, 0.0, 0.1]", "[0.3, -0.2, 0.1]"])
def test_zero_or_negative_size(tiny_sequence, size: str) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    (root / "objects.yaml").write_text(f"classes:\n  block:\n    size: {size}\n")
    err = _error(root)
    assert err.path is not None and err.path.name == "objects.yaml"
    assert err.line == 3, str(err)
    assert "size" in str(err)


@pytest.mark.parametrize(("column", "value"), [("w", "0"), ("h", "-2.5")])
def test_box_with_non_positive_side(tiny_sequence, column: str, value: str) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "boxes.csv", 5, column, value)
    _assert_error(_error(root), "boxes.csv", 5, f"box {column} must be > 0")


@pytest.mark.parametrize("value", ["1.01", "-0.1"])
def test_score_outside_unit_interval(tiny_sequence, value: str) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "boxes.csv", 3, "score", value)
    _assert_error(_error(root), "boxes.csv", 3, "score must be in [0, 1]")


# ----------------------------------------------------------------------------- quaternions

@pytest.mark.parametrize(("file", "line"), [("gt.csv", 3), ("init.csv", 2)])
def test_quaternion_norm_off(tiny_sequence, file: str, line: int) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    path = root / file
    _field(path, line, "qx", "0.5")
    _field(path, line, "qy", "0.5")
    _field(path, line, "qz", "0.5")
    _field(path, line, "qw", "0.51")
    _assert_error(_error(root), file, line, "quaternion", "norm 1.005")


def test_quaternion_slightly_off_is_accepted(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _field(root / "init.csv", 2, "qx", "0")
    _field(root / "init.csv", 2, "qy", "0")
    _field(root / "init.csv", 2, "qz", "0")
    _field(root / "init.csv", 2, "qw", "0.9991")
    seq = load_sequence(root)
    assert seq.init is not None
    np.testing.assert_allclose(seq.init.quat_xyzw[0], [0, 0, 0, 1])


# ----------------------------------------------------------------------------- images

def test_missing_image(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence(images=True)
    (root / "images" / "000003.png").unlink()
    _assert_error(_error(root), "frames.csv", 5, "frame 3 has no image", "images/000003.png",
                  "images/000003.jpg")


def test_images_required_but_absent(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    _assert_error(_error(root, require_images=True), "images", None, "missing")


# ----------------------------------------------------------------------------- other files

def _poses_file(tmp_path: Path, rows: list[str], header: str | None = None) -> Path:
    path = tmp_path / "poses.csv"
    head = header or "frame,timestamp,object_id,class,tx,ty,tz,qx,qy,qz,qw,status"
    path.write_text(head + "\n" + "\n".join(rows) + "\n")
    return path


def test_poses_lost_row_with_values(tmp_path: Path) -> None:
    path = _poses_file(
        tmp_path, ["0,0,1,mug,1,2,3,0,0,0,1,tracking", "1,0.1,1,mug,1,2,3,0,0,0,1,lost"]
    )
    with pytest.raises(InputError) as info:
        read_poses(path)
    _assert_error(info.value, "poses.csv", 3, "lost", "empty pose columns")


def test_poses_tracking_row_without_pose(tmp_path: Path) -> None:
    path = _poses_file(tmp_path, ["0,0,1,mug,,,,,,,,tracking"])
    with pytest.raises(InputError) as info:
        read_poses(path)
    _assert_error(info.value, "poses.csv", 2, "empty", "'tx'")


def test_poses_unknown_status(tmp_path: Path) -> None:
    path = _poses_file(tmp_path, ["0,0,1,mug,1,2,3,0,0,0,1,found"])
    with pytest.raises(InputError) as info:
        read_poses(path)
    _assert_error(info.value, "poses.csv", 2, "status must be one of", "'found'")


def test_poses_incomplete_std_columns(tmp_path: Path) -> None:
    path = _poses_file(
        tmp_path, ["0,0,1,mug,1,2,3,0,0,0,1,tracking,0.1"],
        header="frame,timestamp,object_id,class,tx,ty,tz,qx,qy,qz,qw,status,std_tx",
    )
    with pytest.raises(InputError) as info:
        read_poses(path)
    _assert_error(info.value, "poses.csv", 1, "std columns incomplete", "std_rz")


def test_poses_unknown_class_when_classes_given(tmp_path: Path) -> None:
    path = _poses_file(tmp_path, ["0,0,1,mug,1,2,3,0,0,0,1,tracking"])
    with pytest.raises(InputError) as info:
        read_poses(path, classes={"can": None})
    _assert_error(info.value, "poses.csv", 2, "unknown class 'mug'")


def test_gt_boxes_visible_out_of_range(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    (root / "gt_boxes.csv").write_text(
        "frame,object_id,class,visible,x0,y0,x1,y1,cx,cy,w,h,angle,pcx,pcy,pw,ph,pangle\n"
        "0,0,block,1.5,1,2,3,4,2,3,2,2,0,2,3,2,2,0\n"
    )
    _assert_error(_error(root), "gt_boxes.csv", 2, "visible must be in [0, 1]")
    (root / "gt_boxes.csv").write_text(
        "frame,object_id,class,visible,x0,y0,x1,y1,cx,cy,w,h,angle,pcx,pcy,pw,ph,pangle\n"
        "0,0,block,0.5,5,2,3,4,2,3,2,2,0,2,3,2,2,0\n"
    )
    with pytest.raises(InputError) as info:
        read_gt_boxes(root / "gt_boxes.csv")
    _assert_error(info.value, "gt_boxes.csv", 2, "x0 <= x1")


@pytest.mark.parametrize(
    ("text", "line", "word"),
    [
        ("# c\n1 2 3 4 0 0 0 1\n2 2 3 4 0 0 1\n", 3, "7 fields"),
        ("1 2 3 4 0 0 0 x\n", 1, "not a number"),
        ("1 2 nan 4 0 0 0 1\n", 1, "non-finite"),
        ("1 2 3 4 0 0 0 2\n", 1, "norm"),
    ],
)
def test_tum_errors(tmp_path: Path, text: str, line: int, word: str) -> None:
    path = tmp_path / "traj.txt"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_tum(path)
    _assert_error(info.value, "traj.txt", line, word)


def test_not_utf8(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    root = tiny_sequence()
    (root / "boxes.csv").write_bytes(b"frame,timestamp\xff\xfe\n")
    _assert_error(_error(root), "boxes.csv", None, "utf-8")


# ----------------------------------------------------------------------------- robustness

def test_random_corruption_never_escapes_as_other_exception(tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    """Seeded fuzzing: random edits of every file either load or raise InputError."""
    rng = random.Random(1234)
    base = tiny_sequence("base", images=True)
    names = ["camera.yaml", "objects.yaml", "frames.csv", "boxes.csv", "gt.csv", "init.csv"]
    originals = {n: (base / n).read_text() for n in names}
    junk = [",", "\n", "nan", "-", "1e999", '"', ":", "[", "x", "0", " ", "\t", "#", "{"]
    outcomes = {"ok": 0, "error": 0}
    for _ in range(300):
        name = rng.choice(names)
        text = originals[name]
        chars = list(text)
        for _ in range(rng.randint(1, 3)):
            pos = rng.randrange(len(chars))
            op = rng.random()
            if op < 0.4:
                del chars[pos]
            elif op < 0.8:
                chars.insert(pos, rng.choice(junk))
            else:
                chars[pos] = rng.choice(junk)
        (base / name).write_text("".join(chars))
        try:
            load_sequence(base)
            outcomes["ok"] += 1
        except InputError as err:
            assert err.path is not None
            outcomes["error"] += 1
        (base / name).write_text(originals[name])
    assert outcomes["error"] > 100
