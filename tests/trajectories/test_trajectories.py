"""Facts about the analytic reference trajectories (``trajectories.shapes``).

* Each analytic derivative is the time derivative of the one below it
  (p -> v -> a -> j -> s, psi -> psi_dot -> psi_ddot), checked by central
  differences with a tolerance derived from the step (Taylor remainder plus rounding).
* Parameters broadcast over the batch axis: a helix with a (B,) radius array is B helices.
* The tilt of the thrust axis on a helix is atan(r W^2 / g) (centripetal over gravity),
  the same as the tilt of the body z axis that flatness gives.
* Invalid parameters raise ParameterError naming the parameter.
"""

from __future__ import annotations

import numpy as np
import pytest

from fbl.control.flatness import desired_attitude
from fbl.errors import ParameterError
from trajectories.reference import Reference, Trajectory
from trajectories.shapes import Circle, Helix, Hover, Lissajous, helix_rate_for_tilt, helix_tilt

EPS = np.finfo(float).eps
G = 9.81
H = 1e-3  # finite-difference step [s]
TIMES = (0.0, 0.37, 1.9, 4.25, 11.3)

POS_CHAIN = ("p", "v", "a", "j", "s")
YAW_CHAIN = ("psi", "psi_dot", "psi_ddot")


def _fd(traj: Trajectory, field: str, t: float, h: float = H) -> np.ndarray:
    """Central difference of ``field`` of the reference at t."""
    return (getattr(traj(t + h), field) - getattr(traj(t - h), field)) / (2.0 * h)


def _fd_bound(traj: Trajectory, field: str, t: float, deriv3: np.ndarray, h: float = H) -> np.ndarray:
    """Error bound of the central difference of ``field`` at t.

    Taylor: (f(t+h) - f(t-h)) / 2h = f'(t) + h^2/6 f'''(xi) with |f'''| <= deriv3
    (an analytic bound on the third derivative of ``field``), plus rounding:
    each of f(t +- h) carries a relative error of a few eps, divided by 2h.
    """
    mag = np.maximum(np.abs(getattr(traj(t + h), field)), np.abs(getattr(traj(t - h), field)))
    return h**2 / 6.0 * deriv3 * 1.01 + 8.0 * EPS * (mag + 1.0) / h


def _check_chain(traj: Trajectory, amp: np.ndarray, freq: np.ndarray, yaw_rate_bound: np.ndarray) -> None:
    """Every link of the position and heading chains, at every sample time.

    For a component ``A sin(w t + c)`` (plus a polynomial of degree <= 1) the
    n-th derivative is bounded by ``A w^n`` for n >= 2; ``amp`` and ``freq``
    give A and w per batch member and component.  The headings here are
    linear in t (or constant), so their third derivative is 0 (``yaw_rate_bound``
    is kept for the rounding only).
    """
    for t in TIMES:
        ref = traj(t)
        for k in range(len(POS_CHAIN) - 1):
            lower, upper = POS_CHAIN[k], POS_CHAIN[k + 1]
            fd = _fd(traj, lower, t)
            bound = _fd_bound(traj, lower, t, amp * freq ** (k + 3))
            err = np.abs(fd - getattr(ref, upper))
            assert np.all(err <= bound), (t, lower, upper, err.max(), bound.min())
        for k in range(len(YAW_CHAIN) - 1):
            lower, upper = YAW_CHAIN[k], YAW_CHAIN[k + 1]
            fd = _fd(traj, lower, t)
            bound = _fd_bound(traj, lower, t, 0.0 * yaw_rate_bound)
            err = np.abs(fd - getattr(ref, upper))
            assert np.all(err <= bound), (t, lower, upper, err.max())


def _helix_bounds(r, w, B):
    r = np.broadcast_to(np.asarray(r, float), (B,))
    w = np.abs(np.broadcast_to(np.asarray(w, float), (B,)))
    amp = np.stack([r, r, np.zeros(B)], axis=-1)  # z is c t: its derivatives >= 2 vanish
    freq = np.stack([w, w, np.zeros(B)], axis=-1)
    return amp, freq, w


@pytest.mark.parametrize("yaw", ["tangent", 0.7])
def test_helix_derivatives_match_finite_differences(yaw):
    # two senses of rotation in one batch; radius, rate and climb differ per member
    r, w, c = np.array([5.0, 2.0]), np.array([1.0, -1.7]), np.array([0.5, -0.2])
    traj = Helix(r, w, c, centre=(1.0, -2.0, 3.0), phase=np.array([0.0, 0.4]), yaw=yaw)
    assert traj.batch_size == 2
    amp, freq, wb = _helix_bounds(r, w, 2)
    _check_chain(traj, amp, freq, wb)


def test_circle_derivatives_match_finite_differences_and_stay_level():
    traj = Circle(radius=3.0, rate=-2.0, centre=(0.0, 0.0, 1.5))
    amp, freq, wb = _helix_bounds(3.0, 2.0, 1)
    _check_chain(traj, amp, freq, wb)
    for t in TIMES:
        ref = traj(t)
        assert ref.p[0, 2] == 1.5 and ref.v[0, 2] == 0.0  # zero climb: a horizontal circle
        np.testing.assert_allclose(np.linalg.norm(ref.p[0, :2]), 3.0, rtol=4 * EPS)


def test_lissajous_derivatives_match_finite_differences():
    A = np.array([[2.0, 1.0, 0.5], [1.0, 3.0, 0.0]])
    w = np.array([[0.5, 1.0, 0.5], [1.3, 0.4, 2.0]])
    traj = Lissajous(amplitude=A, rate=w, phase_y=0.3, centre=(0.0, 1.0, 2.0), psi=0.2)
    assert traj.batch_size == 2
    _check_chain(traj, A, w, np.zeros(2))


def test_hover_has_zero_derivatives():
    traj = Hover(centre=np.array([[1.0, 2.0, 3.0], [0.0, 0.0, -1.0]]), psi=np.array([0.3, -2.0]))
    for t in TIMES:
        ref = traj(t)
        np.testing.assert_array_equal(ref.p, traj.centre)
        np.testing.assert_array_equal(ref.psi, [0.3, -2.0])
        for f in ("v", "a", "j", "s"):
            np.testing.assert_array_equal(getattr(ref, f), 0.0)
        np.testing.assert_array_equal(ref.psi_dot, 0.0)
        np.testing.assert_array_equal(ref.psi_ddot, 0.0)
        np.testing.assert_array_equal(_fd(traj, "p", t), 0.0)


def test_every_shape_satisfies_the_trajectory_contract():
    for traj in (Hover(), Helix(), Circle(), Lissajous()):
        assert isinstance(traj, Trajectory)
        ref = traj(0.5)
        assert isinstance(ref, Reference)
        B = traj.batch_size
        for f in POS_CHAIN:
            assert getattr(ref, f).shape == (B, 3)
        for f in YAW_CHAIN:
            assert getattr(ref, f).shape == (B,)
        assert ref.packed().shape == (B, 18)


def test_helix_radius_array_is_a_batch_of_helices():
    radii = np.array([0.0, 1.0, 2.5, 5.0])
    W, c = 1.3, 0.4
    batch = Helix(radius=radii, rate=W, climb=c)
    assert batch.batch_size == radii.size
    for t in (0.0, 0.8, 3.3):
        ref = batch(t)
        assert ref.p.shape == (radii.size, 3)
        for i, r in enumerate(radii):
            single = Helix(radius=r, rate=W, climb=c)(t)
            for f in Reference.__dataclass_fields__:
                np.testing.assert_array_equal(getattr(ref, f)[i], getattr(single, f)[0])
        # geometry: distance from the axis r, speed sqrt(r^2 W^2 + c^2), centripetal acceleration r W^2
        np.testing.assert_allclose(np.linalg.norm(ref.p[:, :2], axis=1), radii, rtol=4 * EPS, atol=0)
        np.testing.assert_allclose(np.linalg.norm(ref.v, axis=1), np.hypot(radii * W, c), rtol=4 * EPS)
        np.testing.assert_allclose(np.linalg.norm(ref.a, axis=1), radii * W**2, rtol=4 * EPS, atol=0)
        np.testing.assert_allclose(ref.p[:, 2], c * t, rtol=4 * EPS, atol=0)


@pytest.mark.parametrize("yaw", ["tangent", -0.4])
def test_helix_tilt_is_the_tilt_of_the_flat_attitude(yaw):
    # tilt = angle between the body z axis of the attitude realising the reference and the world z axis
    r = np.array([0.5, 5.0, 5.0, 2.0, 8.0])
    W = np.array([1.0, 1.0, -1.0, 2.0, 1.5])
    traj = Helix(r, W, climb=0.5, yaw=yaw)
    for t in (0.0, 1.1, 6.0):
        ref = traj(t)
        d = desired_attitude(ref.a, ref.j, ref.s, ref.psi, ref.psi_dot, ref.psi_ddot, 1.2, G)
        tilt = np.arccos(np.clip(d.R[:, 2, 2], -1.0, 1.0))
        # arccos loses precision near 0; tilts here are >= 0.025 rad, where its condition number is ~1/sin(tilt)
        np.testing.assert_allclose(tilt, helix_tilt(r, W, G), rtol=0, atol=1e-12)
    # the figure in the docstring: 5 m at 1 rad/s tilts by atan(5 / 9.81) ~ 27 deg
    assert np.degrees(helix_tilt(5.0, 1.0, G)) == pytest.approx(np.degrees(np.arctan(5.0 / G)), rel=1e-14)


def test_helix_rate_for_tilt_inverts_helix_tilt():
    # W = sqrt(g tan(tilt) / r) is the rate whose tilt atan(r W^2 / g) is tilt, over tilts from level to
    # steep and radii from 0.2 to 20 m (speeds r W from ~0 to ~45 m/s); a few ulps of tan, sqrt and atan2
    tilt = np.radians(np.array([0.0, 0.5, 5.0, 27.0, 45.0, 60.0, 80.0, 89.0]))[:, None]
    r = np.array([0.2, 1.0, 5.0, 20.0])[None, :]
    W = helix_rate_for_tilt(tilt, r, G)
    np.testing.assert_allclose(helix_tilt(r, W, G), np.broadcast_to(tilt, W.shape), rtol=1e-14, atol=1e-15)
    # the figure of helix_tilt's docstring the other way: 27.0 deg on 5 m is about 1 rad/s
    assert float(helix_rate_for_tilt(np.arctan(5.0 / G), 5.0, G)) == pytest.approx(1.0, rel=1e-14)


@pytest.mark.parametrize("tilt, radius", [(np.pi / 2, 5.0), (-0.1, 5.0), (float("nan"), 5.0), (0.3, 0.0)])
def test_helix_rate_for_tilt_rejects_tilts_no_level_helix_has(tilt, radius):
    with pytest.raises(ParameterError, match="tilt|radius"):
        helix_rate_for_tilt(tilt, radius, G)


def test_tangent_yaw_points_along_the_horizontal_velocity():
    for W in (1.0, -0.6):
        traj = Helix(4.0, W, 0.3, phase=0.2, yaw="tangent")
        for t in (0.0, 2.0, 7.5):
            ref = traj(t)
            heading = np.arctan2(ref.v[0, 1], ref.v[0, 0])
            assert abs(np.angle(np.exp(1j * (ref.psi[0] - heading)))) < 1e-12
            assert ref.psi_dot[0] == W and ref.psi_ddot[0] == 0.0


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: Helix(radius=-1.0), "radius"),
        (lambda: Helix(radius=np.nan), "radius"),
        (lambda: Helix(radius=[1.0, -0.1]), "radius"),
        (lambda: Helix(rate=np.inf), "rate"),
        (lambda: Helix(climb=np.nan), "climb"),
        (lambda: Helix(phase=np.nan), "phase"),
        (lambda: Helix(centre=(0.0, np.nan, 0.0)), "centre"),
        (lambda: Helix(centre=(0.0, 0.0)), "centre"),
        (lambda: Helix(yaw="sideways"), "yaw"),
        (lambda: Helix(yaw=np.nan), "yaw"),
        (lambda: Circle(radius=-2.0), "radius"),
        (lambda: Lissajous(amplitude=(np.nan, 1.0, 0.0)), "amplitude"),
        (lambda: Lissajous(rate=(1.0, 2.0)), "rate"),
        (lambda: Lissajous(phase_y=np.inf), "phase_y"),
        (lambda: Hover(centre=(np.nan, 0.0, 0.0)), "centre"),
        (lambda: Hover(psi=np.inf), "psi"),
    ],
)
def test_bad_trajectory_parameters_raise_parameter_error(make, name):
    with pytest.raises(ParameterError) as info:
        make()
    assert info.value.name == name


def test_mismatched_helix_parameter_batches_raise_parameter_error():
    with pytest.raises(ParameterError):
        Helix(radius=[1.0, 2.0], rate=[1.0, 2.0, 3.0])


_TABULATED = {
    "hover": lambda: Hover(centre=[[0.0, 1.0, 2.0], [3.0, -1.0, 0.5]], psi=[0.3, -1.0]),
    "helix": lambda: Helix(radius=[5.0, 2.0, 0.5], rate=[1.0, -0.7, 2.0], climb=0.5, phase=[0.0, 1.0, -2.0]),
    "helix-fixed-yaw": lambda: Helix(radius=3.0, rate=1.5, yaw=0.4),
    "circle": lambda: Circle(radius=[1.0, 2.0], rate=0.8),
    "lissajous": lambda: Lissajous(amplitude=[[2.0, 1.0, 0.5], [1.0, 1.0, 0.0]], rate=(0.5, 1.0, 0.25)),
}


@pytest.mark.parametrize("name", sorted(_TABULATED))
def test_tabulate_rows_are_the_references_of_call(name):
    """tabulate(times)[k] is trajectory(times[k]).packed(), bit for bit, whatever the number of times."""
    traj = _TABULATED[name]()
    times = np.linspace(0.0, 7.3, 41)
    table = traj.tabulate(times)
    assert table.shape == (41, traj.batch_size, 18)
    for k, t in enumerate(times):
        assert np.array_equal(table[k], traj(float(t)).packed())
        assert np.array_equal(table[k], traj.tabulate(np.array([t]))[0])
    # the same numbers in blocks of any length (the closed loops tabulate block by block)
    assert np.array_equal(np.concatenate([traj.tabulate(times[:7]), traj.tabulate(times[7:])]), table)


@pytest.mark.parametrize("times", [np.array([[0.0, 1.0]]), np.array([0.0, np.nan]), np.array([np.inf])])
def test_tabulate_rejects_bad_times(times):
    with pytest.raises(ParameterError, match="times"):
        Helix().tabulate(times)


def test_reference_from_packed_inverts_packed():
    ref = Helix(radius=[1.0, 2.0])(0.7)
    back = Reference.from_packed(ref.packed())
    for f in ref.__dataclass_fields__:
        assert np.array_equal(getattr(back, f), getattr(ref, f))
    with pytest.raises(ValueError, match="18"):
        Reference.from_packed(np.zeros((2, 17)))
