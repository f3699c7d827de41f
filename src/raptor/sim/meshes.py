"""Procedural, low-poly, vertex-coloured meshes of the built-in object classes (render extra).

Every mesh is built in the class's object frame from trimesh primitives and then fitted, axis by
axis, so that its bounding box equals the bounding box of the class's points
(:attr:`ObjectClass.points`): the mesh's size always matches the class definition. A class whose
``mesh`` field names a file (OBJ/PLY/GLB/...) is loaded with trimesh as is (object frame, metres).
A class with neither a built-in shape nor a mesh file is drawn as the convex hull of its points.

Shading is baked into the vertex colours (Lambert from a light above the object's ``up`` axis plus
ambient and a fill light), because the renderer draws flat (unlit) for speed; see
:mod:`raptor.sim.render`.

Conventions: the quadrotor is z-up (arms in the x-y plane); the NOCS-style tabletop classes
(bottle, bowl, camera, can, laptop, mug) are y-up, the camera's lens looks along +z, the mug's
handle is on +x and the laptop's lid stands at -z.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from raptor.errors import InputError, require

#: Built-in class names with a procedural mesh (besides the convex-hull fallback).
PROCEDURAL_CLASSES: tuple[str, ...] = (
    "quadrotor",
    "bottle",
    "bowl",
    "camera",
    "can",
    "laptop",
    "mug",
)


@dataclass(frozen=True)
class ColoredMesh:
    """A triangle mesh with per-vertex RGBA colours, vertices unshared between faces.

    Attributes:
        vertices_obj: (n, 3) float64 vertex positions in the object frame, metres.
        faces: (f, 3) int64 vertex indices, counter-clockwise seen from outside.
        colors: (n, 4) float32 RGBA in [0, 1] (shading baked in).
    """

    vertices_obj: np.ndarray
    faces: np.ndarray
    colors: np.ndarray

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) axis-aligned bounding box [min, max] of the vertices (object frame)."""
        return np.stack([self.vertices_obj.min(axis=0), self.vertices_obj.max(axis=0)])


def _trimesh() -> Any:
    return require("trimesh", "render", "rendering meshes")


# --------------------------------------------------------------------------------------------
# building blocks
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Part:
    mesh: Any  # trimesh.Trimesh
    rgb: tuple[float, float, float]


def _xform(rot: np.ndarray | None = None, trans: tuple[float, float, float] = (0, 0, 0)) -> Any:
    T = np.eye(4)
    if rot is not None:
        T[:3, :3] = rot
    T[:3, 3] = trans
    return T


def _rot_z_to_y() -> np.ndarray:
    """Rotation taking +z to +y (about x by -90 deg)."""
    return np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])


def _lathe(profile_rz: list[tuple[float, float]], sections: int) -> Any:
    """Surface of revolution about +y from an (r, y) profile (closed ends by r = 0 points)."""
    tm = _trimesh()
    mesh = tm.creation.revolve(np.asarray(profile_rz, dtype=float), sections=sections)
    mesh.apply_transform(_xform(_rot_z_to_y()))
    return mesh


def _box(extents: tuple[float, float, float], centre: tuple[float, float, float]) -> Any:
    tm = _trimesh()
    return tm.creation.box(extents=extents, transform=_xform(trans=centre))


def _quadrotor() -> list[_Part]:
    tm = _trimesh()
    parts: list[_Part] = []
    parts.append(_Part(_box((0.11, 0.11, 0.045), (0, 0, 0.005)), (0.15, 0.15, 0.17)))
    parts.append(_Part(_box((0.06, 0.05, 0.02), (0.0, 0.0, 0.035)), (0.85, 0.35, 0.1)))
    for k in range(4):
        ang = np.pi / 4 + k * np.pi / 2
        c, s = np.cos(ang), np.sin(ang)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        arm = _box((0.17, 0.018, 0.014), (0.0, 0.0, 0.0))
        arm.apply_transform(_xform(rot, (0.075 * c, 0.075 * s, 0.01)))
        parts.append(_Part(arm, (0.25, 0.25, 0.28)))
        tip = np.array([0.105 * c, 0.105 * s])
        motor = tm.creation.cylinder(radius=0.012, height=0.03, sections=8)
        motor.apply_transform(_xform(trans=(tip[0], tip[1], 0.025)))
        parts.append(_Part(motor, (0.6, 0.6, 0.62)))
        rotor = tm.creation.cylinder(radius=0.045, height=0.004, sections=12)
        rotor.apply_transform(_xform(trans=(tip[0], tip[1], 0.048)))
        colour = (0.9, 0.1, 0.1) if k < 2 else (0.1, 0.1, 0.9)
        parts.append(_Part(rotor, colour))
        leg = _box((0.008, 0.008, 0.06), (0.04 * c, 0.04 * s, -0.02))
        parts.append(_Part(leg, (0.1, 0.1, 0.1)))
    # A circular prop guard around the rotors: the class models the quadrotor as a cylinder about
    # its z axis (yaw-symmetric), and the guard makes the rendered outline match that model at
    # every yaw (an unguarded "x" frame is up to ~25 % narrower seen along a diagonal).
    guard = tm.creation.annulus(r_min=0.152, r_max=0.16, height=0.012, sections=32)
    guard.apply_transform(_xform(trans=(0.0, 0.0, 0.048)))
    parts.append(_Part(guard, (0.2, 0.2, 0.22)))
    skid = _box((0.008, 0.11, 0.006), (0.0, 0.0, -0.047))
    for dx in (-0.04, 0.04):
        s2 = skid.copy()
        s2.apply_translation((dx, 0.0, 0.0))
        parts.append(_Part(s2, (0.1, 0.1, 0.1)))
    return parts


def _bottle() -> list[_Part]:
    body = _lathe([(0, 0), (0.30, 0), (0.32, 0.02), (0.32, 0.55), (0.25, 0.70),
                   (0.12, 0.80), (0.12, 0.90), (0, 0.90)], 12)
    cap = _lathe([(0, 0.9), (0.13, 0.9), (0.13, 1.0), (0, 1.0)], 12)
    label = _lathe([(0.325, 0.18), (0.325, 0.42)], 12)
    return [_Part(body, (0.2, 0.6, 0.35)), _Part(cap, (0.9, 0.9, 0.92)),
            _Part(label, (0.95, 0.85, 0.3))]


def _bowl() -> list[_Part]:
    shell = _lathe([(0, 0), (0.30, 0), (0.45, 0.12), (0.50, 0.35), (0.50, 0.40),
                    (0.46, 0.40), (0.44, 0.20), (0.28, 0.06), (0, 0.06)], 16)
    return [_Part(shell, (0.85, 0.75, 0.55))]


def _can() -> list[_Part]:
    body = _lathe([(0, 0), (0.45, 0), (0.5, 0.05), (0.5, 0.95), (0.45, 1.0), (0, 1.0)], 14)
    band = _lathe([(0.505, 0.3), (0.505, 0.7)], 14)
    return [_Part(body, (0.75, 0.75, 0.78)), _Part(band, (0.8, 0.1, 0.12))]


def _mug() -> list[_Part]:
    tm = _trimesh()
    body = _lathe([(0, 0), (0.40, 0), (0.40, 1.0), (0.35, 1.0), (0.35, 0.08), (0, 0.08)], 14)
    handle = tm.creation.torus(major_radius=0.22, minor_radius=0.06, major_sections=10,
                               minor_sections=6)
    # torus lies in the x-y plane about z: keep the +x half, move its centre to the mug's side
    keep = handle.triangles_center[:, 0] > 0.0
    handle.update_faces(keep)
    handle.remove_unreferenced_vertices()
    handle.apply_translation((0.40, 0.5, 0.0))
    return [_Part(body, (0.9, 0.92, 0.95)), _Part(handle, (0.9, 0.92, 0.95)),
            _Part(_lathe([(0.351, 0.1), (0.351, 0.98)], 14), (0.45, 0.25, 0.15))]


def _camera() -> list[_Part]:
    tm = _trimesh()
    body = _box((1.0, 0.62, 0.45), (0.0, 0.31, 0.0))
    grip = _box((0.22, 0.62, 0.2), (-0.39, 0.31, 0.30))
    lens = tm.creation.cylinder(radius=0.24, height=0.4, sections=12)
    lens.apply_translation((0.1, 0.31, 0.42))
    glass = tm.creation.cylinder(radius=0.18, height=0.02, sections=12)
    glass.apply_translation((0.1, 0.31, 0.625))
    hump = _box((0.3, 0.18, 0.3), (0.1, 0.71, 0.0))
    button = tm.creation.cylinder(radius=0.05, height=0.06, sections=8,
                                  transform=_xform(_rot_z_to_y().T, (-0.35, 0.65, 0.2)))
    return [_Part(body, (0.12, 0.12, 0.13)), _Part(grip, (0.2, 0.2, 0.2)),
            _Part(lens, (0.25, 0.25, 0.27)), _Part(glass, (0.2, 0.3, 0.5)),
            _Part(hump, (0.15, 0.15, 0.16)), _Part(button, (0.7, 0.1, 0.1))]


def _laptop() -> list[_Part]:
    base = _box((1.0, 0.05, 0.7), (0.0, 0.025, 0.0))
    keys = _box((0.8, 0.004, 0.35), (0.0, 0.052, 0.08))
    # lid hinged at the base's back edge (z = -0.35), opened to 105 deg (leaning back towards -z)
    phi = -np.deg2rad(15.0)
    c, s = np.cos(phi), np.sin(phi)
    rot = np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    lid = _box((1.0, 0.7, 0.03), (0.0, 0.35, 0.0))
    screen = _box((0.88, 0.6, 0.004), (0.0, 0.37, 0.017))
    for m in (lid, screen):
        m.apply_transform(_xform(rot, (0.0, 0.05, -0.335)))
    return [_Part(base, (0.6, 0.6, 0.63)), _Part(keys, (0.1, 0.1, 0.1)),
            _Part(lid, (0.6, 0.6, 0.63)), _Part(screen, (0.1, 0.15, 0.35))]


_BUILDERS: dict[str, Callable[[], list[_Part]]] = {
    "quadrotor": _quadrotor,
    "bottle": _bottle,
    "bowl": _bowl,
    "camera": _camera,
    "can": _can,
    "laptop": _laptop,
    "mug": _mug,
}


# --------------------------------------------------------------------------------------------
# shading and fitting
# --------------------------------------------------------------------------------------------


def _axis_vector(up: str | None, default: str) -> np.ndarray:
    name = up or default
    sign = -1.0 if name.startswith("-") else 1.0
    axis = np.zeros(3)
    axis["xyz".index(name[-1])] = sign
    return axis


def bake_shading(
    vertices: np.ndarray,
    faces: np.ndarray,
    face_rgb: np.ndarray,
    up_obj: np.ndarray,
    ambient: float = 0.35,
) -> ColoredMesh:
    """Unshare vertices and bake Lambert shading per face into vertex colours.

    Args:
        vertices: (n, 3) object-frame vertices.
        faces: (f, 3) indices.
        face_rgb: (f, 3) albedo per face in [0, 1].
        up_obj: (3,) unit "up" axis of the object (key light comes from above, slightly tilted).
        ambient: ambient share.
    """
    tri = vertices[faces]  # (f, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    helper = np.array([1.0, 0.0, 0.0]) if abs(up_obj[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    side = np.cross(up_obj, helper)
    side /= np.linalg.norm(side)
    key = up_obj * 0.8 + side * 0.45 + np.cross(up_obj, side) * 0.4
    key /= np.linalg.norm(key)
    fill = -key + up_obj * 0.5
    fill /= np.linalg.norm(fill)
    shade = (
        ambient
        + 0.6 * np.clip(normals @ key, 0.0, None)
        + 0.2 * np.clip(normals @ fill, 0.0, None)
    )
    rgb = np.clip(face_rgb * shade[:, None], 0.0, 1.0)
    colors = np.concatenate([np.repeat(rgb, 3, axis=0), np.ones((3 * len(faces), 1))], axis=1)
    return ColoredMesh(
        vertices_obj=tri.reshape(-1, 3).astype(np.float64),
        faces=np.arange(3 * len(faces), dtype=np.int64).reshape(-1, 3),
        colors=colors.astype(np.float32),
    )


def _fit_to_bounds(vertices: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Scale and shift vertices axis by axis so that their bounding box is [lo, hi]."""
    vlo, vhi = vertices.min(axis=0), vertices.max(axis=0)
    scale = (hi - lo) / np.maximum(vhi - vlo, 1e-12)
    return (vertices - vlo) * scale + lo


def _outward(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces with outward winding (closed parts: trimesh's fix; open bands: faces
    turned away from the part's centre)."""
    mesh = mesh.copy()
    v = np.asarray(mesh.vertices, dtype=float)
    if mesh.is_watertight:
        mesh.fix_normals()
        return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)
    f = np.asarray(mesh.faces, dtype=np.int64).copy()
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = v.mean(axis=0)
    inward = np.einsum("ij,ij->i", n, tri.mean(axis=1) - centre) < 0
    f[inward] = f[inward][:, ::-1]
    return v, f


def _hull_parts(points: np.ndarray) -> list[_Part]:
    tm = _trimesh()
    hull = tm.convex.convex_hull(np.asarray(points, dtype=float))
    return [_Part(hull, (0.7, 0.55, 0.3))]


def class_mesh(cls: Any, seed: int = 0, base_dir: str | Path | None = None) -> ColoredMesh:
    """The render mesh of an object class, in its object frame.

    Args:
        cls: a :class:`raptor.objects.ObjectClass` (uses ``name``, ``points``, ``up``, ``mesh``).
        seed: varies the albedo slightly (deterministic).
        base_dir: directory that a relative ``cls.mesh`` path is resolved against.

    Returns:
        The mesh; for procedural and hull meshes its bounding box equals that of ``cls.points``.
    """
    points = np.asarray(cls.points, dtype=float)
    default_up = "z" if cls.name == "quadrotor" else "y"
    up_obj = _axis_vector(getattr(cls, "up", None), default_up)
    rng = np.random.default_rng(seed)
    mesh_path = getattr(cls, "mesh", None)
    if mesh_path:
        return load_mesh_file(mesh_path, up_obj, base_dir)
    parts = _BUILDERS.get(cls.name, lambda: _hull_parts(points))()
    vertices = []
    faces = []
    face_rgb = []
    offset = 0
    for part in parts:
        v, f = _outward(part.mesh)
        vertices.append(v)
        faces.append(f + offset)
        jitter = rng.uniform(-0.04, 0.04, size=3)
        face_rgb.append(np.tile(np.clip(np.array(part.rgb) + jitter, 0, 1), (len(f), 1)))
        offset += len(v)
    v_all = np.concatenate(vertices)
    f_all = np.concatenate(faces)
    lo, hi = points.min(axis=0), points.max(axis=0)
    v_all = _fit_to_bounds(v_all, lo, hi)
    return bake_shading(v_all, f_all, np.concatenate(face_rgb), up_obj)


def load_mesh_file(
    path: str | Path, up_obj: np.ndarray | None = None, base_dir: str | Path | None = None
) -> ColoredMesh:
    """Load a mesh file (any format trimesh reads) as a flat-coloured :class:`ColoredMesh`.

    The file's geometry is used as is (object frame, metres). Vertex or face colours are kept when
    the file has them; textures are reduced to their main colour.
    """
    tm = _trimesh()
    p = Path(path)
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    if not p.is_file():
        raise InputError(f"mesh file not found: {p}", p)
    try:
        loaded = tm.load(str(p), force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise InputError(f"cannot read mesh: {exc}", p) from exc
    if len(loaded.faces) == 0:
        raise InputError("mesh has no faces", p)
    try:
        face_rgb = np.asarray(loaded.visual.face_colors, dtype=float)[:, :3] / 255.0
    except Exception:
        face_rgb = np.full((len(loaded.faces), 3), 0.7)
    up = np.array([0.0, 1.0, 0.0]) if up_obj is None else up_obj
    faces = np.asarray(loaded.faces, dtype=np.int64)
    if loaded.is_watertight:
        loaded.fix_normals()
        faces = np.asarray(loaded.faces, dtype=np.int64)
    else:  # open surface: draw both sides (the renderer culls back faces)
        faces = np.concatenate([faces, faces[:, ::-1]])
        face_rgb = np.concatenate([face_rgb, face_rgb])
    return bake_shading(np.asarray(loaded.vertices, dtype=float), faces, face_rgb, up)
