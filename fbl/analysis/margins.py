"""Stability margins at the body-torque input: the former single module, now a facade re-exporting its names.

The code lives by concept in :mod:`fbl.analysis.composition` (plants and controllers composed with
torque perturbations and delays), :mod:`fbl.analysis.frequency_margins` (the loop broken at the torque
input, its frequency-domain and disk margins), :mod:`fbl.analysis.simulated_margins` (the margins flown)
and :mod:`fbl.analysis.bisection` (``batched_bisection`` is
:func:`fbl.analysis.bisection.bisect_batched`).  ``from fbl.analysis.margins import ...`` keeps working
for scripts written against the single module.
"""

from __future__ import annotations

from fbl.analysis.bisection import bisect_batched as batched_bisection
from fbl.analysis.composition import (
    CHANNELS,
    DelayedPlant,
    PerturbedController,
    StackedController,
    StackedPlant,
    TorqueModifier,
)
from fbl.analysis.frequency_margins import (
    Margins,
    TorqueLoop,
    disk_margin,
    linearized_boundary,
    loop_margins,
    margins,
    torque_loop,
)
from fbl.analysis.simulated_margins import simulated_margins

__all__ = [
    "CHANNELS",
    "TorqueModifier",
    "PerturbedController",
    "StackedController",
    "StackedPlant",
    "DelayedPlant",
    "TorqueLoop",
    "torque_loop",
    "linearized_boundary",
    "loop_margins",
    "disk_margin",
    "Margins",
    "margins",
    "batched_bisection",
    "simulated_margins",
]
