"""Why a simulated check misses the atlas (sweeps.atlas_verify.miss_reason, fbl.analysis.floquet.floquet_multipliers).

Facts checked: paper-x's E-L figure-eight at 30 deg, K_p 933, K_d 9.28 loses stability through a complex pair of
Floquet multipliers (a Neimark-Sacker bifurcation: the flights past it stay bounded on a torus, the miss of the
checks); each branch of the miss's reason follows from the row's own numbers.
"""

from __future__ import annotations

import numpy as np

from fbl.analysis.floquet import floquet_multipliers, growth_rates
from fbl.analysis.linear_engine import LoopSettings
from fbl.control.controller import Gains
from fbl.dynamics.presets import preset
from sweeps.atlas_verify import BOUNDED_EFOLDS, miss_reason
from trajectories.registry import TrajectorySpec


def test_the_lightly_damped_figure_eight_loses_stability_through_a_complex_pair_of_multipliers():
    """Either side of its Floquet boundary (about 2 256) the dominant multiplier is one of a complex pair, inside
    the unit circle at 2 200 and outside at 2 300, its modulus that of exp(sigma T) from growth_rates."""
    s = LoopSettings.of(preset("paper-x"), plant_name="analytic-rotors")
    ref = TrajectorySpec(name="lissajous", radius=1.0, peak_tilt=30.0).build()
    args = (s, ref, "el", 933.2622966281409, 9.283177667225555, float(Gains.kp_pos), float(Gains.kd_pos))
    ki = np.array([2200.0, 2300.0])
    lam = floquet_multipliers(*args, ki)
    assert abs(lam[0]) < 1 < abs(lam[1])
    assert np.all(np.abs(lam.imag) > 0.1 * np.abs(lam))  # a complex pair, about 11-13 deg per period
    np.testing.assert_allclose(np.log(np.abs(lam)) / float(ref.period), growth_rates(*args, ki), rtol=1e-9)


def _row(**kw):
    base = {"status": "ok", "difference": 0.0, "efolds_at_simulated": 0.0, "multiplier_at_simulated": None}
    return base | kw


def test_a_miss_is_explained_from_its_own_row():
    tol = 0.01
    assert miss_reason(_row(difference=0.004), tol) is None
    assert miss_reason(_row(status="saturated", difference=2.5), tol).startswith("saturated")
    ns = miss_reason(_row(difference=0.41, efolds_at_simulated=15.3, multiplier_at_simulated=[1.06, 0.23]), tol)
    assert "torus" in ns and "Neimark-Sacker" in ns
    real = miss_reason(_row(difference=0.2, efolds_at_simulated=BOUNDED_EFOLDS, multiplier_at_simulated=[1.4, 0.0]),
                       tol)
    assert "another bounded response" in real
    assert "below what it resolves" in miss_reason(_row(difference=-0.02, efolds_at_simulated=0.3), tol)
    assert miss_reason(_row(difference=0.05, efolds_at_simulated=2.0), tol) == "not explained"
    assert miss_reason(_row(difference=-0.05, efolds_at_simulated=-5.0), tol) == "not explained"
