"""Overlays of the tracking state on the camera image, an overlay video writer and a window.

:func:`draw_overlay` draws, per tracked object (:class:`OverlayItem`):

* the 12 edges of the class's 3D bounding box (``ObjectClass.size``, centred on the object
  origin) under ``T_cam_obj``, projected through :meth:`Camera.project` (with distortion: each
  edge is drawn as a polyline so that it bends like the image does);
* optionally the class's points (dots);
* the measured angled box (:func:`raptor.geometry.box_corners`), labelled with where it came from
  (detector / tracker);
* the uncertainty: the ``sigma``-sigma ellipse of the projected object origin from the position
  covariance (linearised projection), and/or the ellipse of the predicted box centre from the
  innovation covariance ``S`` (the predicted box itself is drawn dashed);
* a label ``#id class status score [box source]`` (:func:`label_text`) coloured by status
  (tracking green, predicted orange, lost red), on a darkened box behind the text
  (:func:`draw_label`) so that it reads on any image.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from raptor.camera import Camera
from raptor.errors import RaptorError
from raptor.geometry import box_corners, transform_points
from raptor.objects import ObjectClass
from raptor.pipeline.video import VideoWriter

__all__ = [
    "BOX_EDGES",
    "DisplayUnavailableError",
    "OverlayItem",
    "OverlayStyle",
    "OverlayVideoWriter",
    "bbox_corners",
    "draw_label",
    "draw_overlay",
    "label_text",
    "projected_position_cov",
    "show",
]

Color = tuple[int, int, int]

#: Index pairs of the 12 edges of :func:`bbox_corners`' 8 corners.
BOX_EDGES: np.ndarray = np.array(
    [[0, 1], [1, 3], [3, 2], [2, 0],  # z = -
     [4, 5], [5, 7], [7, 6], [6, 4],  # z = +
     [0, 4], [1, 5], [2, 6], [3, 7]],
    dtype=np.int64,
)
_EDGE_SAMPLES = 12  # polyline segments per edge when the camera has distortion
_COORD_LIMIT = 1e5  # pixel coordinates are clipped to this before int conversion
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def bbox_corners(size: Sequence[float] | np.ndarray) -> np.ndarray:
    """(8, 3) corners ``points_obj`` of a box of extents ``size (3,)`` centred on the origin;
    corner ``i`` has sign ``+`` on axis ``k`` when bit ``k`` of ``i`` is set (x = bit 0)."""
    half = 0.5 * np.asarray(size, dtype=np.float64).reshape(3)
    bits = (np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1
    out: np.ndarray = (2.0 * bits - 1.0) * half
    return out


@dataclass(frozen=True, eq=False)
class OverlayItem:
    """What to draw for one object.

    Attributes:
        class_name, object_id: the label.
        p_cam_obj: (3,) object origin in the camera frame (m), or None (lost: no estimate).
        q_cam_obj: (4,) xyzw orientation, or None.
        size: (3,) extents of the class's bounding box along object x, y, z (m), or None.
        points_obj: optional (n, 3) class points to draw as dots.
        box: optional (5,) measured angled box ``[cx, cy, w, h, angle]`` (px, rad).
        box_source: where the box came from (``"detector"`` / ``"tracker"`` /
            ``"init_box"``), or None.
        status: ``"tracking"``, ``"predicted"`` or ``"lost"``.
        position_cov: optional (3, 3) covariance of ``p_cam_obj`` (m^2).
        predicted_box: optional (5,) box predicted by the filter.
        box_cov: optional (5, 5) innovation covariance ``S`` of the predicted box (its centre
            block is drawn as an ellipse about ``predicted_box``'s centre).
        score: optional confidence in [0, 1], shown in the label.
    """

    class_name: str
    object_id: int
    p_cam_obj: np.ndarray | None = None
    q_cam_obj: np.ndarray | None = None
    size: tuple[float, float, float] | None = None
    points_obj: np.ndarray | None = None
    box: np.ndarray | None = None
    box_source: str | None = None
    status: str = "tracking"
    position_cov: np.ndarray | None = None
    predicted_box: np.ndarray | None = None
    box_cov: np.ndarray | None = None
    score: float | None = None

    @classmethod
    def for_class(
        cls, obj: ObjectClass, object_id: int, *, with_points: bool = False, **kw: object
    ) -> OverlayItem:
        """An item for an object of class ``obj`` (its name and size; its points when
        ``with_points``); other fields from ``kw``."""
        p, q = kw.get("p_cam_obj"), kw.get("q_cam_obj")
        if p is not None and q is not None and not obj.is_centred:
            # the pose is the user frame's; the size box and the points are about the centre
            kw = {**kw, "p_cam_obj": obj.to_centre(np.asarray(p), np.asarray(q))}
        return cls(
            class_name=obj.name,
            object_id=object_id,
            size=tuple(float(s) for s in obj.size),  # type: ignore[arg-type]
            points_obj=np.asarray(obj.points) if with_points else None,
            **kw,  # type: ignore[arg-type]
        )


def _default_status_colors() -> dict[str, Color]:
    return {"tracking": (60, 200, 60), "predicted": (0, 165, 255), "lost": (60, 60, 230)}


@dataclass(frozen=True)
class OverlayStyle:
    """Colours (BGR), line widths and the uncertainty scale of :func:`draw_overlay`."""

    status_colors: dict[str, Color] = field(default_factory=_default_status_colors)
    box_color: Color = (255, 200, 0)
    predicted_color: Color = (200, 200, 200)
    uncertainty_color: Color = (255, 0, 255)
    points_color: Color = (0, 255, 255)
    thickness: int = 2
    font_scale: float = 0.5
    sigma: float = 2.0
    antialias: bool = True

    def color(self, status: str) -> Color:
        return self.status_colors.get(status, (255, 255, 255))


def _clip_segments(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Liang-Barsky clipping of segments ``a (m, 2) -> b (m, 2)`` to the rectangle [lo, hi].

    Returns the clipped ends and a ``(m,) bool`` mask of segments that intersect it (NaN ends
    are dropped)."""
    d = b - a
    t0 = np.zeros(a.shape[0])
    t1 = np.ones(a.shape[0])
    keep = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(2):
            for p, q in ((-d[:, k], a[:, k] - lo[k]), (d[:, k], hi[k] - a[:, k])):
                parallel = p == 0
                keep &= ~(parallel & (q < 0))
                r = q / p
                t0 = np.where(~parallel & (p < 0), np.maximum(t0, r), t0)
                t1 = np.where(~parallel & (p > 0), np.minimum(t1, r), t1)
    keep &= t0 <= t1
    return a + t0[:, None] * d, a + t1[:, None] * d, keep


def _draw_segments(image: np.ndarray, a: np.ndarray, b: np.ndarray, color: Color,
                   thickness: int, line_type: int) -> None:
    """Draw segments ``a (m, 2) -> b (m, 2)`` (float px), clipped to a margin around the image."""
    h, w = image.shape[:2]
    lo = np.array([-w, -h], dtype=np.float64)
    hi = np.array([2.0 * w, 2.0 * h])
    ca, cb, keep = _clip_segments(a, b, lo, hi)
    for p, q in zip(np.rint(ca[keep]).astype(np.int64), np.rint(cb[keep]).astype(np.int64),
                    strict=True):
        cv2.line(image, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), color, thickness,
                 line_type)


def _project_edges(camera: Camera, p_cam_obj: np.ndarray, q_cam_obj: np.ndarray,
                   size: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Projected segments (starts (m, 2), ends (m, 2)) of the 12 bounding-box edges."""
    corners = bbox_corners(size)
    n = _EDGE_SAMPLES if camera.has_distortion else 1
    s = np.linspace(0.0, 1.0, n + 1)
    e0 = corners[BOX_EDGES[:, 0]]
    e1 = corners[BOX_EDGES[:, 1]]
    pts_obj = e0[:, None, :] + s[None, :, None] * (e1 - e0)[:, None, :]  # (12, n+1, 3)
    pts_cam = transform_points(p_cam_obj, q_cam_obj, pts_obj.reshape(-1, 3))
    uv = camera.project(pts_cam).reshape(12, n + 1, 2)
    return uv[:, :-1].reshape(-1, 2), uv[:, 1:].reshape(-1, 2)


def projected_position_cov(camera: Camera, p_cam_obj: np.ndarray,
                           position_cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linearised image of a position uncertainty: ``(uv (2,), cov_uv (2, 2))``.

    ``cov_uv = J cov J^T`` with ``J (2, 3)`` the Jacobian of :meth:`Camera.project` at
    ``p_cam_obj`` (central differences, so distortion is included).
    """
    p = np.asarray(p_cam_obj, dtype=np.float64).reshape(3)
    eps = 1e-6 * max(1.0, float(np.linalg.norm(p)))
    deltas = np.concatenate([np.eye(3), -np.eye(3)]) * eps
    uv = camera.project(np.concatenate([p[None], p + deltas]))
    J = (uv[1:4] - uv[4:7]).T / (2.0 * eps)
    cov = J @ np.asarray(position_cov, dtype=np.float64).reshape(3, 3) @ J.T
    return uv[0], 0.5 * (cov + cov.T)


def _draw_ellipse(image: np.ndarray, centre: np.ndarray, cov: np.ndarray, sigma: float,
                  color: Color, thickness: int, line_type: int) -> None:
    if not (np.all(np.isfinite(centre)) and np.all(np.isfinite(cov))):
        return
    evals, evecs = np.linalg.eigh(cov)
    evals = np.clip(evals, 0.0, None)
    axes = sigma * np.sqrt(evals)  # semi-axes, minor first
    if not np.all(axes < _COORD_LIMIT) or np.any(np.abs(centre) > _COORD_LIMIT):
        return
    angle = math.degrees(math.atan2(evecs[1, 1], evecs[0, 1]))
    c = (round(float(centre[0])), round(float(centre[1])))
    ax = (max(1, round(float(axes[1]))), max(1, round(float(axes[0]))))
    cv2.ellipse(image, c, ax, angle, 0.0, 360.0, color, thickness, line_type)


def _box_segments(box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = box_corners(np.asarray(box, dtype=np.float64).reshape(5))
    return c, np.roll(c, -1, axis=0)


def _dashed(a: np.ndarray, b: np.ndarray, dashes: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Split segments into ``dashes`` pieces and keep every other one."""
    s = np.linspace(0.0, 1.0, 2 * dashes + 1)
    pts = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]
    return pts[:, 0:-1:2].reshape(-1, 2), pts[:, 1::2].reshape(-1, 2)


def draw_overlay(
    image: np.ndarray,
    camera: Camera,
    tracks: Sequence[OverlayItem],
    *,
    text: str | None = None,
    style: OverlayStyle | None = None,
    copy: bool = True,
) -> np.ndarray:
    """Draw the tracking state of ``tracks`` on ``image (H, W, 3) BGR uint8``.

    Args:
        image: the camera image (``camera``'s size, not checked; larger/smaller images draw
            where the pixels are).
        camera: projects the bounding boxes and the uncertainty.
        tracks: one item per object.
        text: optional header line (frame index, rate ...), drawn top-left.
        style: colours and scales (default :class:`OverlayStyle`).
        copy: draw on a copy (default) or in place.

    Returns:
        The drawn image (``image`` itself when ``copy`` is False).
    """
    st = style or OverlayStyle()
    out = np.array(image, dtype=np.uint8, copy=True) if copy else image
    if out.ndim == 2:
        out = cv2.cvtColor(out, cv2.COLOR_GRAY2BGR)
    lt = cv2.LINE_AA if st.antialias else cv2.LINE_8
    th = max(1, int(st.thickness))
    for item in tracks:
        _draw_track(out, camera, item, st, th, lt)
    if text:
        draw_label(out, text, (8, 20), (255, 255, 255), st)
    return out


def label_text(item: OverlayItem) -> str:
    """``#id class status[ score][ [box source]]``, e.g. ``#0 quadrotor tracking 0.97
    [tracker]``."""
    label = f"#{item.object_id} {item.class_name} {item.status}"
    if item.score is not None:
        label += f" {item.score:.2f}"
    if item.box_source:
        label += f" [{item.box_source}]"
    return label


_LABEL_PAD = 3  # px of background around a label's text
_LABEL_SHADE = 0.3  # a label's background keeps this share of the image's brightness


def draw_label(out: np.ndarray, text: str, origin: tuple[int, int], color: Color,
               style: OverlayStyle | None = None) -> tuple[int, int, int, int]:
    """Draw ``text`` with its baseline starting at ``origin (x, y)`` (moved inside the image
    when it would leave it) on a darkened box just larger than the text, in place.

    The text is drawn once, in one thickness, so nothing drifts apart along the line (an
    outline drawn thicker advances each glyph further). Returns the background box
    ``(x0, y0, x1, y1)``, exclusive ends."""
    st = style or OverlayStyle()
    lt = cv2.LINE_AA if st.antialias else cv2.LINE_8
    (tw, t_h), base = cv2.getTextSize(text, _FONT, st.font_scale, 1)
    h, w = out.shape[:2]
    p = _LABEL_PAD
    x = int(np.clip(origin[0], p, max(p, w - tw - p)))
    y = int(np.clip(origin[1], t_h + p, max(t_h + p, h - base - p)))
    x0, y0 = max(0, x - p), max(0, y - t_h - p)
    x1, y1 = min(w, x + tw + p), min(h, y + base + p)
    roi = out[y0:y1, x0:x1]
    roi[...] = (roi * _LABEL_SHADE).astype(np.uint8)
    cv2.putText(out, text, (x, y), _FONT, st.font_scale, color, 1, lt)
    return x0, y0, x1, y1


def _draw_track(
    out: np.ndarray, camera: Camera, item: OverlayItem, st: OverlayStyle, th: int, lt: int
) -> None:
    """One object: predicted box and its uncertainty, measured box, pose, label."""
    color = st.color(item.status)
    anchor: np.ndarray | None = None
    has_pose = (
        item.p_cam_obj is not None
        and item.q_cam_obj is not None
        and bool(np.all(np.isfinite(item.p_cam_obj)))
        and bool(np.all(np.isfinite(item.q_cam_obj)))
    )
    if item.predicted_box is not None and np.all(np.isfinite(item.predicted_box)):
        a, b = _dashed(*_box_segments(item.predicted_box))
        _draw_segments(out, a, b, st.predicted_color, 1, lt)
        if item.box_cov is not None:
            S = np.asarray(item.box_cov, dtype=np.float64)[:2, :2]
            _draw_ellipse(out, np.asarray(item.predicted_box)[:2], S, st.sigma,
                          st.uncertainty_color, 1, lt)
    if item.box is not None and np.all(np.isfinite(item.box)):
        a, b = _box_segments(item.box)
        _draw_segments(out, a, b, st.box_color, th, lt)
        anchor = a[np.argmin(a[:, 1])]
    if has_pose:
        anchor = _draw_pose(out, camera, item, color, st, th, lt, anchor)
    if anchor is None or not np.all(np.isfinite(anchor)):
        return  # nothing of this object is drawn: no label either
    lim = _COORD_LIMIT
    origin = (int(np.clip(anchor[0], -lim, lim)), int(np.clip(anchor[1] - 6, -lim, lim)))
    draw_label(out, label_text(item), origin, color, st)


def _draw_pose(
    out: np.ndarray, camera: Camera, item: OverlayItem, color: Color, st: OverlayStyle, th: int,
    lt: int, anchor: np.ndarray | None,
) -> np.ndarray | None:
    """The pose's bounding box, points and position uncertainty; returns the label anchor (the
    box's top end point, else ``anchor``, else the projected position)."""
    assert item.p_cam_obj is not None and item.q_cam_obj is not None
    p = np.asarray(item.p_cam_obj, dtype=np.float64).reshape(3)
    q = np.asarray(item.q_cam_obj, dtype=np.float64).reshape(4)
    if item.size is not None:
        a, b = _project_edges(camera, p, q, item.size)
        _draw_segments(out, a, b, color, th, lt)
        ends = np.concatenate([a, b])
        ends = ends[np.isfinite(ends).all(axis=1)]
        if ends.size:
            anchor = ends[np.argmin(ends[:, 1])]
    if item.points_obj is not None:
        uv = camera.project(transform_points(p, q, np.asarray(item.points_obj)))
        ok = camera.in_image(uv)
        for u, v in np.rint(uv[ok]).astype(np.int64):
            cv2.circle(out, (int(u), int(v)), max(1, th), st.points_color, -1, lt)
    if item.position_cov is not None and p[2] > 0:
        uv0, cov_uv = projected_position_cov(camera, p, item.position_cov)
        _draw_ellipse(out, uv0, cov_uv, st.sigma, st.uncertainty_color, th, lt)
        if anchor is None:
            anchor = uv0
    return anchor


# ----------------------------------------------------------------------------------- sinks


class OverlayVideoWriter(VideoWriter):
    """The overlay video: H.264 in .mp4 / .m4v / .mov (PyAV; :class:`VideoWriter`), else
    OpenCV's mp4v, else MJPG in .avi (``path`` becomes the .avi); other extensions use
    :func:`raptor.pipeline.video.default_codecs`. ``codec`` names what was used.

    Raises:
        InputError: naming the file when no codec can be opened.
    """

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int]) -> None:
        p = Path(path)
        try:
            super().__init__(p, fps, size)
        except RaptorError:
            if p.suffix.lower() not in (".mp4", ".m4v", ".mov"):
                raise
            fallback = p.with_suffix(".avi")
            super().__init__(fallback, fps, size, codecs=("MJPG",))


class DisplayUnavailableError(RaptorError):
    """No window can be shown (headless OpenCV build or no display)."""


def show(image: np.ndarray, window: str = "raptor", wait_ms: int = 1) -> int:
    """Show ``image`` in a window (``cv2.imshow``) and return the key pressed within ``wait_ms``
    ms (-1 for none).

    Raises:
        DisplayUnavailableError: in a headless environment (no X display / Wayland on Linux, or
            an OpenCV built without GUI, such as opencv-python-headless); write a video with
            ``--video`` instead.
    """
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise DisplayUnavailableError(
            "cannot show a window: no display (DISPLAY is not set); use --video FILE instead"
        )
    try:
        cv2.imshow(window, image)
        return int(cv2.waitKey(max(1, int(wait_ms))))
    except cv2.error as exc:
        raise DisplayUnavailableError(
            "cannot show a window: this OpenCV has no GUI support (headless build); install "
            f"opencv-contrib-python instead of the headless package, or use --video FILE ({exc})"
        ) from exc
