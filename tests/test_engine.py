"""The fused closed loop (fbl.engine) against the step-by-step loop of fbl.simulation.fly: bit-identical.

Both paths run the same per-vehicle numba kernels in the same order, so every
field of the FlightResult must agree exactly (NaN where NaN), for a batch that
mixes compensations and contains members that diverge and are dropped.
"""

from __future__ import annotations

import numpy as np
import pytest

from fbl import engine
from fbl.controller import Controller, Gains
from fbl.simulation import _can_fuse, fly, initial_state
from fbl.stability import DetectorSettings
from fbl.vehicle import preset
from plants.analytic import AnalyticPlant
from trajectories.shapes import Helix

FIELDS = ("stable", "growth_rate", "t_end", "max_error", "final_error", "envelope", "clipped_ticks")


def _fly_both(ki, comps, duration=1.2, speed_limits=None, integrator="rk4", plant_step=1e-3, sequence="ZYX",
              kick=(0.02, 0.02, 0.02)):
    veh = preset("paper-x")
    traj = Helix()
    q0 = initial_state(traj, veh.mass, veh.gravity, sequence, kick=kick)
    det = DetectorSettings(window=0.2)
    out = []
    for fused in (False, True):
        ctrl = Controller(veh, Gains(ki=np.asarray(ki, dtype=float)), comps, sequence=sequence,
                          speed_limits=speed_limits)
        plant = AnalyticPlant(veh, ctrl.batch_size, "ne", sequence, step=plant_step, integrator=integrator)
        if fused:
            assert _can_fuse(plant, ctrl, record=False)
        out.append(fly(plant, ctrl, traj, duration, q0, detector=det, fused=fused))
    return out


def _assert_identical(a, b):
    for f in FIELDS:
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        assert x.shape == y.shape, f
        assert np.array_equal(x, y, equal_nan=True), f"{f}: {x} != {y}"
    assert a.status == b.status
    assert a.reason == b.reason
    assert a.window == b.window


def test_fused_loop_is_bit_identical_with_el_cel_mix_and_a_diverging_member():
    # K_i = 3e5 is far beyond K_p K_d = 16 000: those members blow through the 1 rad bound within the run
    ki = [8e3, 15.5e3, 3e5, 8e3, 16e3, 3e5]
    comps = ["el", "el", "el", "cel", "cel", "none"]
    slow, fast = _fly_both(ki, comps)
    _assert_identical(slow, fast)
    assert "diverged" in fast.status and "completed" in fast.status
    assert not fast.stable[2] and np.isfinite(fast.t_end[2]) and fast.t_end[2] < 1.2


def test_fused_loop_is_bit_identical_with_clipping_substeps_and_another_sequence():
    veh = preset("paper-x")
    w_h = float(veh.hover_speeds()[0])
    slow, fast = _fly_both([8e3, 3e5, 12e3], ["cel", "el", "el"], duration=0.6, speed_limits=(0.9 * w_h, 1.03 * w_h),
                           integrator="ode3", plant_step=5e-4, sequence="XYZ")
    _assert_identical(slow, fast)
    assert fast.clipped_ticks.sum() > 0


@pytest.mark.parametrize("block", [7, 1000])
def test_block_size_does_not_change_the_result(block, monkeypatch):
    """The reference is tabulated block by block; the block length is invisible in the result."""
    real = engine.run_fused

    def run(*args, **kw):
        kw["block"] = block
        return real(*args, **kw)

    monkeypatch.setattr(engine, "run_fused", run)
    slow, fast = _fly_both([8e3, 3e5], ["el", "cel"], duration=0.3)
    _assert_identical(slow, fast)
