"""``fbl boundary`` on a periodic reference: ``--peak-tilt`` sets the rate, the simulated bisection runs as on the
helix, and the linearised theory it reports is Floquet's (the loop linearised along its periodic orbit), which the
simulation agrees with; on the yaw-tangent helix the theory stays the relative equilibrium's."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fbl.cli.app import main
from trajectories.periodic import peak_tilt
from trajectories.registry import TrajectorySpec


@pytest.mark.parametrize(("trajectory", "comp", "radius", "rate"),
                         [("lissajous", "el", 0.2, 1000.0), ("lemniscate", "cel", 2.0, 250.0)])
def test_the_floquet_theory_of_a_figure_eight_is_what_the_flights_find(capsys, trajectory, comp, radius, rate):
    """The lemniscate turns its heading with the path: its yaw acceleration grows as the figure shrinks at a given
    peak tilt (0.4 m at 10 deg: 14 rad/s^2, which clips paper-x's rotors in flight), so it is flown larger, at
    250 Hz to keep the period's ticks few."""
    argv = ["boundary", "--trajectory", trajectory, "--peak-tilt", "10", "--radius", str(radius), "--comp", comp,
            "--rate", str(rate), "--kick", "2e-4", "2e-4", "2e-4", "--json", "--no-files", "--quiet"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    th = out["theories"]
    assert th["linearized_method"] == "floquet" and out["theory_name"] == "linearized"
    assert th["floquet"]["status"] == "ok" and th["floquet"]["orbit_residual"] < 1e-10
    spec = TrajectorySpec(name=trajectory, radius=radius, peak_tilt=10.0)
    assert th["floquet"]["period_ticks"] == round(spec.period * rate)
    assert np.degrees(peak_tilt(spec.build(), spec.period)[0]) == pytest.approx(10.0, abs=0.2)
    assert out["status"] == "ok"
    assert abs(out["relative_gap_to_theory"]) < 2e-3  # the bisection's 1e-3 and Floquet's 1e-4


def test_on_the_tangent_helix_the_theory_is_the_relative_equilibrium(capsys):
    argv = ["boundary", "--trajectory", "helix", "--peak-tilt", "20", "--comp", "cel", "--json", "--no-files",
            "--quiet", "--no-horizon-check"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["theories"]["linearized_method"] == "relative equilibrium"


def test_a_period_that_is_not_whole_ticks_is_named_not_hidden(capsys):
    # the default lissajous (helix rate 1 rad/s, period 4 pi s) is not a whole number of 1 ms ticks
    argv = ["boundary", "--trajectory", "lissajous", "--radius", "0.2", "--comp", "cel", "--json", "--no-files",
            "--quiet", "--no-horizon-check"]
    assert main(argv) == 0
    th = json.loads(capsys.readouterr().out)["theories"]
    assert th["linearized"] is None and "whole number of control ticks" in th["linearized_error"]


def test_a_lemniscate_the_rotors_cannot_fly_gets_no_floquet_number_and_its_flight_a_warning(capsys):
    """X500, 1 m at 20 deg peak tilt: the nose-first heading's yaw asks for drag torques the rotors cannot make
    (fbl.control.feasibility).  ``fbl boundary``'s Floquet theory is refused naming the trajectory (it returned "no
    stable K_i" before: the reference is no orbit of the clipped loop); ``fbl fly`` flies it and warns that the
    clipping is the reference's.  At 5 m it fits: no warning."""
    from fbl.cli.boundary import linearized_theory
    from fbl.dynamics.presets import preset
    from fbl.sim.setup import FlightSetup

    v = preset("x500")
    ref = TrajectorySpec(name="lemniscate", radius=1.0, peak_tilt=20.0).build()
    th = linearized_theory(FlightSetup(v, ref, plant_name="analytic", rate=500.0), "cel", 285.6, 34.5, 4.0, 4.0,
                           "analytic", 1.0, 0.0)
    assert th["linearized_method"] == "floquet" and th["linearized"] is None
    assert th["linearized_error"].startswith("trajectory = 'lemniscate' is invalid")
    base = ["fly", "--vehicle", "x500", "--trajectory", "lemniscate", "--peak-tilt", "20", "--plant", "analytic",
            "--rate", "500", "--duration", "0.2", "--kick", "0", "0", "0", "--no-files", "--json", "--quiet"]
    assert main(base + ["--radius", "1"]) == 0
    warned = json.loads(capsys.readouterr().out)["warnings"]
    assert any("the rotors cannot fly" in w and "max_rotor_speed 1000" in w for w in warned)
    assert main(base + ["--radius", "5"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == []
