"""The default ``flow`` tracker on the shared real footage against the hand-made keyframe labels
(issue 19), and unit tests of the steps added for it (side gate, texture gate).

The real-footage tests skip when ../shared/real (next to the repository root) or a video's
labels are absent. They run the tracker from init_box.csv's frame-0 box, as
``benchmarks/bench_real_tracker.py`` does: the first 401 frames of the handheld video (keyframes
0-400: static cube, picked up and turned by a hand) and the whole pillar video (grey, 261
frames). Thresholds are set from the measured values (docs/TRACKER.md, "Real footage (issue
19)") with a margin; the previous tracker fails them (handheld frame 50: IoU 0.70, median of
keyframes 0-400 0.42; pillar: median 0.19, 21 of 32 keyframes <= 0.3). The tracker is chaotic
on the handheld video (small changes flip whole stretches, see the docs), so a failure after a
change may be such a flip rather than a broken step.
"""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from raptor.eval_boxes import rotated_iou
from raptor.frontend.track import make_tracker
from raptor.frontend.track.side_gate import moved_crop, side_change
from raptor.frontend.track.silhouette import (
    ColourModel,
    SilhouetteConfig,
    colour_index,
    make_roi,
)

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "real"
LABELS = ROOT / "tests" / "data" / "real"


def _need(video: str) -> None:
    if not (REAL / video / "video.mp4").is_file():
        pytest.skip(f"real video not found at {REAL / video} (../shared/real next to the repo)")
    if not (LABELS / video / "keyframes.csv").is_file():
        pytest.skip(f"no keyframe labels for {video} in {LABELS}")


def _frames(video: str, limit: int) -> list[np.ndarray]:
    av = pytest.importorskip("av")
    out = []
    with av.open(str(REAL / video / "video.mp4")) as container:
        for i, frame in enumerate(container.decode(video=0)):
            if i >= limit:
                break
            out.append(frame.to_ndarray(format="bgr24"))
    return out


def _first_box(video: str) -> np.ndarray:
    with (REAL / video / "init_box.csv").open() as f:
        row = next(csv.DictReader(f))
    x0, y0, x1, y1 = (float(row[k]) for k in ("x0", "y0", "x1", "y1"))
    return np.array([x0, y0, x1, y1])


def _keyframe_ious(video: str, limit: int, config: dict | None = None
                   ) -> dict[int, tuple[float, bool]]:
    """frame -> (rotated IoU of the tracker's box with the label, occluded) for the visible
    cube keyframes among the first ``limit`` frames (``flow`` tracker with ``config``)."""
    frames = _frames(video, limit)
    tracker = make_tracker("flow", config or {})
    first = _first_box(video)
    tracker.init(frames[0], first)
    x0, y0, x1, y1 = first
    boxes = [np.array([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0 + 1, y1 - y0 + 1, 0.0])]
    boxes += [np.asarray(tracker.update(im).box, dtype=np.float64) for im in frames[1:]]
    out = {}
    with (LABELS / video / "keyframes.csv").open() as f:
        for row in csv.DictReader(f):
            k = int(row["frame"])
            if int(row["object_id"]) != 1 or float(row["visible"]) <= 0 or k >= len(frames):
                continue
            label = np.array([float(row[c]) for c in ("cx", "cy", "w", "h", "angle")])
            iou = float(rotated_iou(boxes[k][None], label[None])[0])
            out[k] = (iou, row["occluded"].strip() == "1")
    return out


@pytest.mark.parametrize(("config", "min_median"), [
    ({}, 0.45),
    ({"silhouette": {"texture": 0.5}}, 0.55),
], ids=["default", "texture-0.5"])
def test_handheld_first_400_frames(config: dict, min_median: float) -> None:
    """Measured, default / with the colour texture gate (``silhouette.texture`` 0.5):
    unoccluded keyframes 0 and 50 IoU 0.96 and 0.85 / 0.96 and 0.86 (the previous tracker:
    0.96 and 0.70); median over keyframes 0-400 0.53 / 0.71 (previous: 0.42)."""
    _need("visp-cube-handheld")
    ious = _keyframe_ious("visp-cube-handheld", 401, config)
    assert len(ious) == 21
    clean = [v for v, occ in ious.values() if not occ]
    assert min(clean) > 0.75, ious          # the static cube: the box stays on it
    assert float(np.median([v for v, _ in ious.values()])) > min_median, ious


def test_pillar_whole_video() -> None:
    """Measured: median 0.88, least 0.71 (frame 0: the axis-aligned init box on a turned
    cube), every keyframe unoccluded. The previous tracker: median 0.19, least 0.00."""
    _need("visp-cube-pillar")
    ious = _keyframe_ious("visp-cube-pillar", 261)
    assert len(ious) >= 30
    values = [v for v, _ in ious.values()]
    assert float(np.median(values)) > 0.8, ious
    assert min(values) > 0.6, ious


# ------------------------------------------------------------------------- unit tests, no video


def _textured_scene(shift: int = 0) -> np.ndarray:
    """A 240 x 320 grey-blue scene: smooth background, a 100 px square of random texture at
    x = 110 + shift, y = 70."""
    rng = np.random.default_rng(0)
    img = np.full((240, 320, 3), (120, 110, 100), np.uint8)
    patch = rng.integers(0, 255, (25, 25, 3), dtype=np.uint8)
    img[70:170, 110 + shift:210 + shift] = cv2.resize(patch, (100, 100),
                                                      interpolation=cv2.INTER_NEAREST)
    return img


def test_side_change_static_and_moving_neighbour() -> None:
    """Nothing changes in a static scene; a neighbour moving next to one side changes only
    that side's band."""
    img = _textured_scene()
    box = np.array([159.5, 119.5, 100.0, 100.0, 0.0])
    roi = make_roi(box, 0.5, 4.0, img.shape, 128)
    assert roi is not None
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    crop = cv2.resize(grey[roi.y0:roi.y1, roi.x0:roi.x1], roi.size, interpolation=cv2.INTER_AREA)
    identity = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    still = side_change(roi, crop, moved_crop(crop, identity, roi), box, 0.08, 12.0)
    np.testing.assert_allclose(still, 0.0)
    other = img.copy()
    other[90:150, 212:228] = (20, 200, 240)        # something appears right of the +w/2 side
    g2 = cv2.cvtColor(other, cv2.COLOR_BGR2GRAY)
    crop2 = cv2.resize(g2[roi.y0:roi.y1, roi.x0:roi.x1], roi.size, interpolation=cv2.INTER_AREA)
    share = side_change(roi, crop2, moved_crop(crop, identity, roi), box, 0.08, 12.0)
    assert share[1] > 0.1 and share[0] == 0.0 and share[2] == 0.0 and share[3] == 0.0


def test_moved_crop_follows_the_fit() -> None:
    """The previous crop moved by the object's translation matches the new crop inside it."""
    a, b = _textured_scene(0), _textured_scene(6)
    box = np.array([159.5, 119.5, 100.0, 100.0, 0.0])
    roi = make_roi(box, 0.5, 4.0, a.shape, 400)      # no downscaling: exact pixel shift
    assert roi is not None and roi.scale == 1.0
    ga = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY)[roi.y0:roi.y1, roi.x0:roi.x1]
    gb = cv2.cvtColor(b, cv2.COLOR_BGR2GRAY)[roi.y0:roi.y1, roi.x0:roi.x1]
    M = np.array([[1.0, 0.0, 6.0], [0.0, 1.0, 0.0]])
    moved = moved_crop(np.ascontiguousarray(ga), M, roi)
    inner = (slice(80 - roi.y0, 160 - roi.y0), slice(125 - roi.x0, 205 - roi.x0))
    assert np.array_equal(moved[inner], gb[inner])


def test_texture_gate_only_for_textured_objects() -> None:
    """A large textured first box turns the texture gate on; a flat one or a small one does
    not (the rendered objects keep the colour-only silhouette)."""
    img = _textured_scene()
    box = np.array([159.5, 119.5, 100.0, 100.0, 0.0])
    assert ColourModel.from_image(img, box, texture=True).textured
    flat = img.copy()
    flat[70:170, 110:210] = (30, 60, 200)
    assert not ColourModel.from_image(flat, box, texture=True).textured
    small = np.array([159.5, 119.5, 30.0, 30.0, 0.0])
    assert not ColourModel.from_image(img, small, texture=True).textured
    grey = cv2.cvtColor(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
    assert ColourModel.from_image(grey, box, texture=True).grey
    assert not ColourModel.from_image(img, box).textured     # the adapters: colour only


def test_texture_gate_drops_smooth_pixels() -> None:
    """With a texture share, smooth pixels of the object's colours are background."""
    img = _textured_scene()
    box = np.array([159.5, 119.5, 100.0, 100.0, 0.0])
    cfg = SilhouetteConfig(texture=0.5)
    model = ColourModel.from_image(img, box, cfg, texture=True)
    crop = np.full((20, 20, 3), img[120, 160], np.uint8)      # an object colour, no texture
    idx = colour_index(crop, cfg.bins_log2)
    assert float(model.probability(idx).max()) > 0.5
    assert float(model.pixel_probability(crop, idx).max()) == 0.0
