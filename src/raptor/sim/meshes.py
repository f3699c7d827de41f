"""Procedural, low-poly, vertex-coloured meshes of the built-in object classes (render extra).

Every mesh is built in the class's object frame from trimesh primitives, on the class's points
(:attr:`ObjectClass.points`): its silhouette's outline is the outline of the projected points at
every view, so that the min-area box of a rendered silhouette is the box the measurement model
predicts from the points. Symmetric classes (two rings of 16 points) are surfaces of revolution
with 16 sides at the rings' angles; vertex classes follow their vertices' hull (bowl rings, mug
handle, laptop lid); box classes fill their box. Details stand at most 0.2 mm proud of the faces.
The mesh is then fitted, axis by axis, so that its bounding box equals the bounding box of the
points (an identity for the built-in sizes): the mesh's size always matches the class definition.
A class whose ``mesh`` field names a file (OBJ/PLY/GLB/...) is loaded with trimesh as is (object
frame, metres).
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


#: Sides of the procedural surfaces of revolution: as many as the points in each ring of a
#: symmetric class (:data:`raptor.objects.CYLINDER_RING_POINTS`) and at the same angles, so that a
#: cylindrical mesh's outline is exactly the hull of the class's rings at every view.
_SECTIONS = 16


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
    """A ducted quadrotor, 0.27 m across and 0.13 m high (the class's cylinder of points).

    The class models the drone as a cylinder about its z axis (two rings of 16 points), so the
    mesh's outline is made to be that cylinder's at every view: a rotor duct (16-sided, aligned
    with the points' rings) at the top and a landing hoop of the same radius at the bottom, joined
    by four struts. Seen from any direction the min-area box of the silhouette is then the points'
    box (an open "x" frame would be up to ~25 % narrower seen along a diagonal, and legs narrower
    than the rotors ~10 % lower seen from slightly above).
    """
    tm = _trimesh()
    r_out, half_h = 0.135, 0.065
    parts: list[_Part] = []
    parts.append(_Part(_box((0.10, 0.10, 0.04), (0, 0, 0.0)), (0.15, 0.15, 0.17)))
    parts.append(_Part(_box((0.06, 0.05, 0.016), (0.0, 0.0, 0.028)), (0.85, 0.35, 0.1)))
    for k in range(4):
        ang = np.pi / 4 + k * np.pi / 2
        c, s = np.cos(ang), np.sin(ang)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        arm = _box((0.13, 0.016, 0.012), (0.0, 0.0, 0.0))
        arm.apply_transform(_xform(rot, (0.065 * c, 0.065 * s, 0.012)))
        parts.append(_Part(arm, (0.25, 0.25, 0.28)))
        tip = np.array([0.085 * c, 0.085 * s])
        motor = tm.creation.cylinder(radius=0.012, height=0.024, sections=8)
        motor.apply_transform(_xform(trans=(tip[0], tip[1], 0.03)))
        parts.append(_Part(motor, (0.6, 0.6, 0.62)))
        rotor = tm.creation.cylinder(radius=0.042, height=0.004, sections=12)
        rotor.apply_transform(_xform(trans=(tip[0], tip[1], 0.044)))
        colour = (0.9, 0.1, 0.1) if k < 2 else (0.1, 0.1, 0.9)
        parts.append(_Part(rotor, colour))
        strut = _box((0.01, 0.01, 0.11), (0.0, 0.0, 0.0))
        strut.apply_transform(_xform(rot, (0.128 * c, 0.128 * s, -0.005)))
        parts.append(_Part(strut, (0.1, 0.1, 0.1)))
    duct = tm.creation.annulus(r_min=r_out - 0.008, r_max=r_out, height=0.04, sections=16)
    duct.apply_transform(_xform(trans=(0.0, 0.0, half_h - 0.02)))
    parts.append(_Part(duct, (0.2, 0.2, 0.22)))
    hoop = tm.creation.annulus(r_min=r_out - 0.008, r_max=r_out, height=0.01, sections=16)
    hoop.apply_transform(_xform(trans=(0.0, 0.0, -half_h + 0.005)))
    parts.append(_Part(hoop, (0.1, 0.1, 0.1)))
    return parts


def _bands(r: float, edges: list[float], rgbs: list[tuple[float, float, float]]) -> list[_Part]:
    """Open cylindrical bands of radius r about +y between consecutive heights ``edges``."""
    return [_Part(_lathe([(r, y0), (r, y1)], _SECTIONS), rgb)
            for y0, y1, rgb in zip(edges[:-1], edges[1:], rgbs, strict=True)]


def _bottle() -> list[_Part]:
    """A flask-like bottle 0.08 x 0.22 m: the class's cylinder with a lid as wide as the body and
    a groove under it. A narrow neck would not fit the class's points: seen from 40 deg above it
    makes the outline ~7 % shorter, and the near (top) ring, the widest in the image, narrower."""
    r, h = 0.04, 0.11
    bottom = _lathe([(0, -h), (r, -h)], _SECTIONS)
    groove = _lathe([(r, 0.07), (0.037, 0.073), (0.037, 0.077), (r, 0.08)], _SECTIONS)
    lid = _lathe([(r, 0.08), (r, h), (0, h)], _SECTIONS)
    green, label = (0.2, 0.6, 0.35), (0.95, 0.85, 0.3)
    return [_Part(bottom, green), *_bands(r, [-h, -0.05, 0.03, 0.07], [green, label, green]),
            _Part(groove, green), _Part(lid, (0.9, 0.9, 0.92))]


def _bowl() -> list[_Part]:
    """A bowl whose outer surface is the hull of the class's three rings (rim, belly, foot)."""
    shell = _lathe([(0, -0.035), (0.035, -0.035), (0.068, 0.0), (0.08, 0.035),
                    (0.075, 0.035), (0.063, 0.0), (0.03, -0.029), (0, -0.029)], _SECTIONS)
    return [_Part(shell, (0.85, 0.75, 0.55))]


def _can() -> list[_Part]:
    """A can: the class's cylinder (0.07 x 0.12 m), grey with a red band."""
    r, h = 0.035, 0.06
    bottom = _lathe([(0, -h), (r, -h)], _SECTIONS)
    top = _lathe([(r, h), (0, h)], _SECTIONS)
    grey, red = (0.75, 0.75, 0.78), (0.8, 0.1, 0.12)
    return [_Part(bottom, grey), *_bands(r, [-h, -0.025, 0.025, h], [grey, red, grey]),
            _Part(top, grey)]


def _mug() -> list[_Part]:
    """A mug on the class's vertices: body rings (0.09 m wide, 0.10 m high, axis at x = -0.015)
    and a squared handle whose outer bar spans the 6 handle vertices (x = 0.06)."""
    tm = _trimesh()
    body = _lathe([(0, -0.05), (0.045, -0.05), (0.045, 0.05), (0.041, 0.05), (0.041, -0.042),
                   (0, -0.042)], _SECTIONS)
    body.apply_translation((-0.015, 0.0, 0.0))
    coffee = tm.creation.cylinder(radius=0.0405, height=0.002, sections=_SECTIONS,
                                  transform=_xform(_rot_z_to_y(), (-0.015, 0.03, 0.0)))
    white = (0.9, 0.92, 0.95)
    handle = [
        _box((0.01, 0.064, 0.016), (0.055, 0.0, 0.0)),
        _box((0.03, 0.01, 0.016), (0.04, 0.027, 0.0)),
        _box((0.03, 0.01, 0.016), (0.04, -0.027, 0.0)),
    ]
    return [_Part(body, white), _Part(coffee, (0.45, 0.25, 0.15)),
            *(_Part(m, white) for m in handle)]


def _camera() -> list[_Part]:
    """A box camera filling the class's 0.11 x 0.08 x 0.12 m box (the class's 8 corner points),
    its lens (looking along +z), a viewfinder and a button only 0.2 mm proud of the faces: any part
    standing out of the body's box (a long lens barrel) would leave the box's corners empty and
    the outline a few percent smaller than the points'."""
    tm = _trimesh()
    sx, sy, sz = 0.11, 0.08, 0.12
    proud = 2e-4
    body = _box((sx, sy, sz), (0.0, 0.0, 0.0))
    ring = tm.creation.annulus(r_min=0.026, r_max=0.034, height=proud, sections=_SECTIONS)
    ring.apply_translation((0.012, 0.0, 0.5 * sz + 0.5 * proud))
    glass = tm.creation.cylinder(radius=0.026, height=proud / 2, sections=_SECTIONS)
    glass.apply_translation((0.012, 0.0, 0.5 * sz + 0.25 * proud))
    finder = _box((0.03, 0.02, proud), (-0.03, 0.025, -0.5 * sz - 0.5 * proud))
    button = _box((0.012, proud, 0.012), (-0.035, 0.5 * sy + 0.5 * proud, 0.03))
    return [_Part(body, (0.12, 0.12, 0.13)), _Part(ring, (0.3, 0.3, 0.32)),
            _Part(glass, (0.2, 0.3, 0.5)), _Part(finder, (0.05, 0.05, 0.06)),
            _Part(button, (0.7, 0.1, 0.1))]


def _laptop() -> list[_Part]:
    """An open laptop on the class's 12 vertices: the base slab (0.32 x 0.02 x 0.22 m) and a lid
    from the hinge at the base's back edge to the 8 mm thick top edge, opened to 105 deg towards
    -z (the convex hull of the 4 top-edge vertices and the hinge). The keyboard and screen stand
    0.2 mm proud of faces inside the vertices' hull, so the mesh's hull is exactly theirs."""
    tm = _trimesh()
    x, y0, y1, z0, z1 = 0.16, -0.1114, -0.0914, -0.079, 0.141
    proud = 2e-4
    base = _box((2 * x, y1 - y0, z1 - z0), (0.0, 0.5 * (y0 + y1), 0.5 * (z0 + z1)))
    keys = _box((0.26, proud, 0.10), (0.0, y1 + 0.5 * proud, 0.02))
    top_front = np.array([0.1114, -0.1333])  # (y, z) of the lid's top edge
    top_back = np.array([0.1094, -0.1410])
    hinge_front = np.array([y1, z0])
    hinge_back = np.array([y1 - 0.008, z0])
    yz = np.array([top_front, top_back, hinge_front, hinge_back])
    lid = tm.convex.convex_hull(np.array([[sx, yy, zz] for sx in (-x, x) for yy, zz in yz]))
    # the screen: a thin slab on the lid's front face (hinge_front -> top_front), inset
    along = top_front - hinge_front
    normal = np.array([-along[1], along[0]]) / np.linalg.norm(along)
    if normal[1] < 0:  # out of the lid's front face: up and towards +z
        normal = -normal
    corners = [hinge_front + t * along + h * normal for t in (0.12, 0.95) for h in (0.0, proud)]
    screen = tm.convex.convex_hull(np.array([[sx, yy, zz] for sx in (-0.14, 0.14)
                                             for yy, zz in corners]))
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


def _outward(mesh: Any, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces with outward winding (closed parts: trimesh's fix; open parts such as
    bands and end disks: faces turned away from ``centre`` (3,), the centre of the whole object,
    so that a disk closing a band faces out of the object, not at random)."""
    mesh = mesh.copy()
    v = np.asarray(mesh.vertices, dtype=float)
    if mesh.is_watertight:
        mesh.fix_normals()
        return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)
    f = np.asarray(mesh.faces, dtype=np.int64).copy()
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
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
    if mesh_path:  # the file is in the class's user frame; the scenes move its centre
        mesh = load_mesh_file(mesh_path, up_obj, base_dir)
        centre = np.asarray(getattr(cls, "centre", (0.0, 0.0, 0.0)), dtype=float)
        if np.any(centre != 0.0):
            mesh = ColoredMesh(mesh.vertices_obj - centre, mesh.faces, mesh.colors)
        return mesh
    parts = _BUILDERS.get(cls.name, lambda: _hull_parts(points))()
    vertices = []
    faces = []
    face_rgb = []
    offset = 0
    all_v = np.concatenate([np.asarray(p.mesh.vertices, dtype=float) for p in parts])
    centre = 0.5 * (all_v.min(axis=0) + all_v.max(axis=0))
    for part in parts:
        v, f = _outward(part.mesh, centre)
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
