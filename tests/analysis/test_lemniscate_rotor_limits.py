"""The nose-first lemniscate against the rotors' limits (fbl.control.feasibility, the Floquet engine's check).

Facts checked: on a lemniscate the X500 can fly (5 m at 20 deg peak tilt; the flatness rotor speeds within
[0, max_rotor_speed]), c-E-L's periodic orbit on the N-E plant is the reference up to the sampling and the loop has a
K_i boundary; a lemniscate it cannot fly (1 m at 20 deg: the yaw's drag torque asks for w^2 < 0 on one rotor pair
and beyond the maximum on the other) is refused by the penalty naming the peak tilt, with the smallest radius and
the largest peak tilt that fit, both checked on either side, and by the engine naming the trajectory; the demand's
verdict is the controller's: a c-E-L flight from the reference clips on no tick where the demand fits and on most
where it does not.  Before the check the engine returned "no stable K_i" for the 1 m lemniscate (no orbit found).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from fbl.analysis.floquet import _flat, floquet_boundaries, period_ticks, periodic_orbit
from fbl.analysis.linear_engine import STATUS_OK, Group, LoopSettings
from fbl.analysis.penalty import periodic_el_penalty
from fbl.control.feasibility import check_flyable, reference_rows, rotor_demand
from fbl.dynamics.presets import preset
from fbl.errors import ParameterError
from trajectories.registry import TrajectorySpec

KP, KD = 285.6, 34.5  # a cell of the X500's default 4 x 4 grid
RATE = 500.0


def test_on_a_lemniscate_the_x500_can_fly_the_cel_orbit_is_the_reference_and_a_boundary_exists():
    v = preset("x500")
    spec = TrajectorySpec(name="lemniscate", radius=5.0, peak_tilt=20.0)
    demand = check_flyable(v, spec, RATE)
    assert demand is not None and demand.flyable and demand.torque_scale() > 1.0
    s = LoopSettings.of(v, rate=RATE, plant_name="analytic")
    ref = spec.build()
    P = period_ticks(ref, RATE)
    g = Group(ref, "cel", np.array([KP]), np.array([KD]), 4.0, 4.0)
    flat = _flat(s, [g], P)
    loop = flat.loop(np.arange(1), np.array([0.5 * KP * KD]))
    orb = periodic_orbit(loop, flat.guess, P, restrict=loop.restrict)
    assert orb.residual[0] < 1e-10
    # position, velocity, attitude and rates: the flatness solution at t = 0 (the reference) up to the sampling
    assert np.max(np.abs(orb.y0[0, :12] - flat.guess[0, :12])) < 1e-3
    fb = floquet_boundaries(s, [g], P, rtol=1e-2)
    assert fb.status[0] == STATUS_OK and fb.ki[0] > 0 and fb.orbits_not_found[0] == 0


def test_a_lemniscate_the_rotors_cannot_fly_is_refused_naming_the_peak_tilt_and_the_range_that_fits():
    v = preset("x500")
    with pytest.raises(ParameterError) as err:
        periodic_el_penalty(v, KP, KD, "lemniscate", 20.0, "analytic", radius=1.0, rate=RATE)
    e = err.value
    assert e.name == "peak_tilt_deg" and e.value == 20.0
    assert "max_rotor_speed 1000" in e.detail and "below 0" in e.detail
    top = float(re.search(r"below about ([0-9.]+) deg", e.valid).group(1))
    size = float(re.search(r"radius >= about ([0-9.]+) m", e.valid).group(1))
    assert 1.0 < size < 10.0 and 0.0 < top < 20.0
    for radius, tilt in ((1.02 * size, 20.0), (1.0, 0.97 * top)):  # just inside: flown
        check_flyable(v, TrajectorySpec(name="lemniscate", radius=radius, peak_tilt=tilt), RATE)
    for radius, tilt in ((0.98 * size, 20.0), (1.0, 1.03 * top)):  # just outside: refused
        with pytest.raises(ParameterError):
            check_flyable(v, TrajectorySpec(name="lemniscate", radius=radius, peak_tilt=tilt), RATE)


def test_the_floquet_engine_refuses_a_reference_whose_rotor_speeds_clip_naming_the_trajectory():
    s = LoopSettings.of(preset("iris"), rate=RATE, plant_name="analytic")
    ref = TrajectorySpec(name="lemniscate", radius=4.0, peak_tilt=20.0).build()
    g = Group(ref, "cel", np.array([KP]), np.array([KD]), 4.0, 4.0)
    with pytest.raises(ParameterError, match="lemniscate") as err:
        floquet_boundaries(s, [g], period_ticks(ref, RATE))
    assert err.value.name == "trajectory" and "clips" in err.value.detail


@pytest.mark.parametrize(("radius", "clips"), [(5.0, False), (1.0, True)])
def test_the_demand_verdict_is_the_controllers_a_cel_flight_from_the_reference_clips_where_it_does_not_fit(radius,
                                                                                                           clips):
    from fbl.sim.setup import FlightSetup, fly_gains

    v = preset("x500")
    ref = TrajectorySpec(name="lemniscate", radius=radius, peak_tilt=20.0).build()
    demand = rotor_demand(v, reference_rows(ref, RATE))
    assert demand.flyable is not clips
    setup = FlightSetup(v, ref, duration=1.0, plant_name="analytic", rate=RATE, kick=(0.0, 0.0, 0.0))
    res = fly_gains(setup, {"kp": KP, "kd": KD, "ki": 0.3 * KP * KD}, "cel")
    assert bool(res.clipped_ticks[0] > 0) is clips
    if clips:  # on most ticks flown (the flight may stop early, diverged)
        assert res.clipped_ticks[0] > 0.5 * res.t_end[0] * RATE
