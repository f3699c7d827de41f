"""Tests of raptor.objects: point generation, the built-in library, objects.yaml I/O and errors."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from raptor.cli import main as cli_main
from raptor.errors import InputError
from raptor.objects import (
    CYLINDER_RING_POINTS,
    CameraAttitude,
    FilterNoise,
    ObjectClass,
    builtin_classes,
    load_objects,
    points_from_size,
    save_objects,
)

# ---------------------------------------------------------------------- points


def test_box_points_are_corners() -> None:
    pts = points_from_size((0.3, 0.2, 0.1), None)
    assert pts.shape == (8, 3)
    signs = (-1, 1)
    expected = {(sx * 0.15, sy * 0.1, sz * 0.05) for sx in signs for sy in signs for sz in signs}
    assert {tuple(np.round(p, 12)) for p in pts} == {tuple(np.round(e, 12)) for e in expected}


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_cylinder_points(axis: str) -> None:
    a = "xyz".index(axis)
    size = [0.1, 0.2, 0.3]
    pts = points_from_size(tuple(size), axis)  # type: ignore[arg-type]
    assert pts.shape == (2 * CYLINDER_RING_POINTS, 3)
    others = [i for i in range(3) if i != a]
    radius = 0.5 * max(size[i] for i in others)
    # two rings at the ends of the axis
    levels = np.sort(np.unique(np.round(pts[:, a], 12)))
    np.testing.assert_allclose(levels, [-size[a] / 2, size[a] / 2])
    np.testing.assert_allclose(np.linalg.norm(pts[:, others], axis=1), radius)
    # bounding-box centre at the origin, extents = diameter across and length along the axis
    ext = pts.max(0) - pts.min(0)
    np.testing.assert_allclose(ext[others], 2 * radius, atol=1e-15)
    assert ext[a] == pytest.approx(size[a])
    np.testing.assert_allclose(pts.max(0) + pts.min(0), 0.0, atol=1e-15)


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    return Rotation.from_rotvec(axis * angle).as_matrix()


@pytest.mark.parametrize("name", ["quadrotor", "bottle", "can"])
def test_cylinder_outline_invariant_under_rotation_about_axis(name: str) -> None:
    """Turning a symmetric class about its axis leaves the projected outline (the min-area box of
    the projected points) unchanged up to the ring discretisation."""
    cls = builtin_classes()[name]
    assert cls.symmetry_axis is not None
    rng = np.random.default_rng(0)
    K = np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])
    scale = 4.0 * max(cls.size)
    for _ in range(10):
        R = Rotation.random(random_state=rng).as_matrix()
        t = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(4, 8)]) * scale
        boxes = []
        extents = []
        for angle in np.linspace(0, 2 * np.pi, 13):
            R_sym = R @ _rotation_about(cls.symmetry_axis, angle)
            p_cam = cls.points @ R_sym.T + t
            uv = (p_cam @ K.T)[:, :2] / p_cam[:, 2:3]
            (cx, cy), (w, h), _ = cv2.minAreaRect(uv.astype(np.float32))
            boxes.append([cx, cy, max(w, h), min(w, h)])
            extents.append(np.concatenate([uv.min(0), uv.max(0)]))
        boxes_a = np.array(boxes)
        extents_a = np.array(extents)
        size_px = boxes_a[:, 2].mean()
        # ring of 16 points: the outline of the polygon differs from the circle by 1 - cos(pi/16)
        tol = 0.03 * size_px
        assert np.ptp(boxes_a, axis=0).max() < tol
        assert np.ptp(extents_a, axis=0).max() < tol
    # control: viewed across the axis, the 8 corners of the same box change width by ~sqrt(2)
    # when turned by 45 degrees about it, the cylinder points do not
    box = ObjectClass.from_size("box", cls.size, None)
    a = cls.symmetry_axis
    to_vertical = Rotation.align_vectors([[0.0, 1.0, 0.0]], [a])[0].as_matrix()
    t = np.array([0.0, 0.0, 5 * scale])

    def u_width(points: np.ndarray, angle: float) -> float:
        p_cam = points @ (to_vertical @ _rotation_about(a, angle)).T + t
        uv = (p_cam @ K.T)[:, :2] / p_cam[:, 2:3]
        return float(np.ptp(uv[:, 0]))

    w_box = [u_width(box.points, angle) for angle in (0.0, np.pi / 4)]
    w_cyl = [u_width(cls.points, angle) for angle in (0.0, np.pi / 4)]
    assert w_box[1] > 1.3 * w_box[0]
    assert abs(w_cyl[1] - w_cyl[0]) < 0.03 * w_cyl[0]


# ---------------------------------------------------------------------- built-in library

EXPECTED_CLASSES = {
    "quadrotor", "bottle", "bowl", "camera", "can", "laptop", "mug", "person", "car"
}


def test_builtin_library_contents() -> None:
    lib = builtin_classes()
    assert set(lib) >= EXPECTED_CLASSES
    for name, cls in lib.items():
        assert cls.name == name
        assert cls.points.ndim == 2 and cls.points.shape[1] == 3 and len(cls.points) >= 3
        np.testing.assert_allclose(cls.points.max(0) + cls.points.min(0), 0.0, atol=1e-9)
        assert all(s > 0 for s in cls.size)
        assert cls.aspect_ratio is not None and 0 < cls.aspect_ratio[0] <= cls.aspect_ratio[1]
        assert len(cls.noise.meas_std) == 5 and min(cls.noise.meas_std) > 0
    quad = lib["quadrotor"]
    assert quad.size == (0.27, 0.27, 0.13)
    assert quad.symmetry == "z" and quad.up == "z"
    assert quad.points.shape == (2 * CYLINDER_RING_POINTS, 3)
    assert quad.dynamics == "quadrotor"
    assert quad.aspect_ratio == (1.0, 5.0)
    np.testing.assert_array_equal(quad.symmetry_axis, [0, 0, 1])
    for name in ("bottle", "bowl", "can"):
        assert lib[name].symmetry == "y" and lib[name].up == "y"
        np.testing.assert_array_equal(lib[name].up_axis, [0, 1, 0])
    for name in ("bottle", "bowl", "camera", "can", "laptop", "mug"):
        assert lib[name].dynamics == "static"
        assert lib[name].noise.accel_std < quad.noise.accel_std
    assert lib["mug"].symmetry is None and lib["mug"].symmetry_axis is None
    assert lib["laptop"].points.shape == (12, 3)
    assert 20 <= len(lib["mug"].points) <= 50
    bounds = {
        "person": (0.1, 0.4),
        "bowl": (0.5, 2.0),
        "mug": (0.2, 1.3),
        "laptop": (0.3, 3.0),
        "bottle": (0.1, 1.0),
    }
    for name, b in bounds.items():
        assert lib[name].aspect_ratio == b


def test_laptop_is_an_open_l_shape() -> None:
    lap = builtin_classes()["laptop"]
    pts = lap.points
    y = pts[:, 1]
    # 8 base corners at the bottom of the bounding box, the lid's 4 top corners near the top
    low = y < y.min() + 0.03
    assert low.sum() == 8 and (~low).sum() == 4
    lid = pts[~low]
    assert np.all(lid[:, 1] > y.max() - 0.01)
    # the lid's top edge is behind the base (open beyond 90 degrees), at the back (-z)
    assert lid[:, 2].max() < pts[low][:, 2].min() + 0.02


def test_mug_has_handle_on_one_side() -> None:
    mug = builtin_classes()["mug"]
    x = mug.points[:, 0]
    # the handle makes the x extent larger than the z extent (body diameter)
    assert mug.size[0] > mug.size[2] + 0.02
    handle = mug.points[x > x.max() - 1e-9]
    assert len(handle) >= 4


def test_builtin_classes_cached_and_copied() -> None:
    a = builtin_classes()
    a.pop("quadrotor")
    b = builtin_classes()
    assert "quadrotor" in b
    assert b["bottle"] is builtin_classes()["bottle"]
    with pytest.raises(ValueError):
        b["bottle"].points[0, 0] = 1.0


# ---------------------------------------------------------------------- objects.yaml


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "objects.yaml"
    p.write_text(text)
    return p


def test_load_contract_example(tmp_path: Path) -> None:
    p = _write(
        tmp_path,
        """\
classes:
  drone:
    size: [0.30, 0.30, 0.10]
    symmetry: z
    up: z
    dynamics: constant_velocity
  block:
    size: [0.1, 0.2, 0.3]
    symmetry: none
  tri:
    vertices: [[-1, -1, -1], [1, 1, -1], [0, 0, 1]]
    noise: {accel_std: 0.5}
""",
    )
    classes = load_objects(p)
    assert list(classes) == ["drone", "block", "tri"]
    drone = classes["drone"]
    assert drone.points.shape == (32, 3) and drone.size == (0.3, 0.3, 0.1)
    assert drone.up == "z" and drone.symmetry == "z"
    block = classes["block"]
    assert block.points.shape == (8, 3) and block.symmetry is None and block.up is None
    assert block.dynamics == "constant_velocity" and block.noise == FilterNoise()
    tri = classes["tri"]
    assert tri.size == (2.0, 2.0, 2.0) and tri.points.shape == (3, 3)
    assert tri.noise == replace(FilterNoise(), accel_std=0.5)


def test_base_and_overrides(tmp_path: Path) -> None:
    p = _write(
        tmp_path,
        """\
classes:
  drone:
    base: quadrotor
    size: [0.5, 0.5, 0.2]
    noise:
      meas_std: [1, 1, 1, 1, 0.01]
  flat_drone:
    base: quadrotor
    symmetry: none
  my_mug:
    base: mug
    dynamics: constant_velocity
    aspect_ratio: null
    mesh: meshes/mug.obj
  plain:
    base: bottle
""",
    )
    lib = builtin_classes()
    classes = load_objects(p)
    drone = classes["drone"]
    assert drone.name == "drone" and drone.size == (0.5, 0.5, 0.2)
    assert drone.symmetry == "z" and drone.points.shape == (32, 3)
    np.testing.assert_allclose(np.ptp(drone.points, axis=0), [0.5, 0.5, 0.2])
    # deep merge: meas_std replaced, the rest of the noise from the base
    assert drone.noise.meas_std == (1.0, 1.0, 1.0, 1.0, 0.01)
    assert drone.noise.accel_std == lib["quadrotor"].noise.accel_std
    assert drone.noise.init_pos_std == lib["quadrotor"].noise.init_pos_std
    # changing the symmetry of a size-based base regenerates its points
    flat = classes["flat_drone"]
    assert flat.symmetry is None and flat.points.shape == (8, 3)
    # vertices are inherited
    mug = classes["my_mug"]
    np.testing.assert_array_equal(mug.points, lib["mug"].points)
    assert mug.dynamics == "constant_velocity" and mug.aspect_ratio is None
    assert mug.mesh == str(tmp_path / "meshes" / "mug.obj")
    plain = classes["plain"]
    assert plain == replace(lib["bottle"], name="plain")


def test_save_load_round_trip(tmp_path: Path) -> None:
    lib = builtin_classes()
    custom = ObjectClass.from_vertices(
        "wedge",
        np.array([[-0.1, -0.05, -0.2], [0.1, -0.05, -0.2], [0.0, 0.05, 0.2], [0.03, 0.0, 0.1]]),
        up="-y",
        dynamics="heading",
        noise=FilterNoise(
            meas_std=(1.5, 1.5, 2.5, 2.5, 0.03), accel_std=0.123456789, shape_angle_gain=0.75
        ),
        mesh=str(tmp_path / "wedge.obj"),
    )
    odd = ObjectClass.from_size("odd", (0.1, 0.3, 0.2), "x", aspect_ratio=(0.25, 4.0))
    classes = {**lib, "wedge": custom, "odd": odd}
    p = tmp_path / "out" / "objects.yaml"
    p.parent.mkdir()
    save_objects(classes, p)
    text = p.read_text()
    assert "base:" not in text
    again = load_objects(p)
    assert list(again) == list(classes)
    for name in classes:
        assert again[name] == classes[name], name
    # sized classes are written as size, vertex classes as vertices
    saved = load_objects(p)
    assert saved["quadrotor"].from_size_points and not saved["laptop"].from_size_points
    # an iterable of classes works too
    save_objects([odd], p)
    assert load_objects(p) == {"odd": odd}


def test_equality_and_hash() -> None:
    a = ObjectClass.from_size("a", (1.0, 2.0, 3.0))
    b = ObjectClass.from_size("a", (1.0, 2.0, 3.0))
    assert a == b and hash(a) == hash(b)
    assert a != replace(a, dynamics="static")
    assert a != ObjectClass.from_size("a", (1.0, 2.0, 3.0), "z")


def test_constructor_validation() -> None:
    with pytest.raises(ValueError):
        ObjectClass.from_size("a", (0.0, 1.0, 1.0))
    with pytest.raises(ValueError):
        ObjectClass.from_size("a", (1.0, 1.0, 1.0), "w")
    with pytest.raises(ValueError):
        ObjectClass.from_size("a b", (1.0, 1.0, 1.0))
    # vertices in any object frame: the bounding-box centre becomes the class's centre
    off = ObjectClass.from_vertices("a", np.array([[0, 0, 0], [1, 1, 1], [2, 0, 1.0]]))
    assert off.centre == (1.0, 0.5, 0.5) and not off.is_centred
    np.testing.assert_array_equal(off.vertices, [[0, 0, 0], [1, 1, 1], [2, 0, 1.0]])
    with pytest.raises(ValueError):
        FilterNoise(meas_std=(1, 1, 1, 1, 0))  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        FilterNoise(accel_std=-1.0)


# ---------------------------------------------------------------------- errors


def _error(tmp_path: Path, text: str) -> InputError:
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_objects(p)
    assert info.value.path == p and str(p) in str(info.value)
    return info.value


GOOD = """\
classes:
  a:
    size: [0.1, 0.2, 0.3]
  b:
    vertices: [[-1, -1, -1], [1, 1, -1], [0, 0, 1]]
"""


def test_good_file_loads(tmp_path: Path) -> None:
    assert set(load_objects(_write(tmp_path, GOOD))) == {"a", "b"}


def test_error_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        load_objects(tmp_path / "objects.yaml")


def test_error_malformed_yaml(tmp_path: Path) -> None:
    err = _error(tmp_path, "classes:\n  a:\n    size: [0.1, 0.2\n  b: {\n")
    assert "malformed YAML" in err.problem and err.line is not None and err.line >= 3


def test_error_structure(tmp_path: Path) -> None:
    assert "classes" in _error(tmp_path, "things:\n  a: 1\n").problem
    assert "classes" in _error(tmp_path, "classes:\n").problem
    assert "empty" in _error(tmp_path, "# nothing\n").problem
    err = _error(tmp_path, "classes:\n  a:\n    size: [1, 1, 1]\n  a:\n    size: [1, 1, 1]\n")
    assert "duplicate" in err.problem and err.line == 4
    err = _error(tmp_path, "classes:\n  'a b':\n    size: [1, 1, 1]\n")
    assert "class name" in err.problem and err.line == 2


def test_error_unknown_base(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD + "  c:\n    base: helicopter\n")
    assert "unknown base class 'helicopter'" in err.problem and "quadrotor" in err.problem
    assert err.line == 7


def test_error_unknown_keys(tmp_path: Path) -> None:
    text = GOOD.replace("    size: [0.1, 0.2, 0.3]", "    size: [0.1, 0.2, 0.3]\n    colour: red")
    err = _error(tmp_path, text)
    assert "unknown key 'colour'" in err.problem and err.line == 4
    err = _error(tmp_path, GOOD + "  c:\n    base: mug\n    noise: {accel: 1}\n")
    assert "unknown noise key 'accel'" in err.problem and err.line == 8


def test_error_bad_size(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace("[0.1, 0.2, 0.3]", "[0.1, 0, 0.3]"))
    assert "size along y must be positive" in err.problem and err.line == 3
    err = _error(tmp_path, GOOD.replace("[0.1, 0.2, 0.3]", "[0.1, -0.2, 0.3]"))
    assert "positive" in err.problem
    err = _error(tmp_path, GOOD.replace("[0.1, 0.2, 0.3]", "[0.1, 0.2]"))
    assert "3 extents" in err.problem and err.line == 3
    err = _error(tmp_path, GOOD.replace("[0.1, 0.2, 0.3]", "[0.1, .nan, 0.3]"))
    assert "finite" in err.problem


def test_error_bad_symmetry_and_up(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace("  b:\n", "    symmetry: w\n  b:\n"))
    assert "bad symmetry 'w'" in err.problem and err.line == 4
    err = _error(tmp_path, GOOD.replace("  b:\n", "    up: sideways\n  b:\n"))
    assert "bad up 'sideways'" in err.problem and err.line == 4
    text = GOOD.replace("  b:\n", "    up: -y\n    symmetry: Z\n  b:\n")
    ok = load_objects(_write(tmp_path, text))
    assert ok["a"].up == "-y" and ok["a"].symmetry == "z"
    np.testing.assert_array_equal(ok["a"].up_axis, [0, -1, 0])


def test_camera_attitude_key_default_and_round_trip(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace("  b:\n", "    camera_attitude: tilted\n  b:\n"))
    assert "bad camera_attitude 'tilted'" in err.problem and err.line == 4
    assert "no_roll" in err.problem and "level" in err.problem
    text = GOOD.replace("  b:\n", "    camera_attitude: LEVEL\n  b:\n")
    ok = load_objects(_write(tmp_path, text))
    assert ok["a"].camera_attitude == CameraAttitude.LEVEL
    assert ok["b"].camera_attitude is None
    # without the key: level for quadrotor dynamics (it needs the world's up), else no roll
    lib = builtin_classes()
    assert lib["quadrotor"].assumed_camera_attitude == CameraAttitude.LEVEL
    assert lib["mug"].assumed_camera_attitude == CameraAttitude.NO_ROLL
    assert ok["a"].assumed_camera_attitude == CameraAttitude.LEVEL
    save_objects(ok, tmp_path / "out.yaml")
    back = load_objects(tmp_path / "out.yaml")
    assert back == ok and back["a"].camera_attitude == CameraAttitude.LEVEL
    with pytest.raises(ValueError, match="camera_attitude"):
        replace(lib["mug"], camera_attitude="sideways")


def test_error_bad_vertices(tmp_path: Path) -> None:
    two = GOOD.replace("[[-1, -1, -1], [1, 1, -1], [0, 0, 1]]", "[[-1, -1, -1], [1, 1, 1]]")
    err = _error(tmp_path, two)
    assert "at least 3" in err.problem and err.line == 5
    err = _error(tmp_path, GOOD.replace("[0, 0, 1]]", "[0, .inf, 1]]"))
    assert "finite" in err.problem and err.line == 5
    err = _error(tmp_path, GOOD.replace("[0, 0, 1]]", "[0, 1]]"))
    assert "vertex 2" in err.problem
    # not centred on their bounding box: accepted, the centre (0, 0, 1) kept as the class's offset
    shifted = load_objects(_write(tmp_path, GOOD.replace("[0, 0, 1]]", "[0, 0, 3]]")))["b"]
    assert shifted.centre == (0.0, 0.0, 1.0)
    np.testing.assert_array_equal(shifted.points, [[-1, -1, -2], [1, 1, -2], [0, 0, 2]])
    err = _error(tmp_path, GOOD.replace("[0, 0, 1]]", "[0, 0, -1]]"))
    assert "zero size along z" in err.problem
    # within the tolerance (1e-6 of the size) the vertices are accepted
    near = GOOD.replace("[0, 0, 1]]", "[0, 0, 1.000001]]")
    near_cls = load_objects(_write(tmp_path, near))["b"]
    assert near_cls.points.shape == (3, 3) and near_cls.is_centred


def test_error_size_and_vertices(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD.replace("  b:\n", "    vertices: [[0, 0, 0]]\n  b:\n"))
    assert "exactly one of size and vertices" in err.problem and err.line == 4
    err = _error(tmp_path, GOOD + "  c:\n    symmetry: z\n")
    assert "missing size or vertices" in err.problem and err.line == 6
    err = _error(tmp_path, GOOD + "  c:\n")
    assert "empty" in err.problem and err.line == 6


def test_error_bad_noise_and_aspect(tmp_path: Path) -> None:
    err = _error(tmp_path, GOOD + "  c:\n    base: mug\n    noise: {meas_std: [1, 2, 3]}\n")
    assert "meas_std must have 5" in err.problem and err.line == 8
    err = _error(tmp_path, GOOD + "  c:\n    base: mug\n    noise: {accel_std: -1}\n")
    assert ">= 0" in err.problem
    err = _error(tmp_path, GOOD + "  c:\n    base: mug\n    aspect_ratio: [2, 1]\n")
    assert "aspect_ratio" in err.problem and err.line == 8


# ---------------------------------------------------------------------- CLI


def test_cli_classes_lists_builtin(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["classes"]) == 0
    out = capsys.readouterr().out
    for name in EXPECTED_CLASSES:
        assert name in out
    line = next(row for row in out.splitlines() if row.split()[:1] == ["laptop"])
    assert "12" in line.split()


def test_cli_classes_with_objects_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = _write(tmp_path, GOOD)
    assert cli_main(["classes", "--objects", str(p)]) == 0
    out = capsys.readouterr().out
    assert "a" in out.split() and "b" in out.split() and "quadrotor" not in out
    bad = _write(tmp_path, "classes:\n  a:\n    size: [0, 1, 1]\n")
    assert cli_main(["classes", "--objects", str(bad)]) == 2
    assert "line 3" in capsys.readouterr().err


def test_shape_angle_gain_per_class(tmp_path: Path) -> None:
    lib = builtin_classes()
    # round tabletop classes inflate the angle variance of near-square boxes, the quadrotor not
    assert lib["bowl"].noise.shape_angle_gain == 1.0
    assert lib["quadrotor"].noise.shape_angle_gain == 0.0
    p = _write(
        tmp_path,
        """\
classes:
  round_drone:
    base: quadrotor
    noise:
      shape_angle_gain: 0.5
""",
    )
    drone = load_objects(p)["round_drone"]
    assert drone.noise.shape_angle_gain == 0.5
    assert drone.noise.accel_std == lib["quadrotor"].noise.accel_std
    with pytest.raises(ValueError):
        FilterNoise(shape_angle_gain=-1.0)
