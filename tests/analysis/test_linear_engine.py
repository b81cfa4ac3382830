"""The batched linear-theory engine (fbl.analysis.linear_engine) against the per-K_i linearisation it replaces.

The engine rests on two facts of the loop (its module docstring): the relative equilibrium does not depend on the
attitude gains (so one Newton solve serves a group), and the tick's Jacobian is affine in K_i (so two Jacobians
serve every K_i).  Each is checked here against the independent path of fbl.analysis.theory, which finds the
equilibrium by Newton's method and differentiates the tick again at every K_i, over a spread of vehicles,
sequences, compensations, tilts and gains that the engine was not developed on.
"""

from __future__ import annotations

import numpy as np
import pytest

from fbl.analysis import theory
from fbl.analysis.linear_engine import (
    STATUS_NO_STABLE,
    STATUS_OK,
    BatchTick,
    Group,
    LoopSettings,
    ki_boundaries,
    linearize_groups,
)
from fbl.control.controller import Gains
from fbl.dynamics.presets import preset
from fbl.errors import ParameterError
from trajectories.shapes import Helix, Hover

RTOL = 1e-4  # the bisection tolerance of both searches


def _helix(tilt_deg: float, radius: float = 5.0) -> Helix:
    return Helix(radius, float(np.sqrt(9.81 * np.tan(np.radians(tilt_deg)) / radius)), 0.5)


def _per_ki_boundary(vehicle, comp, traj, kp, kd, sequence="ZYX") -> float:
    """The search of linear_boundary with a fresh Newton solve and Jacobian at every K_i (theory's own path)."""
    def stable(ki: float) -> bool:
        g = Gains(kp=kp, ki=ki, kd=kd)
        return theory.closed_loop_linearization(vehicle, comp, g, traj, sequence=sequence).stable

    lo, hi = 0.05 * kp * kd, 1.2 * kp * kd
    while not stable(lo):
        lo, hi = lo / 4, lo
    return theory.bisect_boundary(stable, lo, hi, RTOL)


CASES = [  # vehicle, compensation, tilt [deg], K_p, K_d, sequence
    ("paper-x", "el", 27.0, 400.0, 40.0, "ZYX"),
    ("paper-x", "el", 25.0, 1600.0, 25.0, "ZYX"),
    ("paper-x", "cel", 20.0, 900.0, 30.0, "ZYX"),
    ("hexa", "el", 15.0, 300.0, 20.0, "ZYX"),
    ("paper", "cel", 40.0, 600.0, 60.0, "ZXY"),
    ("paper-x", "cel", 10.0, 150.0, 60.0, "ZYZ"),
]


@pytest.mark.parametrize("name, comp, tilt, kp, kd, seq", CASES)
def test_boundary_equals_per_ki_linearisation(name, comp, tilt, kp, kd, seq):
    """Both searches bracket the same crossing to a relative width <= RTOL, so their midpoints differ by <= RTOL."""
    veh = preset(name)
    traj = _helix(tilt)
    lin = linearize_groups(LoopSettings.of(veh, sequence=seq), [Group(traj, comp, [kp], [kd])])
    b = ki_boundaries(lin, RTOL)
    assert b.status[0] == STATUS_OK
    ref = _per_ki_boundary(veh, comp, traj, kp, kd, seq)
    assert b.ki[0] == pytest.approx(ref, rel=RTOL)
    assert b.ki[0] == pytest.approx(theory.linear_boundary(veh, comp, traj, kp, kd, sequence=seq), rel=RTOL)


@pytest.mark.parametrize("plant", ["analytic", "analytic-rotors"])
def test_equilibrium_independent_of_attitude_gains(plant):
    """One Newton solve per group: every other cell's transferred fixed point is one to rounding (1e-10 relative;
    a tick's rounding is ~1e-13), over K_p, K_d spanning two decades, both compensations, a lagged motor."""
    veh = preset("paper-x").replace(motor_time_constant=0.01)
    kp = np.geomspace(30.0, 3000.0, 7)
    kd = np.geomspace(3.0, 150.0, 7)[::-1]
    groups = [Group(_helix(t), c, kp, kd) for t in (0.0, 30.0) for c in ("el", "cel")]
    lin = linearize_groups(LoopSettings.of(veh, plant_name=plant), groups)
    assert np.all(lin.residual < 1e-10), lin.residual


def test_jacobian_affine_in_ki():
    """A0 + K_i S at a third K_i equals theory's Jacobian there, Newton and differences taken afresh.

    Tolerance: central differences of step 1e-6 max(|y|, 1) with rounding ~1e-16 |F| (|F| <= ~500 rad/s for the
    speed rows) err by <= ~5e-8 absolute; 1e-6 leaves a factor 20."""
    veh = preset("paper-x")
    traj = _helix(27.0)
    kp, kd, ki = 400.0, 40.0, 0.3 * 16000.0
    lin = linearize_groups(LoopSettings.of(veh), [Group(traj, "el", [kp], [kd])])
    ref = theory.closed_loop_linearization(veh, "el", Gains(kp=kp, ki=ki, kd=kd), traj).sys.A
    np.testing.assert_allclose(lin.jacobian(ki)[0], ref, rtol=1e-6, atol=1e-6)


def test_chunking_is_bit_identical_and_cells_alone_agree():
    """Each member's tick is its own, so how the cells are cut into batched ticks changes nothing, bit for bit;
    a cell linearised alone (its own Newton solve instead of its group's) agrees to the search tolerance."""
    veh = preset("paper-x")
    groups = [Group(_helix(30.0), c, [200.0, 900.0, 400.0], [50.0, 30.0, 40.0]) for c in ("el", "cel")]
    whole = ki_boundaries(linearize_groups(LoopSettings.of(veh), groups)).ki
    pieces = ki_boundaries(linearize_groups(LoopSettings.of(veh), groups, chunk=1)).ki
    assert whole.tolist() == pieces.tolist()
    settings = LoopSettings.of(veh)
    alone = [ki_boundaries(linearize_groups(settings, [Group(g.trajectory, g.compensation, [p], [d])])).ki[0]
             for g in groups for p, d in zip(g.kp, g.kd, strict=True)]
    np.testing.assert_allclose(whole, alone, rtol=RTOL)


def test_hover_is_the_sampled_axis_boundary_for_both_compensations():
    """At hover W = I: E-L and c-E-L coincide to first order, and on the N-E plant the yaw channel, a pure sampled
    axis loop, limits (the roll/pitch channels carry the outer loop and sit higher): theory.sampled_boundary,
    within the two bisections' tolerances."""
    veh = preset("paper-x")
    for kp, kd in ((400.0, 40.0), (900.0, 20.0), (100.0, 80.0)):
        groups = [Group(Hover(), c, [kp], [kd]) for c in ("el", "cel")]
        b = ki_boundaries(linearize_groups(LoopSettings.of(veh), groups))
        assert b.ki[0] == b.ki[1]
        assert b.ki[0] == pytest.approx(theory.sampled_boundary(kp, kd, 1000.0), rel=RTOL + 1e-6)


def test_helix_at_zero_tilt_is_hover():
    """A helix of rate 0 is a vertical climb at constant speed: the same loop as hover, the same boundary."""
    veh = preset("hexa")
    b = ki_boundaries(linearize_groups(LoopSettings.of(veh), [Group(Hover(), "el", [500.0], [30.0]),
                                                          Group(_helix(0.0), "el", [500.0], [30.0])]))
    assert b.ki[0] == pytest.approx(b.ki[1], rel=RTOL)


def test_no_stable_ki_is_a_named_result_and_true():
    """E-L at high K_p, low K_d on a 27 deg helix: no stable K_i down to 1e-4 K_p K_d; the per-K_i path agrees
    that the bottom of the search is unstable."""
    veh = preset("paper-x")
    traj = _helix(27.0)
    b = ki_boundaries(linearize_groups(LoopSettings.of(veh), [Group(traj, "el", [2500.0], [8.0])]))
    assert b.status[0] == STATUS_NO_STABLE and b.ki[0] == 0.0
    g = Gains(kp=2500.0, ki=1e-4 * 2500.0 * 8.0, kd=8.0)
    assert not theory.closed_loop_linearization(veh, "el", g, traj).stable


def test_lagged_motor_lowers_the_boundary_below_the_continuous_limit():
    """A first-order motor lag tau lowers the single-axis continuous limit to K_p K_d - tau K_p^2; the rotor plant's
    hover boundary with the lag must lie below the ideal motor's and fall as tau grows."""
    veh = preset("paper-x")
    taus = (0.0, 0.01, 0.02, 0.04)
    ki = [ki_boundaries(linearize_groups(LoopSettings.of(veh.replace(motor_time_constant=t),
                                                         plant_name="analytic-rotors"),
                                         [Group(Hover(), "cel", [400.0], [40.0])])).ki[0] for t in taus]
    assert all(a > b for a, b in zip(ki, ki[1:], strict=False)), ki


def test_loop_settings_are_a_flight_setup_and_repeat_none_of_its_fields():
    """The engine reads the setup a flight flies: no field of LoopSettings repeats one of FlightSetup's, the setup's
    allocation ("auto") resolves as in the flight, and LoopSettings.of gives the same linearisation bit for bit."""
    from dataclasses import fields

    from fbl.sim.setup import FlightSetup
    from trajectories.shapes import Helix

    assert not {f.name for f in fields(LoopSettings)} & {f.name for f in fields(FlightSetup)}
    veh = preset("crazyflie")
    traj = Helix(1.0, 1.5, 0.0)
    setup = FlightSetup(veh, traj, plant_name="analytic-rotors", rate=500.0)
    groups = [Group(traj, "el", [81.0], [14.6])]
    a = linearize_groups(LoopSettings(setup), groups)
    b = linearize_groups(LoopSettings.of(veh, plant_name="analytic-rotors", rate=500.0), groups)
    assert np.array_equal(a.jacobian(100.0), b.jacobian(100.0))
    tick = BatchTick(LoopSettings(setup), traj.tabulate(np.array([0.0]))[0], traj.tabulate(np.array([2e-3]))[0],
                     ["el"], np.array([81.0]), np.array([0.0]), np.array([14.6]), np.array([1.0]), np.array([2.0]))
    flown = setup.make_controller(Gains(kp=81.0, kd=14.6), "el")
    flown.match_plant(setup.make_plant(1))
    assert tick.controller.allocation_mode == flown.allocation_mode == setup.allocation_mode == "reaction"
    with pytest.raises(ParameterError, match="plant"):
        LoopSettings(FlightSetup(veh, traj, plant_name="mujoco"))
    with pytest.raises(ParameterError, match="rate"):
        LoopSettings.of(veh, rate=-1.0)
