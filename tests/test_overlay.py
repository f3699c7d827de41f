"""Overlay drawing (projected 3D box, angled box, uncertainty), the overlay video writer, the
window helper, and the per-stage timer."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.geometry import quat_from_rotvec
from raptor.objects import builtin_classes
from raptor.pipeline import overlay as overlay_mod
from raptor.pipeline.overlay import (
    BOX_EDGES,
    DisplayUnavailableError,
    OverlayItem,
    OverlayStyle,
    OverlayVideoWriter,
    bbox_corners,
    draw_label,
    draw_overlay,
    label_text,
    projected_position_cov,
    show,
)
from raptor.pipeline.timing import StageTimer

W, H = 320, 240
CAM = Camera.from_intrinsics(300.0, 310.0, 159.5, 119.5, W, H)
CAM_DIST = Camera.from_intrinsics(300.0, 310.0, 159.5, 119.5, W, H,
                                  dist=[-0.2, 0.05, 0.001, -0.001, 0.0])
SIZE = (0.4, 0.3, 0.2)
P = np.array([0.1, -0.05, 2.0])
RVEC = np.array([0.3, -0.4, 0.5])
Q = quat_from_rotvec(RVEC)
PLAIN = OverlayStyle(antialias=False)


def _oracle_corners(camera: Camera) -> np.ndarray:
    """Projected bounding-box corners by cv2.projectPoints (independent of raptor's code)."""
    corners = bbox_corners(SIZE)
    uv, _ = cv2.projectPoints(corners, RVEC, P, camera.K, camera.dist)
    return uv.reshape(-1, 2)


def _changed(before: np.ndarray, after: np.ndarray, uv: np.ndarray, r: int = 1) -> bool:
    u, v = round(float(uv[0])), round(float(uv[1]))
    a = after[max(0, v - r): v + r + 1, max(0, u - r): u + r + 1]
    b = before[max(0, v - r): v + r + 1, max(0, u - r): u + r + 1]
    return bool(np.any(a != b))


def test_bbox_corners_and_edges() -> None:
    c = bbox_corners(SIZE)
    assert c.shape == (8, 3)
    np.testing.assert_allclose(c.max(axis=0), np.array(SIZE) / 2)
    np.testing.assert_allclose(c.min(axis=0), -np.array(SIZE) / 2)
    # each edge joins corners that differ along exactly one axis; 12 distinct edges
    diff = np.abs(c[BOX_EDGES[:, 0]] - c[BOX_EDGES[:, 1]]) > 0
    assert np.all(diff.sum(axis=1) == 1)
    assert len({tuple(sorted(e)) for e in BOX_EDGES.tolist()}) == 12


@pytest.mark.parametrize("camera", [CAM, CAM_DIST])
def test_projected_box_edges_are_drawn_where_opencv_projects_them(camera: Camera) -> None:
    img = np.zeros((H, W, 3), np.uint8)
    item = OverlayItem("thing", 1, P, Q, size=SIZE)
    out = draw_overlay(img, camera, [item], style=PLAIN)
    assert np.all(img == 0), "draw_overlay must not modify its input by default"
    uv = _oracle_corners(camera)
    color = np.array(PLAIN.color("tracking"))
    for i, j in BOX_EDGES.tolist():
        # the projected 3D midpoint of each edge (on the drawn polyline also with distortion)
        mid3 = 0.5 * (bbox_corners(SIZE)[i] + bbox_corners(SIZE)[j])
        m, _ = cv2.projectPoints(mid3[None], RVEC, P, camera.K, camera.dist)
        assert _changed(img, out, m.reshape(2)), f"edge {i}-{j} not drawn"
    for k in range(8):
        u, v = np.rint(uv[k]).astype(int)
        patch = out[v - 1: v + 2, u - 1: u + 2].reshape(-1, 3)
        assert np.any(np.all(patch == color, axis=1)), f"corner {k} not in the status colour"
    # far from the object (image corners) nothing changes
    assert np.all(out[:5, :5] == 0) and np.all(out[-5:, -5:] == 0)
    assert np.any(out != 0)


def test_measured_box_is_drawn() -> None:
    img = np.zeros((H, W, 3), np.uint8)
    box = np.array([200.0, 150.0, 60.0, 30.0, 0.4])
    out = draw_overlay(img, CAM, [OverlayItem("thing", 2, box=box, box_source="detector")],
                       style=PLAIN)
    pts = cv2.boxPoints(((200.0, 150.0), (60.0, 30.0), np.degrees(0.4)))
    for k in range(4):
        mid = 0.5 * (pts[k] + pts[(k + 1) % 4])
        u, v = np.rint(mid).astype(int)
        patch = out[v - 1: v + 2, u - 1: u + 2].reshape(-1, 3)
        assert np.any(np.all(patch == np.array(PLAIN.box_color), axis=1))
    assert np.all(out[150, 200] == 0)  # the box is not filled


def test_uncertainty_ellipse() -> None:
    # the linearised projection equals the analytic pinhole Jacobian
    cov = np.diag([0.01, 0.004, 0.09])
    uv, cov_uv = projected_position_cov(CAM, P, cov)
    x, y, z = P
    J = np.array([[CAM.fx / z, 0, -CAM.fx * x / z**2], [0, CAM.fy / z, -CAM.fy * y / z**2]])
    np.testing.assert_allclose(uv, CAM.project(P))
    np.testing.assert_allclose(cov_uv, J @ cov @ J.T, rtol=1e-5)
    # the 2-sigma ellipse passes through centre +- 2 sigma_u along u (axis-aligned covariance)
    cov_xy = np.diag([0.01, 0.0001, 0.0])
    _, cu = projected_position_cov(CAM, np.array([0.0, 0.0, 2.0]), cov_xy)
    su = np.sqrt(cu[0, 0])
    img = np.zeros((H, W, 3), np.uint8)
    item = OverlayItem("thing", 3, np.array([0.0, 0.0, 2.0]), np.array([0, 0, 0, 1.0]),
                       position_cov=np.diag([0.01, 0.0001, 0.0]))
    out = draw_overlay(img, CAM, [item], style=PLAIN)
    c = CAM.project(np.array([0.0, 0.0, 2.0]))
    mag = np.array(PLAIN.uncertainty_color)
    for sign in (-1, 1):
        u = round(float(c[0] + sign * 2 * su))
        v = round(float(c[1]))
        patch = out[v - 1: v + 2, u - 1: u + 2].reshape(-1, 3)
        assert np.any(np.all(patch == mag, axis=1))
    # predicted box with its S ellipse
    pred = np.array([100.0, 80.0, 40.0, 20.0, 0.0])
    out2 = draw_overlay(img, CAM, [OverlayItem("t", 4, predicted_box=pred,
                                               box_cov=np.diag([25.0, 4.0, 1, 1, 0.01]))],
                        style=PLAIN)
    assert np.any(np.all(out2[79:82, 108:113] == mag, axis=-1))  # u = 100 + 2 * 5


def test_lost_and_degenerate_items_draw_safely() -> None:
    img = np.full((H, W, 3), 7, np.uint8)
    lost = OverlayItem("thing", 5, None, None, size=SIZE, status="lost")
    assert np.array_equal(draw_overlay(img, CAM, [lost]), img)
    behind = OverlayItem("thing", 6, np.array([0.0, 0.0, -2.0]), Q, size=SIZE,
                         position_cov=np.eye(3))
    assert np.array_equal(draw_overlay(img, CAM, [behind]), img)
    # straddling the camera plane: huge projected coordinates are clipped, no exception
    near = OverlayItem("thing", 7, np.array([0.0, 0.0, 0.05]), Q, size=(1.0, 1.0, 1.0),
                       position_cov=np.eye(3) * 1e6)
    out = draw_overlay(img, CAM_DIST, [near], text="frame 3")
    assert out.shape == img.shape
    # in place
    buf = img.copy()
    res = draw_overlay(buf, CAM, [OverlayItem("thing", 1, P, Q, size=SIZE)], copy=False)
    assert res is buf and np.any(buf != 7)


def test_for_class_uses_class_size_and_points() -> None:
    quad = builtin_classes()["quadrotor"]
    item = OverlayItem.for_class(quad, 9, with_points=True, p_cam_obj=P, q_cam_obj=Q,
                                 status="predicted")
    assert item.size == tuple(quad.size) and item.points_obj is not None
    out = draw_overlay(np.zeros((H, W, 3), np.uint8), CAM, [item], style=PLAIN)
    assert np.any(np.all(out == np.array(PLAIN.color("predicted")), axis=-1))
    assert np.any(np.all(out == np.array(PLAIN.points_color), axis=-1))


def test_overlay_video_writer_produces_a_readable_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "out" / "overlay.mp4"
    with OverlayVideoWriter(path, 15.0, (W, H)) as w:
        for i in range(5):
            img = np.zeros((H, W, 3), np.uint8)
            img[:, 20 * i: 20 * i + 20] = 255
            w.write(draw_overlay(img, CAM, [OverlayItem("thing", 1, P, Q, size=SIZE)]))
    assert w.frames_written == 5 and w.path.exists()
    cap = cv2.VideoCapture(str(w.path))
    n = 0
    while True:
        ok, img = cap.read()
        if not ok:
            break
        assert img.shape == (H, W, 3)
        n += 1
    cap.release()
    assert n == 5
    (tmp_path / "blocker").write_text("")
    with pytest.raises(InputError, match="cannot"):
        OverlayVideoWriter(tmp_path / "blocker" / "x.mp4", 15.0, (W, H))


def _probe(path: object) -> tuple[str, str, int, int, int]:
    """(codec, pixel format, width, height, decoded frames) of a video, read with PyAV."""
    av = pytest.importorskip("av")
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        n = sum(1 for _ in c.decode(video=0))
        return s.codec_context.name, s.codec_context.pix_fmt, s.width, s.height, n


def test_overlay_mp4_is_h264_and_complete_when_interrupted(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from raptor.pipeline.video import h264_encoder

    assert h264_encoder() == "libx264"  # PyAV's wheel bundles libx264
    path = tmp_path / "overlay.mp4"
    with pytest.raises(KeyboardInterrupt):
        with OverlayVideoWriter(path, 30.0, (W, H)) as w:
            for i in range(40):
                w.write(np.full((H, W, 3), 5 * i, np.uint8))
                if i == 24:
                    raise KeyboardInterrupt  # close() still flushes the encoder
    assert w.codec == "H.264, libx264" and w.fourcc == "avc1" and w.path == path
    # every frame written is in the file (PyAV's container.close() alone would drop the
    # frames the encoder still buffers)
    assert _probe(path) == ("h264", "yuv420p", W, H, 25)
    # odd sizes are padded to even (yuv420p), all frames there
    odd = tmp_path / "odd.mp4"
    with OverlayVideoWriter(odd, 15.0, (W - 1, H - 1)) as w:
        for _ in range(3):
            w.write(np.zeros((H - 1, W - 1, 3), np.uint8))
    assert _probe(odd) == ("h264", "yuv420p", W, H, 3)


def test_video_falls_back_to_opencv_and_says_so(tmp_path, monkeypatch, caplog) -> None:  # type: ignore[no-untyped-def]
    import raptor.pipeline.video as video_mod

    monkeypatch.setattr(video_mod, "h264_encoder", lambda: None)
    with OverlayVideoWriter(tmp_path / "o.mp4", 15.0, (W, H)) as w:
        w.write(np.zeros((H, W, 3), np.uint8))
    assert w.codec == "MPEG-4 Part 2, OpenCV mp4v" and "no H.264 encoder" in caplog.text
    assert _probe(w.path)[0] == "mpeg4"


def test_label_text_reads_with_spaces() -> None:
    item = OverlayItem("quadrotor", 0, P, Q, size=SIZE, score=0.97, box_source="tracker")
    assert label_text(item) == "#0 quadrotor tracking 0.97 [tracker]"
    assert label_text(OverlayItem("mug", 3, status="lost")) == "#3 mug lost"


def test_label_text_sits_inside_its_background() -> None:
    """The text is drawn once, at one origin, on a darkened box: its pixels and the box's span
    the same columns (an outline drawn thicker than the text drifts right along the line)."""
    grey = np.full((H, W, 3), 200, np.uint8)
    color = (0, 255, 0)
    text = "#0 quadrotor tracking 0.97 [tracker]"
    out = grey.copy()
    x0, y0, x1, y1 = draw_label(out, text, (10, 60), color, PLAIN)
    (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, PLAIN.font_scale, 1)
    changed = np.any(out != grey, axis=-1)
    ys, xs = np.nonzero(changed)
    assert (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1) == (x0, y0, x1, y1)
    green = np.all(out == color, axis=-1)
    gy, gx = np.nonzero(green)
    assert gx.min() >= x0 and gx.max() < x1 and gy.min() >= y0 and gy.max() < y1
    assert x1 - x0 <= tw + 8 and tw - 30 <= gx.max() - gx.min() <= tw
    # on the drawn overlay: all of the label's text lies on its shaded box, which is as wide
    # as the text plus the padding
    item = OverlayItem("quadrotor", 0, P, Q, size=SIZE, score=0.97, box_source="tracker")
    img = draw_overlay(grey, CAM, [item], style=PLAIN)
    shade = np.all(img == 60, axis=-1)  # 200 darkened to 30 %
    sy, sx = np.nonzero(shade)
    assert sx.size and sx.max() - sx.min() + 1 <= tw + 6
    text_px = np.all(img == PLAIN.color("tracking"), axis=-1)
    text_px[:, :] &= (np.arange(H)[:, None] >= sy.min()) & (np.arange(H)[:, None] <= sy.max())
    _, tx = np.nonzero(text_px)
    assert tx.size > 100 and tx.min() >= sx.min() and tx.max() <= sx.max()
    # pinned inside the image at the right edge
    edge = grey.copy()
    x0, _, x1, _ = draw_label(edge, text, (W - 5, 60), color, PLAIN)
    assert x1 <= W and x0 >= 0 and np.all(edge == color, axis=-1)[:, : W].any()


def test_show_in_headless_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    img = np.zeros((4, 4, 3), np.uint8)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(overlay_mod.sys, "platform", "linux")
    with pytest.raises(DisplayUnavailableError, match="no display"):
        show(img)
    monkeypatch.setenv("DISPLAY", ":99")

    def no_gui(*args: object) -> None:
        raise cv2.error("The function is not implemented")

    monkeypatch.setattr(overlay_mod.cv2, "imshow", no_gui)
    with pytest.raises(DisplayUnavailableError, match="no GUI support"):
        show(img)


def test_stage_timer() -> None:
    now = [0.0]

    def clock() -> float:
        return now[0]

    timer = StageTimer(clock)
    for d in (0.010, 0.030, 0.020):
        with timer.stage("detect"):
            now[0] += d
    with timer.stage("track"):
        now[0] += 0.005
    with pytest.raises(RuntimeError), timer.stage("io"):
        now[0] += 0.001
        raise RuntimeError("boom")
    s = timer.stats("detect")
    assert (s.count, s.total_s, s.mean_s, s.median_s, s.max_s) == pytest.approx(
        (3, 0.06, 0.02, 0.02, 0.03))
    assert timer.stats("io").count == 1  # timed although it raised
    assert timer.names == ["detect", "track", "io"]
    assert timer.stats("never").count == 0
    text = timer.format_breakdown(frames=3, total_s=0.1)
    lines = text.splitlines()
    assert lines[0].split()[0] == "stage"
    det = next(line for line in lines if line.startswith("detect"))
    assert "60.0%" in det and "20.000" in det  # share of 0.1 s; mean ms
    assert "3 frames in 0.100 s: 30.0 frames/s" in text
    timer.reset()
    assert timer.all_stats() == []
