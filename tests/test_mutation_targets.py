"""tools/mutate.py stays runnable: every mutation it lists still applies to the source, exactly once.

The mutation check itself (a pytest run per mutation in a temporary copy) is too slow for CI; see
docs/mutation.md.  What CI can check cheaply is that the list has not rotted: each mutation's text occurs once
in its file, the mutated text differs, and every test the check runs exists.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("fbl_mutate", ROOT / "tools" / "mutate.py")
mutate = importlib.util.module_from_spec(_spec)
sys.modules["fbl_mutate"] = mutate  # dataclasses look their module up while the class is built
_spec.loader.exec_module(mutate)


@pytest.mark.parametrize("m", mutate.MUTATIONS, ids=lambda m: m.name)
def test_mutation_applies_once_and_changes_the_source(m):
    text = (ROOT / m.path).read_text()
    assert text.count(m.old) == 1, f"{m.name}: update tools/mutate.py, its target text moved"
    assert m.new != m.old
    for nodeid in m.tests:
        assert (ROOT / nodeid.split("::")[0]).is_file(), nodeid


def test_the_list_covers_every_physics_module():
    touched = {m.path for m in mutate.MUTATIONS}
    # the compensations, kinematics, models and controller kernels live in the kernel layer (fbl/kernels)
    assert {"fbl/kernels/control.py", "fbl/kernels/euler.py", "fbl/kernels/dynamics.py",
            "fbl/dynamics/vehicle.py", "fbl/sim/detector.py"} <= touched
    assert len({m.name for m in mutate.MUTATIONS}) == len(mutate.MUTATIONS)
