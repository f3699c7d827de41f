"""Object classes: geometry (points approximating the volume), symmetry, dynamics and filter noise.

An :class:`ObjectClass` describes a kind of object in its own frame. The points are what the
measurement model projects: the angled box of an object is the minimum-area rectangle around its
projected points.

Object frames: ``vertices`` may be given in any object frame (a CAD model's, origin at a corner):
the *user frame*, in which init.csv and gt.csv are read and poses.csv, TUM files and bags are
written. The filter works about the bounding-box centre: :attr:`ObjectClass.points` are centred
and :attr:`ObjectClass.centre` is the centre ``c`` in the user frame, so that with the object's
rotation ``R``, ``p_user = p_centre - R c`` and ``p_centre = p_user + R c``
(:meth:`ObjectClass.to_centre`, :meth:`ObjectClass.from_centre`). Directions (``symmetry``,
``up``) are the same in both frames. Classes from ``size`` are centred (``c = 0``).

objects.yaml
------------
::

    classes:
      drone:
        base: quadrotor                 # optional: start from a built-in class and override
        size: [0.30, 0.30, 0.10]        # extents along object x, y, z (m); or
        # vertices: [[x, y, z], ...]    # explicit points in the object (user) frame, any origin
        symmetry: z                     # none | x | y | z: continuous rotational symmetry axis
        up: z                           # optional: x | y | z | -x | -y | -z
        dynamics: constant_velocity     # optional: constant_velocity (default) | static | ...
        noise:                          # optional; merged field by field over the base's noise
          meas_std: [2, 2, 3, 3, 0.05]  # std-devs of box [cx, cy, w, h, angle]: px, px, px, px, rad
          accel_std: 2.0                # m/s^2/sqrt(Hz)
          ang_accel_std: 2.0            # rad/s^2/sqrt(Hz)
          init_pos_std: 0.3             # m
          init_vel_std: 0.1             # m/s
          init_rot_std: 0.3             # rad
          init_angvel_std: 0.1          # rad/s
        aspect_ratio: [1.0, 5.0]        # optional: accepted w/h of a detection's axis-aligned box
        mesh: meshes/drone.obj          # optional: mesh for rendering, relative to objects.yaml

Points from ``size``: with ``symmetry: none`` the 8 box corners; with a symmetry axis a cylinder
about it (two rings of 16 points at the ends), its length the extent along the axis and its diameter
the larger extent across it, so that turning about the axis leaves the outline unchanged.

The built-in class library (``raptor/data/classes.yaml``, :func:`builtin_classes`) uses the same
format without ``base``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields, replace
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from raptor._yaml import (
    as_float,
    as_float_list,
    as_float_rows,
    is_null,
    line_of,
    mapping_items,
    read_yaml_node,
    scalar_text,
)
from raptor.errors import InputError, nums
from raptor.geometry import matrix_from_quat

__all__ = [
    "CYLINDER_RING_POINTS",
    "FilterNoise",
    "ObjectClass",
    "builtin_classes",
    "centred_vertices",
    "load_objects",
    "points_from_size",
    "save_objects",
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
    "dynamics",
    "noise",
    "aspect_ratio",
    "mesh",
)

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


# ---------------------------------------------------------------------- reading


def _parse_symmetry(node: yaml.Node, path: Path, where: str) -> str | None:
    if is_null(node):
        return None
    text = scalar_text(node, path, f"{where}: symmetry").strip().lower()
    if text in _NONE_WORDS:
        return None
    if text not in _AXES:
        raise InputError(
            f"{where}: bad symmetry {node.value!r}: expected none, x, y or z", path, line_of(node)
        )
    return text


def _parse_up(node: yaml.Node, path: Path, where: str) -> str | None:
    if is_null(node):
        return None
    text = scalar_text(node, path, f"{where}: up").strip().lower().lstrip("+")
    if text in _NONE_WORDS:
        return None
    if text not in _UP_VALUES:
        raise InputError(
            f"{where}: bad up {node.value!r}: expected one of {', '.join(_UP_VALUES)}",
            path,
            line_of(node),
        )
    return text


def _parse_size(node: yaml.Node, path: Path, where: str) -> tuple[float, float, float]:
    values = as_float_list(node, path, f"{where}: size")
    if len(values) != 3:
        raise InputError(
            f"{where}: size must be 3 extents [x, y, z] in metres, got {len(values)} values",
            path,
            line_of(node),
        )
    for axis, item, value in zip("xyz", node.value, values, strict=True):
        if value <= 0:
            raise InputError(
                f"{where}: size along {axis} must be positive, got {value:g}", path, line_of(item)
            )
    return (values[0], values[1], values[2])


def _parse_vertices(node: yaml.Node, path: Path, where: str) -> np.ndarray:
    rows = as_float_rows(node, path, f"{where}: vertices")
    for i, (item, row) in enumerate(zip(node.value, rows, strict=True)):
        if len(row) != 3:
            raise InputError(
                f"{where}: vertex {i} must be [x, y, z], got {len(row)} values",
                path,
                line_of(item),
            )
    if len(rows) < 3:
        raise InputError(
            f"{where}: vertices must list at least 3 points, got {len(rows)}", path, line_of(node)
        )
    v = np.array(rows, dtype=np.float64)
    ext = v.max(axis=0) - v.min(axis=0)
    for axis, e in zip("xyz", ext, strict=True):
        if e <= 0:
            raise InputError(
                f"{where}: the vertices have zero size along {axis} (all points in one plane)",
                path,
                line_of(node),
            )
    return v


def _parse_noise(node: yaml.Node, path: Path, where: str, start: FilterNoise) -> FilterNoise:
    known = [f.name for f in fields(FilterNoise)]
    changes: dict[str, Any] = {}
    for key, key_node, value_node in mapping_items(node, path, f"{where}: noise"):
        if key not in known:
            raise InputError(
                f"{where}: unknown noise key {key!r} (expected one of {', '.join(known)})",
                path,
                line_of(key_node),
            )
        if key == "meas_std":
            values = as_float_list(value_node, path, f"{where}: noise.meas_std")
            if len(values) != 5:
                raise InputError(
                    f"{where}: noise.meas_std must have 5 std-devs [cx, cy, w, h, angle], "
                    f"got {len(values)}",
                    path,
                    line_of(value_node),
                )
            if min(values) <= 0:
                raise InputError(
                    f"{where}: noise.meas_std values must be positive, got {nums(values)}",
                    path,
                    line_of(value_node),
                )
            changes[key] = tuple(values)
        else:
            value = as_float(value_node, path, f"{where}: noise.{key}")
            if value < 0:
                raise InputError(
                    f"{where}: noise.{key} must be >= 0, got {value:g}", path, line_of(value_node)
                )
            changes[key] = value
    return replace(start, **changes)


def _parse_aspect(node: yaml.Node, path: Path, where: str) -> tuple[float, float] | None:
    if is_null(node):
        return None
    values = as_float_list(node, path, f"{where}: aspect_ratio")
    if len(values) != 2 or not (0 < values[0] <= values[1]):
        raise InputError(
            f"{where}: aspect_ratio must be [lo, hi] with 0 < lo <= hi, got {nums(values)}",
            path,
            line_of(node),
        )
    return (values[0], values[1])


def _parse_class(
    name: str,
    key_node: yaml.Node,
    body: yaml.Node,
    path: Path,
    bases: Mapping[str, ObjectClass] | None,
) -> ObjectClass:
    where = f"class {name!r}"
    items = _class_items(name, key_node, body, path, bases, where)

    def value(key: str) -> yaml.Node | None:
        return items[key][1] if key in items else None

    base = _parse_base(value("base"), path, where, bases)
    size_node, vert_node = value("size"), value("vertices")
    if size_node is not None and vert_node is not None:
        raise InputError(
            f"{where}: give exactly one of size and vertices, not both",
            path,
            line_of(items["vertices"][0]),
        )
    if size_node is None and vert_node is None and base is None:
        raise InputError(
            f"{where}: missing size or vertices (give exactly one, or a base class)",
            path,
            line_of(key_node),
        )

    symmetry = base.symmetry if base is not None else None
    if (node := value("symmetry")) is not None:
        symmetry = _parse_symmetry(node, path, where)
    up = base.up if base is not None else None
    if (node := value("up")) is not None:
        up = _parse_up(node, path, where)
    size, points, centre = _class_points(size_node, vert_node, base, symmetry, path, where)
    dynamics = base.dynamics if base is not None else "constant_velocity"
    if (node := value("dynamics")) is not None:
        dynamics = scalar_text(node, path, f"{where}: dynamics").strip()
        if not _NAME_RE.match(dynamics):
            raise InputError(
                f"{where}: bad dynamics name {node.value!r}", path, line_of(node)
            )
    noise = base.noise if base is not None else FilterNoise()
    if (node := value("noise")) is not None and not is_null(node):
        noise = _parse_noise(node, path, where, noise)
    aspect = base.aspect_ratio if base is not None else None
    if (node := value("aspect_ratio")) is not None:
        aspect = _parse_aspect(node, path, where)
    mesh = base.mesh if base is not None else None
    if (node := value("mesh")) is not None:
        mesh = _parse_mesh(node, path, where)

    return ObjectClass(
        name=name,
        points=points,
        size=size,
        symmetry=symmetry,
        up=up,
        dynamics=dynamics,
        noise=noise,
        aspect_ratio=aspect,
        mesh=mesh,
        centre=centre,
    )


def _class_items(
    name: str,
    key_node: yaml.Node,
    body: yaml.Node,
    path: Path,
    bases: Mapping[str, ObjectClass] | None,
    where: str,
) -> dict[str, tuple[yaml.Node, yaml.Node]]:
    """A class entry's keys -> (key node, value node), after checking its name and keys."""
    if not _NAME_RE.match(name):
        raise InputError(
            f"bad class name {name!r}: use letters, digits, '_', '.', '-'", path, line_of(key_node)
        )
    if is_null(body):
        raise InputError(f"{where} is empty: give it a size or vertices", path, line_of(key_node))
    items: dict[str, tuple[yaml.Node, yaml.Node]] = {}
    for key, kn, vn in mapping_items(body, path, where):
        if key not in _CLASS_KEYS or (key == "base" and bases is None):
            allowed = [k for k in _CLASS_KEYS if k != "base" or bases is not None]
            raise InputError(
                f"{where}: unknown key {key!r} (expected one of {', '.join(allowed)})",
                path,
                line_of(kn),
            )
        items[key] = (kn, vn)
    return items


def _parse_base(
    node: yaml.Node | None, path: Path, where: str, bases: Mapping[str, ObjectClass] | None
) -> ObjectClass | None:
    """The class named by ``base:`` (None without the key)."""
    if node is None:
        return None
    assert bases is not None
    base_name = scalar_text(node, path, f"{where}: base").strip()
    if base_name not in bases:
        raise InputError(
            f"{where}: unknown base class {base_name!r} (built-in classes: "
            f"{', '.join(sorted(bases))})",
            path,
            line_of(node),
        )
    return bases[base_name]


def _class_points(
    size_node: yaml.Node | None,
    vert_node: yaml.Node | None,
    base: ObjectClass | None,
    symmetry: str | None,
    path: Path,
    where: str,
) -> tuple[tuple[float, float, float], np.ndarray, tuple[float, float, float]]:
    """The class's size, (centred) points and centre: from ``size`` (points generated for
    ``symmetry``, centre 0), from ``vertices`` (size = their extent), or from the base class."""
    if size_node is not None:
        size = _parse_size(size_node, path, where)
        return size, points_from_size(size, symmetry), (0.0, 0.0, 0.0)
    if vert_node is not None:
        points, centre = centred_vertices(_parse_vertices(vert_node, path, where))
        ext = points.max(axis=0) - points.min(axis=0)
        return (float(ext[0]), float(ext[1]), float(ext[2])), points, centre
    assert base is not None
    size = base.size
    if base.from_size_points:
        return size, points_from_size(size, symmetry), (0.0, 0.0, 0.0)
    return size, base.points, base.centre


def _parse_mesh(node: yaml.Node, path: Path, where: str) -> str | None:
    """``mesh:`` as an absolute path (relative to the objects file's folder); None for null."""
    if is_null(node):
        return None
    text = scalar_text(node, path, f"{where}: mesh").strip()
    mesh_path = Path(text).expanduser()
    if not mesh_path.is_absolute():
        mesh_path = path.parent / mesh_path
    return str(mesh_path.absolute())


def _parse_objects_file(
    path: Path, what: str, bases: Mapping[str, ObjectClass] | None
) -> dict[str, ObjectClass]:
    root = read_yaml_node(path, what)
    classes_node: yaml.Node | None = None
    for key, key_node, value_node in mapping_items(root, path, what):
        if key != "classes":
            raise InputError(
                f"unknown top-level key {key!r} in {what} (expected 'classes')",
                path,
                line_of(key_node),
            )
        classes_node = value_node
    if classes_node is None:
        raise InputError(f"{what} has no 'classes:' mapping", path, line_of(root))
    if is_null(classes_node):
        raise InputError(f"{what}: 'classes' is empty", path, line_of(classes_node))
    out: dict[str, ObjectClass] = {}
    for name, key_node, body in mapping_items(classes_node, path, "classes"):
        out[name] = _parse_class(name, key_node, body, path, bases)
    if not out:
        raise InputError(f"{what}: 'classes' is empty", path, line_of(classes_node))
    return out


@cache
def _builtin_classes_cached() -> Mapping[str, ObjectClass]:
    ref = resources.files("raptor") / "data" / "classes.yaml"
    with resources.as_file(ref) as path:
        return _parse_objects_file(Path(path), "built-in class library", None)


def builtin_classes() -> dict[str, ObjectClass]:
    """The built-in class library (``raptor/data/classes.yaml``), parsed once and cached.

    Returns a new dict each call (the classes themselves are immutable).
    """
    return dict(_builtin_classes_cached())


def load_objects(path: str | Path) -> dict[str, ObjectClass]:
    """Read an objects.yaml: ``classes:`` mapping class name -> definition (see module docs).

    A class may name ``base: <built-in class>`` and override any field; ``noise`` is merged field
    by field over the base's. ``mesh`` paths are made absolute, relative ones against the file's
    directory.

    Raises:
        InputError: naming the file, the line and the problem: missing file, malformed YAML,
            unknown keys, unknown base class, missing or both of size/vertices, a zero or negative
            size, bad symmetry/up values, fewer than 3 or non-finite vertices, bad noise or
            aspect-ratio values.
    """
    return _parse_objects_file(Path(path), "objects file", builtin_classes())


# ---------------------------------------------------------------------- writing


def _class_to_yaml(obj: ObjectClass) -> dict[str, Any]:
    entry: dict[str, Any] = {}
    if obj.from_size_points and obj.is_centred:
        entry["size"] = [float(s) for s in obj.size]
    else:
        entry["vertices"] = [[float(x) for x in row] for row in obj.vertices]
    entry["symmetry"] = obj.symmetry if obj.symmetry is not None else "none"
    if obj.up is not None:
        entry["up"] = obj.up
    entry["dynamics"] = obj.dynamics
    noise = obj.noise
    entry["noise"] = {
        f.name: (
            [float(x) for x in noise.meas_std]
            if f.name == "meas_std"
            else float(getattr(noise, f.name))
        )
        for f in fields(FilterNoise)
    }
    entry["aspect_ratio"] = list(obj.aspect_ratio) if obj.aspect_ratio is not None else None
    if obj.mesh is not None:
        entry["mesh"] = str(Path(obj.mesh).absolute())
    return entry


def save_objects(
    classes: Mapping[str, ObjectClass] | Iterable[ObjectClass], path: str | Path
) -> None:
    """Write a self-contained objects.yaml (no ``base:``; every field explicit).

    ``classes`` is a mapping (its values are used) or an iterable of classes; each is written under
    its own ``name``. :func:`load_objects` reads the file back to equal classes (mesh paths are
    written absolute).
    """
    items = list(classes.values()) if isinstance(classes, Mapping) else list(classes)
    names = [c.name for c in items]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate class names: {names}")
    data = {"classes": {c.name: _class_to_yaml(c) for c in items}}
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    Path(path).write_text(text, encoding="utf-8")
