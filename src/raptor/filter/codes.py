"""Integer codes shared by the compiled kernels (:mod:`raptor.filter.kernels`) and the filter.

The kernels return plain ints (numba compiles the module-level ``int`` copies below as
constants); the Python side compares them with these enums. Importable without numba.
"""

from __future__ import annotations

import enum

__all__ = ["DynamicsKernel", "GateCode", "StepCode"]


class StepCode(enum.IntEnum):
    """Outcome of a filter step (predict, update, upright prior), compiled or numpy.

    * ``OK``: the new state and covariance were written (and pinned about a symmetry axis).
    * ``INPUT_NOT_SPD``: the input covariance (``P`` for a prediction or measurement, ``S`` for
      an update) is not positive definite; nothing was written.
    * ``OUTPUT_NOT_SPD``: the new covariance is not positive definite and was not pinned; the
      caller repairs it (nearest SPD matrix) and pins it.
    * ``REANCHOR``: written and valid, but the symmetry axis turned too far from the reference
      orientation to pin; the caller re-anchors the reference at the new orientation.
    """

    OK = 0
    INPUT_NOT_SPD = 1
    OUTPUT_NOT_SPD = 2
    REANCHOR = 8


class GateCode(enum.IntEnum):
    """Outcome of the gate (:class:`raptor.filter.GateStatus`, in the same order)."""

    ACCEPTED = 0
    OUTLIER = 1
    NEAR_EDGE = 2
    INVALID = 3
    DIVERGED = 4


class DynamicsKernel(enum.IntEnum):
    """Dynamics models with a compiled propagation (``DynamicsModel.kernel_id``)."""

    CONSTANT_VELOCITY = 0
    STATIC = 1
    HEADING = 2
    QUADROTOR = 3
