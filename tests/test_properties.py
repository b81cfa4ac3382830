"""Property-based tests (Hypothesis) of the public entry points.

Random vehicles, TOML texts, gains, Euler sequences, trajectories, time steps, plant states and command
lines either work or fail with the package's own error (:class:`fbl.errors.FblError`, usually its
:class:`~fbl.errors.ParameterError`): never an uncaught exception from deep inside numpy, numba or
MuJoCo, and never a NaN presented as a number (in a verdict, a table or JSON).

Every test is derandomized (the same examples on every run) and bounded in examples; the whole module
takes well under a minute on two cores.
"""

from __future__ import annotations

import io
import json
import math
import re
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fbl import kinematics as kin
from fbl import theory
from fbl.boundary import FlightSetup, fly_gains
from fbl.cli import main
from fbl.controller import Controller, Gains
from fbl.equivalence import equivalence_study, markdown_table
from fbl.errors import FblError
from fbl.inputs import read_rotor_csv
from fbl.results import to_jsonable
from fbl.stability import DetectorSettings
from fbl.vehicle import Vehicle, preset
from trajectories.shapes import Helix, Hover, Lissajous


def bounded(n: int, **kw):
    """Settings: derandomized, n examples, no deadline (numba and MuJoCo warm up on the first call)."""
    return settings(derandomize=True, max_examples=n, deadline=None, database=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much], **kw)


NAN_WORD = re.compile(r"\bnan\b|\binf\b", re.IGNORECASE)

# anything a user might pass for a number
wild = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(-1e3, 1e3),
    st.integers(-5, 5),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1.0, float("nan"), float("inf")]),
)
finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


def _no_nan_text(text: str) -> None:
    assert not NAN_WORD.search(text), f"NaN or inf shown as a number: {text!r}"


def _json_clean(obj) -> str:
    return json.dumps(to_jsonable(obj), allow_nan=False)


# ------------------------------------------------------------------ vehicles
@st.composite
def raw_vehicle_args(draw):
    n = draw(st.integers(2, 9))
    pos = draw(st.one_of(
        st.lists(st.lists(st.floats(-2, 2), min_size=3, max_size=3), min_size=n, max_size=n),
        st.lists(st.lists(wild, min_size=3, max_size=3), min_size=n, max_size=n),
        st.lists(st.lists(st.floats(-2, 2), min_size=2, max_size=4), min_size=n, max_size=n),
    ))
    dirs = draw(st.lists(st.one_of(st.sampled_from([1, -1]), wild), min_size=n - 1, max_size=n + 1))
    diag = draw(st.lists(st.one_of(st.floats(1e-6, 1.0), wild), min_size=3, max_size=3))
    off = draw(st.floats(-0.5, 0.5))
    inertia = np.diag(diag).tolist()
    if draw(st.booleans()):
        inertia[0][1] = off
        if draw(st.booleans()):
            inertia[1][0] = off
    return dict(name=draw(st.sampled_from(["v", "", "x y"])), mass=draw(st.one_of(st.floats(1e-3, 50), wild)),
                inertia=inertia, rotor_positions=pos, rotor_directions=dirs,
                k_f=draw(st.one_of(st.floats(1e-9, 1e-3), wild)), k_m=draw(st.one_of(st.floats(0, 1e-4), wild)),
                rotor_inertia=draw(st.one_of(st.floats(0, 1e-3), wild)), gravity=draw(st.one_of(st.just(9.81), wild)))


@bounded(200)
@given(raw_vehicle_args())
def test_vehicle_is_built_or_rejected_with_a_parameter_error(kwargs):
    try:
        v = Vehicle(**kwargs)
    except FblError:
        return
    w = v.hover_speeds()
    assert np.all(np.isfinite(w)) and np.all(w >= 0)
    assert np.all(np.isfinite(v.allocation))
    again = Vehicle.from_toml(v.to_toml(), source="roundtrip")
    assert again.as_dict() == v.as_dict()


TOML = preset("paper-x").to_toml()
TOML_LINES = TOML.splitlines()


@bounded(150)
@given(st.lists(st.tuples(st.integers(0, len(TOML_LINES) - 1),
                          st.sampled_from(["delete", "garble", "value", "duplicate", "unknown"]),
                          st.text(max_size=12)), min_size=1, max_size=3))
def test_malformed_vehicle_toml_is_a_parameter_error_naming_the_source(edits):
    lines = list(TOML_LINES)
    for i, kind, text in edits:
        i = min(i, len(lines) - 1)
        if kind == "delete":
            del lines[i]
        elif kind == "garble":
            lines[i] = lines[i][: len(lines[i]) // 2] + text
        elif kind == "value" and "=" in lines[i]:
            lines[i] = lines[i].split("=")[0] + "= " + (text or '""')
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        else:
            lines.insert(i, "zz_unknown = 1")
        if not lines:
            lines = [""]
    text = "\n".join(lines) + "\n"
    try:
        Vehicle.from_toml(text, source="quad.toml")
    except FblError as exc:
        assert "quad.toml" in str(exc)


# ---------------------------------------------------------------- kinematics
@bounded(150)
@given(st.lists(st.lists(finite, min_size=3, max_size=3), min_size=1, max_size=4),
       st.one_of(st.sampled_from(kin.SEQUENCES), st.sampled_from(["zyx", "ZZX", "XYZW", "", "ZYZ "]),
                 st.text(max_size=4)))
def test_kinematics_of_finite_angles_are_finite_or_the_sequence_is_rejected(eta, seq):
    eta = np.array(eta)
    try:
        R = kin.rotation(eta, seq)
        Wm = kin.W(eta, seq)
        d = kin.det_W(eta, seq)
    except FblError:
        return
    assert np.all(np.isfinite(R)) and np.all(np.isfinite(Wm)) and np.all(np.isfinite(d))
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
    back = kin.euler_from_rotation(R, seq)
    assert np.all(np.isfinite(back))
    np.testing.assert_allclose(kin.rotation(back, seq), R, atol=1e-6)


# ----------------------------------------------------------------- gains
@bounded(150)
@given(st.dictionaries(st.sampled_from(["kp", "ki", "kd", "kp_pos", "kd_pos"]),
                       st.one_of(wild, st.lists(wild, min_size=0, max_size=3),
                                 st.lists(st.lists(st.floats(0, 1e4), min_size=2, max_size=4), min_size=1,
                                          max_size=3), st.sampled_from(["400", None, [[1.0, 2.0, 3.0]]]))))
def test_gains_are_built_or_rejected_with_a_parameter_error(kwargs):
    try:
        g = Gains(**kwargs)
    except FblError:
        return
    for arr in g.full(g.batch_size):
        assert arr.shape == (g.batch_size, 3) and np.all(np.isfinite(arr)) and np.all(arr >= 0)


# ---------------------------------------------------------- closed loop
@st.composite
def sane_vehicle(draw):
    n = draw(st.sampled_from([4, 6, 8]))
    arm = draw(st.floats(0.05, 0.6))
    mass = draw(st.floats(0.05, 10.0))
    ixx = draw(st.floats(1e-4, 0.2))
    iyy = ixx * draw(st.floats(0.5, 2.0))
    izz = (ixx + iyy) * draw(st.floats(0.5, 1.0))
    hover = draw(st.floats(200.0, 2000.0))
    k_f = mass * 9.81 / (n * hover ** 2)
    ang = draw(st.floats(0, 1)) * np.pi + 2 * np.pi * np.arange(n) / n
    pos = np.stack([arm * np.cos(ang), arm * np.sin(ang), np.zeros(n)], axis=1)
    return Vehicle(name="random", mass=mass, inertia=np.diag([ixx, iyy, izz]), rotor_positions=pos,
                   rotor_directions=(-1.0) ** np.arange(n), k_f=k_f, k_m=k_f * draw(st.floats(0.005, 0.05)),
                   rotor_inertia=draw(st.floats(0, 1e-4)))


trajectories = st.one_of(
    st.builds(Hover, centre=st.tuples(finite, finite, finite), psi=st.floats(-10, 10)),
    st.builds(Helix, radius=st.floats(0, 20), rate=st.floats(-3, 3), climb=st.floats(-3, 3),
              yaw=st.one_of(st.just("tangent"), st.floats(-4, 4))),
    st.builds(Lissajous, amplitude=st.tuples(st.floats(0, 5), st.floats(0, 5), st.floats(0, 2)),
              rate=st.tuples(st.floats(0, 2), st.floats(0, 2), st.floats(0, 2)), psi=st.floats(-4, 4)),
)
STATUSES = {"completed", "diverged", "non-finite state", "singular attitude"}


@bounded(60)
@given(vehicle=sane_vehicle(), traj=trajectories, seq=st.sampled_from(kin.SEQUENCES),
       comp=st.sampled_from(["el", "cel", "none"]),
       kp=st.floats(0, 2e3), ki=st.floats(0, 1e5), kd=st.floats(0, 200), kp_pos=st.floats(0, 20),
       kd_pos=st.floats(0, 20), timing=st.one_of(
           st.tuples(st.sampled_from([5e-4, 1e-3, 2e-3, 5e-3]), st.integers(1, 10)).map(lambda t: (1 / (t[0] * t[1]),
                                                                                                    t[0])),
           st.tuples(st.sampled_from([50.0, 333.0, 1000.0]), st.sampled_from([3e-3, 0.02, 0.07]))),
       integrator=st.sampled_from(["euler", "ode3", "rk4"]),
       duration=st.floats(0.01, 0.4), start=st.sampled_from(["reference", "rest"]),
       kick=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)),
       window=st.floats(0.01, 0.5))
def test_closed_loop_flies_or_fails_cleanly_and_shows_no_nan(vehicle, traj, seq, comp, kp, ki, kd, kp_pos, kd_pos,
                                                            timing, integrator, duration, start, kick, window):
    rate, plant_step = timing
    try:
        setup = FlightSetup(vehicle, traj, duration=duration, rate=rate, plant_step=plant_step,
                            integrator=integrator, sequence=seq, start=start, kick=kick,
                            detector=DetectorSettings(window=window))
        res = fly_gains(setup, Gains(kp=kp, ki=ki, kd=kd, kp_pos=kp_pos, kd_pos=kd_pos), comp)
    except FblError:
        return
    assert res.stable.dtype == bool and res.stable.shape == (1,)
    assert set(res.status) <= STATUSES
    assert np.all(np.isfinite(res.t_end)) and np.all(np.isfinite(res.max_error))
    for i in range(res.batch_size):
        line = res.summary(i)
        _no_nan_text(line)
        if res.status[i] != "completed":
            assert res.reason[i] and not res.stable[i]
    _json_clean({"stable": res.stable, "growth": res.growth_rate, "final": res.final_error, "max": res.max_error})


@pytest.mark.parametrize("duration", [1e300, 1e12, 1e9])
def test_fly_with_an_absurd_duration_is_a_parameter_error(duration):
    """A flight whose envelope would not fit in memory is refused up front, naming the duration and its bound."""
    from fbl.errors import ParameterError

    setup = FlightSetup(preset("paper-x"), Hover(), duration=duration)
    with pytest.raises(ParameterError, match=r"duration = .* expected a flight time in \(0, .*\] s") as err:
        fly_gains(setup, Gains(), "cel")
    assert err.value.name == "duration"


def test_a_shared_gain_set_survives_a_diverged_member():
    from fbl.simulation import fly, initial_state
    from plants.analytic import AnalyticPlant

    vehicle = preset("paper-x")
    helix = Helix(5.0, 1.0, 0.5)
    ctrl = Controller(vehicle, Gains(ki=15.5e3), ["el", "cel"])
    q0 = initial_state(helix, vehicle.mass, vehicle.gravity, kick=(0.02, 0.02, 0.02))
    res = fly(AnalyticPlant(vehicle, 2), ctrl, helix, 3.0, q0, fused=False)
    assert not res.stable[0] and res.stable[1]


# -------------------------------------------------------------- MuJoCo plant
@bounded(25)
@given(timestep=st.one_of(st.sampled_from([1e-4, 5e-4, 1e-3, 2e-3, 0.01]), wild),
       integrator=st.sampled_from(["RK4", "Euler", "implicit", "rk4"]),
       q0=st.lists(st.one_of(st.floats(-10, 10), wild), min_size=12, max_size=12),
       w=st.lists(st.one_of(st.floats(0, 3000), wild), min_size=4, max_size=4),
       dt_steps=st.one_of(st.integers(-1, 5), st.floats(-1, 5)),
       batch=st.integers(1, 3))
def test_mujoco_plant_steps_or_fails_cleanly(timestep, integrator, q0, w, dt_steps, batch):
    from plants.mujoco_plant import MujocoPlant

    vehicle = preset("paper-x")
    try:
        plant = MujocoPlant(vehicle, batch, timestep=timestep, integrator=integrator)
        plant.reset(np.array(q0))
        plant.step(np.tile(w, (batch, 1)), dt_steps * plant.timestep)
        q = plant.observe()
    except FblError:
        return
    assert q.shape == (batch, 12)
    bad = ~np.all(np.isfinite(q), axis=1)
    # a NaN row is only ever a member the plant marks diverged, with a message why
    assert np.array_equal(bad & ~plant.diverged, np.zeros(batch, bool))
    for i in np.flatnonzero(plant.diverged):
        assert plant.divergence_message(i)


# ------------------------------------------------------------ open-loop study
@bounded(30)
@given(horizon=st.one_of(st.floats(0.01, 0.5), wild), steps=st.lists(st.one_of(st.sampled_from([0.1, 0.05, 0.01,
                                                                                              0.003, 0.002]),
                                                                             wild), min_size=0, max_size=3),
       integrator=st.sampled_from(["euler", "ode3", "rk4", "rk45"]), seq=st.sampled_from(kin.SEQUENCES + ("QQQ",)),
       inp=st.sampled_from(["bounded", "paper", "chirp"]),
       vehicle=st.sampled_from(["paper-x", "paper", "hexa", "crazyflie", "nope"]))
def test_equivalence_study_runs_or_fails_cleanly_and_its_tables_show_no_nan(horizon, steps, integrator, seq, inp,
                                                                            vehicle):
    # known bug, pinned by test_equivalence_with_an_absurdly_small_step_is_a_parameter_error: no bound on
    # the number of steps (numpy's ValueError); beyond 2e4 steps per run the study is merely slow
    assume(not any(_finite_pos(h) and _finite_pos(horizon) and horizon / h > 2e4 for h in steps))
    try:
        s = equivalence_study(vehicle, inp, horizon=horizon, steps=steps, integrator=integrator, sequence=seq)
    except FblError:
        return
    json.dumps(s, allow_nan=False)
    _no_nan_text(markdown_table(s).replace("n/a", ""))
    for m, per in s["rmse"].items():
        for k, vals in per.items():
            assert all(v is None or (math.isfinite(v) and v >= 0) for v in vals), (m, k, vals)


def test_equivalence_with_an_absurdly_small_step_is_a_parameter_error():
    with pytest.raises(FblError):
        equivalence_study("paper-x", "bounded", horizon=0.5, steps=[1e-300], integrator="euler")


# ------------------------------------------------------------------ theory
@bounded(60)
@given(kp=wild, kd=wild, rate=st.one_of(st.floats(1e-3, 1e7), wild))
def test_theory_boundaries_are_positive_numbers_or_a_parameter_error(kp, kd, rate):
    # overflowing K_p K_d and sampled loops beyond float range are ParameterErrors (tests below)
    try:
        rh = theory.routh_hurwitz_boundary(kp, kd)
    except FblError:
        return
    assert math.isfinite(rh) and rh >= 0  # 0 where K_p K_d underflows
    assume(0 < rh < 1e12 and _finite_pos(rate) and 1e-3 <= rate <= 1e7)
    try:
        sb = theory.sampled_boundary(kp, kd, rate, rtol=1e-3)
    except FblError:
        return
    assert math.isfinite(sb) and sb > 0


def _finite_pos(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_routh_hurwitz_boundary_does_not_overflow_to_inf():
    try:
        value = theory.routh_hurwitz_boundary(369.0, 4.8717971134480106e305)
    except FblError:
        return
    assert math.isfinite(value), value


def test_sampled_boundary_at_an_absurd_rate_is_a_parameter_error():
    with pytest.raises(FblError):
        theory.sampled_boundary(1.0, 1.0, 1.1335016790577412e-152, rtol=1e-3)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_sampled_boundary_at_absurd_gains_is_a_parameter_error():
    with pytest.raises(FblError):
        theory.sampled_boundary(1e300, 1e10, 1000.0, rtol=1e-3)


# ------------------------------------------------------------------ CSV input
@bounded(120)
@given(st.lists(st.lists(st.one_of(st.sampled_from(["0", "0.1", "476", "-1", "nan", "inf", "", "t", "w1", " 2 "]),
                                   st.text(alphabet="0123456789.-e,\"x", max_size=6)), min_size=0, max_size=6),
                min_size=0, max_size=5))
def test_malformed_rotor_csv_is_a_parameter_error_naming_the_file(tmp_path_factory, rows):
    path = tmp_path_factory.mktemp("csv") / "rotors.csv"
    buf = io.StringIO()
    for r in rows:
        buf.write(",".join(r) + "\n")
    path.write_text(buf.getvalue())
    try:
        t, w = read_rotor_csv(path)
    except FblError as exc:
        assert str(path) in str(exc)
        return
    assert np.all(np.isfinite(t)) and np.all(np.diff(t) > 0) and np.all(w >= 0) and np.all(np.isfinite(w))


# ------------------------------------------------------------- command line
@st.composite
def fig3_flags(draw):
    """Mostly valid flags, with at most one of them replaced by a wild value."""
    flags = {"--kp": draw(st.floats(0, 2e3)), "--ki": draw(st.floats(0, 3e4)),
             "--rate": draw(st.sampled_from([100.0, 500.0, 1000.0])), "--duration": draw(st.floats(0.01, 0.3)),
             "--plant-step": draw(st.sampled_from([1e-3, 2e-3])), "--radius": draw(st.floats(0, 10)),
             "--helix-rate": draw(st.floats(-2, 2))}
    bad = draw(st.sampled_from([None, *flags]))
    if bad is not None:
        flags[bad] = draw(wild)
    # known bug, pinned by test_fly_with_an_absurd_duration_is_a_parameter_error: no bound on the ticks
    assume(not (_finite_pos(flags["--duration"]) and _finite_pos(flags["--rate"])
                and flags["--duration"] * flags["--rate"] > 1e6))
    argv = [tok for k, v in flags.items() for tok in (k, repr(float(v)))]
    argv += ["--sequence", draw(st.sampled_from(["ZYX", "xyz", "ZXZ", "YXY", "ABC"])),
             "--trajectory", draw(st.sampled_from(["helix", "hover"])),
             "--start", draw(st.sampled_from(["reference", "rest"]))]
    return argv


@bounded(12)
@given(fig3_flags())
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_fig3_command_exits_cleanly_and_prints_strict_json(flags):
    argv = ["fig3", "--plant", "analytic", "--no-files", "--json", "--quiet", *flags]
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse rejected a flag
            code = exc.code
    assert code in (0, 2), err.getvalue()
    assert "Traceback" not in err.getvalue()
    if code == 0:
        obj = json.loads(out.getvalue(), parse_constant=lambda c: pytest.fail(f"{c} in the JSON output"))
        assert set(obj) >= {"kp", "ki", "stable", "max_error_rad"}
    else:
        assert err.getvalue().startswith("fbl fig3: error:") or "usage:" in err.getvalue()
