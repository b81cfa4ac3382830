"""The kernel layer (fbl/kernels) stays a layer: it imports only numpy, numba, the standard library's typing and
enum (its named hand-overs, fbl/kernels/handover.py) and itself.  Read from the source
(no numba compile).  That it is the only place whose ``_``-names other modules may import is
tests/test_architecture.py's rule."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, [a.name for a in node.names], node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [], node.lineno


def foreign_imports(path: Path) -> list[str]:
    """The imports of the module at ``path`` from outside numpy, numba and the kernel layer, as ``line: module``."""
    return [f"{line}: {module}" for module, _, line in _imports(path)
            if module.split(".")[0] not in ("__future__", "typing", "enum", "numpy", "numba")
            and not module.startswith("fbl.kernels")]


def test_reader_finds_a_planted_foreign_import(tmp_path):
    """A planted kernel module importing the dynamics layer is reported, its allowed imports are not."""
    planted = tmp_path / "planted.py"
    planted.write_text("from __future__ import annotations\nimport numpy as np\nfrom numba import njit\n"
                       "from fbl.kernels.layout import REF_P\nfrom fbl.dynamics import kinematics\nimport fbl.sim\n")
    assert foreign_imports(planted) == ["5: fbl.dynamics", "6: fbl.sim"]


@pytest.mark.parametrize("path", sorted((ROOT / "fbl" / "kernels").glob("*.py")), ids=lambda p: p.name)
def test_kernel_modules_import_only_numpy_numba_and_the_kernel_layer(path):
    found = foreign_imports(path)
    assert not found, f"{path.relative_to(ROOT)} imports " + "; ".join(found)


def test_hand_over_ids_are_one_map():
    """Model and compensation ids agree where their names agree (a compensation's id is the model it inverts),
    integrator codes are the tableaus' order, and every kernel status has the words the flight results use."""
    from fbl.control.compensation import COMPENSATION_ID
    from fbl.dynamics.integrators import INTEGRATORS, METHOD_ID, STAGES, TABLEAUS
    from fbl.dynamics.models import MODEL_ID, MODELS
    from fbl.kernels.handover import ModelId, Status

    assert all(COMPENSATION_ID[name] == MODEL_ID[name] for name in set(COMPENSATION_ID) & set(MODEL_ID))
    assert len(set(COMPENSATION_ID.values()) | set(MODEL_ID.values())) == len(ModelId)
    assert [MODEL_ID[m] for m in MODELS] == list(range(len(MODELS)))
    assert [METHOD_ID[m] for m in INTEGRATORS] == list(range(len(INTEGRATORS)))
    for m in INTEGRATORS:  # the stage count is the tableau's: weights beyond it are zero
        assert TABLEAUS[m][1][STAGES[m]:].tolist() == [0.0] * (4 - STAGES[m]) and TABLEAUS[m][1][STAGES[m] - 1] != 0
    assert Status.COMPLETED.label == Status.EARLY.label == "completed"
    assert {s.label for s in Status} == {"completed", "non-finite state", "singular attitude", "diverged",
                                         "attitude runaway"}


def test_no_kernel_indexes_a_state_by_number():
    """Kernels index states and reference rows through the layout's names (fbl/kernels/layout.py), not q[6]."""
    import re

    pattern = re.compile(r"\b(q|x|xb|qb|s|ref|dx)\[(?:[1-9]|1[0-7])\]")
    for path in sorted((ROOT / "fbl" / "kernels").glob("*.py")):
        if path.name == "algebra.py":  # the tuple algebra itself
            continue
        hits = [f"{i}: {line.strip()}" for i, line in enumerate(path.read_text().splitlines(), 1)
                if pattern.search(line)]
        assert not hits, f"{path.name}: " + "; ".join(hits)
