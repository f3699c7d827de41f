"""Object classes: :class:`ObjectClass`, its :class:`FilterNoise` and :class:`CameraAttitude`
(objects.yaml is read and written by :mod:`raptor.objects.yaml_io`; see :mod:`raptor.objects`)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import Any

import numpy as np

from raptor.errors import nums
from raptor.geometry import matrix_from_quat

__all__ = [
    "CYLINDER_RING_POINTS",
    "CameraAttitude",
    "FilterNoise",
    "ObjectClass",
    "centred_vertices",
    "points_from_size",
]

#: Points per ring of the cylinder that a symmetric class's ``size`` produces.
CYLINDER_RING_POINTS = 16

_AXES: dict[str, tuple[float, float, float]] = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
}
_UP_VALUES = ("x", "y", "z", "-x", "-y", "-z")
_NONE_WORDS = frozenset({"none", "null", "~", ""})
_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$")
_CLASS_KEYS = (
    "base",
    "size",
    "vertices",
    "symmetry",
    "up",
    "camera_attitude",
    "dynamics",
    "noise",
    "aspect_ratio",
    "mesh",
)

class CameraAttitude(StrEnum):
    """What is assumed about the camera's attitude relative to gravity when its poses are
    unknown (the upright prior of a class with an ``up`` axis without ego poses)."""

    FREE = "free"  #: nothing: no upright prior
    NO_ROLL = "no_roll"  #: the camera's x axis is horizontal: the world's up is in its y-z plane
    LEVEL = "level"  #: no roll and no pitch: the world's up is camera ``-y``


#: Relative tolerance (of the largest extent) under which explicit vertices count as centred.
CENTRE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class FilterNoise:
    """Per-class noise parameters of the pose filter. All values are standard deviations.

    Attributes:
        meas_std: std-devs of the angled-box measurement ``[cx, cy, w, h, angle]`` in
            (px, px, px, px, rad). Standard deviations, **not** variances.
        accel_std: square root of the spectral density of the continuous white-noise linear
            acceleration, in m/s^2/sqrt(Hz) (i.e. m/s^(3/2)): the velocity's variance grows by
            ``accel_std**2 * dt`` per step. Dynamics models without a velocity state (``static``)
            use it as their position random-walk density; the dynamics model defines the details.
        ang_accel_std: the same for angular acceleration, rad/s^2/sqrt(Hz).
        init_pos_std: std-dev of the initial position, m (per axis).
        init_vel_std: std-dev of the initial linear velocity, m/s (per axis).
        init_rot_std: std-dev of the initial orientation, rad (rotation vector, per axis).
        init_angvel_std: std-dev of the initial angular velocity, rad/s (per axis).
        shape_angle_gain: extra angle variance of near-square boxes, dimensionless: the filter
            adds ``shape_angle_gain (std_w^2 + std_h^2) / (w - h)^2`` (rad^2, capped at
            ``(pi/4)^2``) to the angle variance of the predicted box, because the angle of the
            rectangle around a near-round outline is ill-conditioned. 0 disables it (classes whose
            elongated boxes carry a tilt in the angle, such as the quadrotor); 1 for round
            tabletop objects. ``UKFConfig.shape_angle_gain`` overrides it for every class.
    """

    meas_std: tuple[float, float, float, float, float] = (2.0, 2.0, 3.0, 3.0, 0.04)
    accel_std: float = 1.0
    ang_accel_std: float = 1.0
    init_pos_std: float = 0.3
    init_vel_std: float = 0.1
    init_rot_std: float = 0.3
    init_angvel_std: float = 0.1
    shape_angle_gain: float = 0.0

    def __post_init__(self) -> None:
        meas = tuple(float(x) for x in self.meas_std)
        if len(meas) != 5:
            raise ValueError(f"meas_std must have 5 values, got {len(meas)}")
        if not all(np.isfinite(x) and x > 0 for x in meas):
            raise ValueError(f"meas_std values must be positive and finite, got {meas}")
        object.__setattr__(self, "meas_std", meas)
        for f in fields(self):
            if f.name == "meas_std":
                continue
            value = float(getattr(self, f.name))
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{f.name} must be finite and >= 0, got {value}")
            object.__setattr__(self, f.name, value)


def _axis_vector(name: str | None) -> np.ndarray | None:
    if name is None:
        return None
    sign = -1.0 if name.startswith("-") else 1.0
    v = sign * np.array(_AXES[name.lstrip("+-")])
    v.setflags(write=False)
    return v


def points_from_size(size: tuple[float, float, float], symmetry: str | None) -> np.ndarray:
    """Points approximating a class of the given extents.

    Args:
        size: extents along object x, y, z (m), all > 0.
        symmetry: None for the 8 box corners; ``"x" | "y" | "z"`` for a cylinder about that axis:
            two rings of :data:`CYLINDER_RING_POINTS` points at the ends, its length the extent
            along the axis, its diameter the larger extent across it.

    Returns:
        points_obj (n, 3) with n = 8 (box) or 32 (cylinder), bounding-box centre at the origin.
    """
    ext = np.asarray(size, dtype=np.float64)
    if symmetry is None:
        signs = np.array([[sx, sy, sz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
        out: np.ndarray = 0.5 * signs * ext
        return out
    a = "xyz".index(symmetry)
    b, c = (a + 1) % 3, (a + 2) % 3  # right-handed (b, c, a)
    radius = 0.5 * max(ext[b], ext[c])
    half_len = 0.5 * ext[a]
    theta = 2.0 * np.pi * np.arange(CYLINDER_RING_POINTS) / CYLINDER_RING_POINTS
    cos_t = np.cos(theta)
    sin_t = np.sin(theta)
    # exact zeros at the quarter turns so that the extents are exactly the diameter
    cos_t[np.abs(cos_t) < 1e-15] = 0.0
    sin_t[np.abs(sin_t) < 1e-15] = 0.0
    ring = np.zeros((CYLINDER_RING_POINTS, 3))
    ring[:, b] = radius * cos_t
    ring[:, c] = radius * sin_t
    bottom = ring.copy()
    bottom[:, a] = -half_len
    top = ring.copy()
    top[:, a] = half_len
    return np.concatenate([bottom, top], axis=0)


def centred_vertices(vertices: np.ndarray) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Vertices (n, 3) in the user's object frame -> ``(points, centre)``: the points about their
    bounding-box centre and that centre in the user frame. A centre within
    :data:`CENTRE_TOLERANCE` (of the largest extent) of the origin counts as the origin: the
    vertices are kept exactly and the centre is ``(0, 0, 0)``."""
    v = np.asarray(vertices, dtype=np.float64)
    ext = v.max(axis=0) - v.min(axis=0)
    centre = 0.5 * (v.max(axis=0) + v.min(axis=0))
    if np.max(np.abs(centre)) <= CENTRE_TOLERANCE * max(float(ext.max()), 1e-12):
        return v, (0.0, 0.0, 0.0)
    return v - centre, (float(centre[0]), float(centre[1]), float(centre[2]))


@dataclass(frozen=True, eq=False)
class ObjectClass:
    """A kind of object: its points in the object frame, symmetry, dynamics and filter noise.

    Attributes:
        name: class name (letters, digits, ``_ . -``), as used in the CSV files.
        points: points_obj (n, 3), n >= 3 (m), about the bounding-box centre: the frame the filter
            works in.
        size: extents along object x, y, z (m); for classes given by vertices, the extents of the
            points.
        symmetry: continuous rotational symmetry axis ``"x" | "y" | "z"`` or None.
        up: the object axis that points against gravity in the usual pose
            (``"x" | "y" | "z" | "-x" | "-y" | "-z"``) or None.
        camera_attitude: what the upright prior assumes about the camera when its poses are
            unknown (:class:`CameraAttitude`), or None: see :meth:`assumed_camera_attitude`.
        dynamics: name of a dynamics model in the filter's registry.
        noise: the filter's noise parameters for this class.
        aspect_ratio: ``(lo, hi)`` accepted range of w/h of a detection's axis-aligned box, or None.
        mesh: path of a mesh file for rendering (user frame), or None.
        centre: ``c``, the bounding-box centre of the points in the user's object frame (the frame
            of objects.yaml's vertices and of every pose read or written); ``(0, 0, 0)`` when the
            two frames coincide. See :meth:`to_centre` / :meth:`from_centre`.

    Use :meth:`from_size` / :meth:`from_vertices` to build one. Arrays are read-only; two classes
    are equal when all fields are (points compared exactly).
    """

    name: str
    points: np.ndarray
    size: tuple[float, float, float]
    symmetry: str | None = None
    up: str | None = None
    camera_attitude: CameraAttitude | None = None
    dynamics: str = "constant_velocity"
    noise: FilterNoise = field(default_factory=FilterNoise)
    aspect_ratio: tuple[float, float] | None = None
    mesh: str | None = None
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            raise ValueError(f"bad class name {self.name!r}: use letters, digits, '_', '.', '-'")
        pts = np.array(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 3:
            raise ValueError(f"points must have shape (n >= 3, 3), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite")
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)
        size = tuple(float(s) for s in self.size)
        if len(size) != 3 or not all(np.isfinite(s) and s > 0 for s in size):
            raise ValueError(f"size must be 3 positive extents, got {nums(size)}")
        object.__setattr__(self, "size", size)
        centre = tuple(float(c) + 0.0 for c in self.centre)  # + 0.0: no -0.0
        if len(centre) != 3 or not all(np.isfinite(c) for c in centre):
            raise ValueError(f"centre must be 3 finite coordinates, got {nums(centre)}")
        object.__setattr__(self, "centre", centre)
        if self.symmetry not in (None, "x", "y", "z"):
            raise ValueError(f"symmetry must be None, 'x', 'y' or 'z', got {self.symmetry!r}")
        if self.up is not None and self.up not in _UP_VALUES:
            raise ValueError(f"up must be None or one of {_UP_VALUES}, got {self.up!r}")
        try:
            if self.camera_attitude is not None:
                object.__setattr__(self, "camera_attitude", CameraAttitude(self.camera_attitude))
        except ValueError:
            raise ValueError(
                f"camera_attitude must be one of {', '.join(CameraAttitude)}, "
                f"got {self.camera_attitude!r}") from None
        if not self.dynamics or not isinstance(self.dynamics, str):
            raise ValueError("dynamics must be a non-empty name")
        if self.aspect_ratio is not None:
            lo, hi = (float(x) for x in self.aspect_ratio)
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
                raise ValueError(
                    f"aspect_ratio must be (lo, hi) with 0 < lo <= hi, got {nums((lo, hi))}")
            object.__setattr__(self, "aspect_ratio", (lo, hi))

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_size(
        cls, name: str, size: tuple[float, float, float], symmetry: str | None = None, **kw: Any
    ) -> ObjectClass:
        """A class whose points come from its extents (see :func:`points_from_size`)."""
        return cls(
            name=name, points=points_from_size(size, symmetry), size=size, symmetry=symmetry, **kw
        )

    @classmethod
    def from_vertices(cls, name: str, vertices: np.ndarray, **kw: Any) -> ObjectClass:
        """A class with explicit vertices (n, 3) in the user's object frame (any origin); ``size``
        is their bounding-box extents, ``centre`` the bounding-box centre (see
        :func:`centred_vertices`)."""
        points, centre = centred_vertices(vertices)
        ext = points.max(axis=0) - points.min(axis=0)
        return cls(name=name, points=points, size=(float(ext[0]), float(ext[1]), float(ext[2])),
                   centre=centre, **kw)

    # ------------------------------------------------------------------ properties

    @property
    def symmetry_axis(self) -> np.ndarray | None:
        """(3,) unit vector of the symmetry axis in the object frame, or None."""
        return _axis_vector(self.symmetry)

    @property
    def up_axis(self) -> np.ndarray | None:
        """(3,) unit vector (signed) of the up axis in the object frame, or None."""
        return _axis_vector(self.up)

    @property
    def assumed_camera_attitude(self) -> CameraAttitude:
        """``camera_attitude``, or without one ``level`` for ``quadrotor`` dynamics (which need
        the world's up) and ``no_roll`` otherwise."""
        if self.camera_attitude is not None:
            return self.camera_attitude
        return CameraAttitude.LEVEL if self.dynamics == "quadrotor" else CameraAttitude.NO_ROLL

    @property
    def is_centred(self) -> bool:
        """True when the user frame is the filter's (``centre == (0, 0, 0)``)."""
        return self.centre == (0.0, 0.0, 0.0)

    @property
    def vertices(self) -> np.ndarray:
        """(n, 3) the points in the user's object frame (``points + centre``)."""
        if self.is_centred:
            return self.points
        out: np.ndarray = self.points + np.asarray(self.centre)
        return out

    def to_centre(self, position: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
        """Positions (..., 3) of the user frame's origin -> of the centre: ``p + R c``
        (``quat_xyzw`` (..., 4) the rotation, the same in both frames). Unchanged (a copy) when
        :attr:`is_centred`."""
        p = np.array(position, dtype=np.float64)
        if self.is_centred:
            return p
        out: np.ndarray = p + matrix_from_quat(np.asarray(quat_xyzw, np.float64)) @ np.asarray(
            self.centre)
        return out

    def from_centre(self, position: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
        """Positions (..., 3) of the centre -> of the user frame's origin: ``p - R c``."""
        p = np.array(position, dtype=np.float64)
        if self.is_centred:
            return p
        out: np.ndarray = p - matrix_from_quat(np.asarray(quat_xyzw, np.float64)) @ np.asarray(
            self.centre)
        return out

    @property
    def bounding_radius(self) -> float:
        """Largest distance of a point from the origin (m)."""
        return float(np.max(np.linalg.norm(self.points, axis=1)))

    @property
    def from_size_points(self) -> bool:
        """True when the points are exactly those that ``size`` and ``symmetry`` produce."""
        generated = points_from_size(self.size, self.symmetry)
        return generated.shape == self.points.shape and bool(np.array_equal(generated, self.points))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ObjectClass):
            return NotImplemented
        return (
            self.name == other.name
            and self.size == other.size
            and self.symmetry == other.symmetry
            and self.up == other.up
            and self.camera_attitude == other.camera_attitude
            and self.dynamics == other.dynamics
            and self.noise == other.noise
            and self.aspect_ratio == other.aspect_ratio
            and self.mesh == other.mesh
            and self.centre == other.centre
            and self.points.shape == other.points.shape
            and bool(np.array_equal(self.points, other.points))
        )

    def __hash__(self) -> int:
        return hash((self.name, self.size, self.symmetry, self.up, self.points.tobytes()))

    def __repr__(self) -> str:
        return (
            f"ObjectClass(name={self.name!r}, n_points={len(self.points)}, size={self.size}, "
            f"symmetry={self.symmetry!r}, up={self.up!r}, dynamics={self.dynamics!r})"
        )


