"""Early verdicts: a member of a batched flight stops once its verdict is certain, and no verdict changes.

* The rule (:func:`fbl.sim.detector.early_decision`) on constructed envelopes: a fast decay is decided stable, a
  slow decay (near the boundary) is not, a growing large oscillation is decided unstable.
* The fused and the step-by-step loops stop the same members at the same tick (bit-identical results).
* On the default K_i grid of ``fbl sweep`` (reduced size here; ``fbl bench`` runs the full one and reports any
  difference), both plants and both compensations, the verdicts with early stopping equal those of full-length
  flights, and the far-inside members are the ones that stop early.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fbl.control.controller import Controller, Gains
from fbl.errors import ParameterError
from fbl.sim.closed_loop import fly, initial_state
from fbl.sim.detector import DetectorSettings, early_decision
from fbl.sim.setup import FlightSetup, fly_gains
from plants.analytic import AnalyticPlant
from trajectories.shapes import Helix

EARLY = DetectorSettings(early=True)
WIN = EARLY.window


def _env(sigmas, amp=0.02, n=12) -> np.ndarray:
    """(1, 3, n) envelope: per axis amp * exp(sigma t) at the window centres."""
    t = (np.arange(n) + 0.5) * WIN
    return np.stack([amp * np.exp(s * t) for s in sigmas])[None]


def test_the_rule_on_constructed_envelopes() -> None:
    fast = _env([-2.0, -2.5, -3.0])         # decays 100x within 2.3 s: certain
    slow = _env([-0.07, -2.0, -2.0])        # one axis near the boundary (c-E-L at 16e3): not decided
    grow = _env([0.5, -2.0, -2.0], amp=0.15)  # above the amplitude and growing: certainly unstable
    env = np.concatenate([fast, slow, grow])
    rows = np.arange(3)
    assert early_decision(env, rows, 12, WIN, EARLY).tolist() == [1, 0, 2]
    assert early_decision(env, rows, EARLY.early_windows - 1, WIN, EARLY).tolist() == [0, 0, 0]  # too few windows
    assert early_decision(env, rows, 12, WIN, DetectorSettings()).tolist() == [0, 0, 0]  # off by default
    noisy = fast * np.exp(2.0 * (-1.0) ** np.arange(12))  # zigzag of +-2 in log: the slope's error bound is too wide
    assert early_decision(noisy, np.arange(1), 12, WIN, EARLY).tolist() == [0]


def test_bad_early_settings_are_refused() -> None:
    for kw in ({"early_windows": 2}, {"early_decay": 1.0}, {"early_margin": -1.0}, {"early_z": np.nan}):
        with pytest.raises(ParameterError):
            DetectorSettings(**kw)


def test_fused_and_step_by_step_loops_stop_the_same_members_bit_for_bit(paper_x) -> None:
    v = paper_x
    traj = Helix(5.0, 1.0, 0.5)
    ki = np.array([4e3, 8e3, 12e3, 14.5e3, 15.5e3, 16.5e3, 30e3, 8e3])
    comps = ["el", "cel", "el", "cel", "el", "cel", "cel", "none"]
    q0 = initial_state(traj, v.mass, v.gravity, kick=(0.02, 0.02, 0.02))
    out = []
    for fused in (True, False):
        ctrl = Controller(v, Gains(ki=ki), comps)
        out.append(fly(AnalyticPlant(v, ki.size), ctrl, traj, 8.0, q0, detector=EARLY, fused=fused))
    a, b = out
    assert a.decided_early.any() and not a.decided_early.all()
    for f in ("decided_early", "t_end", "growth_rate", "max_error", "final_error", "envelope", "clipped_ticks"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.verdict == b.verdict and a.status == b.status


@pytest.mark.parametrize(("plant", "duration", "n"), [("analytic", 20.0, 48),
                                                 pytest.param("mujoco", 8.0, 12, marks=pytest.mark.mujoco)])
def test_verdicts_with_early_stopping_equal_full_length_flights(paper_x, plant: str, duration: float, n: int) -> None:
    """The default K_i grid of ``fbl sweep`` (8e3 .. 20e3), both compensations, fewer points and (MuJoCo) a shorter
    horizon here; on MuJoCo the sweep's lumped-rotor model, as the sweeps fly it."""
    ki = np.linspace(8e3, 20e3, n)
    comps = ["el"] * n + ["cel"] * n
    setup = FlightSetup(paper_x, Helix(5.0, 1.0, 0.5), duration=duration,
                        plant_name="mujoco-lumped" if plant == "mujoco" else plant)
    full = fly_gains(setup, Gains(ki=np.tile(ki, 2)), comps)
    early = fly_gains(dataclasses.replace(setup, detector=EARLY), Gains(ki=np.tile(ki, 2)), comps)
    assert early.verdict == full.verdict
    assert not full.decided_early.any()
    assert early.decided_early[0] and early.t_end[0] < duration / 2  # K_i = 8e3: far inside, decided early
    flown = early.t_end.sum() / full.t_end.sum()
    assert flown < 0.9, flown
