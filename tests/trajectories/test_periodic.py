"""Periodic references set by their peak tilt (trajectories.periodic, the registry's new names).

Facts checked: the lemniscate's table is its own derivatives (finite differences of p, v, a, j and psi), its
heading is the direction of its velocity, it is smooth and repeats after its period; every named shape repeats
after period_of; a peak tilt asked for is the peak tilt measured on the built reference (to the period's 20 ms
rounding), and for the helix it is the closed form atan(r W^2 / g).
"""

from __future__ import annotations

import numpy as np
import pytest

from fbl.errors import ParameterError
from fbl.kernels.layout import REF_A, REF_J, REF_P, REF_PSI, REF_PSI_DDOT, REF_PSI_DOT, REF_S, REF_V
from trajectories.periodic import peak_tilt
from trajectories.registry import PERIOD_QUANTUM_S, TrajectorySpec
from trajectories.shapes import Lemniscate, helix_tilt

MOVING = ("helix", "circle", "circle-fixed-heading", "lissajous", "lemniscate")


@pytest.mark.parametrize(("size", "rate"), [(0.8, 0.5), (2.0, 1.7), (0.1, 4.0)])
def test_the_lemniscate_table_is_its_own_derivatives(size, rate):
    lem = Lemniscate(size, rate)
    t = np.linspace(0.0, 2 * np.pi / rate, 4001)
    rows = lem.tabulate(t)[:, 0]
    dt = 1e-6
    up, dn = lem.tabulate(t + dt)[:, 0], lem.tabulate(t - dt)[:, 0]
    for f, d in ((REF_P, REF_V), (REF_V, REF_A), (REF_A, REF_J), (REF_J, REF_S)):
        scale = np.abs(rows[:, d]).max()
        np.testing.assert_allclose((up[:, f] - dn[:, f]) / (2 * dt), rows[:, d], rtol=0, atol=1e-6 * scale)
    dpsi = (up[:, REF_PSI] - dn[:, REF_PSI]) / (2 * dt)
    np.testing.assert_allclose(dpsi, rows[:, REF_PSI_DOT], rtol=0, atol=1e-6 * np.abs(rows[:, REF_PSI_DOT]).max())
    ddpsi = (up[:, REF_PSI_DOT] - dn[:, REF_PSI_DOT]) / (2 * dt)
    np.testing.assert_allclose(ddpsi, rows[:, REF_PSI_DDOT], rtol=0,
                               atol=1e-6 * np.abs(rows[:, REF_PSI_DDOT]).max())


def test_the_lemniscate_flies_nose_first_and_its_heading_is_smooth_and_periodic():
    lem = Lemniscate(0.8, 0.5)
    T = 2 * np.pi / 0.5
    t = np.linspace(0.0, T, 20001)
    rows = lem.tabulate(t)[:, 0]
    v = rows[:, REF_V][:, :2]
    head = np.stack([np.cos(rows[:, REF_PSI]), np.sin(rows[:, REF_PSI])], axis=1)
    np.testing.assert_allclose(head, v / np.linalg.norm(v, axis=1)[:, None], atol=1e-12)
    assert np.max(np.abs(np.diff(rows[:, REF_PSI]))) < 10 * np.abs(rows[:, REF_PSI_DOT]).max() * (t[1] - t[0])
    np.testing.assert_allclose(lem.tabulate(np.array([T]))[0, 0], rows[0], atol=1e-12)


@pytest.mark.parametrize("name", MOVING)
def test_every_named_shape_repeats_after_its_period(name):
    spec = TrajectorySpec(name=name, radius=1.5, helix_rate=1.3, climb=0.0, yaw="tangent")
    tr = spec.build()
    T = spec.period
    assert T == pytest.approx(2 * np.pi * (2 if name in ('lissajous', 'lemniscate') else 1) / 1.3)
    t = np.linspace(0.0, 3.0, 50)
    a, b = tr.tabulate(t)[:, 0], tr.tabulate(t + T)[:, 0]
    a[:, REF_PSI] = np.angle(np.exp(1j * a[:, REF_PSI]))
    b[:, REF_PSI] = np.angle(np.exp(1j * b[:, REF_PSI]))
    np.testing.assert_allclose(b, a, atol=1e-9)


@pytest.mark.parametrize("name", MOVING)
@pytest.mark.parametrize("tilt", [5.0, 20.0, 40.0])
@pytest.mark.parametrize("radius", [0.5, 5.0])
def test_a_peak_tilt_asked_for_is_the_peak_tilt_of_the_reference(name, tilt, radius):
    spec = TrajectorySpec(name=name, radius=radius, peak_tilt=tilt)
    T = spec.period
    assert T / PERIOD_QUANTUM_S == pytest.approx(round(T / PERIOD_QUANTUM_S), abs=1e-9)
    got = float(np.degrees(peak_tilt(spec.build(), T)[0]))
    # the period's rounding moves W^2 by at most 2 * (quantum / 2) / T relative, and the tilt by less
    w2_rel = PERIOD_QUANTUM_S / T
    bound = np.degrees(np.tan(np.radians(tilt)) * w2_rel / (1 + np.tan(np.radians(tilt)) ** 2)) + 1e-6
    assert abs(got - tilt) <= bound
    if name in ("helix", "circle", "circle-fixed-heading"):
        assert got == pytest.approx(np.degrees(helix_tilt(radius, spec.rate)), abs=1e-7)


def test_hover_has_no_peak_tilt_and_the_range_is_checked():
    with pytest.raises(ParameterError, match="peak_tilt"):
        TrajectorySpec(name="hover", peak_tilt=10.0).build()
    with pytest.raises(ParameterError, match="peak_tilt"):
        TrajectorySpec(name="lissajous", peak_tilt=95.0).build()
    with pytest.raises(ParameterError, match="size"):
        Lemniscate(-1.0)


@pytest.mark.parametrize("name", MOVING)
def test_the_rms_tilt_is_the_peak_tilt_where_the_tilt_is_constant_and_below_it_elsewhere(name):
    """On the circles and the helix the tilt is constant, so its RMS is its peak; on the figure-eights it passes
    through zero twice a period, so the RMS lies well below the peak and above zero."""
    from trajectories.periodic import rms_tilt

    spec = TrajectorySpec(name=name, radius=1.0, peak_tilt=20.0)
    ref, T = spec.build(), spec.period
    peak, rms = float(peak_tilt(ref, T)[0]), float(rms_tilt(ref, T)[0])
    if name in ("helix", "circle", "circle-fixed-heading"):
        assert rms == pytest.approx(peak, rel=1e-9)
    else:
        assert 0.3 * peak < rms < 0.95 * peak
    with pytest.raises(ParameterError, match="period"):
        rms_tilt(ref, -1.0)
