"""Facts about the vehicle parameter object: allocation, hover, TOML form, validation."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fbl import cli
from fbl.dynamics.presets import PRESETS, preset
from fbl.dynamics.vehicle import Vehicle
from fbl.dynamics.vehicle_toml import from_toml, load_vehicle, to_toml
from fbl.errors import ParameterError

EPS = np.finfo(float).eps
E3 = np.array([0.0, 0.0, 1.0])


def _wrench_from_first_principles(veh: Vehicle, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Thrust k_f w^2 along +z_body at r_i: T = sum f_i, M = sum r_i x f_i e3 - sum d_i k_m w_i^2 e3."""
    w2 = np.asarray(w, float) ** 2
    f = veh.k_f * w2
    M = np.einsum("...ni->...i", np.cross(veh.rotor_positions, f[..., None] * E3))
    M = M - (veh.k_m * (w2 @ veh.rotor_directions))[..., None] * E3
    return f.sum(-1), M


def _quad(**kw) -> Vehicle:
    base = dict(
        name="q", mass=1.0, inertia=np.diag([0.01, 0.01, 0.018]),
        rotor_positions=[[0.2, 0, 0], [0, 0.2, 0], [-0.2, 0, 0], [0, -0.2, 0]],
        rotor_directions=[1, -1, 1, -1], k_f=1e-5, k_m=2e-7,
    )
    base.update(kw)
    return Vehicle(**base)


def _same_parameters(a: Vehicle, b: Vehicle) -> None:
    """Every parameter the TOML form carries (a documented hover speed is a check, not a parameter: not printed)."""
    assert a.name == b.name
    assert a.notes == b.notes
    assert a.source == b.source
    for f in ("mass", "gravity", "k_f", "k_m", "rotor_inertia", "motor_time_constant", "motor_torque_max",
              "max_rotor_speed"):
        assert getattr(a, f) == getattr(b, f), f
    for f in ("inertia", "rotor_positions", "rotor_directions"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    np.testing.assert_array_equal(a.allocation, b.allocation)


# ---------------------------------------------------------------------------- allocation
@pytest.mark.parametrize("name", list(PRESETS))
def test_wrench_is_sum_of_rotor_forces_and_drag_torques(name):
    veh = preset(name)
    rng = np.random.default_rng(1)
    w = veh.hover_speeds() * rng.uniform(0.5, 1.5, size=(10, veh.n_rotors))
    T, M = veh.wrench(w)
    T_ref, M_ref = _wrench_from_first_principles(veh, w)
    assert T.shape == (10,) and M.shape == (10, 3)
    np.testing.assert_allclose(T, T_ref, rtol=1e-14)
    np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-14 * np.max(np.abs(T_ref)))


def test_roll_pitch_yaw_signs():
    """Body x forward, y left, z up: speeding up the +y rotor rolls +x; the +x rotor pitches -y;
    a +1 (counter-clockwise seen from above) rotor yaws the frame the other way."""
    veh = preset("paper")  # plus layout: rotors on +x, +y, -x, -y
    np.testing.assert_allclose(veh.rotor_positions[:, :2], 0.225 * np.array([[1, 0], [0, 1], [-1, 0], [0, -1]]),
                               atol=1e-12)
    h = veh.hover_speeds()
    for i, (axis, sign) in enumerate([(1, -1), (0, +1), (1, +1), (0, -1)]):
        w = h.copy()
        w[i] *= 1.01
        _, M = veh.wrench(w[None])
        assert np.sign(M[0, axis]) == sign
        assert np.sign(M[0, 2]) == -veh.rotor_directions[i]


@pytest.mark.parametrize("name", ["paper", "paper-x", "crazyflie"])
def test_quad_allocation_round_trip_is_exact(name):
    veh = preset(name)
    rng = np.random.default_rng(2)
    w = veh.hover_speeds() * rng.uniform(0.3, 1.7, size=(50, 4))
    back = veh.rotor_speeds(*veh.wrench(w))
    # A is 4x4 invertible; the round trip loses ~cond(A) eps in w^2 and half that in w
    tol = 10 * np.linalg.cond(veh.allocation) * EPS
    np.testing.assert_allclose(back, w, rtol=tol)


def test_hexa_allocation_is_minimum_norm_and_realises_the_wrench():
    veh = preset("hexa")
    rng = np.random.default_rng(3)
    A = veh.allocation
    T = veh.weight * rng.uniform(0.7, 1.3, size=30)
    M = rng.uniform(-0.3, 0.3, size=(30, 3))
    w = veh.rotor_speeds(T, M)
    assert w.shape == (30, 6)
    w2 = veh.rotor_speeds_squared(T, M)
    assert np.all(w2 > 0), "the test wrenches are feasible (no clipping)"
    T2, M2 = veh.wrench(w)
    tol = 10 * np.linalg.cond(A) * EPS
    np.testing.assert_allclose(T2, T, rtol=tol)
    np.testing.assert_allclose(M2, M, rtol=0, atol=tol * np.max(T))
    # minimum norm: w^2 has no component in the null space of A (it lies in the row space of A)
    U, s, Vt = np.linalg.svd(A)
    null = Vt[4:]  # (2, 6)
    np.testing.assert_allclose(w2 @ null.T, 0.0, rtol=0, atol=tol * np.max(np.abs(w2)))


def test_infeasible_wrench_is_clipped_not_nan():
    veh = preset("paper")
    w = veh.rotor_speeds(np.array([0.1]), np.array([[5.0, 0.0, 0.0]]))  # far more roll than thrust allows
    assert np.all(np.isfinite(w)) and np.all(w >= 0)
    assert np.any(veh.rotor_speeds_squared(np.array([0.1]), np.array([[5.0, 0.0, 0.0]])) < 0)


@settings(derandomize=True, max_examples=50, deadline=None)
@given(
    mass=st.floats(0.02, 10.0),
    arm=st.floats(0.03, 0.6),
    arm_jitter=st.lists(st.floats(0.8, 1.25), min_size=4, max_size=4),
    phase=st.floats(-np.pi, np.pi),
    ang_jitter=st.lists(st.floats(-0.3, 0.3), min_size=4, max_size=4),
    first_dir=st.sampled_from([-1, 1]),
    k_f=st.floats(1e-9, 1e-4),
    drag_ratio=st.floats(0.005, 0.05),
    spread=st.lists(st.floats(0.4, 1.6), min_size=4, max_size=4),
)
def test_allocation_round_trip_random_quads(mass, arm, arm_jitter, phase, ang_jitter, first_dir, k_f, drag_ratio,
                                            spread):
    ang = phase + np.pi / 2 * np.arange(4) + np.array(ang_jitter)
    r = arm * np.array(arm_jitter)
    pos = np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros(4)], axis=1)
    dirs = first_dir * np.array([1, -1, 1, -1])
    veh = Vehicle(name="h", mass=mass, inertia=np.diag([1.0, 1.0, 1.8]) * mass * arm**2 / 4,
                  rotor_positions=pos, rotor_directions=dirs, k_f=k_f, k_m=drag_ratio * k_f)
    w = math.sqrt(veh.weight / (4 * k_f)) * np.array(spread)
    T, M = veh.wrench(w[None])
    T_ref, M_ref = _wrench_from_first_principles(veh, w[None])
    np.testing.assert_allclose(T, T_ref, rtol=1e-13)
    back = veh.rotor_speeds(T, M)[0]
    # Relative error in w^2 is bounded by ~cond(A) eps (forward and inverse map); sqrt halves it.
    tol = 20 * np.linalg.cond(veh.allocation) * EPS
    np.testing.assert_allclose(back, w, rtol=tol)


# ---------------------------------------------------------------------------- hover
@pytest.mark.parametrize("name", [n for n in PRESETS if preset(n).hover_speed_documented is not None])
def test_preset_hovers_at_documented_speed(name):
    veh = preset(name)
    h = veh.hover_speeds()
    assert h.shape == (veh.n_rotors,)
    # the documented speed is given to ~5 significant figures for the paper quads (476.05 rad/s)
    np.testing.assert_allclose(h, veh.hover_speed_documented, rtol=1e-9)
    T, M = _wrench_from_first_principles(veh, h[None])
    np.testing.assert_allclose(T, veh.mass * veh.gravity, rtol=1e-13)
    # torque: sums of terms of size k_f l w^2 cancelling to zero: rounding ~ eps * T * arm
    np.testing.assert_allclose(M, 0.0, rtol=0, atol=1e-13 * veh.weight * np.max(veh.arm_lengths()))


def test_paper_presets_match_the_papers_input(paper_x):
    """Notes: the paper's input u ~ 476 rad/s is near hover, so m / k_f ~ 9.24e4 (m g = 4 k_f 476^2)."""
    for name in ("paper", "paper-x"):
        veh = preset(name)
        assert veh.mass / veh.k_f == pytest.approx(4 * 476.05**2 / 9.81, rel=1e-12)
        assert veh.mass / veh.k_f == pytest.approx(9.24e4, rel=2e-3)
        assert veh.k_m / veh.k_f == pytest.approx(0.0237, rel=1e-12)
        np.testing.assert_allclose(veh.arm_lengths(), 0.225, rtol=1e-12)
        np.testing.assert_array_equal(veh.inertia, np.diag([0.0131, 0.0131, 0.0234]))
        assert "ASSUMED" in veh.notes
    x = paper_x.rotor_positions
    np.testing.assert_allclose(np.abs(x[:, 0]), np.abs(x[:, 1]), atol=1e-12)  # X layout: on the diagonals


# ---------------------------------------------------------------------------- TOML
def _full_inertia_vehicle() -> Vehicle:
    rng = np.random.default_rng(4)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    J = Q @ np.diag([0.021, 0.025, 0.04]) @ Q.T
    return preset("hexa").replace(name="skewed hexa", inertia=J, notes='line one\nwith "quotes" and a \\ backslash',
                                  hover_speed_documented=None, gravity=9.80665)


@pytest.mark.parametrize("make", [*[lambda n=n: preset(n) for n in PRESETS], _full_inertia_vehicle],
                         ids=[*PRESETS, "full-inertia"])
def test_toml_round_trip_is_exact(make):
    veh = make()
    text = to_toml(veh)
    tomllib.loads(text)  # valid TOML
    back = from_toml(text)
    _same_parameters(veh, back)
    assert to_toml(back) == text


def test_full_inertia_vehicle_really_has_off_diagonal_terms():
    J = _full_inertia_vehicle().inertia
    assert np.min(np.abs(J[np.triu_indices(3, 1)])) > 1e-4
    np.testing.assert_array_equal(J, J.T)


def test_toml_round_trip_name_with_quote_and_backslash():
    veh = preset("paper").replace(name='my "fast" quad \\ v2')
    _same_parameters(veh, from_toml(to_toml(veh)))


def test_load_vehicle_from_file(tmp_path):
    veh = _full_inertia_vehicle()
    path = tmp_path / "v.toml"
    path.write_text(to_toml(veh))
    _same_parameters(veh, load_vehicle(path))
    _same_parameters(veh, load_vehicle(str(path)))
    assert load_vehicle(veh) is veh
    _same_parameters(load_vehicle("crazyflie"), preset("crazyflie"))


@pytest.mark.parametrize("name", ["paper-x", "hexa"])
def test_cli_vehicle_prints_toml_that_parses_back(name, capsys):
    assert cli.main(["vehicle", name]) == 0
    out = capsys.readouterr().out
    _same_parameters(from_toml(out), preset(name))


def test_cli_vehicle_default_is_paper_x(paper_x, capsys):
    assert cli.main(["vehicle"]) == 0
    _same_parameters(from_toml(capsys.readouterr().out), paper_x)


def test_cli_vehicle_bad_file_reports_the_file(tmp_path, capsys):
    bad = tmp_path / "broken.toml"
    bad.write_text("mass = = 1\n")
    assert cli.main(["vehicle", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "TOML" in err


def test_cli_vehicle_unknown_preset(capsys):
    assert cli.main(["vehicle", "no-such-drone"]) == 2
    err = capsys.readouterr().err
    assert "no-such-drone" in err and "paper-x" in err


# ---------------------------------------------------------------------------- validation
def _expect(match_name: str, match_valid: str, **kw):
    with pytest.raises(ParameterError) as exc:
        _quad(**kw)
    msg = str(exc.value)
    assert match_name in exc.value.name, msg
    assert match_valid in msg, msg
    return exc.value


@pytest.mark.parametrize("mass", [0.0, -1.0])
def test_nonpositive_mass(mass):
    _expect("mass", "> 0", mass=mass)


@pytest.mark.parametrize("mass", [float("nan"), float("inf"), -float("inf")])
def test_nonfinite_mass(mass):
    _expect("mass", "finite", mass=mass)


def test_non_numeric_mass():
    _expect("mass", "real number", mass="heavy")


@pytest.mark.parametrize("field,value,valid", [
    ("gravity", 0.0, "> 0"), ("k_f", -1e-5, "> 0"), ("k_m", -1e-7, ">= 0"), ("rotor_inertia", -1e-6, ">= 0"),
    ("k_f", float("nan"), "finite"),
])
def test_other_scalar_ranges(field, value, valid):
    _expect(field, valid, **{field: value})


def test_inertia_not_symmetric():
    J = np.diag([0.01, 0.01, 0.018])
    J[0, 1] = 1e-3
    _expect("inertia", "symmetric", inertia=J)


def test_inertia_not_positive_definite():
    _expect("inertia", "positive definite", inertia=np.diag([0.01, 0.02, -0.005]))
    _expect("inertia", "positive definite", inertia=np.diag([0.01, 0.0, 0.01]))
    # symmetric with positive diagonal but an indefinite off-diagonal coupling
    _expect("inertia", "positive definite", inertia=np.array([[0.01, 0.02, 0], [0.02, 0.01, 0], [0, 0, 0.015]]))


def test_inertia_triangle_inequality():
    """Principal moments of a real body obey I1 + I2 >= I3 (a thin disc has Izz = Ixx + Iyy exactly)."""
    _expect("inertia", "triangle inequality", inertia=np.diag([0.01, 0.01, 0.021]))
    _quad(inertia=np.diag([0.01, 0.01, 0.02]))  # the limiting flat plate is allowed
    # the test is on principal moments, not the diagonal: rotate a bad diagonal
    c, s = np.cos(0.5), np.sin(0.5)
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    J = Rx @ np.diag([0.05, 0.01, 0.01]) @ Rx.T
    _expect("inertia", "triangle inequality", inertia=0.5 * (J + J.T))


def test_inertia_wrong_shape_and_nan():
    _expect("inertia", "3x3", inertia=np.eye(2))
    _expect("inertia", "finite", inertia=np.diag([0.01, np.nan, 0.02]))


def test_fewer_than_four_rotors():
    e = _expect("rotor", "at least 4", rotor_positions=[[0.2, 0, 0], [-0.1, 0.17, 0], [-0.1, -0.17, 0]],
                rotor_directions=[1, -1, 1])
    assert e.value == 3


def test_rotors_on_a_line_are_rank_deficient():
    pos = [[0.3, 0, 0], [0.1, 0, 0], [-0.1, 0, 0], [-0.3, 0, 0]]  # no roll authority
    e = _expect("rotor layout", "rank 4", rotor_positions=pos)
    assert "singular values" in str(e)


def test_all_rotors_same_direction_has_no_yaw_authority():
    _expect("rotor layout", "rank 4", rotor_directions=[1, 1, 1, 1])


def test_zero_drag_has_no_yaw_authority():
    _expect("rotor layout", "rank 4", k_m=0.0)


@pytest.mark.parametrize("dirs", [[1, -1, 1, 0], [1, -1, 2, -1], [1, -1, 1], [0.5, -1, 1, -1]])
def test_directions_must_be_plus_minus_one(dirs):
    _expect("rotor_directions", "+1 or -1", rotor_directions=dirs)


def test_positions_must_be_n_by_3():
    _expect("rotor_positions", "(n, 3)", rotor_positions=[[0.2, 0], [0, 0.2], [-0.2, 0], [0, -0.2]])


def test_empty_name():
    _expect("name", "non-empty", name="")


def test_vehicle_is_read_only():
    veh = preset("paper")
    with pytest.raises(ValueError):
        veh.inertia[0, 0] = 1.0
    with pytest.raises(ValueError):
        veh.allocation[0, 0] = 1.0


# ---------------------------------------------------------------------------- TOML errors
_GOOD = to_toml(preset("paper"))


def test_toml_syntax_error_names_the_file(tmp_path):
    path = tmp_path / "bad_syntax.toml"
    path.write_text(_GOOD.replace("mass = ", "mass == ", 1))
    with pytest.raises(ParameterError) as exc:
        load_vehicle(path)
    assert str(path) in str(exc.value) and "valid TOML" in str(exc.value)
    with pytest.raises(ParameterError, match="myfile.toml"):
        from_toml("[[rotor]\n", source="myfile.toml")


@pytest.mark.parametrize("field", ["name", "mass", "inertia", "k_f", "k_m", "rotor"])
def test_toml_missing_field(field):
    lines = _GOOD.splitlines()
    if field == "rotor":
        text = "\n".join(ln for ln in lines[: lines.index("[[rotor]]")])
    else:
        text = "\n".join(ln for ln in lines if not ln.startswith(f"{field} ="))
    with pytest.raises(ParameterError) as exc:
        from_toml(text, source="v.toml")
    assert f"field {field}" in str(exc.value) and "v.toml" in str(exc.value) and "missing" in str(exc.value)


def test_toml_missing_rotor_key():
    text = _GOOD.replace("direction = -1", "", 1)
    with pytest.raises(ParameterError, match=r"rotor\[1\]\.direction"):
        from_toml(text, source="v.toml")


def test_toml_unknown_rotor_field():
    text = _GOOD.replace("direction = -1", "direction = -1\nthrust_coefficient = 2e-5", 1)
    with pytest.raises(ParameterError) as exc:
        from_toml(text, source="v.toml")
    msg = str(exc.value)
    assert "rotor[1].thrust_coefficient" in msg and "position" in msg and "v.toml" in msg


@pytest.mark.parametrize("value,valid", [("-5.0", "> 0"), ('"fast"', "real number"), ("nan", "finite")])
def test_toml_bad_hover_speed(value, valid):
    with pytest.raises(ParameterError) as exc:
        from_toml(_GOOD.replace("gravity =", f"hover_speed = {value}\ngravity =", 1), source="v.toml")
    assert "hover_speed" in str(exc.value) and valid in str(exc.value)


def test_toml_unknown_field():
    with pytest.raises(ParameterError) as exc:
        from_toml('colour = "red"\n' + _GOOD, source="v.toml")
    assert "colour" in str(exc.value) and "mass" in str(exc.value)  # names the field and lists the valid ones


@pytest.mark.parametrize("old,new", [
    ("inertia = [[0.0131, 0, 0]", 'inertia = [["a", 0, 0]'),
    ("inertia = [[0.0131, 0, 0]", "inertia = [[0.0131, 0]"),  # ragged
    ("position = [0.225, 0, 0]", 'position = [0.225, "x", 0]'),
])
def test_toml_non_numeric_arrays(old, new):
    assert old in _GOOD
    with pytest.raises(ParameterError) as exc:
        from_toml(_GOOD.replace(old, new, 1), source="v.toml")
    msg = str(exc.value)
    assert "v.toml" in msg and ("numeric" in msg or "array of numbers" in msg)  # names what a valid value is
    assert ("inertia" in msg) if "inertia" in old else ("rotor" in msg)


@pytest.mark.parametrize("old,new,field,valid", [
    ("mass = 1.2", "mass = -1.2", "mass", "> 0"),
    ("mass = 1.2", "mass = nan", "mass", "finite"),
    ("mass = 1.2", "mass = inf", "mass", "finite"),
    ("mass = 1.2", 'mass = "1.2kg"', "mass", "real number"),
    ("direction = -1", "direction = 3", "rotor_directions", "+1 or -1"),
    ("inertia = [[0.0131, 0, 0]", "inertia = [[0.0131, 0.001, 0]", "inertia", "symmetric"),
])
def test_toml_bad_values_name_source_and_field(old, new, field, valid):
    assert old in _GOOD
    with pytest.raises(ParameterError) as exc:
        from_toml(_GOOD.replace(old, new, 1), source="v.toml")
    msg = str(exc.value)
    assert "v.toml" in msg and field in msg and valid in msg, msg


def test_a_deep_copy_of_a_controller_shares_its_immutable_vehicle_and_its_read_only_arrays():
    """The step loop's twins deep-copy the controller; the vehicle (frozen, arrays read-only) is shared, so the
    kernels see the same read-only arrays from flight and twin (a copy was writable: numba compiled every kernel the
    controller reaches a second time for it)."""
    import copy

    from fbl.control.controller import Controller, Gains

    v = preset("crazyflie")
    c = Controller(v, Gains(), "cel")
    twin = copy.deepcopy(c)
    assert copy.copy(v) is v and twin.vehicle is v
    k = twin.vehicle.kernel_arrays()
    assert not any(a.flags.writeable for a in (k.J, k.A, k.A_pinv, k.dirs))
    assert twin.xi is not c.xi  # the controller's own state is still copied
