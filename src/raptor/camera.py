"""Pinhole camera with plumb_bob distortion: projection, undistortion and camera.yaml I/O.

Conventions
-----------
* Camera frame: OpenCV (x right, y down, z forward), metres.
* Pixels: ``u`` = column, ``v`` = row in the raw (distorted) image; integer coordinates are pixel
  centres, so the image spans ``[0, W-1] x [0, H-1]``.
* Distortion: OpenCV / ROS ``plumb_bob`` with coefficients ``[k1, k2, p1, p2, k3]``. For normalized
  coordinates ``(x, y) = (X/Z, Y/Z)`` and ``r2 = x^2 + y^2``::

      radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3
      x_d = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
      y_d = y radial + p1 (r2 + 2 y^2) + 2 p2 x y
      [u, v, 1]^T = K [x_d, y_d, 1]^T

  This is exactly what ``cv2.projectPoints`` computes for 5 coefficients.

camera.yaml
-----------
The OpenCV calibration / ROS ``camera_info`` layout::

    image_width: 640
    image_height: 480
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob                     # optional
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}   # optional

A dump of a ROS ``sensor_msgs/CameraInfo`` message (``width``, ``height``, ``K`` (9), ``D``,
``distortion_model``, ``P`` (12); ROS 2's lower-case ``k``/``d``/``p`` too) is also accepted. Other
keys (``camera_name``, ``rectification_matrix``, ``header`` ...) are ignored.

``projection_matrix`` / ``P``: when its left 3 x 3 block differs from the camera matrix and the
distortion is all zero, the file describes *rectified* images and P's intrinsics (fx', fy', cx',
cy') are used (its translation column, a stereo baseline, is ignored). With non-zero distortion the
camera matrix and distortion (raw images) are used and a warning is logged once per file.

Also read (see docs/FORMAT.md):

* OpenCV's ``interactive-calibration`` output (``cameraResolution: [w, h]``, ``cameraMatrix``,
  ``dist_coeffs``; ``%YAML:1.0`` and ``!!opencv-matrix`` tags) and the OpenCV tutorial's keys
  (``image_Width``, ``image_Height``, ``Camera_Matrix``, ``Distortion_Coefficients``).
* A Kalibr camchain (``cam0: {camera_model: pinhole, intrinsics: [fu, fv, pu, pv],
  distortion_model: radtan, distortion_coeffs: [k1, k2, r1, r2], resolution: [w, h]}``): ``cam0``
  (or the only camera) unless another is named, ``load_camera(path, camera="cam1")`` or the path
  ``camchain.yaml#cam1``. ``radtan`` becomes plumb_bob ``[k1, k2, r1, r2, 0]``; ``none`` zero
  distortion; other models (``equidistant``, ``fov``, ``omni`` ...) are refused.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml

from raptor._yaml import (
    as_float_list,
    as_float_rows,
    as_int,
    is_null,
    line_of,
    mapping_items,
    read_yaml_node,
    scalar_text,
)
from raptor.errors import InputError, nums

__all__ = ["Camera", "camera_file", "load_camera", "save_camera"]

#: Distortion model names accepted as plumb_bob (5-coefficient Brown-Conrady).
_PLUMB_BOB_NAMES = frozenset({"plumb_bob", "radtan", "radial-tangential", "brown"})

#: Keys of a camera matrix (OpenCV / ROS / ROS 2 / OpenCV interactive-calibration / tutorial).
_K_KEYS = ("camera_matrix", "K", "k", "cameraMatrix", "Camera_Matrix")
#: Keys of the distortion coefficients, in the same order.
_D_KEYS = ("distortion_coefficients", "D", "d", "dist_coeffs", "Distortion_Coefficients")
#: Keys of the projection matrix (ROS camera_info), 3 x 4.
_P_KEYS = ("projection_matrix", "P", "p")
#: A Kalibr camchain's camera keys.
_KALIBR_CAM = re.compile(r"^cam\d+$")

_log = logging.getLogger(__name__)
#: Files whose projection-matrix warning was logged (once per file).
_WARNED_P: set[str] = set()

#: Iterations of the Newton inverse in :meth:`Camera.undistort_points`.
_UNDISTORT_MAX_ITER = 20
_UNDISTORT_TOL = 1e-14


def _intrinsics_problem(K: np.ndarray, dist: np.ndarray, width: int, height: int) -> str | None:
    """Describe what is wrong with a set of intrinsics, or return None when they are valid."""
    if K.shape != (3, 3):
        return f"camera matrix must be 3 x 3, got shape {K.shape}"
    if not np.all(np.isfinite(K)):
        return "camera matrix has non-finite values"
    if dist.shape != (5,):
        return f"distortion must have 4 or 5 plumb_bob coefficients, got {dist.size}"
    if not np.all(np.isfinite(dist)):
        return "distortion coefficients have non-finite values"
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        return f"focal lengths must be positive, got fx={K[0, 0]:g}, fy={K[1, 1]:g}"
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        return "camera matrix must have the form [fx, s, cx; 0, fy, cy; 0, 0, 1]"
    if width <= 0 or height <= 0:
        return f"image size must be positive, got {width} x {height}"
    return None


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated pinhole camera with plumb_bob distortion.

    Attributes:
        K: (3, 3) camera matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` (pixels; skew ``s``
            is normally 0).
        dist: (5,) plumb_bob coefficients ``[k1, k2, p1, p2, k3]``; a 4-vector is padded with
            ``k3 = 0``.
        width: image width in pixels.
        height: image height in pixels.

    The arrays are copied to float64 and made read-only. Invalid intrinsics raise ``ValueError``
    (the file reader reports them as :class:`~raptor.errors.InputError` first).
    """

    K: np.ndarray
    dist: np.ndarray
    width: int
    height: int

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=np.float64)
        dist = np.array(self.dist, dtype=np.float64).reshape(-1)
        if dist.size == 4:
            dist = np.concatenate([dist, [0.0]])
        width, height = int(self.width), int(self.height)
        problem = _intrinsics_problem(K, dist, width, height)
        if problem is not None:
            raise ValueError(problem)
        K.setflags(write=False)
        dist.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "height", height)

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_intrinsics(
        cls,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        dist: np.ndarray | tuple[float, ...] | list[float] | None = None,
    ) -> Camera:
        """Build a camera from focal lengths and principal point (pixels); ``dist`` defaults to
        zero distortion."""
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        d = np.zeros(5) if dist is None else np.asarray(dist, dtype=np.float64)
        return cls(K=K, dist=d, width=width, height=height)

    def scaled(self, width: int, height: int) -> Camera:
        """The same camera for an image resized to ``width x height`` pixels.

        Focal lengths scale with the image; the principal point scales about the pixel-centre
        convention (``u' = (u + 0.5) * s - 0.5``). Distortion acts on normalized coordinates and is
        unchanged.
        """
        sx = width / self.width
        sy = height / self.height
        K = self.K.copy()
        K[0, 0] *= sx
        K[0, 1] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return Camera(K=K, dist=self.dist.copy(), width=width, height=height)

    # ------------------------------------------------------------------ properties

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @cached_property
    def has_distortion(self) -> bool:
        """True when any distortion coefficient is non-zero (then the polynomial is skipped)."""
        return bool(np.any(self.dist != 0.0))

    @cached_property
    def _K2(self) -> np.ndarray:
        """(2, 2) upper-left block of K: [[fx, s], [0, fy]]."""
        out = np.ascontiguousarray(self.K[:2, :2])
        out.setflags(write=False)
        return out

    @cached_property
    def _f2(self) -> np.ndarray:
        """(2,) focal lengths [fx, fy]."""
        out = np.array([self.K[0, 0], self.K[1, 1]])
        out.setflags(write=False)
        return out

    @cached_property
    def _c2(self) -> np.ndarray:
        """(2,) principal point [cx, cy]."""
        out = np.ascontiguousarray(self.K[:2, 2])
        out.setflags(write=False)
        return out

    @cached_property
    def K_inv(self) -> np.ndarray:
        """(3, 3) inverse of :attr:`K`."""
        K_inv = np.linalg.inv(self.K)
        K_inv.setflags(write=False)
        return K_inv

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Camera):
            return NotImplemented
        return (
            self.width == other.width
            and self.height == other.height
            and np.array_equal(self.K, other.K)
            and np.array_equal(self.dist, other.dist)
        )

    def __hash__(self) -> int:
        return hash((self.width, self.height, self.K.tobytes(), self.dist.tobytes()))

    def __repr__(self) -> str:
        return (
            f"Camera(fx={self.fx:.6g}, fy={self.fy:.6g}, cx={self.cx:.6g}, cy={self.cy:.6g}, "
            f"size={self.width}x{self.height}, dist={np.round(self.dist, 6).tolist()})"
        )

    # ------------------------------------------------------------------ geometry

    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Apply plumb_bob distortion to normalized coordinates: (..., 2) -> (..., 2)."""
        xy = np.asarray(xy, dtype=np.float64)
        if not self.has_distortion:
            return xy.copy()
        k1, k2, p1, p2, k3 = self.dist
        x = xy[..., 0]
        y = xy[..., 1]
        xx = x * x
        yy = y * y
        xy2 = 2.0 * x * y
        r2 = xx + yy
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + p1 * xy2 + p2 * (r2 + 2.0 * xx)
        yd = y * radial + p1 * (r2 + 2.0 * yy) + p2 * xy2
        return np.stack([xd, yd], axis=-1)

    def _pixels_from_normalized_distorted(self, xy_d: np.ndarray) -> np.ndarray:
        if self.K[0, 1] == 0.0:
            out: np.ndarray = xy_d * self._f2 + self._c2
        else:
            out = xy_d @ self._K2.T + self._c2
        return out

    def _normalized_distorted_from_pixels(self, uv: np.ndarray) -> np.ndarray:
        K = self.K
        y = (uv[..., 1] - K[1, 2]) / K[1, 1]
        x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        return np.stack([x, y], axis=-1)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project camera-frame points to raw (distorted) pixels.

        Args:
            points_cam: (..., 3) points in the camera frame (metres).

        Returns:
            (..., 2) pixel coordinates ``[u, v]``. Points with ``z <= 0`` (on or behind the camera
            plane) have no image and give NaN.
        """
        p = np.asarray(points_cam, dtype=np.float64)
        if p.shape[-1:] != (3,):
            raise ValueError(f"points_cam must have shape (..., 3), got {p.shape}")
        z = p[..., 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = np.where(z > 0.0, p[..., :2] / z, np.nan)
        if self.has_distortion:
            xy = self.distort_normalized(xy)
        return self._pixels_from_normalized_distorted(xy)

    def undistort_normalized(self, xy_d: np.ndarray) -> np.ndarray:
        """Invert plumb_bob distortion: distorted normalized (..., 2) -> ideal normalized (..., 2).

        Vectorised Newton iterations with the analytic 2 x 2 Jacobian, starting from the distorted
        point, stopping when every residual is below 1e-14 or after 20 iterations. Converges for
        realistic calibrations inside the image; far outside the calibrated field (where the
        polynomial folds over) the result is the Newton iterate and may be meaningless.
        """
        xy_d = np.asarray(xy_d, dtype=np.float64)
        if not self.has_distortion:
            return xy_d.copy()
        k1, k2, p1, p2, k3 = self.dist
        xd = xy_d[..., 0]
        yd = xy_d[..., 1]
        x = xd.copy()
        y = yd.copy()
        for _ in range(_UNDISTORT_MAX_ITER):
            xx = x * x
            yy = y * y
            r2 = xx + yy
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * xx) - xd
            fy = y * radial + p1 * (r2 + 2.0 * yy) + 2.0 * p2 * x * y - yd
            if not np.any(np.abs(fx) > _UNDISTORT_TOL) and not np.any(np.abs(fy) > _UNDISTORT_TOL):
                break
            # d radial / d r2
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
            a = radial + 2.0 * xx * dradial + 2.0 * p1 * y + 6.0 * p2 * x  # d fx / dx
            b = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y  # d fx / dy = d fy / dx
            d = radial + 2.0 * yy * dradial + 6.0 * p1 * y + 2.0 * p2 * x  # d fy / dy
            det = a * d - b * b
            with np.errstate(divide="ignore", invalid="ignore"):
                x = x - (d * fx - b * fy) / det
                y = y - (a * fy - b * fx) / det
        return np.stack([x, y], axis=-1)

    def normalized_from_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Raw pixels (..., 2) -> ideal normalized image coordinates (..., 2) ``(X/Z, Y/Z)``.

        ``project([x, y, 1]) == uv`` for the returned ``(x, y)``.
        """
        uv = np.asarray(uv, dtype=np.float64)
        return self.undistort_normalized(self._normalized_distorted_from_pixels(uv))

    def undistort_points(self, uv: np.ndarray) -> np.ndarray:
        """Raw pixels (..., 2) -> ideal pixels (..., 2): the distortion removed, K applied.

        Equals ``cv2.undistortPoints(uv, K, dist, P=K)`` iterated to convergence. Without distortion
        this returns a copy of ``uv``.
        """
        uv = np.asarray(uv, dtype=np.float64)
        if not self.has_distortion:
            return uv.copy()
        return self._pixels_from_normalized_distorted(self.normalized_from_pixels(uv))

    def ray_from_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Raw pixels (..., 2) -> unit viewing rays (..., 3) in the camera frame."""
        xy = self.normalized_from_pixels(uv)
        rays = np.concatenate([xy, np.ones((*xy.shape[:-1], 1))], axis=-1)
        out: np.ndarray = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
        return out

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(..., 2) pixels -> (...) bool: inside ``[margin, W-1-margin] x [margin, H-1-margin]``.

        NaN pixels (points behind the camera) are outside.
        """
        uv = np.asarray(uv, dtype=np.float64)
        u = uv[..., 0]
        v = uv[..., 1]
        out: np.ndarray = (
            (u >= margin)
            & (u <= self.width - 1 - margin)
            & (v >= margin)
            & (v <= self.height - 1 - margin)
        )
        return out


# ---------------------------------------------------------------------- camera.yaml I/O


def _matrix_values(node: yaml.Node, path: Path, key: str) -> tuple[list[float], yaml.Node]:
    """Numbers of an OpenCV-style matrix ``{rows, cols, data}`` (any tag) or a plain list (flat or
    nested). Returns the flat values and the node that holds them (for error lines)."""
    if isinstance(node, yaml.MappingNode):
        fields = {k: v for k, _, v in mapping_items(node, path, key)}
        if "data" not in fields:
            raise InputError(f"{key} has no 'data' list", path, line_of(node))
        rows = as_int(fields["rows"], path, f"{key}.rows") if "rows" in fields else None
        cols = as_int(fields["cols"], path, f"{key}.cols") if "cols" in fields else None
        values, data_node = _matrix_values(fields["data"], path, f"{key}.data")
        declared = rows * cols if rows is not None and cols is not None else None
        if declared is not None and declared != len(values):
            raise InputError(
                f"{key} declares {rows} x {cols} but its data has {len(values)} numbers",
                path,
                line_of(fields["data"]),
            )
        if key in _K_KEYS and (rows not in (None, 3) or cols not in (None, 3)):
            raise InputError(f"{key} must be 3 x 3, got {rows} x {cols}", path, line_of(node))
        return values, data_node
    if isinstance(node, yaml.SequenceNode) and node.value and isinstance(
        node.value[0], yaml.SequenceNode
    ):
        rows_ = as_float_rows(node, path, key)
        return [x for row in rows_ for x in row], node
    return as_float_list(node, path, key), node


#: ``pick(*names)``: the first of the keys ``names`` that the file gives (not null), and its node.
_Pick = Callable[..., tuple[str, yaml.Node] | None]


def camera_file(path: str | Path) -> Path:
    """The file that a camera path names: ``camchain.yaml#cam1`` -> ``camchain.yaml`` (when no
    file named ``camchain.yaml#cam1`` exists); any other path unchanged. For callers that check
    that the file exists before :func:`load_camera`."""
    p = Path(path)
    if "#" in p.name and not p.is_file():
        return p.with_name(p.name.rpartition("#")[0])
    return p


def load_camera(path: str | Path, camera: str | None = None) -> Camera:
    """Read a camera file: camera.yaml (OpenCV calibration / ROS camera_info keys), a ROS
    CameraInfo dump, an OpenCV interactive-calibration file or a Kalibr camchain.

    Args:
        path: the file. ``camchain.yaml#cam1`` names a camera of a Kalibr camchain (when no file
            of that name exists).
        camera: the camchain's camera (``"cam1"``); default ``cam0``, or the only camera.

    Raises:
        InputError: naming the file, the line and the problem, for a missing file, malformed YAML,
            missing keys, wrong matrix sizes, non-finite numbers, non-positive focal lengths or
            image size, a distortion model other than plumb_bob / radtan, or an unknown camera.
    """
    p = camera_file(path)
    if camera is None and p != Path(path):
        camera = Path(path).name.rpartition("#")[2]
    root = read_yaml_node(p, "camera file")
    fields: dict[str, tuple[yaml.Node, yaml.Node]] = {
        k: (kn, vn) for k, kn, vn in mapping_items(root, p, "camera file")
    }
    cams = [k for k, (_, vn) in fields.items()
            if _KALIBR_CAM.match(k) and isinstance(vn, yaml.MappingNode)]
    if cams and not any(k in fields for k in _K_KEYS):
        return _kalibr_camera(fields, cams, camera, root, p)
    if camera is not None:
        raise InputError(f"camera {camera!r} was asked for, but this is not a Kalibr camchain "
                         "(no cam0, cam1 ... entries)", p, line_of(root))

    def pick(*names: str) -> tuple[str, yaml.Node] | None:
        for name in names:
            if name in fields and not is_null(fields[name][1]):
                return name, fields[name][1]
        return None

    width, height = _image_size(pick, root, p)
    K = _camera_matrix(pick, root, p)
    dist = _distortion(pick, p)
    K = _rectified_matrix(pick, K, dist, p)
    return Camera(K=K, dist=dist, width=width, height=height)


def _image_size(pick: _Pick, root: yaml.Node, p: Path) -> tuple[int, int]:
    """camera.yaml's image width and height (positive integers)."""
    res = pick("cameraResolution")
    if res is not None:  # OpenCV interactive-calibration: [width, height]
        values = as_float_list(res[1], p, "cameraResolution")
        if len(values) != 2:
            raise InputError(f"cameraResolution must be [width, height], got {len(values)} values",
                             p, line_of(res[1]))
        _check_size(values, p, res[1], "cameraResolution")
        return int(values[0]), int(values[1])
    size: list[int] = []
    for names, label in (
        (("image_width", "width", "image_Width"), "image width"),
        (("image_height", "height", "image_Height"), "image height"),
    ):
        found = pick(*names)
        if found is None:
            raise InputError(
                f"missing {label}: expected key {names[0]!r} (or {names[1]!r} of a ROS "
                "CameraInfo dump, 'cameraResolution' of OpenCV's interactive calibration, or "
                "cam0: {resolution: [w, h], ...} of a Kalibr camchain)",
                p,
                line_of(root),
            )
        name, node = found
        value = as_int(node, p, name)
        if value <= 0:
            raise InputError(f"{name} must be positive, got {value}", p, line_of(node))
        size.append(value)
    return size[0], size[1]


def _check_size(values: list[float], p: Path, node: yaml.Node, what: str) -> None:
    """``[width, height]``: positive integers."""
    if not all(v > 0 and v == int(v) for v in values):
        raise InputError(f"{what} must be two positive integers [width, height], got "
                         f"{nums(values)}", p, line_of(node))


def _camera_matrix(pick: _Pick, root: yaml.Node, p: Path) -> np.ndarray:
    """camera.yaml's (3, 3) camera matrix: positive focal lengths, ``[fx, s, cx, 0, fy, cy, 0, 0,
    1]``."""
    found = pick(*_K_KEYS)
    if found is None:
        raise InputError(
            "missing camera matrix: expected key 'camera_matrix' (or 'K' of a ROS CameraInfo dump)",
            p,
            line_of(root),
        )
    k_name, k_node = found
    k_values, k_node = _matrix_values(k_node, p, k_name)
    if len(k_values) != 9:
        raise InputError(
            f"{k_name} must have 9 numbers (3 x 3, row-major), got {len(k_values)}",
            p,
            line_of(k_node),
        )
    K = np.array(k_values, dtype=np.float64).reshape(3, 3)
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise InputError(
            f"{k_name}: focal lengths must be positive, got fx={K[0, 0]:g}, fy={K[1, 1]:g}",
            p,
            line_of(k_node),
        )
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise InputError(
            f"{k_name} must have the form [fx, 0, cx, 0, fy, cy, 0, 0, 1], got {nums(k_values)}",
            p,
            line_of(k_node),
        )
    return K


def _distortion(pick: _Pick, p: Path) -> np.ndarray:
    """camera.yaml's plumb_bob coefficients ``(5,)`` [k1, k2, p1, p2, k3] (zeros when absent)."""
    model_found = pick("distortion_model")
    if model_found is not None:
        model = scalar_text(model_found[1], p, "distortion_model").strip()
        if model and model.lower() not in _PLUMB_BOB_NAMES:
            raise InputError(
                f"distortion model {model!r} is not supported: only plumb_bob "
                "([k1, k2, p1, p2, k3]) is supported",
                p,
                line_of(model_found[1]),
            )
    d_found = pick(*_D_KEYS)
    dist = np.zeros(5)
    if d_found is not None:
        d_name, d_node = d_found
        d_values, d_node = _matrix_values(d_node, p, d_name)
        n = len(d_values)
        if n in (8, 12, 14):
            raise InputError(
                f"{d_name} has {n} coefficients (rational_polynomial / thin-prism model): only "
                "plumb_bob with 4 or 5 coefficients [k1, k2, p1, p2, k3] is supported",
                p,
                line_of(d_node),
            )
        if n not in (0, 4, 5):
            raise InputError(
                f"{d_name} must have 4 or 5 plumb_bob coefficients [k1, k2, p1, p2, k3], got {n}",
                p,
                line_of(d_node),
            )
        dist[:n] = d_values
    return dist


def _rectified_matrix(pick: _Pick, K: np.ndarray, dist: np.ndarray, p: Path) -> np.ndarray:
    """The camera matrix to use given the projection matrix ``P`` (3 x 4) of a ROS camera_info:
    P's intrinsics when P differs from K and the distortion is zero (rectified images), else K
    (with a warning, once per file, when P differs)."""
    found = pick(*_P_KEYS)
    if found is None:
        return K
    name, node = found
    values, node = _matrix_values(node, p, name)
    if len(values) != 12:
        raise InputError(f"{name} must have 12 numbers (3 x 4, row-major), got {len(values)}",
                         p, line_of(node))
    KP = np.array(values, dtype=np.float64).reshape(3, 4)[:, :3]
    if np.allclose(KP, K, rtol=1e-9, atol=1e-9):
        return K
    if np.any(dist != 0.0):
        key = str(p.absolute())
        if key not in _WARNED_P:
            _WARNED_P.add(key)
            _log.warning(
                "%s: %s differs from the camera matrix; using the camera matrix and the distortion "
                "(raw images). For rectified images (image_rect) give zero distortion, then %s's "
                "intrinsics are used.", p, name, name)
        return K
    if not (KP[0, 0] > 0 and KP[1, 1] > 0) or KP[1, 0] != 0 or KP[2, 0] != 0 or KP[2, 1] != 0 \
            or KP[2, 2] != 1:
        raise InputError(f"{name} must have the form [fx', 0, cx', Tx, 0, fy', cy', Ty, 0, 0, 1, "
                         f"0] with positive focal lengths, got {nums(values)}", p, line_of(node))
    return KP


def _kalibr_camera(fields: dict[str, tuple[yaml.Node, yaml.Node]], cams: list[str],
                   camera: str | None, root: yaml.Node, p: Path) -> Camera:
    """Camera ``camera`` (default ``cam0``, or the only one) of a Kalibr camchain."""
    if camera is None:
        if "cam0" not in cams and len(cams) > 1:
            raise InputError(f"Kalibr camchain without cam0: name one of {', '.join(cams)} "
                             "(camera='cam1' or the path camchain.yaml#cam1)", p, line_of(root))
        camera = "cam0" if "cam0" in cams else cams[0]
    if camera not in cams:
        raise InputError(f"Kalibr camchain has no camera {camera!r} (it has {', '.join(cams)})",
                         p, line_of(root))
    where = f"{camera}"
    body = {k: (kn, vn) for k, kn, vn in mapping_items(fields[camera][1], p, where)}
    cam_line = line_of(fields[camera][0])

    def need(key: str) -> yaml.Node:
        if key not in body or is_null(body[key][1]):
            raise InputError(f"{where}: missing {key!r}", p, cam_line)
        return body[key][1]

    model_node = body.get("camera_model", (None, None))[1]
    model = "pinhole" if model_node is None else scalar_text(model_node, p, "camera_model").strip()
    if model.lower() != "pinhole":
        raise InputError(f"{where}: camera model {model!r} is not supported: only pinhole",
                         p, line_of(model_node) if model_node is not None else cam_line)
    intr = as_float_list(need("intrinsics"), p, f"{where}.intrinsics")
    if len(intr) != 4:
        raise InputError(f"{where}: intrinsics must be [fu, fv, pu, pv], got {len(intr)} values",
                         p, line_of(need("intrinsics")))
    res = as_float_list(need("resolution"), p, f"{where}.resolution")
    if len(res) != 2:
        raise InputError(f"{where}: resolution must be [width, height], got {len(res)} values",
                         p, line_of(need("resolution")))
    _check_size(res, p, need("resolution"), f"{where}: resolution")
    dist = _kalibr_distortion(body, p, where, cam_line)
    fu, fv, pu, pv = intr
    if not (fu > 0 and fv > 0):
        raise InputError(f"{where}: focal lengths must be positive, got fu={fu:g}, fv={fv:g}",
                         p, line_of(need("intrinsics")))
    return Camera.from_intrinsics(fu, fv, pu, pv, int(res[0]), int(res[1]), dist=dist)


def _kalibr_distortion(body: dict[str, tuple[yaml.Node, yaml.Node]], p: Path, where: str,
                       cam_line: int) -> np.ndarray:
    """A Kalibr camera's distortion as plumb_bob: radtan ``[k1, k2, r1, r2]`` -> ``[k1, k2, r1,
    r2, 0]``; ``none`` (or no model) -> zeros; other models refused."""
    model_node = body.get("distortion_model", (None, None))[1]
    model = "none" if model_node is None or is_null(model_node) else scalar_text(
        model_node, p, "distortion_model").strip()
    if model.lower() == "none":
        return np.zeros(5)
    if model.lower() != "radtan":
        raise InputError(
            f"{where}: distortion model {model!r} is not supported: only radtan (plumb_bob "
            "[k1, k2, p1, p2]) or none; recalibrate with radtan, or rectify the images and give "
            "their intrinsics with zero distortion", p,
            cam_line if model_node is None else line_of(model_node))
    d_node = body.get("distortion_coeffs", (None, None))[1]
    if d_node is None or is_null(d_node):
        raise InputError(f"{where}: missing 'distortion_coeffs' for radtan", p, cam_line)
    d = as_float_list(d_node, p, f"{where}.distortion_coeffs")
    if len(d) != 4:
        raise InputError(f"{where}: radtan distortion_coeffs must be [k1, k2, r1, r2], got "
                         f"{len(d)} values", p, line_of(d_node))
    return np.array([*d, 0.0])


def save_camera(camera: Camera, path: str | Path) -> None:
    """Write ``camera`` as a camera.yaml with the contract's keys (readable by
    :func:`load_camera`, OpenCV users and ROS ``camera_info_manager``)."""
    data = {
        "image_width": int(camera.width),
        "image_height": int(camera.height),
        "camera_matrix": {
            "rows": 3,
            "cols": 3,
            "data": [float(x) for x in camera.K.reshape(-1)],
        },
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {
            "rows": 1,
            "cols": 5,
            "data": [float(x) for x in camera.dist],
        },
    }
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    Path(path).write_text(text, encoding="utf-8")
