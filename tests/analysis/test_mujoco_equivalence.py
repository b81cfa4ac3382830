"""Open-loop equivalence against MuJoCo (paper Tables 3-4), short horizon (60 s table: docs/mujoco_equivalence.md).

N-E and c-E-L agree with the MuJoCo multibody plant to a floor set by what the
models leave out (the rotor reaction torque, J_r sum_i d_i dw_i/dt) and by
the plant's zero-order hold of the input (O(h^2)); E-L is orders of magnitude worse.
"""

from __future__ import annotations

import json
import math

import pytest

from fbl.analysis.equivalence import QUANTITIES, REFERENCES, equivalence_study

pytestmark = [pytest.mark.mujoco]

HORIZON = 3.0
STEPS = (0.01, 0.001)


@pytest.fixture(scope="module")
def study() -> dict:
    return equivalence_study("paper-x", "bounded", HORIZON, STEPS, "ode3", reference="mujoco")


def test_mujoco_is_a_registered_reference() -> None:
    assert "mujoco" in REFERENCES and "ne" in REFERENCES


def test_summary_has_the_ne_reference_shape_plus_ne(study: dict) -> None:
    ne_ref = equivalence_study("paper-x", "bounded", 0.1, STEPS, "ode3")
    assert set(study) == set(ne_ref)
    assert study["reference"] == "mujoco" and ne_ref["reference"] == "ne"
    assert list(study["rmse"]) == ["ne", "el", "cel"] and list(ne_ref["rmse"]) == ["el", "cel"]
    assert set(study["runs"]) == {"mujoco", "ne", "el", "cel"}
    for m in study["rmse"]:
        assert set(study["rmse"][m]) == set(QUANTITIES)
        assert all(len(v) == len(STEPS) for v in study["rmse"][m].values())
    assert all(r["status"] == "completed" for runs in study["runs"].values() for r in runs)


def test_ne_and_cel_agree_with_mujoco_and_el_does_not(study: dict) -> None:
    r = study["rmse"]
    for i in range(len(STEPS)):
        for k in QUANTITIES:
            ne, cel, el = r["ne"][k][i], r["cel"][k][i], r["el"][k][i]
            assert cel < 3e-5, (k, STEPS[i], cel)  # measured <= 1.3e-5 (p_dot at 10 ms)
            assert cel == pytest.approx(ne, rel=0.05), (k, STEPS[i])  # c-E-L is N-E rewritten
            assert math.log10(el / cel) > 2.5, (k, STEPS[i], el, cel)  # measured 3.1 .. 4.2 orders at 3 s


def test_floor_is_the_rotor_dynamics_and_the_input_hold(paper_x) -> None:
    """Without rotor inertia the residual falls ~h^2 (the plant's ZOH of the input); with it, it does not."""
    v0 = paper_x.replace(rotor_inertia=0.0, name="paper-x-jr0")
    s0 = equivalence_study(v0, "bounded", HORIZON, STEPS, "ode3", reference="mujoco")
    for k in QUANTITIES:
        drop = s0["rmse"]["cel"][k][0] / s0["rmse"]["cel"][k][1]
        assert 70 < drop < 140, (k, drop)  # 10x smaller step, ~100x smaller error


def test_cli_json(capsys: pytest.CaptureFixture[str]) -> None:
    from fbl.cli import main

    assert main(["equivalence", "--reference", "mujoco", "--horizon", "0.2", "--step", "0.01", "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["reference"] == "mujoco" and set(obj["rmse"]) == {"ne", "el", "cel"}
