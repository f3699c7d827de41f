"""Partial-occlusion evidence (raptor.frontend.track.occlusion) and its use by the flow tracker
and the image loop."""

from __future__ import annotations

import numpy as np
import pytest

from raptor.frontend.track import TrackResult
from raptor.frontend.track.flow import FlowTracker, FlowTrackerConfig
from raptor.frontend.track.occlusion import OcclusionConfig, occluding_edge

ON = OcclusionConfig(enabled=True)


def _scene(rng: np.random.Generator, pillar_x0: int | None, obj_x: tuple[int, int] = (30, 70),
           size: tuple[int, int] = (100, 100)) -> tuple[np.ndarray, np.ndarray]:
    """A noisy grey-green background, a red object at columns ``obj_x`` (rows 35-64) and an
    optional blue pillar over all rows from column ``pillar_x0`` (in front of the object):
    ``(image (h, w, 3) uint8, visible object mask (h, w) uint8)``."""
    h, w = size
    img = np.clip(rng.normal([90, 110, 90], 12, (h, w, 3)), 0, 255)
    mask = np.zeros((h, w), np.uint8)
    mask[35:65, obj_x[0]:obj_x[1]] = 1
    img[mask > 0] = [40, 40, 200]
    if pillar_x0 is not None:
        img[:, pillar_x0:pillar_x0 + 20] = [200, 120, 60]
        mask[:, pillar_x0:pillar_x0 + 20] = 0
    img = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    return img, mask


def test_an_occluders_edge_that_cuts_the_silhouette_is_found() -> None:
    rng = np.random.default_rng(0)
    img, mask = _scene(rng, pillar_x0=55)          # the pillar hides the object's right part
    ev = occluding_edge(img, mask, config=ON)
    assert ev.partial
    assert ev.edge_roi is not None
    # the cutting edge is the vertical hull edge at the pillar's left side
    assert np.allclose(ev.edge_roi[:, 0], 54.0, atol=1.0)
    assert ev.consistency >= 0.8 and ev.relative > 2.0


def test_a_complete_outline_and_a_nearby_but_not_touching_pillar_give_no_evidence() -> None:
    rng = np.random.default_rng(1)
    img, mask = _scene(rng, pillar_x0=None)
    assert not occluding_edge(img, mask, config=ON).partial
    img2, mask2 = _scene(rng, pillar_x0=78)        # 8 px to the right of the object
    assert not occluding_edge(img2, mask2, config=ON).partial
    # the object's own straight sides do not go on into the background
    assert occluding_edge(img, mask, config=ON).strength < 6.0


def test_disabled_and_degenerate_inputs() -> None:
    rng = np.random.default_rng(2)
    img, mask = _scene(rng, pillar_x0=55)
    assert not occluding_edge(img, mask, config=OcclusionConfig(enabled=False)).partial
    assert not OcclusionConfig().enabled  # off by default (cost, low recall)
    assert not occluding_edge(img, np.zeros_like(mask), config=ON).partial
    with pytest.raises(ValueError):
        OcclusionConfig(min_samples=1)


def test_flow_tracker_flags_an_object_sliding_behind_a_pillar() -> None:
    """The object stands still, the pillar (moving with the background) slides over it: the
    tracker's box shrinks and is flagged ``partial``; fully visible frames are not."""
    rng = np.random.default_rng(3)
    tr = FlowTracker(FlowTrackerConfig(occlusion=OcclusionConfig(enabled=True)))
    img, _ = _scene(rng, None, size=(120, 160))
    tr.init(img, np.array([30.0, 35.0, 69.0, 64.0]))
    flags, sil = [], []
    for k in range(14):
        x0 = 95 - 3 * k                           # pillar's left edge: 95 -> 56
        img, _ = _scene(rng, x0 if x0 < 120 else None, size=(120, 160))
        res: TrackResult = tr.update(img)
        flags.append(res.partial)
        sil.append(res.silhouette)
    # pillar left edge beyond the object (x >= 70) for k <= 8: never flagged
    assert not any(flags[:8])
    # cut by >= 7 % of its width (x0 <= 65): flagged in most frames
    assert sum(flags[10:]) >= 3, flags
    assert all(sil[:8])
