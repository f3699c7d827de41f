"""Measurement gating: Mahalanobis test and image-edge z-tests.

* **Outlier gate.** ``d2 = r^T S^-1 r`` (the SQUARED Mahalanobis distance of the innovation
  ``r = box_residual(z, z_hat)``) is compared with ``chi2.ppf(p, 5)`` (20.52 for the default
  ``p = 0.999``). Under the filter's own model ``d2`` is chi-square with 5 dof, so a correct filter
  rejects a fraction ``1 - p`` of good boxes.
* **Edge z-tests.** The predicted box's axis-aligned extent ``[u0, v0, u1, v1]`` (for
  ``z_hat = [cx, cy, w, h, a]``: ``u0,1 = cx -+ (|w cos a| + |h sin a|) / 2`` and
  ``v0,1 = cy -+ (|w sin a| + |h cos a|) / 2``) is linearised about ``z_hat``; its std-dev
  ``sigma_e = sqrt(J_e S J_e^T)`` (for ``a = 0`` and the left border ``J = [1, 0, -1/2, 0, 0]``,
  which gives the reference's ``sqrt(S_xx + S_ww/4)`` plus the cross term) gives
  ``edge_z = [(u0 - m) / s_u0, (v0 - m) / s_v0, (W - 1 - m - u1) / s_u1, (H - 1 - m - v1) / s_v1]``
  (left, top, right, bottom; ``m`` the margin in px). The object may be partly out of view when any
  ``edge_z < threshold`` (2.33 = one-sided 99 %).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["GateResult", "GateStatus", "chi2_threshold", "edge_z_scores"]

FloatArray = np.ndarray


class GateStatus(enum.Enum):
    """Outcome of testing a box against the filter's prediction.

    * ``ACCEPTED``: inside the chi-square gate and well inside the image.
    * ``REJECTED_OUTLIER``: ``d2`` above the chi-square threshold; the box is inconsistent with
      the prediction (tracker drift, wrong association). The front-end should re-detect.
    * ``NEAR_EDGE``: inside the gate, but the predicted box comes within ``edge_z`` standard
      deviations of an image border, so the object may be partly out of view and the box
      truncated. Used for the update only when ``UKFConfig.gate.update_near_edge``.
    * ``NEAR_EDGE_PARTIAL``: near the edge, and some sides of the *measured* box are at the
      image border (cut); the filter was updated with the box's other sides only
      (``UKFConfig.gate.partial_near_edge``, docs/FILTER.md "Boxes cut by the border").
    * ``REJECTED_INVALID``: not a usable box (non-finite numbers, ``w <= 0`` or ``h <= 0``).
    * ``FILTER_DIVERGED``: the prediction could not be computed (non-finite state); the track
      should be re-initialised.
    """

    ACCEPTED = "accepted"
    REJECTED_OUTLIER = "rejected_outlier"
    NEAR_EDGE = "near_edge"
    NEAR_EDGE_PARTIAL = "near_edge_partial"
    REJECTED_INVALID = "rejected_invalid"
    FILTER_DIVERGED = "filter_diverged"


@dataclass(frozen=True, eq=False)
class GateResult:
    """Result of :meth:`PoseUKF.gate` / :meth:`PoseUKF.update`.

    Attributes:
        status: the test outcome (see :class:`GateStatus`).
        updated: whether the filter state was updated with this box.
        d2: squared Mahalanobis distance of the innovation (``inf`` when not computable).
        threshold: chi-square threshold on ``d2``.
        z_hat: (5,) predicted box.
        S: (5, 5) innovation covariance.
        residual: (5,) innovation ``box_residual(z, z_hat)``.
        edge_z: (4,) z-scores of the predicted box against the left, top, right, bottom borders.
        edge_threshold: threshold of the edge z-tests.
        sides: (4,) bool, the sides (left, top, right, bottom) of the measured box a partial
            update used (``NEAR_EDGE_PARTIAL``, or a box the partial gate rejected), None when
            the whole box was tested. ``d2`` and ``threshold`` are then those of the partial
            test (chi-square with as many dof as sides); ``z_hat``, ``S`` and ``residual``
            stay the whole box's.
    """

    status: GateStatus
    updated: bool
    d2: float
    threshold: float
    z_hat: FloatArray
    S: FloatArray
    residual: FloatArray
    edge_z: FloatArray
    edge_threshold: float
    sides: FloatArray | None = None

    @property
    def accepted(self) -> bool:
        """True when the box passed both tests."""
        return self.status is GateStatus.ACCEPTED


@lru_cache(maxsize=64)
def chi2_threshold(probability: float, dof: int = 5) -> float:
    """``chi2.ppf(probability, dof)``: the threshold on a squared Mahalanobis distance of ``dof``
    degrees of freedom that a consistent estimate stays below with ``probability`` (the gate, the
    robust update and adaptive fading use ``dof = 5``, the box dimension). Cached."""
    from scipy.stats import chi2

    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability must be in (0, 1), got {probability}")
    return float(chi2.ppf(probability, dof))


def edge_z_scores(
    z_hat: FloatArray, S: FloatArray, width: int, height: int, margin_px: float = 0.0
) -> FloatArray:
    """Edge z-scores ``(4,)`` (left, top, right, bottom) of the predicted box ``z_hat`` with
    innovation covariance ``S`` in a ``width x height`` image (see the module docstring)."""
    cx, cy, w, h, a = (float(v) for v in z_hat)
    c, s = math.cos(a), math.sin(a)
    sc, ss = math.copysign(1.0, c), math.copysign(1.0, s) if s != 0.0 else 0.0
    ex = 0.5 * (abs(w * c) + abs(h * s))
    ey = 0.5 * (abs(w * s) + abs(h * c))
    # d ex / d(w, h, a), d ey / d(w, h, a)
    dex = np.array([0.5 * abs(c), 0.5 * abs(s), 0.5 * (-w * s * sc + h * c * ss)])
    dey = np.array([0.5 * abs(s), 0.5 * abs(c), 0.5 * (w * c * ss - h * s * sc)])
    Ju = np.zeros(5)
    Ju[0] = 1.0
    Jv = np.zeros(5)
    Jv[1] = 1.0
    Jex = np.zeros(5)
    Jex[2:5] = dex
    Jey = np.zeros(5)
    Jey[2:5] = dey
    J = np.stack([Ju - Jex, Jv - Jey, Ju + Jex, Jv + Jey])  # (4, 5): u0, v0, u1, v1
    var = np.einsum("ij,jk,ik->i", J, S, J)
    sd = np.sqrt(np.maximum(var, 1e-12))
    dist = np.array(
        [
            (cx - ex) - margin_px,
            (cy - ey) - margin_px,
            (width - 1 - margin_px) - (cx + ex),
            (height - 1 - margin_px) - (cy + ey),
        ]
    )
    return dist / sd


def mahalanobis2(r: np.ndarray, S: np.ndarray) -> float:
    """``r^T S^-1 r`` (``inf`` when ``S`` is not positive definite), the squared Mahalanobis
    distance of the numpy steps (the compiled gate has its own, ``kernels.core``)."""
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return math.inf
    y = np.linalg.solve(L, r)
    return float(y @ y)
