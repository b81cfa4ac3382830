"""Floquet theory of the sampled loop on periodic references (fbl.analysis.floquet).

Facts checked: on a linear periodic system whose monodromy is known in closed form (a constant system seen from
a rotating frame) the engine's monodromy and periodic orbit are the closed form's; a relative equilibrium is a
periodic orbit whose monodromy over P ticks is A^P, so the helix's Floquet boundary is the relative-equilibrium
engine's; on a figure-eight the Floquet boundary is the simulated one; as the figure-eight shrinks to a point
E-L's penalty goes to zero.
"""

from __future__ import annotations

import numpy as np
import pytest
from _periodic_paths import figure_eight
from scipy.linalg import expm

from fbl.analysis.boundary import simulated_boundary
from fbl.analysis.floquet import floquet_boundaries, monodromy_pass, periodic_orbit
from fbl.analysis.linear_engine import Group, LoopSettings, ki_boundaries, linearize_groups
from fbl.dynamics.presets import preset
from fbl.sim.setup import FlightSetup
from trajectories.shapes import Helix, Hover, helix_rate_for_tilt

H = 1e-3


def _rotating_system(P: int, omega_turns: int = 1):
    """x' = R(wt) B R(wt)^T x + R(wt) g: in the rotating frame z = R^T x it is z' = (B - Om) z + g, constant.

    Returns the exact tick maps' parts (Phi_k, f_k), the closed-form monodromy exp((B - Om) T) and orbit."""
    rng = np.random.default_rng(3)
    B = rng.normal(size=(3, 3)) * 0.8 - 0.5 * np.eye(3)
    g = rng.normal(size=3)
    T = P * H
    w = 2 * np.pi * omega_turns / T
    Om = np.zeros((3, 3))
    Om[0, 1], Om[1, 0] = -w, w  # R(wt) = exp(Om t) turns the first two coordinates
    K = B - Om
    Ad = expm(K * H)
    # the exact one-tick map of the rotating-frame state with a constant g: z+ = Ad z + int_0^h exp(K s) ds g
    aug = np.zeros((4, 4))
    aug[:3, :3], aug[:3, 3] = K * H, g * H
    gd = expm(aug)[:3, 3]

    def R(t: float) -> np.ndarray:
        return expm(Om * t)

    Phi = [R((k + 1) * H) @ Ad @ R(k * H).T for k in range(P)]
    f = [R((k + 1) * H) @ gd for k in range(P)]
    M = expm(K * T)  # R(T) = I after whole turns
    c = np.zeros(3)
    for k in range(P):
        c = Phi[k] @ c + f[k]
    return Phi, f, M, np.linalg.solve(np.eye(3) - M, c)


@pytest.mark.parametrize("P", [20, 40, 200])
def test_monodromy_and_orbit_of_a_rotating_frame_system_are_the_closed_form(P):
    """The orbit to 1e-9 at every period; the monodromy to 1e-9 up to 40 ticks.  Each tick's Jacobian is a central
    difference of step 1e-6 (the engine's), exact for a linear map but for rounding, ~1e-16 / 1e-6 = 1e-10 relative
    per tick: over 200 ticks the product is within 2e-8 (measured 3.6e-9), so that period's monodromy is checked to
    the rounding's bound, P 1e-10."""
    Phi, f, M_exact, y_exact = _rotating_system(P)

    def step(k: int, Y: np.ndarray) -> np.ndarray:
        return np.einsum("ij,cmj->cmi", Phi[k], Y) + f[k]

    y0 = np.zeros((2, 3))
    y0[1] = [0.3, -0.2, 0.1]
    _, M = monodromy_pass(step, y0, P)
    tol = 1e-9 if P <= 40 else P * 1e-10
    np.testing.assert_allclose(M, np.broadcast_to(M_exact, M.shape), rtol=0, atol=tol * np.abs(M_exact).max())
    orb = periodic_orbit(step, y0, P)
    np.testing.assert_allclose(orb.y0, np.broadcast_to(y_exact, (2, 3)), rtol=0, atol=1e-9 * np.abs(y_exact).max())
    assert np.all(orb.residual < 1e-12)
    np.testing.assert_allclose(orb.spectral_radius, np.max(np.abs(np.linalg.eigvals(M_exact))), rtol=tol)


CASES = [("paper-x", "analytic", 30.0), ("x500", "analytic-rotors", 20.0)]


@pytest.mark.parametrize(("vehicle", "plant", "tilt"), CASES)
def test_a_helix_is_a_periodic_orbit_whose_monodromy_is_the_relative_equilibrium_jacobian_to_the_power_p(
        vehicle, plant, tilt):
    v = preset(vehicle)
    s = LoopSettings.of(v, plant_name=plant)
    tr = Helix(5.0, float(helix_rate_for_tilt(np.radians(tilt), 5.0)), 0.5)
    kp, kd = (np.array([400.0, 1000.0]), np.array([40.0, 60.0])) if vehicle == "paper-x" else \
        (np.array([150.0, 300.0]), np.array([25.0, 35.0]))
    groups = [Group(tr, "el", kp, kd), Group(tr, "cel", kp, kd)]
    lin = linearize_groups(s, groups)
    want = ki_boundaries(lin, rtol=1e-4)
    P = 60
    got = floquet_boundaries(s, groups, P, rtol=1e-4)
    assert list(got.status) == list(want.status)
    ok = want.status == "ok"
    np.testing.assert_allclose(got.ki[ok], want.ki[ok], rtol=2e-4)
    assert np.all(got.residual < 1e-10)


def test_on_a_figure_eight_the_floquet_boundary_is_the_simulated_one():
    """paper-x, 400/40, a 1 s figure-eight of 10 deg peak tilt: E-L and c-E-L, each within the two searches'
    tolerances (1e-3 each) of the simulated bisection on the same plant.  (At 20 deg this short a figure-eight
    clips the rotors in flight: the simulated bisection ends 'saturated'; a 2 s one agrees as well, -0.08 % and
    0.00 %, at four times the cost.)"""
    v = preset("paper-x")
    P = 1000
    tr = figure_eight(P, 0.021)
    tab = tr.tabulate(np.arange(P + 1) * H)[:, 0]
    a = tab[:, 6:9]
    peak = np.degrees(np.max(np.arctan2(np.hypot(a[:, 0], a[:, 1]), v.gravity + a[:, 2])))
    assert 9.5 < peak < 11.0
    kp, kd = np.array([400.0]), np.array([40.0])
    fb = floquet_boundaries(LoopSettings.of(v, plant_name="analytic"),
                            [Group(tr, "el", kp, kd), Group(tr, "cel", kp, kd)], P, rtol=1e-3)
    assert list(fb.status) == ["ok", "ok"]
    for c, comp in enumerate(("el", "cel")):
        setup = FlightSetup(v, tr, duration=8.0, plant_name="analytic", kick=(2e-4, 2e-4, 2e-4))
        sim = simulated_boundary(setup, comp, 400.0, 40.0)
        assert sim.status == "ok"
        assert fb.ki[c] == pytest.approx(sim.ki_boundary, rel=2e-3)
    assert fb.ki[0] < fb.ki[1]  # E-L loses a share of K_i on a path whose tilt changes


def test_as_the_figure_eight_shrinks_el_penalty_goes_to_zero():
    v = preset("paper-x")
    s = LoopSettings.of(v, plant_name="analytic")
    kp, kd = np.array([400.0]), np.array([40.0])
    hover = ki_boundaries(linearize_groups(s, [Group(Hover(), "cel", kp, kd)]), rtol=1e-4).ki[0]
    P = 500
    pen = []
    for amp in (4e-3, 4e-4):
        tr = figure_eight(P, amp)
        fb = floquet_boundaries(s, [Group(tr, "el", kp, kd), Group(tr, "cel", kp, kd)], P, rtol=1e-4)
        assert fb.ki[1] == pytest.approx(hover, rel=1e-3)
        pen.append(1 - fb.ki[0] / fb.ki[1])
    assert abs(pen[1]) < abs(pen[0]) or abs(pen[1]) < 2e-4
    assert abs(pen[1]) < 2e-4


def test_which_references_are_relative_equilibria_for_which_sequence():
    """Constant in the heading frame (hover, a tangent helix) and, if it turns, a z-first sequence: only then is the
    tick map the same at every tick; the rest goes to Floquet."""
    from fbl.analysis.linear_engine import is_relative_equilibrium
    from trajectories.shapes import CircleFixedHeading, Lemniscate

    helix = Helix(5.0, 1.0, 0.5)
    assert is_relative_equilibrium(helix, "ZYX") and is_relative_equilibrium(helix, "ZXY")
    assert not is_relative_equilibrium(helix, "XYZ") and not is_relative_equilibrium(helix, "YXZ")
    assert all(is_relative_equilibrium(Hover(), s) for s in ("ZYX", "XYZ", "YZX"))
    for periodic in (figure_eight(500, 0.1), CircleFixedHeading(2.0, 1.0), Lemniscate(0.8, 0.5)):
        assert not is_relative_equilibrium(periodic, "ZYX")


def _orbit_jacobians(s, groups, P, ki):
    """The periodic orbits of the groups' cells at ``ki`` and their tick Jacobians (J_k, k < P)."""
    from fbl.analysis.floquet import PeriodicLoop, _flat

    flat = _flat(s, groups, P)
    idx = np.arange(flat.kp.size)
    loop = flat.loop(idx, ki)
    orb = periodic_orbit(loop, flat.guess, P, restrict=loop.restrict)
    assert np.all(orb.residual < 1e-10)
    J = np.empty((idx.size, P, flat.guess.shape[1], flat.guess.shape[1]))
    monodromy_pass(PeriodicLoop(s, flat.tables, flat.group, flat.comps, flat.kp, flat.kd, ki, flat.kpp, flat.kdp),
                   orb.y0, P, J)
    return orb, J


@pytest.mark.parametrize("yaw_ratio", [1.0, 0.5])
@pytest.mark.parametrize(("vehicle", "plant", "tilt"), CASES)
def test_along_an_orbit_that_stays_put_the_tick_jacobian_is_affine_in_ki(vehicle, plant, tilt, yaw_ratio):
    """K_i acts only through K_i (xi + h e(q)): where the orbit in (q, K_i xi, rotor speeds) does not move with K_i
    (a relative equilibrium: the tangent helix) the tick Jacobian at K_i is ``J + (K_i / K_ref - 1) Z X`` from the
    one at K_ref (OrbitLinearization), to the central differences' rounding (measured below 1e-8 relative)."""
    from fbl.analysis.floquet import OrbitLinearization

    v = preset(vehicle)
    s = LoopSettings.of(v, plant_name=plant, yaw_ratio=yaw_ratio)
    tr = Helix(5.0, float(helix_rate_for_tilt(np.radians(tilt), 5.0)), 0.5)
    kp, kd = (400.0, 40.0) if vehicle == "paper-x" else (150.0, 25.0)
    groups = [Group(tr, c, np.array([kp]), np.array([kd])) for c in ("el", "cel")]
    P = 3
    k_ref, k_at = np.full(2, 0.5 * kp * kd), np.full(2, 0.9 * kp * kd)
    _, J_ref = _orbit_jacobians(s, groups, P, k_ref)
    _, J_at = _orbit_jacobians(s, groups, P, k_at)
    lin = OrbitLinearization(J_ref, k_ref)
    for k in range(P):
        got = lin.jacobian(k, k_at)
        scale = np.abs(J_at[:, k]).max(axis=(1, 2))[:, None, None]
        assert np.max(np.abs(got - J_at[:, k]) / scale) < 1e-7
        assert np.max(np.abs(J_ref[:, k] - J_at[:, k]) / scale) > 1e-3  # the Jacobian does move with K_i


def test_on_a_figure_eight_the_orbit_moves_with_ki_and_the_affine_monodromy_is_a_first_order_model():
    """Along a figure-eight the attitude error is not zero on the orbit (E-L's inversion error, the sampling), so
    the orbit in (q, K_i xi, rotor speeds) moves with K_i and the affine Jacobian is a model, not an identity: its
    error grows with the distance from the K_i it was taken at, linearly (the error model of the engine's
    acceptance rule): in log rho, measured 1.4e-4 at 20 % away and 7e-7 at 0.1 % (the engine re-linearises near
    each boundary)."""
    from fbl.analysis.floquet import OrbitLinearization, _log_rho

    v = preset("paper-x")
    s = LoopSettings.of(v, plant_name="analytic")
    P = 1000
    tr = figure_eight(P, 0.021)
    groups = [Group(tr, c, np.array([400.0]), np.array([40.0])) for c in ("el", "cel")]
    k_ref = np.full(2, 15000.0)
    orb_ref, J_ref = _orbit_jacobians(s, groups, P, k_ref)
    lin = OrbitLinearization(J_ref, k_ref)
    errs = []
    for f in (0.8, 1.001):
        k_at = f * k_ref
        orb_at, J_at = _orbit_jacobians(s, groups, P, k_at)
        z_ref, z_at = orb_ref.y0[:, 12:15] * k_ref[:, None], orb_at.y0[:, 12:15] * k_at[:, None]
        assert np.max(np.abs(z_at - z_ref)) > 1e-6  # K_i xi moves: no identity
        exact = _log_rho(orb_at.monodromy)
        model = lin.log_rho(np.arange(2), k_at)
        errs.append(np.max(np.abs(model - exact)))
    assert errs[0] < 3e-4 and errs[1] < 2e-6
    assert errs[1] < 0.02 * errs[0]  # linear in the distance (the engine's error model): 200 times nearer


FAST_CASES = [("paper-x", "analytic", 1.0, (300.0, 400.0), (30.0, 40.0), 1000, 0.021),
              ("paper-x", "analytic", 0.5, (400.0,), (40.0,), 1000, 0.021),
              ("x500", "analytic-rotors", 1.0, (150.0,), (25.0,), 2000, 0.084)]


@pytest.mark.parametrize(("vehicle", "plant", "yaw_ratio", "kps", "kds", "P", "amplitude"), FAST_CASES)
def test_the_relinearized_search_finds_the_boundaries_of_the_orbit_per_ki_search(vehicle, plant, yaw_ratio, kps,
                                                                                 kds, P, amplitude):
    """The default method (a model of the monodromy from the tick Jacobians along a few orbits proposes, exact orbits
    at both ends of each final bracket decide) against the old one (an orbit and a monodromy pass per K_i): the same
    statuses and boundaries within the search's tolerance, on a figure-eight of 10 deg peak tilt, E-L and c-E-L.
    (x500 flies a 2 s one, to keep the old search's cost down on its 23 coordinates.)"""
    v = preset(vehicle)
    s = LoopSettings.of(v, plant_name=plant, yaw_ratio=yaw_ratio)
    tr = figure_eight(P, amplitude)
    KP, KD = (x.ravel() for x in np.meshgrid(np.array(kps), np.array(kds), indexing="ij"))
    groups = [Group(tr, c, KP, KD) for c in ("el", "cel")]
    fast = floquet_boundaries(s, groups, P, rtol=1e-3)
    old = floquet_boundaries(s, groups, P, rtol=1e-3, method="orbit-per-ki")
    assert list(fast.status) == list(old.status)
    ok = old.status == "ok"
    assert ok.any()
    np.testing.assert_allclose(fast.ki[ok], old.ki[ok], rtol=1e-3)
    assert np.all(fast.upper[ok] >= old.lower[ok]) and np.all(old.upper[ok] >= fast.lower[ok])  # brackets overlap
    assert fast.fallback_cells == 0 and fast.evaluations < old.evaluations
    assert np.all(fast.residual[ok] < 1e-10)


def test_forward_differences_give_the_central_differences_boundary_and_both_the_orbit_per_ki_one():
    """At a tight tolerance (1e-6): the relinearized search with forward differences (N + 1 members, the default),
    with central ones, and the orbit-per-K_i search agree to well inside the tolerance (measured 1e-8 relative),
    far inside the 1e-4 (rtol / 10 at the default 1e-3) asked of forward differences."""
    v = preset("paper-x")
    s = LoopSettings.of(v, plant_name="analytic")
    P = 1000
    tr = figure_eight(P, 0.021)
    groups = [Group(tr, c, np.array([400.0]), np.array([40.0])) for c in ("el", "cel")]
    fwd = floquet_boundaries(s, groups, P, rtol=1e-6)
    cen = floquet_boundaries(s, groups, P, rtol=1e-6, differences="central")
    old = floquet_boundaries(s, groups, P, rtol=1e-6, method="orbit-per-ki")
    for fb in (fwd, cen, old):
        assert list(fb.status) == ["ok", "ok"]
    np.testing.assert_allclose(fwd.ki, cen.ki, rtol=1e-6)
    np.testing.assert_allclose(cen.ki, old.ki, rtol=2e-6)
    np.testing.assert_allclose(fwd.ki, old.ki, rtol=2e-6)


def test_the_periodic_penalty_of_a_batch_of_gain_pairs_is_that_of_each_pair_alone():
    """periodic_el_penalty flies M pairs as one batch of the engine: each pair's boundaries are its own (the search
    is per cell), and the penalty is 1 - K_i(E-L) / K_i(c-E-L) of them."""
    from fbl.analysis.penalty import periodic_el_penalty

    v = preset("paper-x")
    kp, kd = np.array([400.0, 300.0]), np.array([40.0, 35.0])
    both = periodic_el_penalty(v, kp, kd, "lissajous", 10.0, "analytic", radius=0.2)
    assert both.ki.shape == (1, 2, 2) and both.penalty.shape == (1, 2)
    for m in range(2):
        alone = periodic_el_penalty(v, kp[m], kd[m], "lissajous", 10.0, "analytic", radius=0.2)
        np.testing.assert_allclose(both.ki[0, m], alone.ki[0, 0], rtol=1e-9)
        assert list(both.status[0, m]) == list(alone.status[0, 0])
    np.testing.assert_allclose(both.penalty[0], 1.0 - both.ki[0, :, 0] / both.ki[0, :, 1], rtol=1e-12)


def test_a_newton_step_is_skipped_only_for_the_cells_whose_monodromy_minus_one_cannot_be_solved():
    """Shooting's Newton step (M - I)^-1 r per cell: a cell whose M - I is singular (a multiplier exactly 1) or not
    finite (an overflowed model monodromy far above a boundary) takes no step, and the others take theirs (a
    batched solve raised for all of them: the figure-eight study of the Iris stopped with LinAlgError)."""
    from fbl.analysis.floquet import newton_steps_of

    rng = np.random.default_rng(3)
    M = rng.normal(size=(4, 5, 5))
    M[1] = np.eye(5)  # M - I = 0
    M[2, 0, 0] = np.inf
    r = rng.normal(size=(4, 5))
    d = newton_steps_of(M, r)
    for c in (0, 3):
        np.testing.assert_allclose((M[c] - np.eye(5)) @ d[c], r[c], rtol=1e-10, atol=1e-12)
    assert np.all(d[1] == 0.0) and np.all(d[2] == 0.0)


PASS_CASES = [("paper-x", "analytic", "auto", 1.0, False, 1000, 0.021),
              ("x500", "analytic-rotors", "auto", 0.5, False, 2000, 0.084),
              ("crazyflie", "analytic-rotors", "static", 1.0, True, 1000, 0.01),
              ("paper-x", "analytic-rotors", "reaction", 1.0, True, 1000, 0.021)]


@pytest.mark.parametrize(("vehicle", "plant", "allocation", "yaw_ratio", "mismatch", "P", "amplitude"), PASS_CASES)
def test_the_compiled_pass_over_a_period_is_the_tick_by_tick_composition_bit_for_bit(vehicle, plant, allocation,
                                                                                        yaw_ratio, mismatch, P,
                                                                                        amplitude):
    """The compiled pass (fbl.kernels.tick_map) runs the controller's and the plant's kernels in the order
    BatchTick composes them tick by tick: the same state after a period, the same tick Jacobians and monodromy
    (forward and central stencils) and the same nominal orbit pass, to the last bit, for both plants, the
    allocations, a yaw ratio and a controller whose vehicle model is not the plant's (20 % heavier)."""
    from fbl.analysis import floquet as fq

    v = preset(vehicle)
    cv = v.replace(mass=1.2 * v.mass) if mismatch else None
    s = LoopSettings.of(v, controller_vehicle=cv, plant_name=plant, allocation=allocation, yaw_ratio=yaw_ratio)
    kp, kd = (400.0, 40.0) if vehicle == "paper-x" else (150.0, 25.0)
    groups = [Group(figure_eight(P, amplitude), c, np.array([kp, 0.7 * kp]), np.array([kd, 1.3 * kd]))
              for c in ("el", "cel")]
    flat = fq._flat(s, groups, P)
    idx = np.arange(flat.kp.size)
    loop = flat.loop(idx, 0.4 * flat.kp * flat.kd)
    y0 = flat.guess + 1e-3 * np.random.default_rng(1).normal(size=flat.guess.shape) * np.maximum(
        np.abs(flat.guess), 1.0)
    N = y0.shape[1]
    for differences in ("forward", "central"):
        J_c, J_p = np.empty((idx.size, P, N, N)), np.empty((idx.size, P, N, N))
        phi_c, M_c = loop.periodic_pass(y0, P, J_c, differences)
        python = fq.PeriodicLoop(s, flat.tables, flat.group, flat.comps, flat.kp, flat.kd, loop.ki, flat.kpp,
                                 flat.kdp)
        python.periodic_pass = None  # the generic engine ticks it through __call__
        phi_p, M_p = monodromy_pass(python, y0, P, J_p, differences)
        assert np.isfinite(M_p).all() and np.abs(M_p - np.eye(N)).max() > 1e-3
        np.testing.assert_array_equal(phi_c, phi_p)
        np.testing.assert_array_equal(J_c, J_p)
        np.testing.assert_array_equal(M_c, M_p)
    np.testing.assert_array_equal(loop.periodic_pass(y0, P, None, None)[0], fq.orbit_pass(python, y0, P))


def test_a_user_compensation_is_ticked_by_the_python_composition():
    """The compiled pass runs the built-in compensations only: a loop with a user callable gives None there and
    the engine ticks it tick by tick: the monodromy of the built-in it copies, to the rounding of two float paths
    (u = 1.1e-16 per tick map) divided by the finite-difference step (1e-6) and added over P = 1 000 ticks:
    u / 1e-6 * P = 1.1e-7 of the largest entry (measured 9e-9)."""
    from fbl.analysis import floquet as fq
    from fbl.control.compensation import COMPENSATIONS

    cel = COMPENSATIONS["cel"]

    def my_cel(ctx, v):
        return cel(ctx, v)

    s = LoopSettings.of(preset("paper-x"), plant_name="analytic")
    P = 1000
    groups = [Group(figure_eight(P, 0.021), c, np.array([400.0]), np.array([40.0])) for c in ("cel", my_cel)]
    flat = fq._flat(s, groups, P)
    loop = flat.loop(np.arange(2), np.full(2, 8000.0))
    assert loop.restrict(np.array([1])).periodic_pass(flat.guess[1:], P) is None
    phi, M = monodromy_pass(loop, flat.guess, P)
    np.testing.assert_allclose(M[1], M[0], rtol=0, atol=1e-7 * np.abs(M[0]).max())
    assert np.abs(M[0] - np.eye(M.shape[1])).max() > 1e-3


@pytest.mark.parametrize("stride", [1, 16])
def test_a_warm_start_outside_the_orbits_basin_is_not_called_no_stable_ki(stride):
    """paper-x with its motors, the 1 m figure-eight at 20 deg, E-L at K_p = 4271, K_d = 17.2 (a lightly damped
    cell of the default 16 x 16 grid): the search's first model comes from a violently unstable period at K_0, and
    its Newton point led every later orbit off to overflow, so the cell was called "no stable K_i". The orbit solved
    afresh from the flatness guess (fbl.analysis.floquet.growth_rates, central differences) decays 5 % below the
    boundary the search now finds and grows 5 % above it: a stable window the old search missed."""
    from fbl.analysis.floquet import growth_rates, period_ticks, periodic_boundary
    from fbl.control.controller import Gains
    from trajectories.registry import TrajectorySpec

    s = LoopSettings.of(preset("paper-x"), plant_name="analytic-rotors")
    ref = TrajectorySpec(name="lissajous", radius=1.0, peak_tilt=20.0).build()
    assert period_ticks(ref, s.rate) == 3060
    kp, kd, kpp, kdp = 4271.39159559, 17.153917971817886, float(Gains.kp_pos), float(Gains.kd_pos)
    b = floquet_boundaries(s, [Group(ref, "el", np.array([kp]), np.array([kd]), kpp, kdp)], 3060,
                           jacobian_stride=stride)
    assert b.status[0] == "ok", b.status
    sigma = growth_rates(s, ref, "el", kp, kd, kpp, kdp, b.ki[0] * np.array([0.95, 1.05]))
    assert sigma[0] < 0 < sigma[1], sigma
    assert periodic_boundary(s, ref, "el", kp, kd, kpp, kdp)["status"] == "ok"


def test_a_warm_start_whose_newton_fails_is_retried_from_the_flatness_guess():
    """x500 with its motors, the 1 m figure-eight at 10 deg, E-L at K_p = 417.8, K_d = 13.72 (a cell of the default
    16 x 16 grid): the first exact evaluation is at the floor, from the first model's Newton point at K_0 = 3 583
    with K_i xi kept, so xi scaled by about 6 000; Newton's method from there ended without an orbit (residual 128),
    which counts as unstable, and the cell was called "no stable K_i" (stop 38, once the model's rounding had
    changed the search's path).  Retried from the flatness guess the floor's orbit is found and the cell's boundary
    is 670.4, which the orbit solved afresh confirms: it decays 5 % below and grows 5 % above."""
    from fbl.analysis.floquet import growth_rates, period_ticks
    from fbl.control.controller import Gains
    from trajectories.registry import TrajectorySpec

    s = LoopSettings.of(preset("x500"), plant_name="analytic-rotors")
    ref = TrajectorySpec(name="lissajous", radius=1.0, peak_tilt=10.0).build()
    P = period_ticks(ref, s.rate)
    kp, kd, kpp, kdp = 417.76996794068344, 13.723134377454306, float(Gains.kp_pos), float(Gains.kd_pos)
    b = floquet_boundaries(s, [Group(ref, "el", np.array([kp]), np.array([kd]), kpp, kdp)], P)
    assert b.status[0] == "ok", b.status
    sigma = growth_rates(s, ref, "el", kp, kd, kpp, kdp, b.ki[0] * np.array([0.95, 1.05]))
    assert sigma[0] < 0 < sigma[1], sigma
