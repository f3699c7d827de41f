"""Tests of raptor.camera: projection / undistortion against OpenCV, camera.yaml I/O and errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from raptor.camera import Camera, load_camera, save_camera
from raptor.errors import InputError


def _random_camera(rng: np.random.Generator, distortion: bool = True) -> Camera:
    fx = rng.uniform(300, 900)
    fy = fx * rng.uniform(0.95, 1.05)
    cx = 320 + rng.uniform(-20, 20)
    cy = 240 + rng.uniform(-20, 20)
    dist = None
    if distortion:
        dist = np.array(
            [
                rng.uniform(-0.4, 0.2),  # k1
                rng.uniform(-0.1, 0.2),  # k2
                rng.uniform(-2e-3, 2e-3),  # p1
                rng.uniform(-2e-3, 2e-3),  # p2
                rng.uniform(-0.05, 0.05),  # k3
            ]
        )
    return Camera.from_intrinsics(fx, fy, cx, cy, 640, 480, dist)


def _random_points_in_view(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) camera-frame points within roughly the field of view of the cameras above."""
    z = rng.uniform(0.3, 10.0, n)
    x = rng.uniform(-0.45, 0.45, n) * z
    y = rng.uniform(-0.35, 0.35, n) * z
    return np.stack([x, y, z], axis=-1)


@pytest.mark.parametrize("seed", range(5))
def test_project_matches_opencv(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cam = _random_camera(rng)
    pts = _random_points_in_view(rng, 500)
    ours = cam.project(pts)
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-6, rtol=0)


def test_project_without_distortion_is_pinhole() -> None:
    rng = np.random.default_rng(10)
    cam = _random_camera(rng, distortion=False)
    assert not cam.has_distortion
    pts = _random_points_in_view(rng, 100)
    expected = (pts @ cam.K.T)[:, :2] / pts[:, 2:3]
    np.testing.assert_allclose(cam.project(pts), expected, atol=1e-9)
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, None)
    np.testing.assert_allclose(cam.project(pts), ref.reshape(-1, 2), atol=1e-6)


def test_project_batch_shape_and_behind_camera() -> None:
    cam = _random_camera(np.random.default_rng(1))
    pts = np.zeros((4, 7, 3))
    pts[..., 2] = 2.0
    pts[1, 3, 2] = 0.0
    pts[2, 5, 2] = -1.0
    uv = cam.project(pts)
    assert uv.shape == (4, 7, 2)
    assert np.isnan(uv[1, 3]).all() and np.isnan(uv[2, 5]).all()
    assert np.isfinite(np.delete(uv.reshape(-1, 2), [1 * 7 + 3, 2 * 7 + 5], axis=0)).all()
    np.testing.assert_allclose(uv[0, 0], [cam.cx, cam.cy])
    with pytest.raises(ValueError):
        cam.project(np.zeros((3, 2)))


@pytest.mark.parametrize("seed", range(5))
def test_undistort_points_matches_opencv(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    cam = _random_camera(rng)
    uv = np.stack([rng.uniform(0, 639, 400), rng.uniform(0, 479, 400)], axis=-1)
    ours = cam.undistort_points(uv)
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K, criteria=criteria)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-6)
    # and the ideal normalized coordinates
    ref_n = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.dist, criteria=criteria)
    np.testing.assert_allclose(cam.normalized_from_pixels(uv), ref_n.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize("seed", range(3))
def test_undistort_round_trip(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    cam = _random_camera(rng)
    pts = _random_points_in_view(rng, 300)
    uv = cam.project(pts)
    # the ideal pixels are the pinhole projection
    ideal = (pts @ cam.K.T)[:, :2] / pts[:, 2:3]
    np.testing.assert_allclose(cam.undistort_points(uv), ideal, atol=1e-8)
    # and normalized coordinates re-project to the same pixels
    xy = cam.normalized_from_pixels(uv)
    np.testing.assert_allclose(xy, pts[:, :2] / pts[:, 2:3], atol=1e-10)
    back = cam.project(np.concatenate([xy, np.ones((len(xy), 1))], axis=1))
    np.testing.assert_allclose(back, uv, atol=1e-8)
    rays = cam.ray_from_pixels(uv)
    np.testing.assert_allclose(rays, pts / np.linalg.norm(pts, axis=1, keepdims=True), atol=1e-10)


def test_undistort_without_distortion_is_identity() -> None:
    cam = Camera.from_intrinsics(500, 500, 320, 240, 640, 480)
    uv = np.array([[0.0, 0.0], [100.5, 300.25]])
    np.testing.assert_array_equal(cam.undistort_points(uv), uv)
    np.testing.assert_allclose(cam.normalized_from_pixels(uv), (uv - [320, 240]) / 500)


def test_scaled_camera_matches_resized_image() -> None:
    cam = _random_camera(np.random.default_rng(3))
    half = cam.scaled(320, 240)
    assert (half.width, half.height) == (320, 240)
    pts = _random_points_in_view(np.random.default_rng(4), 50)
    # pixel centres: u_half = (u + 0.5) / 2 - 0.5
    np.testing.assert_allclose(half.project(pts), (cam.project(pts) + 0.5) / 2 - 0.5, atol=1e-9)


def test_in_image() -> None:
    cam = Camera.from_intrinsics(500, 500, 320, 240, 640, 480)
    uv = np.array([[0, 0], [639, 479], [639.5, 10], [-0.1, 10], [np.nan, 3], [5, 5]])
    assert cam.in_image(uv).tolist() == [True, True, False, False, False, True]
    assert cam.in_image(uv, margin=5).tolist() == [False, False, False, False, False, True]


def test_constructor_validation() -> None:
    with pytest.raises(ValueError, match="focal"):
        Camera.from_intrinsics(0, 500, 320, 240, 640, 480)
    with pytest.raises(ValueError, match="size"):
        Camera.from_intrinsics(500, 500, 320, 240, 0, 480)
    with pytest.raises(ValueError, match="4 or 5"):
        Camera.from_intrinsics(500, 500, 320, 240, 640, 480, dist=np.zeros(8))
    cam = Camera.from_intrinsics(500, 500, 320, 240, 640, 480, dist=[0.1, 0.0, 0.0, 0.0])
    assert cam.dist.shape == (5,) and cam.dist[0] == 0.1
    with pytest.raises(ValueError):
        cam.K[0, 0] = 3.0  # read-only


# ---------------------------------------------------------------------- files

OPENCV_YAML = """\
image_width: 640
image_height: 480
camera_name: test
camera_matrix:
  rows: 3
  cols: 3
  data: [615.5, 0, 320.25, 0, 616.0, 241.5, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.1, 0.02, 0.001, -0.0005, 0.0]
rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
"""

ROS_DUMP = """\
header:
  seq: 1
  stamp: {secs: 0, nsecs: 0}
  frame_id: camera
height: 480
width: 640
distortion_model: "plumb_bob"
D: [-0.1, 0.02, 0.001, -0.0005, 0.0]
K: [615.5, 0.0, 320.25, 0.0, 616.0, 241.5, 0.0, 0.0, 1.0]
R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
P: [615.5, 0.0, 320.25, 0.0, 0.0, 616.0, 241.5, 0.0, 0.0, 0.0, 1.0, 0.0]
binning_x: 0
---
"""

OPENCV_FILESTORAGE = """\
%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 615.5, 0., 320.25, 0., 616.0, 241.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.1, 0.02, 1.e-3, -5.e-4, 0. ]
"""


def _write(tmp_path: Path, text: str, name: str = "camera.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text", [OPENCV_YAML, ROS_DUMP, OPENCV_FILESTORAGE])
def test_load_formats(tmp_path: Path, text: str) -> None:
    cam = load_camera(_write(tmp_path, text))
    assert (cam.width, cam.height) == (640, 480)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (615.5, 616.0, 320.25, 241.5)
    np.testing.assert_allclose(cam.dist, [-0.1, 0.02, 0.001, -0.0005, 0.0])


def test_load_defaults_and_short_distortion(tmp_path: Path) -> None:
    base = OPENCV_YAML.split("distortion_model")[0]
    cam = load_camera(_write(tmp_path, base))
    np.testing.assert_array_equal(cam.dist, np.zeros(5))
    assert not cam.has_distortion
    four = base + "distortion_coefficients: {rows: 1, cols: 4, data: [0.1, 0.2, 0.0, 1e-5]}\n"
    cam = load_camera(_write(tmp_path, four))
    np.testing.assert_allclose(cam.dist, [0.1, 0.2, 0.0, 1e-5, 0.0])
    ros2 = "width: 64\nheight: 48\nk: [50, 0, 32, 0, 50, 24, 0, 0, 1]\nd: []\n"
    cam = load_camera(_write(tmp_path, ros2))
    assert cam.width == 64 and not cam.has_distortion


def test_save_load_round_trip(tmp_path: Path) -> None:
    cam = _random_camera(np.random.default_rng(7))
    p = tmp_path / "camera.yaml"
    save_camera(cam, p)
    again = load_camera(p)
    assert again == cam
    text = p.read_text()
    for key in ("image_width", "image_height", "camera_matrix", "distortion_coefficients"):
        assert key in text


def _error(tmp_path: Path, text: str) -> InputError:
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_camera(p)
    assert info.value.path == p
    assert str(p) in str(info.value)
    return info.value


def test_error_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found") as info:
        load_camera(tmp_path / "nope.yaml")
    assert info.value.path == tmp_path / "nope.yaml"


def test_error_malformed_yaml(tmp_path: Path) -> None:
    err = _error(tmp_path, "image_width: 640\nimage_height: 480\ncamera_matrix: [1, 2\nfoo: 3\n")
    assert "malformed YAML" in err.problem
    assert err.line in (4, 5)


def test_error_empty_and_not_mapping(tmp_path: Path) -> None:
    assert "empty" in _error(tmp_path, "# nothing\n").problem
    assert "mapping" in _error(tmp_path, "- 1\n- 2\n").problem


def test_error_missing_keys(tmp_path: Path) -> None:
    err = _error(tmp_path, OPENCV_YAML.replace("image_height: 480\n", ""))
    assert "image height" in err.problem and "image_height" in err.problem
    err = _error(tmp_path, "image_width: 640\nimage_height: 480\n")
    assert "camera_matrix" in err.problem


def test_error_wrong_matrix_size(tmp_path: Path) -> None:
    err = _error(tmp_path, OPENCV_YAML.replace("0, 0, 1]", "0, 0]"))
    assert "declares 3 x 3" in err.problem and err.line == 7
    err = _error(tmp_path, OPENCV_YAML.replace("rows: 3\n  cols: 3", "rows: 2\n  cols: 3"))
    assert err.line is not None
    bad_k = ROS_DUMP.replace("0.0, 0.0, 1.0]\nR", "0.0, 1.0]\nR")
    err = _error(tmp_path, bad_k)
    assert "9 numbers" in err.problem and err.line == 9


def test_error_non_finite(tmp_path: Path) -> None:
    err = _error(tmp_path, OPENCV_YAML.replace("615.5", ".nan"))
    assert "finite" in err.problem and err.line == 7
    err = _error(tmp_path, OPENCV_YAML.replace("0.02", ".inf"))
    assert "finite" in err.problem and err.line == 12
    err = _error(tmp_path, OPENCV_YAML.replace("615.5", "abc"))
    assert "number" in err.problem


def test_error_bad_focal_and_size(tmp_path: Path) -> None:
    err = _error(tmp_path, OPENCV_YAML.replace("616.0", "-616.0"))
    assert "focal" in err.problem and err.line == 7
    err = _error(tmp_path, OPENCV_YAML.replace("image_width: 640", "image_width: 0"))
    assert "positive" in err.problem and err.line == 1
    err = _error(tmp_path, ROS_DUMP.replace("height: 480", "height: -3"))
    assert "positive" in err.problem and err.line == 5
    err = _error(tmp_path, OPENCV_YAML.replace("0, 0, 1]", "0, 0, 2]"))
    assert "form" in err.problem


def test_error_unsupported_distortion(tmp_path: Path) -> None:
    rational = OPENCV_YAML.replace("plumb_bob", "rational_polynomial").replace(
        "cols: 5\n  data: [-0.1, 0.02, 0.001, -0.0005, 0.0]",
        "cols: 8\n  data: [-0.1, 0.02, 0.001, -0.0005, 0.0, 0, 0, 0]",
    )
    err = _error(tmp_path, rational)
    assert "plumb_bob" in err.problem and "rational_polynomial" in err.problem and err.line == 8
    eight = ROS_DUMP.replace("-0.0005, 0.0]", "-0.0005, 0.0, 0.1, 0.0, 0.0]").replace(
        '"plumb_bob"', '""'
    )
    err = _error(tmp_path, eight)
    assert "only plumb_bob" in err.problem and "8" in err.problem and err.line == 8
    err = _error(tmp_path, OPENCV_YAML.replace("plumb_bob", "equidistant"))
    assert "only plumb_bob" in err.problem


def test_skew_camera_project_and_undistort() -> None:
    K = np.array([[600.0, 2.5, 320.0], [0.0, 590.0, 240.0], [0.0, 0.0, 1.0]])
    dist = np.array([-0.2, 0.05, 1e-3, -1e-3, 0.0])
    cam = Camera(K=K, dist=dist, width=640, height=480)
    rng = np.random.default_rng(5)
    pts = _random_points_in_view(rng, 200)
    xy = pts[:, :2] / pts[:, 2:3]
    xy_d = cam.distort_normalized(xy)
    expected = (np.concatenate([xy_d, np.ones((200, 1))], axis=1) @ K.T)[:, :2]
    uv = cam.project(pts)
    np.testing.assert_allclose(uv, expected, atol=1e-9)
    np.testing.assert_allclose(cam.normalized_from_pixels(uv), xy, atol=1e-10)
    np.testing.assert_allclose(cam.K_inv @ K, np.eye(3), atol=1e-12)
