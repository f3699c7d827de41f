"""The loop's partly-hidden-box test (``LoopConfig.partial_z``, :func:`looks_partial`)."""

from __future__ import annotations

import numpy as np
import pytest

from raptor.errors import InputError
from raptor.pipeline.loop import LoopConfig, looks_partial


def test_looks_partial_is_one_sided_in_predicted_standard_deviations() -> None:
    z_hat = np.array([100.0, 80.0, 30.0, 20.0, 0.1])
    S = np.diag([4.0, 4.0, 4.0, 1.0, 0.01])          # w std 2 px, h std 1 px
    short_h = z_hat + np.array([0, 0, 0, -3.5, 0])    # 3.5 sigma short
    assert looks_partial(short_h, z_hat, S, 3.0)
    assert not looks_partial(short_h, z_hat, S, 4.0)
    long_h = z_hat + np.array([0, 0, 0, 6.0, 0])      # larger: the gate's business
    assert not looks_partial(long_h, z_hat, S, 3.0)
    # the same box written as (h, w, a + pi/2) is compared in the prediction's representation
    alt = np.array([short_h[0], short_h[1], short_h[3], short_h[2], short_h[4] + np.pi / 2])
    assert looks_partial(alt, z_hat, S, 3.0)


def test_partial_z_is_validated_and_off_by_default() -> None:
    assert LoopConfig().partial_z is None
    with pytest.raises(InputError):
        LoopConfig(partial_z=0.0)


def _loop_with_fake_tracker(config: LoopConfig, partial: bool, silhouette: bool = True
                            ) -> tuple[object, list[object]]:
    """A mug started from init.csv at 0.8 m, a tracker that reports the filter's predicted box
    shrunk to 80 % (what a partly hidden object shows) with the given flags."""
    from raptor.camera import Camera
    from raptor.frontend.track import TrackPrior, TrackResult
    from raptor.io import PoseTable
    from raptor.objects import builtin_classes
    from raptor.pipeline.loop import ImageLoop
    from raptor.pipeline.sources import Frame

    cam = Camera(np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]]), np.zeros(5), 320, 240)
    obj = builtin_classes()["mug"]

    class Fake:
        def init(self, image: np.ndarray, box: np.ndarray) -> None:
            pass

        def update(self, image: np.ndarray, prior: TrackPrior | None = None) -> TrackResult:
            assert prior is not None
            b = prior.z_hat.copy()
            b[2:4] *= 0.8
            return TrackResult(b, 0.9, None, partial, silhouette)

    init = PoseTable(frame=np.array([0]), timestamp=np.array([0.0]), object_id=np.array([0]),
                     class_name=np.array(["mug"]), position=np.array([[0.0, 0.0, 0.8]]),
                     quat_xyzw=np.array([[0.0, 0.0, 0.0, 1.0]]), status=None,
                     position_std=None, rotation_std=None)
    loop = ImageLoop(cam, {"mug": obj}, config, None, tracker_factory=Fake, init=init)
    img = np.zeros((240, 320, 3), np.uint8)
    results = [loop.step(Frame(k, k / 30.0, img)) for k in range(6)]
    return loop, results


def test_partial_boxes_skip_holds_the_depth_and_is_reported() -> None:
    loop, res = _loop_with_fake_tracker(LoopConfig(partial_boxes="skip"), partial=True)
    ms = [m for r in res[1:] for m in r.measurements]  # type: ignore[attr-defined]
    assert ms and all(m.outcome == "partial" and not m.updated and m.partial for m in ms)
    z = loop._tracks[0].ukf.position[2]  # type: ignore[attr-defined]
    assert abs(z - 0.8) < 0.02                 # not pulled away by the short boxes
    assert loop.tracks[0] == "track"           # still tracked (seen, partly hidden)
    # the same boxes used: the short boxes push the object away
    loop2, res2 = _loop_with_fake_tracker(LoopConfig(partial_boxes="use"), partial=True)
    ms2 = [m for r in res2[1:] for m in r.measurements]  # type: ignore[attr-defined]
    assert all(m.updated and m.partial for m in ms2)
    assert loop2._tracks[0].ukf.position[2] > z + 0.03  # type: ignore[attr-defined]


def test_box_handling_options_are_validated() -> None:
    with pytest.raises(InputError):
        LoopConfig(partial_boxes="drop")
    with pytest.raises(InputError):
        LoopConfig(unmeasured_boxes="")
    with pytest.raises(InputError):
        LoopConfig(unmeasured_boxes="centre")
    assert LoopConfig().partial_boxes == "use" and LoopConfig().unmeasured_boxes == "use"
