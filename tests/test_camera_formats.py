"""Camera files users have (issue 17): Kalibr camchains, OpenCV interactive-calibration output,
ROS camera_info with a projection matrix that differs from K."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from raptor import camera as camera_mod
from raptor.camera import load_camera
from raptor.errors import InputError

CAMCHAIN = """\
cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [0.9999, 0.0023, 0.0003, -0.1101]
  - [-0.0023, 0.9999, 0.0140, 0.0004]
  - [-0.0003, -0.0140, 0.9999, -0.0008]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05]
  distortion_model: radtan
  intrinsics: [457.587, 456.134, 379.999, 255.238]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
"""


def _write(tmp_path: Path, text: str, name: str = "camera.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_kalibr_camchain_cam0_by_default(tmp_path: Path) -> None:
    cam = load_camera(_write(tmp_path, CAMCHAIN, "camchain.yaml"))
    assert (cam.width, cam.height) == (752, 480)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (458.654, 457.296, 367.215, 248.375)
    np.testing.assert_array_equal(
        cam.dist, [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0.0]
    )


def test_kalibr_camchain_other_camera(tmp_path: Path) -> None:
    p = _write(tmp_path, CAMCHAIN, "camchain.yaml")
    for cam in (load_camera(p, camera="cam1"), load_camera(f"{p}#cam1")):
        assert (cam.fx, cam.cx) == (457.587, 379.999)
        assert cam.dist[3] == -3.55590700e-05
    with pytest.raises(InputError, match=r"no camera 'cam2'.*cam0, cam1"):
        load_camera(p, camera="cam2")


def test_kalibr_single_camera_and_no_distortion(tmp_path: Path) -> None:
    text = ("cam3:\n  camera_model: pinhole\n  distortion_model: none\n"
            "  intrinsics: [500, 501, 320, 240]\n  resolution: [640, 480]\n")
    cam = load_camera(_write(tmp_path, text))
    assert (cam.fx, cam.fy, cam.width) == (500.0, 501.0, 640)
    assert not cam.has_distortion


@pytest.mark.parametrize(
    ("replace", "match"),
    [
        (("distortion_model: radtan", "distortion_model: equidistant"),
         r"distortion model 'equidistant' is not supported"),
        (("camera_model: pinhole", "camera_model: omni"), r"camera model 'omni' is not supported"),
        (("[752, 480]", "[752]"), "resolution must be"),
        (("intrinsics: [458.654, 457.296, 367.215, 248.375]", "intrinsics: [1, 2, 3]"),
         r"intrinsics must be \[fu, fv, pu, pv\]"),
    ],
)
def test_kalibr_refusals(tmp_path: Path, replace: tuple[str, str], match: str) -> None:
    text = CAMCHAIN.replace(*replace, 1)
    with pytest.raises(InputError, match=match) as e:
        load_camera(_write(tmp_path, text))
    assert e.value.line is not None


OPENCV_INTERACTIVE = """\
%YAML:1.0
---
calibrationDate: "Sat Dec 19 10:00:00 2026"
framesCount: 32
cameraResolution: [ 1280, 720 ]
cameraMatrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 9.1e+02, 0., 6.4e+02, 0., 9.12e+02, 3.6e+02, 0., 0., 1. ]
cameraMatrix_std_dev: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ 1.1, 1.2, 0.5, 0.6 ]
dist_coeffs: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.12, 0.05, 1.0e-3, -2.0e-4, 0. ]
dist_coeffs_std_dev: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ 1e-3, 1e-3, 1e-4, 1e-4, 0. ]
avg_reprojection_error: 0.31
"""


def test_opencv_interactive_calibration(tmp_path: Path) -> None:
    cam = load_camera(_write(tmp_path, OPENCV_INTERACTIVE))
    assert (cam.width, cam.height) == (1280, 720)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (910.0, 912.0, 640.0, 360.0)
    np.testing.assert_array_equal(cam.dist, [-0.12, 0.05, 1e-3, -2e-4, 0.0])


def test_opencv_tutorial_keys(tmp_path: Path) -> None:
    text = ("%YAML:1.0\nimage_Width: 640\nimage_Height: 480\nCamera_Matrix: !!opencv-matrix\n"
            "   rows: 3\n   cols: 3\n   dt: d\n"
            "   data: [500., 0., 320., 0., 500., 240., 0., 0., 1.]\n"
            "Distortion_Coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
            "   data: [0.1, 0., 0., 0., 0.]\n")
    cam = load_camera(_write(tmp_path, text))
    assert (cam.width, cam.fx, cam.dist[0]) == (640, 500.0, 0.1)


ROS_INFO = """\
image_width: 640
image_height: 480
camera_name: cam
camera_matrix: {{rows: 3, cols: 3, data: [500.0, 0.0, 320.0, 0.0, 502.0, 240.0, 0.0, 0.0, 1.0]}}
distortion_model: plumb_bob
distortion_coefficients: {{rows: 1, cols: 5, data: {dist}}}
rectification_matrix: {{rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}}
projection_matrix: {{rows: 3, cols: 4, data: [480.0, 0.0, 318.5, 0.0, 0.0, 481.0, 241.5, 0.0,
  0.0, 0.0, 1.0, 0.0]}}
"""


def test_ros_projection_matrix_used_for_rectified_images(tmp_path: Path) -> None:
    """Zero distortion and P != K: the file describes rectified images; P's intrinsics."""
    cam = load_camera(_write(tmp_path, ROS_INFO.format(dist="[0, 0, 0, 0, 0]")))
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (480.0, 481.0, 318.5, 241.5)
    assert not cam.has_distortion


def test_ros_projection_matrix_with_distortion_warns_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Non-zero distortion and P != K: K and D (raw images), and one warning per file."""
    camera_mod._WARNED_P.clear()
    p = _write(tmp_path, ROS_INFO.format(dist="[-0.2, 0.05, 0, 0, 0]"))
    with caplog.at_level(logging.WARNING, logger="raptor.camera"):
        cam = load_camera(p)
        load_camera(p)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (500.0, 502.0, 320.0, 240.0)
    assert cam.dist[0] == -0.2
    warnings = [r for r in caplog.records if "projection_matrix" in r.getMessage()]
    assert len(warnings) == 1


def test_ros_projection_matrix_equal_to_k_is_silent(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    text = ROS_INFO.format(dist="[-0.2, 0, 0, 0, 0]").replace(
        "[480.0, 0.0, 318.5, 0.0, 0.0, 481.0, 241.5", "[500.0, 0.0, 320.0, 0.0, 0.0, 502.0, 240.0")
    with caplog.at_level(logging.WARNING, logger="raptor.camera"):
        cam = load_camera(_write(tmp_path, text))
    assert cam.fx == 500.0 and not caplog.records


def test_camera_error_numbers_are_plain(tmp_path: Path) -> None:
    text = ROS_INFO.format(dist="[0, 0, 0, 0, 0]").replace(
        "0.0, 0.0, 1.0]}", "0.1, 0.0, 1.0]}", 1)
    with pytest.raises(InputError) as e:
        load_camera(_write(tmp_path, text))
    assert "0.1" in str(e.value) and "np.float64" not in str(e.value)


def test_a_folder_source_takes_a_camchain_camera_by_name(tmp_path: Path) -> None:
    import cv2

    from raptor.pipeline.sources import FolderSource

    p = _write(tmp_path, CAMCHAIN, "camchain.yaml")
    images = tmp_path / "images"
    images.mkdir()
    cv2.imwrite(str(images / "0000.png"), np.zeros((480, 752, 3), np.uint8))
    src = FolderSource(images, f"{p}#cam1", fps=10.0)
    assert src.camera == load_camera(p, camera="cam1")
    assert src.camera != load_camera(p)
