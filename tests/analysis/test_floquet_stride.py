"""Tick Jacobians sampled every ``stride`` ticks and interpolated (fbl.kernels.tick_map, fbl.analysis.floquet).

Facts checked: the nodes are every stride-th tick and the last, and an interval near a clipped tick is taken at
every tick; the cubic through four nodes reproduces a Jacobian that is a cubic in the tick to rounding; a strided
pass keeps the nominal orbit and the nodes' Jacobians bit for bit and its monodromy's ln rho is within 1e-5 of
every tick's; the search gives the same statuses and boundaries within its tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
from _periodic_paths import figure_eight

from fbl.analysis import floquet as fq
from fbl.analysis.linear_engine import Group, LoopSettings
from fbl.dynamics.presets import preset
from fbl.errors import ParameterError
from fbl.kernels.tick_map import INTERPOLATION_RTOL, _interpolate_jacobian, _interpolation_errors, _sampled_ticks


@pytest.mark.parametrize(("P", "stride"), [(1000, 16), (1001, 16), (97, 8), (3060, 16), (50, 32)])
def test_the_nodes_are_every_strideth_tick_and_the_last(P, stride):
    """Nodes 0, s, 2 s, ... and P - 1; every other tick interpolated from the four nodes about its interval
    (the two on each side, one-sided at the ends), none where there are fewer than four nodes."""
    exact, left, nodes = _sampled_ticks(P, stride, np.zeros(P, np.bool_))
    want = sorted(set(range(0, P, stride)) | {P - 1})
    np.testing.assert_array_equal(nodes, want)
    if len(want) < 4:
        assert exact.all()
        return
    np.testing.assert_array_equal(np.flatnonzero(exact), want)
    for k in np.flatnonzero(~exact):
        i = np.searchsorted(nodes, k) - 1  # the interval nodes[i] < k < nodes[i + 1]
        assert left[k] == min(max(i - 1, 0), len(nodes) - 4)
        assert nodes[left[k]] < k < nodes[left[k] + 3]


def test_a_clipped_tick_takes_the_intervals_that_interpolate_across_it_at_every_tick():
    """The tick map is not smooth where a rotor command meets its limit: every interval whose four nodes span
    a clipped tick is taken by the stencil, the others still interpolated; stride 1 takes every tick."""
    P, s = 400, 16
    clipped = np.zeros(P, np.bool_)
    clipped[200] = True
    exact, left, nodes = _sampled_ticks(P, s, clipped)
    for k in range(P):
        if k in nodes:
            continue
        i = np.searchsorted(nodes, k) - 1
        lo = min(max(i - 1, 0), len(nodes) - 4)
        spans = nodes[lo] <= 200 <= nodes[lo + 3]
        assert exact[k] == spans
    assert exact[180:220].all() and not exact[1:16].any()
    assert _sampled_ticks(P, 1, np.zeros(P, np.bool_))[0].all()


def test_the_cubic_through_four_nodes_is_exact_for_a_jacobian_cubic_in_the_tick():
    """Lagrange interpolation of degree 3 reproduces a cubic: J_k = A + B k + C k^2 + D k^3 with unit-scale
    entries, interpolated at every non-node tick of P = 103, stride 8, to 1e-12 of the largest entry
    (k^3 ~ 1e6 makes the rounding ~1e-16 * 1e6 * 8 terms)."""
    rng = np.random.default_rng(5)
    P, N = 103, 5
    A, B, C, D = (rng.normal(size=(N, N)) / 10.0 ** (3 * i) for i in range(4))
    k = np.arange(P, dtype=float)[:, None, None]
    J = A + B * k + C * k ** 2 + D * k ** 3
    exact, left, nodes = _sampled_ticks(P, 8, np.zeros(P, np.bool_))
    Ji = J.copy()
    Ji[~exact] = np.nan
    out = np.empty((N, N))
    for t in np.flatnonzero(~exact):
        _interpolate_jacobian(Ji, int(t), nodes, int(left[t]), out)
        Ji[t] = out
    np.testing.assert_allclose(Ji, J, rtol=0, atol=1e-12 * np.abs(J).max())


CELLS = [("paper-x", "analytic", 2000, 0.042, 400.0, 40.0), ("x500", "analytic-rotors", 2000, 0.084, 150.0, 25.0),
         ("crazyflie", "analytic-rotors", 1500, 0.02, 150.0, 20.0)]


def _cells(vehicle, plant, P, amplitude, kp, kd, stride):
    s = LoopSettings.of(preset(vehicle), plant_name=plant)
    groups = [Group(figure_eight(P, amplitude), c, np.array([kp]), np.array([kd])) for c in ("el", "cel")]
    flat = fq._flat(s, groups, P, stride)
    return flat, flat.loop(np.arange(2), 0.4 * flat.kp * flat.kd)


@pytest.mark.parametrize(("vehicle", "plant", "P", "amplitude", "kp", "kd"), CELLS)
def test_a_strided_pass_keeps_the_orbit_and_the_nodes_and_its_rho_within_1e_5(vehicle, plant, P, amplitude, kp,
                                                                                 kd):
    """Along each cell's periodic orbit (E-L and c-E-L, both plants, three vehicles): stride 16's state after the
    period and its tick Jacobians at the nodes are every tick's bit for bit (the same stencil at the same
    points), and ln rho(M) is within 1e-5 of every tick's. The boundary moves by that over d ln rho / d ln K_i,
    about 10-15 on these loops: a K_i within about 1e-6 relative, a thousandth of the search's 1e-3."""
    flat, loop1 = _cells(vehicle, plant, P, amplitude, kp, kd, 1)
    orb = fq.periodic_orbit(loop1, flat.guess.copy(), P, restrict=loop1.restrict, differences="forward")
    assert np.all(orb.residual < 1e-10)
    N = orb.y0.shape[1]
    J1, J16 = np.empty((2, P, N, N)), np.empty((2, P, N, N))
    phi1, M1 = fq.monodromy_pass(loop1, orb.y0, P, J1, "forward")
    _, loop16 = _cells(vehicle, plant, P, amplitude, kp, kd, 16)
    phi16, M16 = fq.monodromy_pass(loop16, orb.y0, P, J16, "forward")
    np.testing.assert_array_equal(phi16, phi1)
    nodes = sorted(set(range(0, P, 16)) | {P - 1})
    np.testing.assert_array_equal(J16[:, nodes], J1[:, nodes])
    assert not np.array_equal(J16, J1)  # the others were interpolated
    with np.errstate(divide="ignore"):
        d = np.log(np.abs(np.linalg.eigvals(M16)).max(axis=1)) - np.log(np.abs(np.linalg.eigvals(M1)).max(axis=1))
    assert np.all(np.abs(d) < 1e-5), d


def test_the_search_with_stride_16_gives_every_ticks_statuses_and_boundaries_within_its_tolerance():
    """floquet_boundaries on the X500 (motor lag) and paper-x figure-eights at several gains: the same statuses,
    and each K_i within rtol = 1e-3 of the every-tick search's (both are midpoints of brackets of that width)."""
    for vehicle, plant, P, amp, kps, kds in (("x500", "analytic-rotors", 2000, 0.084, [150.0, 600.0], [25.0, 40.0]),
                                             ("paper-x", "analytic", 2000, 0.042, [400.0, 2000.0], [40.0, 60.0])):
        s = LoopSettings.of(preset(vehicle), plant_name=plant)
        groups = [Group(figure_eight(P, amp), c, np.array(kps), np.array(kds)) for c in ("el", "cel")]
        a = fq.floquet_boundaries(s, groups, P, jacobian_stride=1)
        b = fq.floquet_boundaries(s, groups, P)
        np.testing.assert_array_equal(a.status, b.status)
        assert np.all(a.ki > 0)
        np.testing.assert_allclose(b.ki, a.ki, rtol=1e-3)


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "16"])
def test_a_stride_that_is_not_a_positive_integer_is_refused_naming_it(bad):
    with pytest.raises(ParameterError, match="jacobian_stride"):
        fq.check_stride(bad)


def test_the_fourth_difference_marks_the_intervals_where_the_cubic_would_err():
    """A Jacobian cubic in the tick has no fourth difference: no interval is rough. One that oscillates with a
    period of 4 strides (the cubic through four nodes cannot follow it) at 100 INTERPOLATION_RTOL of its largest
    entry is rough where it oscillates and nowhere else; at 1e-3 INTERPOLATION_RTOL nowhere."""
    rng = np.random.default_rng(2)
    P, N, s = 1600, 4, 16
    k = np.arange(P, dtype=float)[:, None, None]
    A, B, C = (rng.normal(size=(N, N)) for _ in range(3))
    smooth = 10.0 + A + B * (k / P) + C * (k / P) ** 3
    exact, _, nodes = _sampled_ticks(P, s, np.zeros(P, np.bool_))
    assert not (_interpolation_errors(smooth, nodes, exact) > INTERPOLATION_RTOL).any()
    burst = ((k > 600) & (k < 900)) * np.sin(2 * np.pi * k / (4 * s)) * np.ones((1, N, N))
    for amplitude, want in ((100 * INTERPOLATION_RTOL, True), (1e-3 * INTERPOLATION_RTOL, False)):
        J = smooth + amplitude * np.abs(smooth).max() * burst
        rough = _interpolation_errors(J, nodes, exact) > INTERPOLATION_RTOL
        assert rough.any() == want
        mid = 0.5 * (nodes[:-1] + nodes[1:])
        assert not rough[(mid < 500) | (mid > 1000)].any()


def test_a_lightly_damped_orbit_is_linearised_at_every_tick_where_the_cubic_would_err():
    """paper-x with its motors, the 1 m figure-eight at 30 deg, E-L at K_p 933, K_d 6.8 (damping ratio 0.11) near
    its boundary (K_i 40.9): the orbit rings at the attitude loop's natural frequency, about 30 rad/s, a period of
    13 strides, and the cubic through the nodes erred by 8.8e-4 in ln rho (the boundary by 0.3 %) before the
    fourth-difference guard; now within 1e-5 of every tick's ln rho, as on the smooth orbits."""
    from trajectories.registry import TrajectorySpec

    s = LoopSettings.of(preset("paper-x"), plant_name="analytic-rotors")
    ref = TrajectorySpec(name="lissajous", radius=1.0, peak_tilt=30.0).build()
    P = fq.period_ticks(ref, s.rate)
    g = Group(ref, "el", np.array([933.2622966281409]), np.array([6.829097747667202]))
    lr = []
    for stride in (1, 16):
        flat = fq._flat(s, [g], P, stride)
        loop = flat.loop(np.arange(1), np.array([40.87]))
        if stride == 1:
            orb = fq.periodic_orbit(loop, flat.guess.copy(), P, restrict=loop.restrict, differences="forward")
            assert orb.residual[0] < 1e-10
        _, M = fq.monodromy_pass(loop, orb.y0, P, None, "forward")
        lr.append(np.log(np.abs(np.linalg.eigvals(M[0])).max()))
    assert abs(lr[1] - lr[0]) < 1e-5, lr
