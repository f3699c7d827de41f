"""The silhouette must not leak into background structure joined to the object through a thin
part (raptor.frontend.track.silhouette, ``core_threshold`` / ``core_reach_px``).

The scene: a quadrotor-like object (a red body and a thin black ring below it, joined by two
struts) over an olive textured wall. The ring's and struts' 1-px borders carry the blend of black
and olive (what optics and antialiasing give a thin dark part), so that blend is an object colour
of the first box. Below the ring, touching it, is a patch of the wall of that same dark-olive
colour: without the hysteresis the patch joins the silhouette through the ring, the box grows
into it by the search margin every frame and so runs away downwards.
"""

from __future__ import annotations

import cv2
import numpy as np

from raptor.frontend.track.flow import FlowTracker, FlowTrackerConfig, LimitsConfig
from raptor.frontend.track.silhouette import SilhouetteConfig
from raptor.geometry import box_residual, canonical_box

WALL = (88, 120, 72)      # BGR, olive; bins (16 levels) (5, 7, 4)
BLEND = (56, 72, 40)      # black / olive blend; bins (3, 4, 2)
BLACK = (8, 8, 8)
RED = (40, 40, 200)


def _scene(scale: float = 1.0, patch: bool = True, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(image (120, 160, 3) uint8, true box (5,))``: the object scaled by ``scale`` about
    (80, 52), with (``patch``) the dark-olive wall patch under its ring."""
    rng = np.random.default_rng(seed)
    img = np.empty((120, 160, 3), np.int16)
    img[:] = WALL
    obj = np.zeros((120, 160), np.uint8)

    def p(x: float, y: float) -> tuple[int, int]:
        return (round(80 + (x - 80) * scale), round(52 + (y - 52) * scale))

    def poly(pts: list[tuple[float, float]], colour: tuple[int, int, int]) -> None:
        q = np.array([p(x, y) for x, y in pts], np.int32)
        cv2.fillConvexPoly(img, q, colour)
        cv2.fillConvexPoly(obj, q, 1)

    def ring(thick: int, colour: tuple[int, int, int]) -> None:
        c = p(80, 66)
        ax = (round(17 * scale), round(5 * scale))
        t = max(1, round(thick * scale))
        cv2.ellipse(img, c, ax, 0, 0, 360, colour, t)
        cv2.ellipse(obj, c, ax, 0, 0, 360, 1, t)

    if patch:
        # a darker patch of the wall, from the ring's bottom downwards
        q = np.array([p(73, 70), p(87, 70), p(87, 104), p(73, 104)], np.int32)
        cv2.fillConvexPoly(img, q, BLEND)
    for thick, colour in ((4, BLEND), (2, BLACK)):
        ring(thick, colour)
        for x in (64.0, 96.0):
            h = 0.5 * thick
            poly([(x - h, 48), (x + h, 48), (x + h, 66), (x - h, 66)], colour)
    poly([(62, 38), (98, 38), (98, 50), (62, 50)], RED)
    poly([(70, 41), (90, 41), (90, 47), (70, 47)], BLACK)
    img += rng.integers(-3, 4, size=img.shape).astype(np.int16)
    pts = cv2.findNonZero(obj).reshape(-1, 2).astype(np.float32)
    (cx, cy), (w, h), deg = cv2.minAreaRect(pts)
    truth = canonical_box(np.array([cx, cy, w + 1.0, h + 1.0, np.deg2rad(deg)]))
    return np.clip(img, 0, 255).astype(np.uint8), truth


def _tracker(core_threshold: float | None) -> FlowTracker:
    sil = SilhouetteConfig() if core_threshold is None else SilhouetteConfig(
        core_threshold=core_threshold)
    return FlowTracker(FlowTrackerConfig(silhouette=sil))


def _run(tracker: FlowTracker, frames: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """``(n - 1, 4)`` residuals ``cx cy w h`` of the tracker's boxes against the true ones."""
    tracker.init(frames[0][0], frames[0][1])
    out = []
    for img, truth in frames[1:]:
        res = tracker.update(img)
        out.append(box_residual(res.box, truth)[:4])
    return np.array(out)


def test_thin_ring_joined_background_patch_does_not_run_away() -> None:
    frames = [_scene(seed=k) for k in range(12)]
    old = _run(_tracker(0.0), frames)           # hysteresis off: the previous behaviour
    new = _run(_tracker(None), frames)
    # the old box's bottom edge runs into the patch, frame after frame
    assert np.abs(old[-1, 3]) > 8.0, old
    assert old[-1, 3] > old[1, 3] + 4.0, old
    # the new one stays at the object (the ring's blended border: about a pixel)
    assert np.all(np.abs(new[:, 3]) < 3.0), new
    assert np.all(np.abs(new[:, 1]) < 1.5), new
    assert np.all(np.abs(new[:, 2]) < 2.0), new


def test_real_scale_change_is_still_followed() -> None:
    frames = [_scene(scale=1.05 ** k, patch=False, seed=k) for k in range(9)]
    res = _run(_tracker(None), frames)
    truth = frames[-1][1]
    assert truth[2] > 1.4 * frames[0][1][2]
    # the size follows the growth (about 2 px per side per frame at the end) frame by frame
    assert np.all(np.abs(res[:, 2:4]) < 4.0), res
    assert np.all(np.abs(res[-1, 2:4]) < 2.0), res
    assert np.all(np.abs(res[:, :2]) < 1.5), res


def test_limit_side_growth_moves_back_only_the_side_that_jumped() -> None:
    from raptor.frontend.track.flow import limit_side_growth

    ref = np.array([100.0, 60.0, 40.0, 20.0, 0.3])
    u = np.array([np.cos(0.3), np.sin(0.3)])
    jumped = ref + np.array([*(5.0 * u), 10.0, 0.0, 0.0])  # the +w side 10 px out
    out = limit_side_growth(jumped, ref, 2.0)
    np.testing.assert_allclose(out, ref + np.array([*(1.0 * u), 2.0, 0.0, 0.0]), atol=1e-12)
    # the same box in another representation gives the same geometric box
    alt = np.array([jumped[0], jumped[1], jumped[3], jumped[2], jumped[4] + np.pi / 2])
    np.testing.assert_allclose(box_residual(limit_side_growth(alt, ref, 2.0), out), 0.0,
                               atol=1e-9)
    # growth within the limit on every side (real scale change) and shrinking are untouched
    for box in (ref * np.array([1, 1, 1.08, 1.08, 1]), ref * np.array([1, 1, 0.7, 0.9, 1])):
        np.testing.assert_allclose(limit_side_growth(box, ref, 2.0), box, atol=1e-12)


def test_a_side_does_not_jump_into_a_same_coloured_neighbour() -> None:
    # a dark body with a red stripe on a light wall; from frame 2 on a pillar of the body's own
    # colour stands right against its +x side (a dark drone in front of a dark box)
    def scene(k: int) -> tuple[np.ndarray, np.ndarray]:
        rng = np.random.default_rng(k)
        img = np.full((120, 160, 3), 185, np.int16)
        cv2.rectangle(img, (60, 50), (99, 65), (40, 40, 40), -1)
        cv2.rectangle(img, (66, 55), (93, 59), (40, 40, 200), -1)
        if k >= 2:
            cv2.rectangle(img, (100, 51), (111, 64), (40, 40, 40), -1)
        img += rng.integers(-3, 4, size=img.shape).astype(np.int16)
        return np.clip(img, 0, 255).astype(np.uint8), np.array([79.5, 57.5, 40.0, 16.0, 0.0])

    frames = [scene(k) for k in range(4)]

    def first_jump(cfg: FlowTrackerConfig) -> float:
        res = _run(FlowTracker(cfg), frames)
        return float(res[1, 2])  # the width error on the first frame with the pillar

    off = first_jump(FlowTrackerConfig(
        limits=LimitsConfig(max_side_growth=0.0, max_side_growth_px=0.0)))
    on = first_jump(FlowTrackerConfig())
    assert off > 4.0, off  # the silhouette took in the pillar up to the search margin
    assert on <= 1.5 + 0.04 * 40 + 0.6, on  # one side may grow by the limit at most
