"""Tests of raptor.frontend.track on small synthetic clips (seeded).

The clip: a two-colour textured rectangle (the object) turning and moving over a smooth random
background; the ground truth is the min-area box of the drawn polygon's pixel squares.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from raptor.errors import InputError
from raptor.eval_boxes import rotated_iou
from raptor.frontend.track import (
    BoxTracker,
    TrackPrior,
    TrackResult,
    as_angled_box,
    make_tracker,
    register_tracker,
    tracker_names,
)
from raptor.frontend.track.mask import MaskBoxTracker, mask_min_area_box
from raptor.frontend.track.opencv import CLASSICAL, LEARNED
from raptor.geometry import box_corners, box_residual

W, H = 320, 240


def _background(rng: np.random.Generator) -> np.ndarray:
    noise = rng.uniform(0, 255, size=(H // 8, W // 8, 3)).astype(np.float32)
    bg = cv2.resize(noise, (W, H), interpolation=cv2.INTER_CUBIC)
    fine = rng.normal(0, 12, size=(H, W, 3))
    return np.clip(0.5 * bg + 40 + fine, 0, 255).astype(np.uint8)


MASKS: list[np.ndarray] = []


def make_clip(n: int = 40, seed: int = 0, turn_deg: float = 2.0, occlude: tuple[int, int] | None
              = None, exit_after: int | None = None) -> tuple[list[np.ndarray], np.ndarray,
                                                              np.ndarray]:
    """Frames, ground-truth boxes (n, 5) and visibility (n,) of a turning textured rectangle.
    The visible masks of the last clip made are left in ``MASKS``."""
    MASKS.clear()
    rng = np.random.default_rng(seed)
    bg = _background(rng)
    frames, gts, vis = [], [], []
    for i in range(n):
        img = bg.copy()
        cx, cy = 120 + 2.0 * i, 110 + 0.8 * i
        if exit_after is not None and i > exit_after:
            cx += 25.0 * (i - exit_after)
        ang = np.deg2rad(10 + turn_deg * i)
        box = np.array([cx, cy, 70.0, 40.0, ang])
        corners = box_corners(box)
        mask = np.zeros((H, W), np.uint8)
        cv2.fillConvexPoly(mask, np.round(corners * 16).astype(np.int32), 1, cv2.LINE_8, 4)
        # two colours (red half, yellow half) with a checker texture for the optical flow
        u = np.array([np.cos(ang), np.sin(ang)])
        yy, xx = np.mgrid[0:H, 0:W]
        along = (xx - cx) * u[0] + (yy - cy) * u[1]
        across = -(xx - cx) * u[1] + (yy - cy) * u[0]
        checker = ((np.floor(along / 6) + np.floor(across / 6)) % 2).astype(bool)
        col = np.where((along < 0)[..., None], [30, 30, 220], [30, 220, 230]).astype(np.uint8)
        col = np.where(checker[..., None], col // 2 + 20, col).astype(np.uint8)
        m = mask.astype(bool)
        img[m] = col[m]
        if occlude is not None and occlude[0] <= i < occlude[1]:
            img[40:200, 60:300] = bg[0:160, 0:240]   # an unrelated patch covers the object
            m = np.zeros_like(m)
        MASKS.append(m)
        gb = mask_min_area_box(m) if m.any() else None
        frames.append(img)
        gts.append(gb if gb is not None else np.full(5, np.nan))
        vis.append(float(m.any()))
    return frames, np.array(gts), np.array(vis)


def run_tracker(tr: BoxTracker, frames: list[np.ndarray], box0: np.ndarray,
                prior: list[TrackPrior | None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    tr.init(frames[0], box0)
    boxes, scores = [as_angled_box(box0)], [1.0]
    for i, f in enumerate(frames[1:], start=1):
        r = tr.update(f, None if prior is None else prior[i])
        assert isinstance(r, TrackResult)
        assert r.box.shape == (5,) and np.all(np.isfinite(r.box))
        assert 0.0 <= r.score <= 1.0
        boxes.append(r.box)
        scores.append(r.score)
    return np.array(boxes), np.array(scores)


def test_flow_follows_rotating_object() -> None:
    frames, gt, _ = make_clip(n=40, turn_deg=2.0)
    boxes, scores = run_tracker(make_tracker("flow"), frames, gt[0])
    iou = rotated_iou(boxes, gt)
    ang_err = np.degrees(np.abs(box_residual(boxes, gt)[:, 4]))
    # the object turns by 78 degrees over the clip: a box that did not follow would be far off
    assert np.median(iou) > 0.8
    assert iou[-5:].min() > 0.7
    assert np.median(ang_err) < 2.5
    assert np.percentile(ang_err, 90) < 6.0
    turned = np.degrees(np.abs(box_residual(boxes[-1], boxes[0])[4]))
    assert turned > 5.0   # not the first box (the relative angle wraps modulo 90 deg)
    assert scores[1:].min() > 0.5


def test_flow_score_drops_when_occluded() -> None:
    frames, gt, _ = make_clip(n=30, occlude=(15, 25))
    _, scores = run_tracker(make_tracker("flow"), frames, gt[0])
    assert scores[1:15].min() > 0.5
    assert scores[16:25].max() < 0.3


def test_flow_score_drops_after_leaving_view() -> None:
    frames, gt, vis = make_clip(n=30, exit_after=10)
    _, scores = run_tracker(make_tracker("flow"), frames, gt[0])
    gone = np.nonzero(vis == 0)[0]
    assert gone.size > 3
    assert scores[1:10].min() > 0.5
    assert scores[gone[1]:].max() < 0.3


def test_prior_is_not_echoed() -> None:
    frames, gt, _ = make_clip(n=12)
    wrong = [TrackPrior(g + np.array([40.0, -30.0, 10.0, 5.0, 0.3]), np.eye(5) * 25.0)
             for g in gt]
    boxes, _ = run_tracker(make_tracker("flow"), frames, gt[0], prior=list(wrong))
    assert np.median(rotated_iou(boxes, gt)) > 0.8
    assert np.all(rotated_iou(boxes[1:], np.array([p.z_hat for p in wrong[1:]])) < 0.5)


@pytest.mark.parametrize("name", sorted(CLASSICAL))
def test_every_adapter_runs_through_the_interface(name: str) -> None:
    frames, gt, _ = make_clip(n=8, turn_deg=1.0)
    tr = make_tracker(name)
    assert isinstance(tr, BoxTracker)
    # init with an axis-aligned box (4,) xyxy works as well as an angled one
    c = box_corners(gt[0])
    xyxy = np.array([*np.floor(c.min(0)), *np.ceil(c.max(0))])
    boxes, scores = run_tracker(tr, frames, xyxy)
    assert rotated_iou(boxes[-1], gt[-1]) > 0.4, name
    assert np.median(scores[1:]) > 0.3, name   # a followed object is not reported lost


@pytest.mark.parametrize("name", sorted(LEARNED))
def test_learned_adapters_need_model_files(name: str, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="needs the ONNX model path"):
        make_tracker(name)
    models = {k: str(tmp_path / f"{k}.onnx") for k in LEARNED[name]}
    with pytest.raises(InputError) as exc:
        make_tracker(name, {"models": models})
    assert exc.value.path is not None and exc.value.path.name.endswith(".onnx")


def test_registry() -> None:
    names = tracker_names()
    assert {"flow", "csrt", "kcf", "mil", "medianflow", "mosse", "nano", "vit",
            "dasiamrpn"} <= set(names)
    with pytest.raises(InputError, match="unknown tracker"):
        make_tracker("nope")
    with pytest.raises(InputError, match="unknown flow tracker options"):
        make_tracker("flow", {"bogus": 1})

    class Fixed:
        def init(self, image: np.ndarray, box: np.ndarray) -> None:
            self.b = as_angled_box(box)

        def update(self, image: np.ndarray, prior: TrackPrior | None = None) -> TrackResult:
            return TrackResult(self.b, 0.5)

    register_tracker("fixed_test", lambda cfg: Fixed())
    t = make_tracker("fixed_test")
    t.init(np.zeros((10, 10, 3), np.uint8), np.array([1, 2, 5, 6]))
    assert np.allclose(t.update(np.zeros((10, 10, 3), np.uint8)).box, [3, 4, 5, 5, 0])


def test_as_angled_box() -> None:
    assert np.allclose(as_angled_box([10, 20, 29, 59]), [19.5, 39.5, 20, 40, 0])
    b = as_angled_box([5, 5, 10, 20, np.pi / 2])
    assert np.allclose(box_residual(b, [5, 5, 10, 20, np.pi / 2]), 0, atol=1e-12)
    with pytest.raises(InputError):
        as_angled_box([0, 0, -1, 3, 0])
    with pytest.raises(InputError):
        as_angled_box([1, 2, 3])


def test_mask_extension_point() -> None:
    frames, gt, _ = make_clip(n=5)

    masks = list(MASKS)

    class Oracle:
        """Returns the drawn object's mask (stands in for SiamMask)."""

        def init(self, image: np.ndarray, box_xywh: tuple[int, int, int, int]) -> None:
            self.i = 0
            self.xywh = box_xywh

        def predict(self, image: np.ndarray) -> tuple[np.ndarray, float]:
            self.i += 1
            return masks[self.i], 0.9

    tr = MaskBoxTracker(Oracle())
    tr.init(frames[0], gt[0])
    for i in range(1, 4):
        res = tr.update(frames[i])
    assert res.mask is not None and res.score == pytest.approx(0.9)
    assert rotated_iou(res.box, gt[3]) > 0.99


def _moving_clip(centres: list[tuple[float, float]], seed: int = 3
                 ) -> tuple[list[np.ndarray], list[np.ndarray | None]]:
    """A textured two-colour object (50 x 30 px, angle 0.2 rad) at ``centres`` (None: hidden)
    over a smooth random background; returns frames and gt boxes (None where hidden)."""
    rng = np.random.default_rng(seed)
    bg = _background(rng)
    tex = cv2.resize(rng.uniform(0.5, 1.0, size=(20, 20)), (80, 80),
                     interpolation=cv2.INTER_NEAREST)   # 4 px blobs, moves with the object
    frames: list[np.ndarray] = []
    gts: list[np.ndarray | None] = []
    for c in centres:
        img = bg.copy()
        if c is None:
            frames.append(img)
            gts.append(None)
            continue
        box = np.array([c[0], c[1], 50.0, 30.0, 0.2])
        mask = np.zeros((H, W), np.uint8)
        cv2.fillConvexPoly(mask, np.round(box_corners(box) * 16).astype(np.int32), 1,
                           cv2.LINE_8, 4)
        yy, xx = np.mgrid[0:H, 0:W]
        t = tex[np.clip(np.round(yy - c[1]).astype(int) + 40, 0, 79),
                np.clip(np.round(xx - c[0]).astype(int) + 40, 0, 79)]
        col = np.where((xx < c[0])[..., None], [200, 40, 40], [40, 200, 60])
        col = (col * t[..., None]).astype(np.uint8)
        m = mask.astype(bool)
        img[m] = col[m]
        frames.append(img)
        gts.append(mask_min_area_box(m))
    return frames, gts


def test_flow_follows_fast_motion_with_motion_prior() -> None:
    # image motion ramps up to 30 px/frame (an ego camera turning)
    xs = 40.0 + np.cumsum(np.minimum(6.0 * np.arange(10), 30.0))
    frames, gts = _moving_clip([(float(x), 120.0) for x in xs])
    gt = np.array(gts)

    def run(cfg: dict[str, object]) -> np.ndarray:
        boxes, _ = run_tracker(make_tracker("flow", cfg), frames, gt[0])
        return rotated_iou(boxes, gt)

    iou = run({})
    assert np.median(iou) > 0.8 and iou[-3:].min() > 0.7
    # without the motion prior (and the whole-image search) the flow loses it at 30 px/frame
    iou_off = run({"flow": {"motion_prior": False}, "search": {"global_search": False}})
    assert iou_off[-3:].max() < 0.5


def test_flow_reacquires_after_reentering_elsewhere() -> None:
    centres: list[tuple[float, float] | None] = [(50.0 + 2 * i, 50.0) for i in range(8)]
    centres += [None] * 6 + [(280.0 - 1 * i, 195.0) for i in range(12)]
    frames, gts = _moving_clip(centres)  # type: ignore[arg-type]
    boxes, scores = run_tracker(make_tracker("flow"), frames, gts[0])
    assert scores[9:14].max() < 0.3          # gone: low score
    seen = list(range(20, len(frames)))
    iou = rotated_iou(boxes[seen], np.array([gts[i] for i in seen]))
    assert iou.min() > 0.7 and scores[seen].min() > 0.3   # found again far from where it left
    tr3 = make_tracker("flow", {"search": {"global_search": False}})
    boxes3, _ = run_tracker(tr3, frames, gts[0])
    assert rotated_iou(boxes3[seen], np.array([gts[i] for i in seen])).max() < 0.5


def test_flow_scores_zero_when_first_box_shows_no_distinct_object() -> None:
    frames, gt, _ = make_clip(n=6)
    wall = [f.copy() for f in frames]
    for f in wall:
        f[60:200, 40:280] = (90, 90, 95)   # a uniform wall covers the object and around it
    _, scores = run_tracker(make_tracker("flow"), wall, gt[0])
    assert scores[1:].max() == 0.0
    _, scores_ok = run_tracker(make_tracker("flow"), frames, gt[0])
    assert scores_ok[1:].min() > 0.5


def test_colour_model_similarity_and_ring_share() -> None:
    from raptor.frontend.track.silhouette import (
        ColourModel,
        SilhouetteConfig,
        colour_index,
        ring_foreground_share,
    )

    frames, gt, _ = make_clip(n=1)
    model = ColourModel.from_image(frames[0], gt[0], SilhouetteConfig())
    rng = np.random.default_rng(1)
    idx = colour_index(rng.integers(0, 256, size=(1, 500, 3), dtype=np.uint8), 4).ravel()
    h = np.bincount(idx, minlength=model.fg.size).astype(np.float32)
    d = cv2.compareHist(h / h.sum(), model.fg.astype(np.float32), cv2.HISTCMP_BHATTACHARYYA)
    assert model.similarity(idx) == pytest.approx(1.0 - d ** 2, abs=1e-4)
    assert ring_foreground_share(frames[0], gt[0], model) < 0.05
    wall = frames[0].copy()
    wall[66:154, 62:179] = (90, 90, 95)   # the box shows part of a wall that goes on around it
    m_wall = ColourModel.from_image(wall, gt[0], SilhouetteConfig())
    assert ring_foreground_share(wall, gt[0], m_wall) > 0.2   # FlowTrackerConfig default


def test_flow_options_are_nested_groups_with_clear_errors() -> None:
    from raptor.frontend.track.flow import FlowConfig, FlowTracker, FlowTrackerConfig

    tr = make_tracker("flow", {"flow": {"win": 21}, "limits": {"max_side_growth": 0.0},
                               "silhouette": {"core_threshold": 0.8}})
    assert isinstance(tr, FlowTracker)
    cfg = tr.config
    assert cfg.flow.win == 21 and cfg.flow.max_features == 40      # the rest keep defaults
    assert cfg.limits.max_side_growth == 0.0 and cfg.limits.max_side_growth_px == 1.5
    assert cfg.silhouette.core_threshold == 0.8
    assert FlowTrackerConfig.from_mapping({"flow": FlowConfig(side=64)}).flow.side == 64
    assert FlowTrackerConfig.from_mapping({}) == FlowTrackerConfig()
    with pytest.raises(InputError, match=r"unknown flow tracker options: flow\.bogus"):
        make_tracker("flow", {"flow": {"bogus": 1}})
    with pytest.raises(InputError, match="unknown flow tracker options: max_side_growth"):
        make_tracker("flow", {"max_side_growth": 0.0})          # a group's option, not top level
    with pytest.raises(InputError, match=r"bad flow tracker options \(flow\): win"):
        make_tracker("flow", {"flow": {"win": 1}})
    with pytest.raises(InputError, match="search must be a mapping"):
        make_tracker("flow", {"search": 3})
    with pytest.raises(InputError, match=r"silhouette\): bins_log2"):
        make_tracker("flow", {"silhouette": {"bins_log2": 9}})


def test_adapter_options_use_the_same_parser() -> None:
    name = sorted(CLASSICAL)[0]
    from raptor.frontend.track.opencv import OpenCVTracker

    tr = make_tracker(name, {"max_area_ratio": 1.5, "silhouette": {"threshold": 0.7}})
    assert isinstance(tr, OpenCVTracker)
    assert tr.config.max_area_ratio == 1.5 and tr.config.silhouette.threshold == 0.7
    with pytest.raises(InputError, match=f"unknown {name} tracker options: bogus"):
        make_tracker(name, {"bogus": 1})
    with pytest.raises(InputError, match=r"silhouette\.bogus"):
        make_tracker(name, {"silhouette": {"bogus": 1}})


def test_one_acceptance_predicate_for_tracking_and_searching() -> None:
    from raptor.frontend.track.flow import (
        MIN_FILL,
        REACQUIRE_MAX_AREA,
        REACQUIRE_MIN_AREA,
        AcceptConfig,
        accepts,
    )
    from raptor.frontend.track.silhouette import Roi, Silhouette

    def sil(box: list[float], area: float | None = None) -> Silhouette:
        b = np.array(box)
        a = float(b[2] * b[3]) if area is None else area
        empty = np.zeros(0, np.intp)
        return Silhouette(b, 0.5, a, Roi(0, 0, 10, 10, 1.0), np.zeros((10, 10), np.uint8),
                          empty, empty)

    lim = AcceptConfig()
    expected = np.array([100.0, 80.0, 40.0, 20.0, 0.0])
    ref = 800.0
    assert accepts(sil([101.0, 80.0, 41.0, 20.0, 0.0]), expected, ref, lim, searching=False)
    assert not accepts(None, expected, ref, lim, searching=False)
    # too large against the propagated box (x1.6 area), or too far off-centre (0.4 x 40 px)
    assert not accepts(sil([100.0, 80.0, 64.0, 20.0, 0.0]), expected, ref, lim, False)
    assert not accepts(sil([116.0, 80.0, 40.0, 20.0, 0.0]), expected, ref, lim, False)
    # a box of the right size but almost no foreground in it
    assert not accepts(sil([100.0, 80.0, 40.0, 20.0, 0.0], area=MIN_FILL * 800.0 * 0.9),
                       expected, ref, lim, False)
    # searching: only the size against the reference area counts, wherever the box is
    far = [300.0, 10.0, 40.0, 20.0, 0.0]
    assert accepts(sil(far), expected, ref, lim, searching=True)
    assert not accepts(sil(far), expected, ref, lim, searching=False)
    side = np.sqrt(REACQUIRE_MAX_AREA * ref) * 1.01
    assert not accepts(sil([300.0, 10.0, side, side, 0.0]), expected, ref, lim, True)
    side = np.sqrt(REACQUIRE_MIN_AREA * ref) * 0.99
    assert not accepts(sil([300.0, 10.0, side, side, 0.0]), expected, ref, lim, True)
