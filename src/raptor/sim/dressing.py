"""Photographic dressing of a static scene: photo walls and floors, photo-textured distractors.

:func:`dress_scene` (called by :func:`raptor.sim.scene.build_scene` when
``SceneConfig.photos`` or ``SceneConfig.distractors`` is set) takes the procedural scene and

* with ``photos``: hangs posters and pictures (crops of the photos, framed) over each wall's
  procedural texture, covers the floor with a seamless tile of a surface photo (brick, gravel,
  grass; any photo of a user's folder) and gives the clutter boxes photo textures;
* with ``distractors = N``: adds N photo-textured objects near the targets: panels (boards,
  screens, posters on stands) and crates standing on the floor behind the target as the camera
  sees it (drone; tabletop: around the table), and boxes (books, packages) and flat sheets
  (papers, magazines) on the table around the objects. Their faces are cells of one photo atlas
  (one draw call). Each is kept clear of the camera's path and of every target at every frame,
  and only while all of them together block the camera's sight line to a target in at most an
  eighth of the frames (they occlude it now and then, as the pillars do).

Distractors are ordinary static geometry: they are drawn in the segmentation pass like the rest
of the scene, so the masks, the visible share and gt_boxes.csv stay exact. The lighting is baked
into them as into the rest of the scene. Deterministic for the seed (its own random stream: the
procedural scene is the same with and without dressing).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from raptor.geometry import matrix_from_quat
from raptor.sim.photos import (
    SKIMAGE,
    PhotoSet,
    load_photos,
    photo_atlas,
    photo_crop,
    poster_wall,
    seamless_tile,
)
from raptor.sim.scene import SceneConfig, SceneMesh, StaticScene, quad_mesh

__all__ = ["Distractor", "dress_scene", "place_distractors"]

_ATLAS_CELLS = 4
# view direction of someone inside the room facing each wall, x up: the wall's rightward axis
_WALL_RIGHT = {"+x": (0.0, -1.0), "-x": (0.0, 1.0), "+y": (1.0, 0.0), "-y": (-1.0, 0.0)}


@dataclass(frozen=True)
class Distractor:
    """An oriented box in the world: ``centre`` (3,), full ``size`` (3,) along its own axes,
    ``yaw`` about z (rad), ``kind`` (panel, crate, box or sheet)."""

    centre: np.ndarray
    size: np.ndarray
    yaw: float
    kind: str

    def axes(self) -> np.ndarray:
        """(3, 3) rows: the box's x, y, z axes in the world."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(...,) distance of points (..., 3) to the box (0 inside)."""
        local = (np.asarray(points, float) - self.centre) @ self.axes().T
        return np.asarray(np.linalg.norm(np.maximum(np.abs(local) - self.size / 2, 0.0), axis=-1))

    def footprint_radius(self) -> float:
        return float(np.linalg.norm(self.size[:2]) / 2)


def dress_scene(static: StaticScene, scenario: Any, config: SceneConfig, seed: int
                ) -> StaticScene:
    """The scene with photo textures (``config.photos``) and ``config.distractors``
    distractors (see the module docstring)."""
    rng = np.random.default_rng([int(seed), 60221])
    photos = load_photos(config.photos if config.photos is not None else SKIMAGE)
    meshes = list(static.meshes)
    if config.photos is not None:
        meshes = _photo_surfaces(rng, photos, meshes)
    if config.distractors > 0:
        boxes = place_distractors(rng, scenario, meshes, config.distractors)
        atlas = photo_atlas(rng, photos, _ATLAS_CELLS, 256)
        ambient = np.asarray(static.ambient, float)
        for d in boxes:
            meshes += _distractor_meshes(rng, d, atlas, static.lights, ambient)
    return dataclasses.replace(static, meshes=tuple(meshes))


# --------------------------------------------------------------------------------------------
# photo surfaces
# --------------------------------------------------------------------------------------------


def _photo_surfaces(rng: np.random.Generator, photos: PhotoSet, meshes: list[SceneMesh]
                    ) -> list[SceneMesh]:
    """Walls with posters, a photo floor, photo-textured clutter boxes."""
    out: list[SceneMesh] = []
    clutter_tex: dict[int, np.ndarray] = {}
    floor_tile = float(rng.uniform(2.0, 4.0))  # metres per (2 x 2 mirrored) floor texture
    for m in meshes:
        side = m.name[-2:]
        if m.name.startswith("wall") and side in _WALL_RIGHT and m.texture is not None:
            out.append(_poster_wall_mesh(rng, photos, m, side))
        elif m.name.startswith("floor") and m.texture is not None:
            tex = seamless_tile(rng, photos, 512)
            uv = (m.vertices_world[:, :2] / floor_tile).astype(np.float32)
            out.append(dataclasses.replace(m, texture=tex, uv=uv))
        elif m.name.startswith("clutter") and m.texture is not None:
            key = id(m.texture)
            if key not in clutter_tex:
                clutter_tex[key] = photo_crop(rng, photos, 256, 256)
            out.append(dataclasses.replace(m, texture=clutter_tex[key]))
        else:
            out.append(m)
    return out


def _poster_wall_mesh(rng: np.random.Generator, photos: PhotoSet, m: SceneMesh, side: str
                      ) -> SceneMesh:
    """One wall, its texture mapped once over it (upright, as seen from inside the room)."""
    right = np.array([*_WALL_RIGHT[side], 0.0])
    u = m.vertices_world @ right
    z = m.vertices_world[:, 2]
    length = float(u.max() - u.min())
    height = float(z.max() - z.min())
    h_px = 512
    w_px = int(np.clip(round(h_px * length / max(height, 1e-6)), 64, 2048))
    # the procedural texture as the paint between the pictures, about 1 m per repeat
    base_px = max(16, round(h_px / max(height, 1e-6)))
    base = cv2.resize(m.texture, (base_px, base_px), interpolation=cv2.INTER_AREA)  # type: ignore[arg-type]
    tex = poster_wall(rng, photos, base, w_px, h_px, coverage=float(rng.uniform(0.45, 0.75)))
    uv = np.stack([(u - u.min()) / max(length, 1e-9), (z - z.min()) / max(height, 1e-9)], 1)
    return dataclasses.replace(m, texture=tex, uv=uv.astype(np.float32))


# --------------------------------------------------------------------------------------------
# distractors
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Tracks:
    """What distractors must keep clear of: camera positions (m, 3), target centres per target
    (m, 3) with their radii, and each target's in-view frames."""

    cams: np.ndarray
    centres: list[np.ndarray]
    radii: list[float]
    in_view: list[np.ndarray]


def _tracks(scenario: Any) -> _Tracks:
    cams = np.asarray(scenario.p_world_cam, float)
    R_wc = matrix_from_quat(np.asarray(scenario.q_world_cam, float))
    centres, radii, in_view = [], [], []
    for o in scenario.objects:
        pts = np.asarray(scenario.classes[o.class_name].points, float)
        c_obj = (pts.min(axis=0) + pts.max(axis=0)) / 2
        radii.append(float(np.max(np.linalg.norm(pts - c_obj, axis=1))))
        R = matrix_from_quat(np.asarray(o.q_world_obj, float))
        c = np.asarray(o.p_world_obj, float) + R @ c_obj
        centres.append(c)
        d_cam = np.einsum("mji,mj->mi", R_wc, c - cams)
        uv = scenario.camera.project(d_cam)
        in_view.append(np.flatnonzero((d_cam[:, 2] > 0.3) & scenario.camera.in_image(uv)))
    return _Tracks(cams, centres, radii, in_view)


def _sight_blocked(d: Distractor, tracks: _Tracks) -> list[np.ndarray]:
    """Per target, (m,) bool: the camera -> target centre segment passes through ``d``."""
    t = np.linspace(0.05, 0.95, 24)[None, :, None]
    out = []
    for c in tracks.centres:
        pts = tracks.cams[:, None] + t * (c - tracks.cams)[:, None]
        out.append(np.any(d.distance(pts) <= 0.0, axis=1))
    return out


def _obstacles(meshes: list[SceneMesh]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(lo, hi) world bounds of the meshes that stand in the room (clutter, pillars, table)."""
    out = []
    for m in meshes:
        if m.name.startswith(("clutter", "pillar", "table", "leg")):
            out.append((m.vertices_world.min(axis=0), m.vertices_world.max(axis=0)))
    return out


def _overlaps(d: Distractor, boxes: list[tuple[np.ndarray, np.ndarray]], margin: float) -> bool:
    r = d.footprint_radius() + margin
    lo_z, hi_z = d.centre[2] - d.size[2] / 2, d.centre[2] + d.size[2] / 2
    for lo, hi in boxes:
        if hi[2] <= lo_z + 1e-6 or lo[2] >= hi_z - 1e-6:
            continue  # one above the other (e.g. a sheet on the table)
        if np.all(d.centre[:2] > lo[:2] - r) and np.all(d.centre[:2] < hi[:2] + r):
            return True
    return False


def place_distractors(rng: np.random.Generator, scenario: Any, meshes: list[SceneMesh],
                      count: int) -> list[Distractor]:
    """Up to ``count`` distractors for the scenario (see the module docstring)."""
    tracks = _tracks(scenario)
    room_lo, room_hi = _room_bounds(meshes)
    obstacles = _obstacles(meshes)
    table = scenario.table_size is not None or scenario.name == "tabletop"
    on_table = count - count // 3 if table else 0
    blocked = [np.zeros(len(tracks.cams), bool) for _ in tracks.centres]
    budget = max(2, len(tracks.cams) // 8)
    placed: list[Distractor] = []
    for n in range(count):
        for _ in range(200):
            if n < on_table:
                d = _propose_on_table(rng, scenario)
            else:
                d = _propose_behind(rng, tracks, room_lo[2], table)
            if d is None or not _inside(d, room_lo, room_hi):
                continue
            if _overlaps(d, obstacles, 0.02) or _too_close(d, tracks, table):
                continue
            hits = _sight_blocked(d, tracks)
            if any(np.count_nonzero(b | h) > budget for b, h in zip(blocked, hits, strict=True)):
                continue
            blocked = [b | h for b, h in zip(blocked, hits, strict=True)]
            placed.append(d)
            lo = d.centre - d.footprint_radius() * np.array([1.0, 1.0, 0.0]) - [0, 0, d.size[2] / 2]
            hi = d.centre + d.footprint_radius() * np.array([1.0, 1.0, 0.0]) + [0, 0, d.size[2] / 2]
            obstacles.append((lo, hi))
            break
    return placed


def _room_bounds(meshes: list[SceneMesh]) -> tuple[np.ndarray, np.ndarray]:
    walls = [m.vertices_world for m in meshes if m.name.startswith(("wall", "floor"))]
    v = np.concatenate(walls) if walls else np.concatenate([m.vertices_world for m in meshes])
    return v.min(axis=0), v.max(axis=0)


def _inside(d: Distractor, lo: np.ndarray, hi: np.ndarray) -> bool:
    r = d.footprint_radius() + 0.05
    return bool(np.all(d.centre[:2] - r > lo[:2]) and np.all(d.centre[:2] + r < hi[:2])
                and d.centre[2] + d.size[2] / 2 < hi[2] - 0.05)


def _too_close(d: Distractor, tracks: _Tracks, table: bool) -> bool:
    """Whether ``d`` comes near the camera's path or a target at some frame."""
    if float(d.distance(tracks.cams).min()) < 0.3:
        return True
    margin = 0.03 if table else 0.3
    return any(float(d.distance(c).min()) < r + margin
               for c, r in zip(tracks.centres, tracks.radii, strict=True))


def _propose_on_table(rng: np.random.Generator, scenario: Any) -> Distractor | None:
    """A box (book, package) or a sheet (paper, magazine) lying on the table top (z = 0)."""
    table = np.asarray(scenario.table_size or (1.2, 0.8, 0.04), float)
    if rng.random() < 0.35:
        size = np.array([rng.uniform(0.15, 0.32), rng.uniform(0.1, 0.24), 0.002])
        kind = "sheet"
    else:
        size = np.array([rng.uniform(0.04, 0.26), rng.uniform(0.04, 0.2), rng.uniform(0.02, 0.22)])
        kind = "box"
    d = Distractor(np.zeros(3), size, float(rng.uniform(0, np.pi)), kind)
    half = table[:2] / 2 - d.footprint_radius() - 0.01
    if np.any(half <= 0):
        return None
    xy = rng.uniform(-half, half)
    return Distractor(np.array([xy[0], xy[1], size[2] / 2]), size, d.yaw, kind)


def _propose_behind(rng: np.random.Generator, tracks: _Tracks, floor_z: float, table: bool
                    ) -> Distractor | None:
    """A panel or a crate on the floor beyond a target, as the camera sees it at some frame."""
    i = int(rng.integers(0, len(tracks.centres)))
    frames = tracks.in_view[i] if len(tracks.in_view[i]) else np.arange(len(tracks.cams))
    k = int(rng.choice(frames))
    target = tracks.centres[i][k]
    sight = target[:2] - tracks.cams[k, :2]
    dist = float(np.linalg.norm(sight))
    if dist < 1e-6:
        return None
    ahead = sight / dist
    lateral = np.array([-ahead[1], ahead[0]])
    near, far = (0.9, 2.5) if table else (0.7, 3.0)
    xy = target[:2] + ahead * rng.uniform(near, far) + lateral * rng.uniform(-1.5, 1.5)
    if rng.random() < 0.55:
        size = np.array([rng.uniform(0.02, 0.05), rng.uniform(0.8, 2.0), rng.uniform(0.8, 2.2)])
        yaw = float(np.arctan2(ahead[1], ahead[0]) + rng.uniform(-0.5, 0.5))
        kind = "panel"  # its broad faces (+-x) towards the camera
    else:
        size = rng.uniform(0.3, 1.0, 3)
        yaw = float(rng.uniform(0, np.pi))
        kind = "crate"
    return Distractor(np.array([xy[0], xy[1], floor_z + size[2] / 2]), size, yaw, kind)


def _distractor_meshes(rng: np.random.Generator, d: Distractor, atlas: np.ndarray,
                       lights: tuple[Any, ...], ambient: np.ndarray) -> list[SceneMesh]:
    """The faces of ``d`` (not the bottom, which rests on a surface), each a random atlas cell
    shown upright (u rightwards, v up as seen from outside)."""
    ex, ey, ez = d.axes()
    hx, hy, hz = d.size / 2
    c = d.centre
    faces = {  # origin, edge_u (rightwards), edge_v (up), both seen from outside
        "+x": (c + hx * ex - hy * ey - hz * ez, 2 * hy * ey, 2 * hz * ez),
        "-x": (c - hx * ex + hy * ey - hz * ez, -2 * hy * ey, 2 * hz * ez),
        "+y": (c + hx * ex + hy * ey - hz * ez, -2 * hx * ex, 2 * hz * ez),
        "-y": (c - hx * ex - hy * ey - hz * ez, 2 * hx * ex, 2 * hz * ez),
        "+z": (c - hx * ex - hy * ey + hz * ez, 2 * hx * ex, 2 * hy * ey),
    }
    out = []
    n = _ATLAS_CELLS
    inset = 2.0 / 256.0
    for key, (o, eu, ev) in faces.items():
        sub = 2 if max(np.linalg.norm(eu), np.linalg.norm(ev)) > 0.5 else 1
        m = quad_mesh(o, eu, ev, atlas, lights, ambient, subdivisions=sub, texel_m=1.0,
                      name=f"distractor-{d.kind}{key}")
        assert m.uv is not None
        a = m.uv[:, 0] / max(float(np.linalg.norm(eu)), 1e-12)
        b = m.uv[:, 1] / max(float(np.linalg.norm(ev)), 1e-12)
        row, col = divmod(int(rng.integers(0, n * n)), n)
        u = (col + inset + a * (1 - 2 * inset)) / n
        v = (n - 1 - row + inset + b * (1 - 2 * inset)) / n
        out.append(dataclasses.replace(m, uv=np.stack([u, v], 1).astype(np.float32)))
    return out
