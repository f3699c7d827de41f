"""Simulated sequences with exact ground truth.

* :mod:`raptor.sim.scenario`: the ground truth (camera and object trajectories) of the ``drone``
  and ``tabletop`` scenarios, :class:`SimConfig`, :func:`make_scenario`.
* :mod:`raptor.sim.boxes`: box measurements of a scenario (min-area rectangles of the projected
  class points plus :class:`BoxNoise`) and :func:`write_simulated_sequence`, which writes a whole
  box-only sequence directory.

Example::

    from pathlib import Path
    from raptor.sim import SimConfig, write_simulated_sequence

    summary = write_simulated_sequence(SimConfig(scenario="drone", seed=1), Path("seq"))
"""

from raptor.sim.boxes import (
    SimSummary,
    exact_boxes,
    fully_in_view,
    ground_truth_table,
    init_table,
    perturb_boxes,
    projected_points,
    simulate_boxes,
    write_ground_truth,
    write_simulated_sequence,
)
from raptor.sim.scenario import (
    DEFAULT_FRAMES,
    SCENARIOS,
    TABLETOP_CLASSES,
    BoxNoise,
    Scenario,
    SimConfig,
    SimObject,
    make_scenario,
    sim_rng,
    upright_rotation,
)

__all__ = [
    "DEFAULT_FRAMES",
    "SCENARIOS",
    "TABLETOP_CLASSES",
    "BoxNoise",
    "Scenario",
    "SimConfig",
    "SimObject",
    "SimSummary",
    "exact_boxes",
    "fully_in_view",
    "ground_truth_table",
    "init_table",
    "make_scenario",
    "perturb_boxes",
    "projected_points",
    "sim_rng",
    "simulate_boxes",
    "upright_rotation",
    "write_ground_truth",
    "write_simulated_sequence",
]
