"""Where E-L's lost margin comes from: the rotation of the commanded eta_ddot, not the Coriolis term.

* On a yaw-tangent helix the E-L inertia map G = W^-1 J^-1 W^T J W has eigenvalues {1, e^{+-i tilt}} (a
  rotation in the pitch-yaw plane), checked here as a property, not by retyping G.
* The modal axis loop under that rotation (:func:`fbl.analysis.theory.rotated_axis_boundary`) reduces to the sampled
  axis loop at zero angle and, at a high controller rate, to the continuous modal cubic
  ``s^3 + e^{i a} (K_d s^2 + K_p s + K_i)`` solved here independently with numpy's roots.
* In the whole linearised loop at 27 deg, E-L's inertia error alone costs what E-L costs (to 0.1 %), its Coriolis
  error alone less than 1 %: the split `fbl tilt --decompose` charts.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from fbl.analysis import theory
from fbl.control.compensation import el_coriolis_error, el_inertia_error
from fbl.control.flatness import desired_attitude
from trajectories.shapes import Helix, helix_tilt


def _continuous_rotated_boundary(kp: float, kd: float, angle: float) -> float:
    lam = np.exp(1j * angle)
    return brentq(lambda ki: np.max(np.roots([1.0, lam * kd, lam * kp, lam * ki]).real), 1.0, kp * kd)


@pytest.mark.parametrize("tilt_deg", [10.0, 27.0, 40.0])
def test_el_inertia_map_is_a_rotation_by_the_tilt(paper_x, tilt_deg: float) -> None:
    v = paper_x
    w = np.sqrt(v.gravity * np.tan(np.radians(tilt_deg)) / 5.0)
    r = Helix(5.0, w, 0.5)(0.0)
    d = desired_attitude(r.a, r.j, r.s, r.psi, r.psi_dot, r.psi_ddot, v.mass, v.gravity)
    tilt = helix_tilt(5.0, w, v.gravity)
    ev = np.linalg.eigvals(theory.el_gain_matrix(d.eta[0], v.inertia))
    np.testing.assert_allclose(np.abs(ev), 1.0, atol=1e-12)  # unit modulus: no gain change
    np.testing.assert_allclose(np.sort(np.angle(ev)), [-tilt, 0.0, tilt], atol=1e-12)


@pytest.mark.parametrize(("kp", "kd"), [(400.0, 40.0), (1200.0, 20.0), (800.0, 30.0)])
def test_rotated_axis_boundary_limits(kp: float, kd: float) -> None:
    """Angle 0: the sampled axis loop (bisection rtol 1e-6 on both).  Rate -> infinity: the continuous cubic;
    the zero-order hold's effect is first order in h = 1 / rate, so the gap must shrink ~10x per decade of
    rate (asserted: at least 5x from 1e4 to 1e5 Hz, and below 0.5 % at 1e5 Hz)."""
    # both bisect from the same bracket [1e-3, 1.5] K_p K_d to rtol 1e-6 on the spectral radius of the same loop
    # matrix (numpy's eigvals here, python-control's poles there), so each midpoint is within rtol / 2 = 5e-7 of the
    # same crossing and the two within 1e-6 of each other; 3e-6 is that bound with room for the two eigenvalue
    # routines rounding differently at the crossing (measured: identical at all three gain pairs)
    assert theory.rotated_axis_boundary(kp, kd, 1000.0, 0.0) == pytest.approx(theory.sampled_boundary(kp, kd, 1000.0),
                                                                             rel=3e-6)
    for angle in (np.radians(10.0), np.radians(27.0)):
        cont = _continuous_rotated_boundary(kp, kd, angle)
        assert cont < kp * kd
        gap = [abs(theory.rotated_axis_boundary(kp, kd, rate, angle) / cont - 1.0) for rate in (1e4, 1e5)]
        assert gap[1] < 5e-3 and gap[1] < gap[0] / 5, gap


def test_the_loss_is_the_inertia_error_not_the_coriolis_error(paper_x) -> None:
    v = paper_x
    w = np.sqrt(v.gravity * np.tan(np.radians(27.0)) / 5.0)
    traj = Helix(5.0, w, 0.5)
    b = {name: theory.linear_boundary(v, comp, traj, rtol=1e-4)
         for name, comp in (("el", "el"), ("cel", "cel"), ("inertia", el_inertia_error),
                            ("coriolis", el_coriolis_error))}
    assert b["el"] < 0.95 * b["cel"]  # E-L loses > 5 % at 27 deg
    assert b["inertia"] == pytest.approx(b["el"], rel=1e-3)
    assert b["coriolis"] > 0.99 * b["cel"]
