"""Static surroundings of a rendered scenario: room, table, clutter, occluders, lighting, textures.

Everything here is plain numpy (no OpenGL): :func:`build_scene` turns a
:class:`raptor.sim.scenario.Scenario` into world-frame triangle meshes with procedural textures and
*baked* lighting, and a per-frame RGB gain curve (the lighting variation). The renderer
(:mod:`raptor.sim.render`) draws them unlit, which is what makes it fast on a CPU rasteriser.

Lighting model (baked into vertex colours): ambient + point lights at the ceiling with Lambert and
a soft ``1 / (1 + (d / d0)^2)`` falloff, evaluated at the vertices of subdivided quads. Lights are
random per seed (position, intensity, colour temperature); the per-frame gain varies smoothly
(slow drift plus flicker) and is applied to the rendered image.

Occluders (drone scenario): pillars are placed on the camera-to-target line of sight at frames
chosen (deterministically from the seed) among those where the target is in front of the camera,
so the target passes behind them; a pillar is kept only if it stays clear of the camera's and the
target's trajectories at all times.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from raptor.geometry import matrix_from_quat


@dataclass(frozen=True)
class SceneConfig:
    """Options of the static scene.

    Attributes:
        clutter: number of clutter boxes/cylinders on the floor (drone) or around the table.
        occluders: number of line-of-sight pillars to try to place (drone scenario).
        texture_size: side of the procedural texture images, pixels.
        light_variation: relative amplitude of the per-frame brightness change (0 = constant).
        subdivisions: quads per side of each wall for baking lighting.
        photos: photographs on the walls, the floor and the clutter (:mod:`raptor.sim.dressing`):
            ``"skimage"`` (scikit-image's bundled photos), a folder of images, or None
            (procedural textures only).
        distractors: photo-textured boxes, panels and sheets placed near the targets and
            behind them as seen from the camera (0: none).
    """

    clutter: int = 8
    occluders: int = 2
    texture_size: int = 256
    light_variation: float = 0.2
    subdivisions: int = 10
    photos: str | None = None
    distractors: int = 0


@dataclass(frozen=True)
class SceneMesh:
    """A static world-frame mesh (unlit, shading baked in).

    Attributes:
        vertices_world: (n, 3) float64, metres, world frame (z up).
        faces: (f, 3) int64.
        colors: (n, 4) float32 RGBA in [0, 1] (multiplies the texture).
        uv: (n, 2) float32 texture coordinates (repeat wrap), or None.
        texture: (s, s, 3) uint8 RGB image, or None.
        name: what it is ("floor", "pillar", ...).
    """

    vertices_world: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    uv: np.ndarray | None
    texture: np.ndarray | None
    name: str = ""


@dataclass(frozen=True)
class Light:
    """A baked point light: position_world (3,), rgb (3,) intensity, falloff distance d0 (m)."""

    position_world: np.ndarray
    rgb: np.ndarray
    d0: float


@dataclass(frozen=True)
class StaticScene:
    """The scene around the targets.

    Attributes:
        meshes: static meshes.
        gains: (m, 3) per-frame RGB multipliers of the rendered image (lighting variation).
        occluder_frames: frames at which an occluder was placed on the target's line of sight.
        background_rgb: clear colour (0..1).
        lights: the baked point lights.
        ambient: the baked ambient irradiance (RGB), for meshes added later
            (:mod:`raptor.sim.dressing`).
    """

    meshes: tuple[SceneMesh, ...]
    gains: np.ndarray
    occluder_frames: tuple[int, ...] = ()
    background_rgb: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lights: tuple[Light, ...] = field(default=())
    ambient: tuple[float, float, float] = (0.35, 0.35, 0.35)


# --------------------------------------------------------------------------------------------
# procedural textures
# --------------------------------------------------------------------------------------------


def _value_noise(rng: np.random.Generator, size: int, octaves: int = 4) -> np.ndarray:
    """Smooth fractal noise in [0, 1], (size, size) float32, tileable enough for repeat wrap."""
    out = np.zeros((size, size), np.float32)
    amp = 1.0
    total = 0.0
    cells = 4
    for _ in range(octaves):
        grid = rng.random((cells, cells)).astype(np.float32)
        grid = np.concatenate([grid, grid[:1]], axis=0)
        grid = np.concatenate([grid, grid[:, :1]], axis=1)
        up = cv2.resize(grid, (size + size // cells, size + size // cells),
                        interpolation=cv2.INTER_CUBIC)[:size, :size]
        out += amp * up
        total += amp
        amp *= 0.5
        cells *= 2
    out /= total
    lo, hi = float(out.min()), float(out.max())
    return (out - lo) / max(hi - lo, 1e-6)


def _rand_rgb(rng: np.random.Generator, lo: float = 0.2, hi: float = 0.9) -> np.ndarray:
    return rng.uniform(lo, hi, size=3)


def make_texture(kind: str, rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """A procedural texture image (size, size, 3) uint8.

    Kinds: ``tiles``, ``wood``, ``plaster``, ``checker``, ``stripes``, ``carpet``, ``concrete``.
    """
    n = _value_noise(rng, size)
    base = _rand_rgb(rng)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    if kind == "tiles":
        k = int(rng.integers(2, 6))
        tile = (np.floor(xx * k) + 7 * np.floor(yy * k)).astype(int)
        jitter = rng.uniform(0.85, 1.15, size=(7 * k + k + 1,))[tile]
        grout = ((xx * k) % 1.0 < 0.04) | ((yy * k) % 1.0 < 0.04)
        img = base[None, None] * (jitter * (0.9 + 0.2 * n))[..., None]
        img[grout] = 0.85 * np.array([0.8, 0.8, 0.78])
    elif kind == "wood":
        rings = 0.5 + 0.5 * np.sin((yy * rng.uniform(20, 40) + 6.0 * n) * np.pi)
        a = np.array([0.55, 0.35, 0.18]) * rng.uniform(0.8, 1.2)
        b = np.array([0.35, 0.2, 0.1]) * rng.uniform(0.8, 1.2)
        img = a[None, None] * rings[..., None] + b[None, None] * (1 - rings[..., None])
    elif kind == "checker":
        k = int(rng.integers(2, 8))
        chk = ((np.floor(xx * k) + np.floor(yy * k)) % 2).astype(np.float32)
        other = _rand_rgb(rng)
        img = (base[None, None] * chk[..., None] + other[None, None] * (1 - chk[..., None]))
        img *= (0.9 + 0.2 * n)[..., None]
    elif kind == "stripes":
        k = int(rng.integers(3, 12))
        st = (np.floor(xx * k) % 2).astype(np.float32)
        other = _rand_rgb(rng)
        img = base[None, None] * st[..., None] + other[None, None] * (1 - st[..., None])
        img *= (0.92 + 0.16 * n)[..., None]
    elif kind == "carpet":
        fine = rng.random((size, size)).astype(np.float32)
        img = base[None, None] * (0.7 + 0.2 * n + 0.2 * fine)[..., None]
    elif kind == "concrete":
        fine = rng.random((size, size)).astype(np.float32)
        grey = rng.uniform(0.45, 0.7)
        img = np.full((size, size, 3), grey, np.float32) * (0.75 + 0.3 * n + 0.1 * fine)[..., None]
    else:  # plaster
        img = base[None, None] * (0.85 + 0.25 * n)[..., None]
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------------------------


def _lighting(points: np.ndarray, normal: np.ndarray, lights: tuple[Light, ...],
              ambient: np.ndarray) -> np.ndarray:
    """Baked irradiance (n, 3) at points (n, 3) with one normal (3,)."""
    rgb = np.tile(ambient, (len(points), 1))
    for light in lights:
        d = light.position_world[None] - points
        dist = np.linalg.norm(d, axis=1)
        cos = np.clip((d @ normal) / np.maximum(dist, 1e-9), 0.0, None)
        rgb += cos[:, None] * light.rgb[None] / (1.0 + (dist[:, None] / light.d0) ** 2)
    return rgb


def quad_mesh(
    origin: np.ndarray,
    edge_u: np.ndarray,
    edge_v: np.ndarray,
    texture: np.ndarray | None,
    lights: tuple[Light, ...],
    ambient: np.ndarray,
    subdivisions: int = 1,
    texel_m: float = 1.0,
    albedo: np.ndarray | None = None,
    name: str = "",
) -> SceneMesh:
    """A subdivided rectangle ``origin + a edge_u + b edge_v`` (a, b in [0, 1]) facing
    ``edge_u x edge_v``, with baked lighting and texture coordinates (one repeat per texel_m)."""
    k = max(1, subdivisions)
    ga, gb = np.meshgrid(np.linspace(0, 1, k + 1), np.linspace(0, 1, k + 1), indexing="ij")
    a = ga.ravel()
    b = gb.ravel()
    verts = origin[None] + a[:, None] * edge_u[None] + b[:, None] * edge_v[None]
    normal = np.cross(edge_u, edge_v)
    normal /= np.linalg.norm(normal)
    idx = np.arange((k + 1) * (k + 1)).reshape(k + 1, k + 1)
    v00 = idx[:-1, :-1].ravel()
    v10 = idx[1:, :-1].ravel()
    v01 = idx[:-1, 1:].ravel()
    v11 = idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([v00, v10, v11], 1), np.stack([v00, v11, v01], 1)])
    irr = _lighting(verts, normal, lights, ambient)
    if albedo is not None:
        irr = irr * albedo[None]
    colors = np.concatenate([np.clip(irr, 0, 1), np.ones((len(verts), 1))], axis=1)
    uv = None
    if texture is not None:
        lu = float(np.linalg.norm(edge_u)) / texel_m
        lv = float(np.linalg.norm(edge_v)) / texel_m
        uv = np.stack([a * lu, b * lv], axis=1).astype(np.float32)
    return SceneMesh(verts, faces.astype(np.int64), colors.astype(np.float32), uv, texture, name)


def box_meshes(
    centre: np.ndarray,
    extents: np.ndarray,
    texture: np.ndarray | None,
    lights: tuple[Light, ...],
    ambient: np.ndarray,
    inward: bool = False,
    subdivisions: int = 1,
    texel_m: float = 1.0,
    albedo: np.ndarray | None = None,
    name: str = "",
    skip: tuple[str, ...] = (),
) -> list[SceneMesh]:
    """The six faces of an axis-aligned box (outward, or inward for a room)."""
    c = np.asarray(centre, float)
    h = np.asarray(extents, float) / 2
    ex, ey, ez = np.eye(3)
    faces: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {
        # origin, edge_u, edge_v with edge_u x edge_v pointing outward
        "+x": (c + np.array([h[0], -h[1], -h[2]]), 2 * h[1] * ey, 2 * h[2] * ez),
        "-x": (c + np.array([-h[0], -h[1], -h[2]]), 2 * h[2] * ez, 2 * h[1] * ey),
        "+y": (c + np.array([-h[0], h[1], -h[2]]), 2 * h[2] * ez, 2 * h[0] * ex),
        "-y": (c + np.array([-h[0], -h[1], -h[2]]), 2 * h[0] * ex, 2 * h[2] * ez),
        "+z": (c + np.array([-h[0], -h[1], h[2]]), 2 * h[0] * ex, 2 * h[1] * ey),
        "-z": (c + np.array([-h[0], -h[1], -h[2]]), 2 * h[1] * ey, 2 * h[0] * ex),
    }
    out = []
    for key, (o, eu, ev) in faces.items():
        if key in skip:
            continue
        if inward:
            eu, ev = ev, eu
        out.append(quad_mesh(o, eu, ev, texture, lights, ambient, subdivisions, texel_m, albedo,
                             f"{name}{key}"))
    return out


def _cylinder_mesh(centre: np.ndarray, radius: float, height: float, albedo: np.ndarray,
                   lights: tuple[Light, ...], ambient: np.ndarray, sections: int = 12,
                   name: str = "") -> SceneMesh:
    """A vertical (z) closed cylinder with per-face baked lighting (flat shaded)."""
    ang = np.linspace(0, 2 * np.pi, sections + 1)[:-1]
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], 1) * radius
    bottom = centre + ring - np.array([0.0, 0.0, height / 2])
    top = centre + ring + np.array([0.0, 0.0, height / 2])
    tris = []
    for i in range(sections):
        j = (i + 1) % sections
        tris.append([bottom[i], bottom[j], top[j]])
        tris.append([bottom[i], top[j], top[i]])
        tris.append([top[i], top[j], centre + np.array([0.0, 0.0, height / 2])])
    tri = np.asarray(tris)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    cols = np.concatenate([
        _lighting(tri[f].mean(0, keepdims=True), normals[f], lights, ambient)
        for f in range(len(tri))
    ]) * albedo[None]
    verts = tri.reshape(-1, 3)
    colors = np.concatenate([np.repeat(np.clip(cols, 0, 1), 3, axis=0),
                             np.ones((len(verts), 1))], axis=1)
    faces = np.arange(len(verts)).reshape(-1, 3)
    return SceneMesh(verts, faces.astype(np.int64), colors.astype(np.float32), None, None, name)


# --------------------------------------------------------------------------------------------
# scene construction
# --------------------------------------------------------------------------------------------


def _gains(rng: np.random.Generator, timestamps: np.ndarray, amplitude: float) -> np.ndarray:
    """(m, 3) smooth per-frame RGB gains around 1."""
    t = np.asarray(timestamps, float) - float(timestamps[0])
    f1, f2 = rng.uniform(0.05, 0.2), rng.uniform(0.5, 2.0)
    ph1, ph2 = rng.uniform(0, 2 * np.pi, 2)
    g = 1.0 + amplitude * (0.8 * np.sin(2 * np.pi * f1 * t + ph1)
                           + 0.2 * np.sin(2 * np.pi * f2 * t + ph2))
    tint = 1.0 + rng.uniform(-0.06, 0.06, size=3) * (amplitude > 0)
    return (g[:, None] * tint[None]).astype(np.float32)


def _random_lights(rng: np.random.Generator, size: np.ndarray, centre: np.ndarray,
                   ceiling_z: float, count: int) -> tuple[Light, ...]:
    lights = []
    for _ in range(count):
        pos = centre + (rng.uniform(-0.4, 0.4, 3) * size) * [1, 1, 0]
        pos[2] = ceiling_z - 0.05
        temp = rng.uniform(-0.12, 0.12)
        rgb = rng.uniform(0.5, 1.1) * np.array([1 + temp, 1.0, 1 - temp])
        lights.append(Light(pos, rgb, float(rng.uniform(2.0, 5.0))))
    return tuple(lights)


def _trajectory_points(scenario: Any) -> tuple[np.ndarray, list[np.ndarray]]:
    cams = np.asarray(scenario.p_world_cam, float)
    objs = [np.asarray(o.p_world_obj, float) for o in scenario.objects]
    return cams, objs


def _clear_of(xy: np.ndarray, r: float, paths: list[np.ndarray], margin: float) -> bool:
    return all(
        float(np.min(np.linalg.norm(p[:, :2] - xy[None], axis=1))) > r + margin for p in paths
    )


def _sight_blocked(cams: np.ndarray, target: np.ndarray, xy: np.ndarray, half: float
                  ) -> np.ndarray:
    """(m,) bool: the camera -> target sight line passes within ``half`` of ``xy`` (plan view;
    pillars span floor to ceiling)."""
    a = cams[:, :2]
    d = target[:, :2] - a
    t = np.clip(np.einsum("mi,mi->m", xy[None] - a, d) / np.maximum(
        np.einsum("mi,mi->m", d, d), 1e-12), 0.0, 1.0)
    closest = a + t[:, None] * d
    out: np.ndarray = np.linalg.norm(closest - xy[None], axis=1) < half
    return out


def _place_occluders(
    scenario: Any, rng: np.random.Generator, count: int, room_size: np.ndarray
) -> list[tuple[np.ndarray, float, int]]:
    """Pillars (xy centre, half-width, frame) on the camera -> target line of sight.

    A candidate is centred on the sight line of a frame where the target is in view, 30 to 70 %
    of the way; it is kept when it stays clear of both trajectories and blocks the sight line in
    at most a fifth of the in-view frames (the target passes behind it, it does not hide it).
    """
    cams, objs = _trajectory_points(scenario)
    if not objs or count <= 0:
        return []
    target = objs[0]
    R_wc = matrix_from_quat(np.asarray(scenario.q_world_cam, float))  # (m, 3, 3)
    d_cam = np.einsum("mji,mj->mi", R_wc, target - cams)  # target in the camera frame
    cam = scenario.camera
    in_front = d_cam[:, 2] > 0.5
    uv = cam.project(d_cam)
    in_view = in_front & cam.in_image(uv, margin=20.0)
    ok = np.flatnonzero(in_view)
    placed: list[tuple[np.ndarray, float, int]] = []
    if len(ok) == 0:
        return placed
    paths = [cams, *objs]
    blocked_any = np.zeros(len(cams), bool)
    budget = max(3, len(ok) // 6)
    for _ in range(count):
        best: tuple[np.ndarray, float, int, np.ndarray] | None = None
        for _ in range(400):
            k = int(rng.choice(ok))
            frac = rng.uniform(0.2, 0.9)
            half = float(rng.uniform(0.1, 0.2))
            sight = target[k, :2] - cams[k, :2]
            normal = np.array([-sight[1], sight[0]]) / max(float(np.linalg.norm(sight)), 1e-9)
            xy = cams[k, :2] + frac * sight + normal * rng.uniform(-0.5, 0.5) * half
            if np.any(np.abs(xy) > room_size[:2] / 2 - half - 0.05):
                continue
            if not _clear_of(xy, half * 1.42, paths, 0.25):
                continue
            if any(np.linalg.norm(xy - p[0]) < half + p[1] + 0.3 for p in placed):
                continue
            blocked = _sight_blocked(cams, target, xy, half) & in_view
            n_new = int(np.count_nonzero(blocked & ~blocked_any))
            if n_new < 2 or np.count_nonzero(blocked_any | blocked) > budget:
                continue
            best = (xy, half, k, blocked)
            break
        if best is None:
            break
        blocked_any |= best[3]
        placed.append((best[0], best[1], best[2]))
    return placed


def build_scene(scenario: Any, config: SceneConfig = SceneConfig(), seed: int = 0) -> StaticScene:
    """Build the static scene for a scenario (deterministic for ``seed``).

    ``drone``: a textured room of ``scenario.room_size`` (floor at z = 0, centred at x = y = 0),
    ceiling lights, clutter along the walls, and line-of-sight pillars. ``tabletop``: a textured
    table of ``scenario.table_size`` (top at z = 0) inside a room, with clutter on the floor.
    """
    rng = np.random.default_rng([seed, 7411])
    ts = config.texture_size
    meshes: list[SceneMesh] = []
    cams, objs = _trajectory_points(scenario)
    ambient = np.full(3, rng.uniform(0.25, 0.45))
    occluder_frames: list[int] = []
    sub = config.subdivisions
    if scenario.name == "tabletop" or getattr(scenario, "table_size", None) is not None:
        table = np.asarray(scenario.table_size or (1.2, 0.8, 0.04), float)
        # table_size: (length x, width y, top thickness); top surface at z = 0
        height = float(rng.uniform(0.7, 0.8))
        extent = np.abs(np.concatenate([cams[:, :2], *(o[:, :2] for o in objs)])).max(axis=0)
        half_room = np.maximum(extent + rng.uniform(0.8, 2.0, 2), 2.0)
        room = np.array([2 * half_room[0], 2 * half_room[1], rng.uniform(2.6, 3.2)])
        centre = np.array([0.0, 0.0, -height + room[2] / 2])
        lights = _random_lights(rng, room, centre, centre[2] + room[2] / 2,
                                int(rng.integers(1, 4)))
        lights = (*lights, Light(np.array([0.3, -0.5, 1.2]) + rng.uniform(-0.3, 0.3, 3),
                                 np.full(3, rng.uniform(0.5, 0.8)), 1.5))
        meshes += _room(rng, room, centre, lights, ambient, ts, sub)
        top_t = float(np.clip(table[2], 0.01, 0.2))
        wood = make_texture("wood", rng, ts)
        meshes += box_meshes(np.array([0.0, 0.0, -top_t / 2]),
                             np.array([table[0], table[1], top_t]), wood, lights, ambient,
                             subdivisions=sub, texel_m=0.6, name="table")
        leg_albedo = rng.uniform(0.2, 0.5, 3)
        for sx in (-1, 1):
            for sy in (-1, 1):
                c = np.array([sx * (table[0] / 2 - 0.06), sy * (table[1] / 2 - 0.06),
                              -top_t - (height - top_t) / 2])
                meshes += box_meshes(c, np.array([0.05, 0.05, height - top_t]), None, lights,
                                     ambient, albedo=leg_albedo, name="leg", skip=("+z",))
        meshes += _clutter(rng, config.clutter, room, centre[2] - room[2] / 2,
                           [cams, *objs], lights, ambient, ts, keep_out=table[:2] / 2 + 0.3)
    else:
        room = np.asarray(scenario.room_size or (12.0, 12.0, 4.0), float)
        centre = np.array([0.0, 0.0, room[2] / 2])
        lights = _random_lights(rng, room, centre, room[2], int(rng.integers(2, 5)))
        meshes += _room(rng, room, centre, lights, ambient, ts, sub)
        meshes += _clutter(rng, config.clutter, room, 0.0, [cams, *objs], lights, ambient, ts,
                           keep_out=None)
        tex = make_texture("concrete", rng, ts)
        for xy, half, k in _place_occluders(scenario, rng, config.occluders, room):
            meshes += box_meshes(np.array([xy[0], xy[1], room[2] / 2]),
                                 np.array([2 * half, 2 * half, room[2]]), tex, lights, ambient,
                                 subdivisions=4, texel_m=0.8, name="pillar", skip=("+z", "-z"))
            occluder_frames.append(k)
    gains = _gains(rng, np.asarray(scenario.timestamps, float), config.light_variation)
    bg = (float(ambient[0]) * 0.3, float(ambient[1]) * 0.3, float(ambient[2]) * 0.3)
    static = StaticScene(tuple(meshes), gains, tuple(sorted(occluder_frames)), bg, lights,
                         (float(ambient[0]), float(ambient[1]), float(ambient[2])))
    if config.photos is not None or config.distractors > 0:
        from raptor.sim.dressing import dress_scene

        static = dress_scene(static, scenario, config, seed)
    return static


def _room(rng: np.random.Generator, room: np.ndarray, centre: np.ndarray,
          lights: tuple[Light, ...], ambient: np.ndarray, ts: int, sub: int) -> list[SceneMesh]:
    floor_tex = make_texture(str(rng.choice(["tiles", "wood", "carpet", "concrete", "checker"])),
                             rng, ts)
    wall_tex = make_texture(str(rng.choice(["plaster", "stripes", "tiles", "concrete"])), rng, ts)
    ceil_tex = make_texture("plaster", rng, ts)
    parts = box_meshes(centre, room, wall_tex, lights, ambient, inward=True, subdivisions=sub,
                       texel_m=float(rng.uniform(0.8, 2.0)), name="wall", skip=("+z", "-z"))
    parts += box_meshes(centre, room, floor_tex, lights, ambient, inward=True,
                        subdivisions=sub, texel_m=float(rng.uniform(0.5, 1.5)), name="floor",
                        skip=("+x", "-x", "+y", "-y", "+z"))
    parts += box_meshes(centre, room, ceil_tex, lights, ambient + 0.2, inward=True,
                        subdivisions=sub, texel_m=2.0, name="ceiling",
                        skip=("+x", "-x", "+y", "-y", "-z"))
    return parts


def _clutter(rng: np.random.Generator, count: int, room: np.ndarray, floor_z: float,
             paths: list[np.ndarray], lights: tuple[Light, ...], ambient: np.ndarray, ts: int,
             keep_out: np.ndarray | None) -> list[SceneMesh]:
    """Boxes and cylinders on the floor, clear of the trajectories (and the table)."""
    out: list[SceneMesh] = []
    kinds = ["checker", "stripes", "wood", "plaster"]
    # two shared textures: every mesh with the same texture is one draw call in the renderer
    textures = [make_texture(str(k), rng, ts // 2) for k in rng.choice(kinds, 2, replace=False)]
    placed = 0
    for _ in range(count * 20):
        if placed >= count:
            break
        size = rng.uniform(0.3, 1.2, 3) * [1, 1, 1.3]
        half = room[:2] / 2 - size[:2] / 2 - 0.05
        if np.any(half <= 0):
            continue
        xy = rng.uniform(-half, half)
        r = float(np.linalg.norm(size[:2]) / 2)
        if not _clear_of(xy, r, paths, 0.4):
            continue
        if keep_out is not None and np.all(np.abs(xy) < keep_out + r):
            continue
        if rng.random() < 0.6:
            tex = textures[int(rng.integers(0, 2))]
            out += box_meshes(np.array([xy[0], xy[1], floor_z + size[2] / 2]), size, tex, lights,
                              ambient, subdivisions=2, texel_m=float(size.max()),
                              name="clutter", skip=("-z",))
        else:
            out.append(_cylinder_mesh(np.array([xy[0], xy[1], floor_z + size[2] / 2]),
                                      float(size[0] / 2), float(size[2]), _rand_rgb(rng),
                                      lights, ambient, name="clutter"))
        placed += 1
    return out
