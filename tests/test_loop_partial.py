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
