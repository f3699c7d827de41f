"""Shared pytest fixtures.

``tiny_sequence`` is a factory that writes a small, valid sequence directory by hand (plain text,
independent of raptor's writers) and returns its path::

    def test_something(tiny_sequence):
        seq = tiny_sequence()                       # 5 frames, boxes/init/gt, no images
        seq = tiny_sequence("other", n_frames=8, images=True, gt=False)

The sequence: a 640x480 pinhole camera (fx = fy = 500, cx = 319.5, cy = 239.5, no distortion), one
class ``block`` (``size: [0.3, 0.2, 0.1]``, ``symmetry: none``, so its points are the 8 box
corners) and one object, ``object_id`` 0, moving in front of the camera at about 3 m and turning
about its z axis, at 10 fps. boxes.csv holds the exact (noise-free) minimum-area rectangles of
the projected corners (computed with OpenCV), with score 0.9; init.csv holds the ground truth at
frame 0. Constants describing it are available as attributes of the factory
(``tiny_sequence.FX`` ...), and ``tiny_sequence.lines(path)`` reads a file's lines for editing.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

# CI runs the property tests on a fixed set of examples (derandomize), so a CI result does not
# depend on the run; locally hypothesis explores new random examples each time.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

TINY_WIDTH, TINY_HEIGHT = 640, 480
TINY_FX = TINY_FY = 500.0
TINY_CX, TINY_CY = 319.5, 239.5
TINY_SIZE = (0.3, 0.2, 0.1)
TINY_FPS = 10.0

CAMERA_YAML = f"""\
image_width: {TINY_WIDTH}
image_height: {TINY_HEIGHT}
camera_matrix:
  rows: 3
  cols: 3
  data: [{TINY_FX}, 0.0, {TINY_CX}, 0.0, {TINY_FY}, {TINY_CY}, 0.0, 0.0, 1.0]
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
"""

OBJECTS_YAML = f"""\
classes:
  block:
    size: [{TINY_SIZE[0]}, {TINY_SIZE[1]}, {TINY_SIZE[2]}]
    symmetry: none
    up: z
    dynamics: constant_velocity
"""


def tiny_pose(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth pose of object 0 at frame ``k``: ``p_cam_obj (3,)``, ``q_cam_obj (4,)`` xyzw
    (a rotation of 0.1 k rad about the object's z axis, after tilting 0.3 rad about x)."""
    p = np.array([0.05 * k - 0.1, 0.02 * k, 3.0 + 0.05 * k])
    yaw, tilt = 0.1 * k, 0.3
    qz = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    qx = np.array([math.sin(tilt / 2), 0.0, 0.0, math.cos(tilt / 2)])
    # q = qx * qz (Hamilton, xyzw)
    x1, y1, z1, w1 = qx
    x2, y2, z2, w2 = qz
    q = np.array([
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    ])
    return p, q


def tiny_box(k: int) -> np.ndarray:
    """Exact angled box ``[cx, cy, w, h, angle]`` (px, rad) of object 0 at frame ``k``: the
    cv2.minAreaRect of the projected 8 corners."""
    import cv2

    p, q = tiny_pose(k)
    hx, hy, hz = (s / 2 for s in TINY_SIZE)
    corners = np.array([[sx * hx, sy * hy, sz * hz]
                        for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    rvec, _ = cv2.Rodrigues(_matrix(q))
    K = np.array([[TINY_FX, 0, TINY_CX], [0, TINY_FY, TINY_CY], [0, 0, 1]])
    uv, _ = cv2.projectPoints(corners, rvec, p, K, np.zeros(5))
    (cx, cy), (w, h), deg = cv2.minAreaRect(uv.reshape(-1, 2).astype(np.float32))
    return np.array([cx, cy, w, h, math.radians(deg)])


def _matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def write_tiny_sequence(
    root: Path,
    *,
    n_frames: int = 5,
    boxes: bool = True,
    init: bool = True,
    gt: bool = True,
    images: bool = False,
) -> Path:
    """Write the tiny sequence described in the module docstring to ``root``; return ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "camera.yaml").write_text(CAMERA_YAML)
    (root / "objects.yaml").write_text(OBJECTS_YAML)
    ts = [k / TINY_FPS for k in range(n_frames)]
    (root / "frames.csv").write_text(
        "frame,timestamp\n" + "".join(f"{k},{t!r}\n" for k, t in enumerate(ts))
    )
    if boxes:
        rows = []
        for k in range(n_frames):
            b = tiny_box(k)
            vals = ",".join(f"{v!r}" for v in b.tolist())
            rows.append(f"{k},{ts[k]!r},0,block,{vals},0.9\n")
        (root / "boxes.csv").write_text(
            "frame,timestamp,object_id,class,cx,cy,w,h,angle,score\n" + "".join(rows)
        )
    if gt:
        rows = []
        for k in range(n_frames):
            p, q = tiny_pose(k)
            vals = ",".join(f"{v!r}" for v in (*p.tolist(), *q.tolist()))
            rows.append(f"{k},{ts[k]!r},0,block,{vals}\n")
        (root / "gt.csv").write_text(
            "frame,timestamp,object_id,class,tx,ty,tz,qx,qy,qz,qw\n" + "".join(rows)
        )
    if init:
        p, q = tiny_pose(0)
        vals = ",".join(f"{v!r}" for v in (*p.tolist(), *q.tolist()))
        (root / "init.csv").write_text(
            f"object_id,class,frame,tx,ty,tz,qx,qy,qz,qw\n0,block,0,{vals}\n"
        )
    if images:
        import cv2

        (root / "images").mkdir(exist_ok=True)
        img = np.zeros((TINY_HEIGHT, TINY_WIDTH, 3), dtype=np.uint8)
        for k in range(n_frames):
            cv2.imwrite(str(root / "images" / f"{k:06d}.png"), img)
    return root


class TinySequenceFactory:
    """Callable returned by the ``tiny_sequence`` fixture (see the module docstring)."""

    WIDTH, HEIGHT = TINY_WIDTH, TINY_HEIGHT
    FX, FY, CX, CY = TINY_FX, TINY_FY, TINY_CX, TINY_CY
    SIZE = TINY_SIZE
    FPS = TINY_FPS
    CLASS = "block"
    pose: Callable[[int], tuple[np.ndarray, np.ndarray]] = staticmethod(tiny_pose)
    box: Callable[[int], np.ndarray] = staticmethod(tiny_box)

    def __init__(self, tmp_path: Path):
        self._tmp = tmp_path

    def __call__(self, name: str = "seq", **kwargs: object) -> Path:
        """Write the sequence to ``tmp_path / name`` (kwargs of :func:`write_tiny_sequence`)."""
        return write_tiny_sequence(self._tmp / name, **kwargs)  # type: ignore[arg-type]

    @staticmethod
    def lines(path: Path) -> list[str]:
        """The lines of a text file, without line endings."""
        return path.read_text().splitlines()

    @staticmethod
    def write_lines(path: Path, lines: list[str]) -> None:
        path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def tiny_sequence(tmp_path: Path) -> TinySequenceFactory:
    """Factory writing a minimal valid sequence directory under ``tmp_path``."""
    return TinySequenceFactory(tmp_path)
