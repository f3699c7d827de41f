"""Reading and writing objects.yaml and the built-in class library (see :mod:`raptor.objects`)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import fields, replace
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

from .classes import (
    _AXES,
    _CLASS_KEYS,
    _NAME_RE,
    _NONE_WORDS,
    _UP_VALUES,
    CameraAttitude,
    FilterNoise,
    ObjectClass,
    centred_vertices,
    points_from_size,
)

__all__ = ["builtin_classes", "load_objects", "save_objects"]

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


def _parse_attitude(node: yaml.Node, path: Path, where: str) -> CameraAttitude:
    text = scalar_text(node, path, f"{where}: camera_attitude").strip().lower()
    try:
        return CameraAttitude(text)
    except ValueError:
        raise InputError(
            f"{where}: bad camera_attitude {node.value!r}: expected one of "
            f"{', '.join(CameraAttitude)}", path, line_of(node)) from None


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
    attitude = base.camera_attitude if base is not None else None
    if (node := value("camera_attitude")) is not None:
        attitude = _parse_attitude(node, path, where)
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
        camera_attitude=attitude,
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
    if obj.camera_attitude is not None:
        entry["camera_attitude"] = obj.camera_attitude.value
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
