"""E-L as its authors write it, for every Tait-Bryan sequence (issue 27).

fbl orders eta by rotation (``eta[0]`` the innermost), so W(0) is a permutation, not I, for five of the six
Tait-Bryan sequences.  The literature names the angles by body axis, which makes its eq. 12 a statement about the
body torque in body-axis order: in fbl's order the generalized force is W(0)^T M.  Facts checked here, for every
Tait-Bryan sequence:

* at hover E-L is N-E to first order: E-L and c-E-L have the same linearisation and the same K_i boundary
  (linearised, and by simulated flights either side of it);
* open loop, E-L's error against N-E is second order in the deviation from hover: scaling the bounded input's
  torque by 0.1 divides it by about 100 (asserted: at least 50);
* the modal structure of E-L's error on a banked attitude: a rotation by the tilt for ZYX, a real gain cos(tilt)
  for ZXY (the bank is then the middle angle), independent of the inertia.

With the old, cross-wired E-L (M taken component by component as eta's generalized force) the first two fail for
ZXY, YXZ, YZX, XYZ and XZY: no stable K_i at hover, and an open-loop error that falls only 10x per 10x.
"""

from __future__ import annotations

import numpy as np
import pytest

from fbl.analysis import theory
from fbl.analysis.linear_engine import Group, LoopSettings, ki_boundaries, linearize_groups
from fbl.control.controller import Gains
from fbl.dynamics import kinematics as kin
from fbl.dynamics.models import make_model
from fbl.errors import ParameterError
from fbl.sim.inputs import BOUNDED_ALPHA, bounded_input
from fbl.sim.openloop import integrate
from fbl.sim.setup import FlightSetup, fly_gains
from trajectories.shapes import Hover

TAIT_BRYAN = ("ZYX", "ZXY", "YXZ", "YZX", "XYZ", "XZY")
KP, KD = 1000.0, 60.0  # an attitude tuning well inside the sampled loop's range at 1 kHz (K_p K_d = 60 000)


def test_body_axis_map_is_the_permutation_to_body_axes() -> None:
    # W(0) e_k is the body axis eta[k] turns about at level attitude: e_{s2}, e_{s1}, e_{s0}
    for seq in TAIT_BRYAN:
        W0 = kin.body_axis_map(seq)
        axes = [{"X": 0, "Y": 1, "Z": 2}[c] for c in seq]
        np.testing.assert_array_equal(W0, np.eye(3)[:, [axes[2], axes[1], axes[0]]])
        np.testing.assert_array_equal(W0 @ W0.T, np.eye(3))
    np.testing.assert_array_equal(kin.body_axis_map("ZYX"), np.eye(3))
    assert sum(not np.array_equal(kin.body_axis_map(s), np.eye(3)) for s in TAIT_BRYAN) == 5
    for seq in kin.PROPER_EULER:
        with pytest.raises(ParameterError, match="Tait-Bryan"):
            kin.body_axis_map(seq)


def _hover_boundaries(vehicle, seq: str) -> np.ndarray:
    """Linearised K_i boundaries [E-L, c-E-L] at hover on the N-E plant (the batched engine)."""
    settings = LoopSettings.of(vehicle, sequence=seq)
    groups = [Group(Hover(), c, np.array([KP]), np.array([KD])) for c in ("el", "cel")]
    lin = linearize_groups(settings, groups)
    return ki_boundaries(lin, rtol=1e-6).ki


@pytest.mark.parametrize("seq", TAIT_BRYAN)
def test_at_hover_el_and_cel_have_the_same_linearisation_and_boundary(paper_x, seq: str) -> None:
    # the tick maps' Jacobians at the hover equilibrium: c-E-L's W^-T equals E-L's W(0)^-T there, and their
    # difference multiplies J_R v + C eta_dot, which vanishes at the equilibrium, so the two agree to first order:
    # the central differences (step eps ~ 1e-6 of each coordinate's scale) leave O(eps) of the entries' scale
    lins = [theory.closed_loop_linearization(paper_x, c, Gains(kp=KP, ki=0.5 * KP * KD, kd=KD), Hover(),
                                             sequence=seq) for c in ("el", "cel")]
    A_el, A_cel = (np.asarray(lin.sys.A) for lin in lins)
    scale = np.max(np.abs(A_cel))
    np.testing.assert_allclose(A_el, A_cel, rtol=0, atol=1e-5 * scale)
    assert lins[0].stable and lins[1].stable
    # the boundaries: the same search on the same map, so equal to its tolerance (rtol 1e-6)
    ki = _hover_boundaries(paper_x, seq)
    assert ki[1] > 0.5 * KP * KD
    assert ki[0] == pytest.approx(ki[1], rel=2e-6)


@pytest.mark.parametrize("seq", TAIT_BRYAN)
def test_at_hover_el_flies_like_cel_either_side_of_the_boundary(paper_x, seq: str) -> None:
    # one batch: E-L and c-E-L at K_i = 0.9 and 1.1 of the linearised hover boundary, a 2e-4 rad kick: both
    # compensations stable below, unstable above (the cross-wired E-L was unstable at every K_i)
    b = float(_hover_boundaries(paper_x, seq)[1])
    setup = FlightSetup(paper_x, Hover(), duration=6.0, sequence=seq, kick=(2e-4, 2e-4, 2e-4))
    ki = np.array([0.9 * b, 1.1 * b, 0.9 * b, 1.1 * b])
    res = fly_gains(setup, Gains(kp=KP, ki=ki, kd=KD), ["el", "el", "cel", "cel"])
    assert res.stable.tolist() == [True, False, True, False], (res.status, res.stable)


def _el_open_loop_error(vehicle, seq: str, scale: float, horizon: float = 8.0) -> float:
    u = bounded_input(vehicle, alpha=scale * BOUNDED_ALPHA)
    q = {m: integrate(make_model(m, vehicle, seq), u, horizon=horizon, step=1e-3, integrator="ode3").q
         for m in ("ne", "el")}
    return float(np.sqrt(np.mean((q["el"][..., 6:9] - q["ne"][..., 6:9]) ** 2)))


@pytest.mark.parametrize("seq", TAIT_BRYAN)
def test_open_loop_el_error_is_second_order_in_the_input_amplitude(paper_x, seq: str) -> None:
    # the bounded input's torque scaled by 0.1, 0.01, 0.001: the attitude scales with it, and E-L's error,
    # (W(0)^T - W^T) M, is a product of two first-order terms, so it falls ~100x per step (at least 50x asserted;
    # a first-order error, the cross-wired E-L's, falls 10x)
    err = [_el_open_loop_error(paper_x, seq, s) for s in (0.1, 0.01, 0.001)]
    assert err[0] > 1e-6  # rad: there is an error to scale
    assert err[0] / err[1] > 50.0 and err[1] / err[2] > 50.0, err


def test_el_is_refused_for_proper_euler_sequences(paper_x) -> None:
    with pytest.raises(ParameterError, match="Tait-Bryan"):
        make_model("el", paper_x, "ZXZ")
    with pytest.raises(ParameterError, match="Tait-Bryan"):
        FlightSetup(paper_x, Hover(), sequence="ZYZ").build(Gains(), "el")


@pytest.mark.parametrize("tilt_deg", [10.0, 27.0, 45.0])
def test_modal_gains_of_el_by_sequence(tilt_deg: float) -> None:
    # the eigenvalues of G = W^-1 J^-1 W(0) W^T J W at a bank by the tilt: those of W(0) W^T, whatever J
    tilt = np.radians(tilt_deg)
    zyx = theory.el_modal_gains(tilt, "ZYX")
    np.testing.assert_allclose(np.abs(zyx), 1.0, atol=1e-12)  # a rotation ...
    np.testing.assert_allclose(np.sort(np.angle(zyx)), [-tilt, 0.0, tilt], atol=1e-12)  # ... by the tilt
    zxy = theory.el_modal_gains(tilt, "ZXY")
    np.testing.assert_allclose(np.angle(zxy), 0.0, atol=1e-12)  # real: a gain reduction ...
    np.testing.assert_allclose(np.sort(zxy.real), [np.cos(tilt), 1.0, 1.0], atol=1e-12)  # ... by cos(tilt)
    J = np.array([[0.0131, 0.0012, -0.0008], [0.0012, 0.0152, 0.0005], [-0.0008, 0.0005, 0.0234]])
    for seq in TAIT_BRYAN:
        eta = kin.euler_from_rotation(kin.elementary(0, tilt), seq)
        ev = np.linalg.eigvals(theory.el_gain_matrix(eta, J, seq))
        ref = theory.el_modal_gains(tilt, seq)
        np.testing.assert_allclose(ev[np.lexsort((np.abs(ev), np.angle(ev)))], ref, atol=1e-12)


@pytest.mark.parametrize(("kp", "kd"), [(400.0, 40.0), (1000.0, 60.0)])
def test_a_real_modal_gain_scales_the_continuous_boundary(kp: float, kd: float) -> None:
    # the modal loop lam L with real lam: s^3 + lam (K_d s^2 + K_p s + K_i) is Hurwitz iff K_i < lam K_p K_d
    # (Routh-Hurwitz); the sampled loop approaches it as the rate grows (the hold's effect is O(h))
    for tilt in np.radians([20.0, 45.0]):
        lam = float(np.cos(tilt))
        cont = lam * kp * kd
        gaps = [abs(theory.modal_axis_boundary(kp, kd, rate, lam) / cont - 1.0) for rate in (1e4, 1e5)]
        assert gaps[1] < 5e-3 and gaps[1] < gaps[0] / 5, gaps


def _body_axis_el(ctx, v):
    """The literature E-L written here from its definition: the angles named by body axis, so the body torque in
    body-axis order is J_R v + C eta_dot in that order; in fbl's eta order M = W(0)^-T (J_R v + C eta_dot) - tau_g,
    with W(0) = W at eta = 0 (a permutation)."""
    W0 = kin.W(np.zeros(3), ctx.sequence)
    rhs = np.einsum("bij,bj->bi", ctx.J_R, v) + ctx.C_eta_dot
    return np.linalg.solve(W0.T, rhs.T).T - ctx.tau_g


@pytest.mark.parametrize("seq", ["ZYX", "ZXY"])
def test_helix_el_boundary_equals_the_body_axis_el_written_here(paper_x, seq: str) -> None:
    # the built-in E-L (the kernels' gather) and the user callable above (numpy's solve with W(0)^T), through the
    # same batched linearisation on a 20 deg helix at 1000/60: the same loop, so the same boundary to the search
    # tolerance (1e-6), and below c-E-L's
    from trajectories.shapes import Helix, helix_rate_for_tilt

    helix = Helix(5.0, float(helix_rate_for_tilt(np.radians(20.0), 5.0, paper_x.gravity)), 0.5)
    groups = [Group(helix, c, np.array([KP]), np.array([KD])) for c in ("el", _body_axis_el, "cel")]
    ki = ki_boundaries(linearize_groups(LoopSettings.of(paper_x, sequence=seq), groups), rtol=1e-6).ki
    assert ki[0] == pytest.approx(ki[1], rel=3e-6)
    assert ki[0] < 0.97 * ki[2]


def test_zxy_penalty_is_the_modal_gain_rule(paper_x) -> None:
    # ZXY banks in its middle angle: E-L's error scales one mode by cos(tilt) (no rotation), so its helix penalty is
    # that of the sampled axis loop with that modal gain, 1 - K_i(cos tilt) / K_i(1), to within what the rest of the
    # loop adds (the outer position loop and the Coriolis terms: measured below 1 point of penalty here)
    from fbl.analysis.penalty import el_penalty

    tilts = np.array([20.0, 45.0])
    pen = el_penalty(paper_x, np.array([KP]), np.array([KD]), tilts, "analytic", sequence="ZXY").penalty.ravel()
    b1 = theory.modal_axis_boundary(KP, KD, 1000.0, 1.0)
    rule = np.array([1.0 - theory.modal_axis_boundary(KP, KD, 1000.0, np.cos(np.radians(t))) / b1 for t in tilts])
    np.testing.assert_allclose(pen, rule, rtol=0, atol=0.01)
    assert np.all(pen > 0.5 * (1.0 - np.cos(np.radians(tilts))))
