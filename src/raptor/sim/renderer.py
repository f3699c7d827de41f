"""The frame renderer: pyrender offscreen, with exact intrinsics, lens distortion and per-target
visibility (render extra: pyrender + trimesh).

The renderer is pyrender, offscreen and CPU-only: EGL with Mesa's llvmpipe
(``PYOPENGL_PLATFORM=egl``, the default set here before OpenGL is imported), or OSMesa when EGL's
library is missing. The camera is a ``pyrender.IntrinsicsCamera`` with exactly the sequence's K;
the OpenCV camera frame becomes OpenGL's by a 180 deg rotation about x, and the principal point is
shifted by +0.5 px because OpenGL puts pixel centres at half-integers while raptor puts them at
integers (a test checks that rendered silhouettes agree with
:meth:`raptor.camera.Camera.project` to within 1 px).

Lens distortion: the scene is rendered by an ideal pinhole camera on a canvas large enough to
cover the distorted image's field of view, then warped to the raw image with ``cv2.remap`` maps
computed once from :meth:`Camera.undistort_points` at every raw pixel (bilinear for the image,
nearest for masks).

Speed: the colour pass is drawn unlit (``RenderFlags.FLAT``) with lighting baked into vertex
colours and textures (see :mod:`raptor.sim.scene`, :mod:`raptor.sim.meshes`), the scene and the
GL context are built once per sequence and only node poses change per frame.

Masks and visibility
--------------------
Per frame: one colour pass of the whole scene (it also gives the depth buffer), then one
segmentation pass of the targets alone (``RenderFlags.SEG``, each target its own colour; targets
whose projected boxes overlap go into separate passes). A target pixel is *visible* when the target
covers it in its own pass and its depth there is not behind the scene's depth (relative tolerance
1e-3). The *full silhouette* is the target's pixel count in its own pass; when the target's
projected bounding box leaves the canvas, it is rendered again alone by a zoomed-out virtual camera
that sees all of it (focal lengths scaled by ``s <= 1``) and its area is ``count / s^2``. The
visible share is ``visible pixels inside the raw image / full silhouette pixels``, both counted on
the ideal canvas.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from raptor.errors import RaptorError, require
from raptor.sim.meshes import ColoredMesh
from raptor.sim.scene import SceneMesh, StaticScene

__all__ = ["FrameRenderer", "RenderBackendError", "RenderedFrame"]

_ZNEAR = 0.02
_ZFAR = 200.0
_DEPTH_TOL = 1e-3
# OpenCV camera frame -> OpenGL camera frame (x right, y up, looking down -z).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


class RenderBackendError(RaptorError):
    """No headless OpenGL backend (EGL or OSMesa) could be used."""


_BACKEND_HELP = (
    "raptor renders offscreen with EGL or OSMesa. Install Mesa's EGL (Debian/Ubuntu: "
    "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or OSMesa (apt-get install libosmesa6, "
    "and pip install 'PyOpenGL>=3.1.5'; then set PYOPENGL_PLATFORM=osmesa)."
)


def _select_platform() -> str:
    """Choose PYOPENGL_PLATFORM before OpenGL is imported: keep the user's, else EGL when its
    library loads, else OSMesa."""
    chosen = os.environ.get("PYOPENGL_PLATFORM")
    if chosen:
        return chosen
    for platform, lib in (("egl", "EGL"), ("osmesa", "OSMesa")):
        name = ctypes.util.find_library(lib)
        if name is None:
            continue
        try:
            ctypes.CDLL(name)
        except OSError:
            continue
        os.environ["PYOPENGL_PLATFORM"] = platform
        return platform
    raise RenderBackendError("no EGL or OSMesa library found. " + _BACKEND_HELP)


def _pyrender() -> Any:
    _select_platform()
    return require("pyrender", "render", "rendering images")




@dataclass(frozen=True)
class RenderedFrame:
    """One rendered frame.

    Attributes:
        image: (H, W, 3) uint8 RGB (raw, distorted image).
        masks: (k, H, W) bool visible silhouette of each target in the raw image.
        visible: (k,) share of each target's full silhouette that is visible in the image.
        full_area_px: (k,) full (unoccluded, unclipped) silhouette area, ideal-canvas pixels.
    """

    image: np.ndarray
    masks: np.ndarray
    visible: np.ndarray
    full_area_px: np.ndarray


@dataclass(frozen=True)
class _Canvas:
    """The ideal (undistorted) render canvas and the maps to the raw image."""

    width: int
    height: int
    K: np.ndarray  # (3, 3) ideal pinhole camera on the canvas (OpenCV pixel convention)
    map1: np.ndarray | None  # cv2.remap maps canvas -> raw (None without distortion)
    map2: np.ndarray | None
    inside_raw: np.ndarray | None  # (Hc, Wc) bool: canvas pixels that land inside the raw image


def _make_canvas(camera: Any) -> _Canvas:
    if not camera.has_distortion:
        return _Canvas(camera.width, camera.height, np.array(camera.K, float), None, None, None)
    W, H = camera.width, camera.height
    uu, vv = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    raw = np.stack([uu, vv], axis=-1)
    ideal = camera.undistort_points(raw)  # (H, W, 2), K applied, no distortion
    finite = np.isfinite(ideal).all(axis=-1)
    lo = np.floor(np.nanmin(ideal[finite], axis=0)) - 2
    hi = np.ceil(np.nanmax(ideal[finite], axis=0)) + 2
    # do not let a wild calibration blow up the canvas
    lo = np.maximum(lo, [-W, -H])
    hi = np.minimum(hi, [2 * W - 1, 2 * H - 1])
    off = -lo
    Wc, Hc = int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
    K = np.array(camera.K, float).copy()
    K[0, 2] += off[0]
    K[1, 2] += off[1]
    mx = (ideal[..., 0] + off[0]).astype(np.float32)
    my = (ideal[..., 1] + off[1]).astype(np.float32)
    mx[~finite] = -1e6
    my[~finite] = -1e6
    map1, map2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
    # which canvas pixels are inside the raw image: distort their ideal rays
    cu, cv_ = np.meshgrid(np.arange(Wc, dtype=float), np.arange(Hc, dtype=float))
    xn = (cu - K[0, 2]) / K[0, 0]
    yn = (cv_ - K[1, 2]) / K[1, 1]
    uv = camera.project(np.stack([xn, yn, np.ones_like(xn)], axis=-1))
    inside = (
        (uv[..., 0] >= -0.5) & (uv[..., 0] < W - 0.5)
        & (uv[..., 1] >= -0.5) & (uv[..., 1] < H - 0.5)
    )
    # points far outside can fold back under the polynomial: keep the region the maps reach
    reach = np.zeros((Hc, Wc), np.uint8)
    ix = np.clip(np.round(mx[finite]).astype(int), 0, Wc - 1)
    iy = np.clip(np.round(my[finite]).astype(int), 0, Hc - 1)
    reach[iy, ix] = 1
    inside &= cv2.dilate(reach, np.ones((3, 3), np.uint8)).astype(bool)
    return _Canvas(Wc, Hc, K, map1, map2, inside)


def _primitive(pyrender: Any, mesh: SceneMesh | ColoredMesh) -> Any:
    if isinstance(mesh, SceneMesh):
        verts, faces, colors, uv, tex = mesh.vertices_world, mesh.faces, mesh.colors, mesh.uv, \
            mesh.texture
    else:
        verts, faces, colors, uv, tex = mesh.vertices_obj, mesh.faces, mesh.colors, None, None
    material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[1.0, 1.0, 1.0, 1.0],
                                                  metallicFactor=0.0, roughnessFactor=1.0)
    if tex is not None and uv is not None:
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=1.0,
            baseColorTexture=pyrender.Texture(source=tex, source_channels="RGB"),
        )
    return pyrender.Primitive(
        positions=np.asarray(verts, np.float32),
        indices=np.asarray(faces, np.uint32),
        color_0=np.asarray(colors, np.float32),
        texcoord_0=None if uv is None else np.asarray(uv, np.float32),
        material=material,
    )


def _merge_by_texture(meshes: Iterable[SceneMesh]) -> list[SceneMesh]:
    """Concatenate meshes that share the same texture image (by identity), or have none."""
    groups: dict[int, list[SceneMesh]] = {}
    for m in meshes:
        groups.setdefault(0 if m.texture is None else id(m.texture), []).append(m)
    out = []
    for members in groups.values():
        offsets = np.cumsum([0] + [len(m.vertices_world) for m in members[:-1]])
        tex = members[0].texture
        out.append(SceneMesh(
            vertices_world=np.concatenate([m.vertices_world for m in members]),
            faces=np.concatenate([m.faces + o for m, o in zip(members, offsets, strict=True)]),
            colors=np.concatenate([m.colors for m in members]),
            uv=None if tex is None else np.concatenate([m.uv for m in members]),
            texture=tex,
            name="+".join(sorted({m.name for m in members})),
        ))
    return out


class FrameRenderer:
    """Renders frames of one scene: static meshes plus moving targets, seen by one camera.

    Build it once per sequence (it owns a GL context; call :meth:`close`, or use it as a context
    manager) and call :meth:`render` per frame with the camera and target poses.

    Args:
        camera: a :class:`raptor.camera.Camera`.
        target_meshes: one mesh per target (object frame).
        static: the static scene (world frame).
        antialias: 4x multisampling in the colour pass (segmentation passes never use it: one
            sample at each pixel centre).

    Only one FrameRenderer may exist at a time in a process (closing one releases the shared
    EGL display).
    """

    def __init__(
        self,
        camera: Any,
        target_meshes: list[ColoredMesh],
        static: StaticScene,
        antialias: bool = True,
    ) -> None:
        pr = _pyrender()
        self._pr = pr
        self.camera = camera
        self.canvas = _make_canvas(camera)
        c = self.canvas
        bg = (*static.background_rgb, 1.0)
        self.scene = pr.Scene(bg_color=bg, ambient_light=(1.0, 1.0, 1.0))
        # static meshes: merge those that share a texture (or have none) into one draw call
        self.static_nodes = [
            self.scene.add(pr.Mesh([_primitive(pr, group)]))
            for group in _merge_by_texture(static.meshes)
        ]
        self.target_meshes = target_meshes
        self.target_bounds = [
            np.array(np.meshgrid(*m.bounds.T, indexing="ij")).reshape(3, -1).T
            for m in target_meshes
        ]  # (8, 3) bounding-box corners (object frame) per target
        self.target_nodes = [
            self.scene.add(pr.Mesh([_primitive(pr, m)]), pose=np.eye(4)) for m in target_meshes
        ]
        self.gl_camera = pr.IntrinsicsCamera(
            fx=c.K[0, 0], fy=c.K[1, 1], cx=c.K[0, 2] + 0.5, cy=c.K[1, 2] + 0.5,
            znear=_ZNEAR, zfar=_ZFAR,
        )
        self.camera_node = self.scene.add(self.gl_camera, pose=np.eye(4))
        try:
            self.renderer = pr.OffscreenRenderer(c.width, c.height)
        except Exception as exc:  # the GL stack raises many types
            raise RenderBackendError(
                f"cannot create an offscreen GL context "
                f"(PYOPENGL_PLATFORM={os.environ.get('PYOPENGL_PLATFORM')}): {exc}. "
                + _BACKEND_HELP
            ) from exc
        # read back only what is needed, without pyrender's depth linearisation (it costs more
        # than the rasterisation): RGB for colour passes, red + raw window depth for SEG passes
        self._want_depth = False
        self._want_red = False
        self._direct = False
        self.antialias = antialias
        inner = self.renderer._renderer
        inner._read_main_framebuffer = self._read_framebuffer
        inner._sorted_mesh_nodes = self._sorted_mesh_nodes
        # draw order: pyrender sorts by node distance only and keeps its set's order (object
        # hashes, which differ from run to run) among ties, such as the static nodes (all at
        # the origin); where two surfaces meet at equal depth the first drawn wins, so the tie
        # is broken by the order the nodes were added (byte-identical images across runs)
        self._node_order = {n: k for k, n in enumerate([*self.static_nodes,
                                                         *self.target_nodes])}
        # back faces are culled (pyrender always culls in SEG passes): meshes face outward
        self._flat = pr.RenderFlags.FLAT
        self._seg = pr.RenderFlags.SEG

    # ------------------------------------------------------------------ context management

    def close(self) -> None:
        """Release the GL context."""
        r = getattr(self, "renderer", None)
        if r is not None:
            r.delete()
            self.renderer = None

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ passes

    def _read_framebuffer(self, scene: Any, flags: Any) -> tuple[np.ndarray, np.ndarray | None]:
        from OpenGL import GL

        inner = self.renderer._renderer
        w, h = inner._main_fb_dims
        if not self._direct:  # resolve the multisampled buffers
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, inner._main_fb_ms)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, inner._main_fb)
            GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_LINEAR)
            if self._want_depth:
                GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_DEPTH_BUFFER_BIT,
                                     GL.GL_NEAREST)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, inner._main_fb)
        if self._want_red:
            buf = GL.glReadPixels(0, 0, w, h, GL.GL_RED, GL.GL_UNSIGNED_BYTE)
            colour = np.frombuffer(buf, np.uint8).reshape(h, w)[::-1]
        else:
            buf = GL.glReadPixels(0, 0, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
            colour = np.frombuffer(buf, np.uint8).reshape(h, w, 3)[::-1]
        depth = None
        if self._want_depth:
            buf = GL.glReadPixels(0, 0, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT)
            depth = np.frombuffer(buf, np.float32).reshape(h, w)[::-1]
        return colour, depth

    def _sorted_mesh_nodes(self, scene: Any) -> list[Any]:
        """pyrender's draw order (opaque before transparent, far to near) with ties broken by
        the order the nodes were added."""
        cam = scene.get_pose(scene.main_camera_node)[:3, 3]
        order = self._node_order

        def key(n: Any) -> tuple[bool, float, int]:
            d = float(np.linalg.norm(scene.get_pose(n)[:3, 3] - cam))
            return bool(n.mesh.is_transparent), -d, order.get(n, len(order))

        return sorted(scene.mesh_nodes, key=key)

    @staticmethod
    def _window_depth(z: float) -> float:
        """Eye depth z (m) -> OpenGL window depth in [0, 1] (what the depth buffer holds)."""
        n, f = _ZNEAR, _ZFAR
        return 0.5 * ((f + n) / (f - n) - 2.0 * f * n / ((f - n) * z) + 1.0)

    def _set_poses(self, T_world_cam: np.ndarray, T_world_obj: np.ndarray) -> None:
        self.scene.set_pose(self.camera_node, T_world_cam @ _CV_TO_GL)
        for node, T in zip(self.target_nodes, T_world_obj, strict=True):
            self.scene.set_pose(node, T)

    def _render(self, flags: Any, seg_map: dict[Any, Any] | None, single_sample: bool
                ) -> tuple[np.ndarray, np.ndarray | None]:
        """One pass; ``single_sample`` draws straight into pyrender's plain (not multisampled)
        framebuffer, by standing it in for the multisampled one for this pass."""
        inner = self.renderer._renderer
        saved = inner._main_fb_ms
        self._direct = single_sample and inner._main_fb is not None
        if self._direct:
            inner._main_fb_ms = inner._main_fb
        try:
            out: tuple[np.ndarray, np.ndarray | None] = self.renderer.render(
                self.scene, flags=flags, seg_node_map=seg_map)
        finally:
            if self._direct:
                inner._main_fb_ms = saved
            self._direct = False
        return out

    def _colour(self) -> np.ndarray:
        """Colour pass: (Hc, Wc, 3) uint8 RGB."""
        self._want_depth, self._want_red = False, False
        colour, _ = self._render(self._flat, None, single_sample=not self.antialias)
        return np.ascontiguousarray(colour)

    def _segment(self, indices: list[int], with_static: bool = False
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Segmentation pass: (Hc, Wc) uint8 ids (slot + 1 for ``indices``, 255 for the static
        scene when drawn, 0 for nothing) and, with the static scene, the (Hc, Wc) raw window
        depth (1 where empty; see :meth:`_window_depth`)."""
        seg_map: dict[Any, tuple[int, int, int]] = {}
        if with_static:
            seg_map.update({n: (255, 0, 0) for n in self.static_nodes})
        seg_map.update({self.target_nodes[i]: (k + 1, 0, 0) for k, i in enumerate(indices)})
        self._want_depth, self._want_red = with_static, True
        colour, depth = self._render(self._seg, seg_map, single_sample=True)
        if depth is None:
            depth = np.ones(colour.shape, np.float32)
        return colour, depth

    def _projected_bbox(self, T_cam_obj: np.ndarray, i: int) -> tuple[np.ndarray, float] | None:
        """Canvas bbox [u0, v0, u1, v1] of target i's mesh bounding box and the box's largest
        depth; None if it crosses the camera plane."""
        pts = self.target_bounds[i] @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
        if np.any(pts[:, 2] <= _ZNEAR * 2):
            return None
        K = self.canvas.K
        u = K[0, 0] * pts[:, 0] / pts[:, 2] + K[0, 2]
        v = K[1, 1] * pts[:, 1] / pts[:, 2] + K[1, 2]
        return np.array([u.min(), v.min(), u.max(), v.max()]), float(pts[:, 2].max())

    def _zoomed_area(self, i: int, bbox: np.ndarray) -> float:
        """Full silhouette area (canvas pixels) of target i, by a zoomed-out virtual camera."""
        c = self.canvas
        bw, bh = bbox[2] - bbox[0] + 4.0, bbox[3] - bbox[1] + 4.0
        s = min(1.0, 0.9 * c.width / bw, 0.9 * c.height / bh)
        uc, vc = (bbox[0] + bbox[2]) / 2, (bbox[1] + bbox[3]) / 2
        cam = self.gl_camera
        saved = (cam.fx, cam.fy, cam.cx, cam.cy)
        cam.fx, cam.fy = c.K[0, 0] * s, c.K[1, 1] * s
        # without zoom, shift by whole pixels: the same sampling grid as the canvas
        du = (c.width - 1) / 2 - s * uc
        dv = (c.height - 1) / 2 - s * vc
        if s == 1.0:
            du, dv = round(du), round(dv)
        cam.cx = s * c.K[0, 2] + du + 0.5
        cam.cy = s * c.K[1, 2] + dv + 0.5
        try:
            seg, _ = self._segment([i])
        finally:
            cam.fx, cam.fy, cam.cx, cam.cy = saved
        return float(np.count_nonzero(seg)) / (s * s)

    def render(
        self,
        T_world_cam: np.ndarray,
        T_world_obj: np.ndarray,
        blur_poses: Iterable[tuple[np.ndarray, np.ndarray]] = (),
        gain: np.ndarray | None = None,
        noise_std: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> RenderedFrame:
        """Render one frame.

        Args:
            T_world_cam: (4, 4) camera pose (OpenCV camera frame) in the world.
            T_world_obj: (k, 4, 4) target poses in the world.
            blur_poses: extra (T_world_cam, T_world_obj) sub-frame poses averaged into the image
                (motion blur); masks and ground truth come from the main pose.
            gain: (3,) RGB multiplier (lighting variation), or None.
            noise_std: sensor read noise std (8-bit DN); needs ``rng``.
            rng: random generator for the sensor noise.
        """
        c = self.canvas
        k = len(self.target_nodes)
        image = self._blurred_colour(T_world_cam, T_world_obj, blur_poses)
        masks_ideal, full = self._silhouettes(T_world_cam, T_world_obj)
        if c.inside_raw is not None:
            masks_ideal &= c.inside_raw[None]
        vis_px = masks_ideal.reshape(k, -1).sum(axis=1).astype(float)
        visible = np.where(full > 0, np.minimum(vis_px / np.maximum(full, 1e-9), 1.0), 0.0)
        image, masks = self._to_raw(image, masks_ideal)
        image = _sensor(image, gain, noise_std, rng)
        return RenderedFrame(np.ascontiguousarray(image), masks, visible, full)

    def _blurred_colour(
        self, T_world_cam: np.ndarray, T_world_obj: np.ndarray,
        blur_poses: Iterable[tuple[np.ndarray, np.ndarray]],
    ) -> np.ndarray:
        """The colour pass at the main pose, averaged with those at the sub-frame poses (float32
        then, else uint8); leaves the main pose set."""
        sub = list(blur_poses)
        acc: np.ndarray | None = None
        for Tc, To in sub:
            self._set_poses(Tc, To)
            img = self._colour()
            acc = img.astype(np.float32) if acc is None else acc + img
        self._set_poses(T_world_cam, T_world_obj)
        image: np.ndarray = self._colour()
        if acc is not None:
            image = ((acc + image) / (len(sub) + 1)).astype(np.float32)
        return image

    def _silhouettes(
        self, T_world_cam: np.ndarray, T_world_obj: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The targets' visible masks on the canvas ``(k, Hc, Wc)`` and full silhouette areas
        ``(k,)`` (canvas pixels) at the poses set."""
        c = self.canvas
        k = len(self.target_nodes)
        T_cam_world = np.linalg.inv(T_world_cam)
        proj = [self._projected_bbox(T_cam_world @ T_world_obj[i], i) for i in range(k)]
        # 1) the whole scene, each target its own id, everything else 255: visible pixels
        seg_all, depth_all = self._segment(list(range(k)), with_static=True)
        masks_ideal = np.stack([seg_all == i + 1 for i in range(k)]) if k else np.zeros(
            (0, c.height, c.width), bool)
        full = np.zeros(k)
        # 2) full silhouettes: the visible pixels, unless something may cover part of the target
        #    or it leaves the canvas; then a pass of the target alone (or a zoomed-out one)
        alone: list[int] = []
        for i in range(k):
            area = self._area_from_scene_pass(i, proj[i], seg_all, depth_all, masks_ideal[i])
            if area is None:
                alone.append(i)
            else:
                full[i] = area
        for group in _disjoint_groups(alone, proj):
            seg, _ = self._segment(group)
            for slot, i in enumerate(group):
                full[i] = float(np.count_nonzero(seg == slot + 1))
        return masks_ideal, full

    def _area_from_scene_pass(
        self, i: int, pb: tuple[np.ndarray, float] | None, seg_all: np.ndarray,
        depth_all: np.ndarray, mask: np.ndarray,
    ) -> float | None:
        """Target i's full silhouette area without a pass of its own: 0 off the canvas, a zoomed
        pass's area when it leaves the canvas, its visible pixels when nothing in front can cover
        it; None when it needs a pass alone (``pb``: its projected bbox and largest depth)."""
        c = self.canvas
        if pb is None:
            return None
        b, zmax = pb
        if b[2] < 0 or b[0] > c.width - 1 or b[3] < 0 or b[1] > c.height - 1:
            return 0.0  # entirely off the canvas: nothing visible, nothing to count
        inside = b[0] >= 0.5 and b[1] >= 0.5 and b[2] <= c.width - 1.5 and \
            b[3] <= c.height - 1.5
        if not inside:
            return self._zoomed_area(i, b)
        u0, v0 = int(np.floor(b[0])), int(np.floor(b[1]))
        u1, v1 = int(np.ceil(b[2])) + 1, int(np.ceil(b[3])) + 1
        s_roi = seg_all[v0:v1, u0:u1]
        d_roi = depth_all[v0:v1, u0:u1]
        other = (s_roi != i + 1) & (s_roi != 0) & (d_roi < self._window_depth(zmax))
        if not np.any(other):
            return float(np.count_nonzero(mask))
        return None

    def _to_raw(self, image: np.ndarray, masks_ideal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Canvas image and masks -> the raw (distorted) image's (identity without distortion)."""
        c = self.canvas
        if c.map1 is None:
            return image, masks_ideal
        k = masks_ideal.shape[0]
        image = cv2.remap(image, c.map1, c.map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        masks = np.stack([
            cv2.remap(masks_ideal[i].view(np.uint8), c.map1, c.map2, cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_CONSTANT).astype(bool)
            for i in range(k)
        ]) if k else np.zeros((0, self.camera.height, self.camera.width), bool)
        return image, masks


def _disjoint_groups(
    indices: list[int], proj: list[tuple[np.ndarray, float] | None]
) -> list[list[int]]:
    """Targets split into segmentation passes: a target joins the first pass whose targets'
    projected bboxes are all disjoint from its own (one without a bbox gets a pass of its own)."""
    passes: list[list[int]] = []
    for i in indices:
        pb = proj[i]
        for group in passes:
            if pb is not None and all(
                _disjoint(pb[0], proj[j][0]) for j in group  # type: ignore[index]
            ):
                group.append(i)
                break
        else:
            passes.append([i])
    return passes


def _sensor(
    image: np.ndarray, gain: np.ndarray | None, noise_std: float, rng: np.random.Generator | None
) -> np.ndarray:
    """Lighting gain and sensor noise (:meth:`FrameRenderer.render`), as uint8."""
    if gain is not None and noise_std <= 0 and image.dtype == np.uint8:
        g = [float(x) for x in gain]
        image = cv2.multiply(image, (g[0], g[1], g[2], 0.0))
    elif gain is not None or noise_std > 0:
        f = image.astype(np.float32)
        if gain is not None:
            f *= np.asarray(gain, np.float32)[None, None, :]
        if noise_std > 0:
            gen = rng if rng is not None else np.random.default_rng(0)
            shot = np.sqrt(np.clip(f, 0, None) * (noise_std / 16.0))
            f += gen.standard_normal(f.shape, dtype=np.float32) * (noise_std + shot)
        image = f
    if image.dtype != np.uint8:
        image = np.clip(image + 0.5, 0, 255).astype(np.uint8)
    return image


def _disjoint(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(a[2] + 1 < b[0] or b[2] + 1 < a[0] or a[3] + 1 < b[1] or b[3] + 1 < a[1])
