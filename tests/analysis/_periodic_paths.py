"""The figure-eight of the Floquet tests, set by its period in control ticks (not by its peak tilt, as
:class:`trajectories.registry.TrajectorySpec` sets it): a short period keeps a test's passes short."""

from __future__ import annotations

import numpy as np

from trajectories.shapes import Lissajous


def figure_eight(period_ticks: int, amplitude: float, h: float = 1e-3) -> Lissajous:
    """The lissajous of amplitudes (a, a / 2, 0) [m] and rates (w, 2 w, w) whose period is ``period_ticks`` ticks of
    ``h`` [s]."""
    w = 2 * np.pi / (period_ticks * h)
    return Lissajous(amplitude=(amplitude, amplitude / 2, 0.0), rate=(w, 2 * w, w))
