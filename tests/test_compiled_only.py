"""Kernels compiled without numba's CPython wrapper (:func:`fbl.kernels.jit.compiled_only`, issue 30: the first
run's compilation) are called from compiled code only, and a call from Python is refused, not a crash.

Which kernels may be compiled-only is read from the source with ``tests/test_kernel_arity.py``'s scan (a kernel
whose name Python code reads, in the packages or in the tests, is Python-called)."""

from __future__ import annotations

import ast

import numpy as np
import pytest
from test_kernel_arity import ROOT, package_trees, scan


def _compiled_only_kernels(trees: dict[str, ast.Module]) -> dict[str, str]:
    """name -> path of every function decorated ``compiled_only(...)`` in ``trees``."""
    out = {}
    for path, tree in trees.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef):
                for d in node.decorator_list:
                    f = d.func if isinstance(d, ast.Call) else d
                    if getattr(f, "id", getattr(f, "attr", "")) == "compiled_only":
                        out[node.name] = path
    return out


def _with_tests(trees: dict[str, ast.Module]) -> dict[str, ast.Module]:
    """``trees`` and the tests (but this file, which calls two compiled-only kernels from Python on purpose)."""
    for file in sorted((ROOT / "tests").rglob("*.py")):
        rel = file.relative_to(ROOT).as_posix()
        if file.name == "test_compiled_only.py":
            continue
        trees[rel] = ast.parse(file.read_text(encoding="utf-8"), filename=rel)
    return trees


def test_no_compiled_only_kernel_is_read_by_python_code():
    trees = _with_tests(package_trees())
    _, called = scan(trees)
    compiled_only = _compiled_only_kernels(trees)
    assert len(compiled_only) > 50  # the scan sees them (the kernel layer has about 75)
    bad = sorted(f"{path}:{name}" for name, path in compiled_only.items() if name in called)
    assert not bad, ("compiled-only kernels (no CPython wrapper) whose names Python code reads; decorate them "
                     "with numba's njit instead:\n" + "\n".join(f"  {b}" for b in bad))


def test_the_scan_reports_a_planted_python_call():
    """A compiled-only kernel that a plain function reads is reported; one that only a kernel calls is not."""
    planted = ast.parse(
        "from fbl.kernels.jit import compiled_only\nfrom numba import njit\n"
        "@compiled_only(cache=True)\ndef _leaf(x):\n    return x\n"
        "@compiled_only(cache=True)\ndef _called(x):\n    return x\n"
        "@njit\ndef _kernel(x):\n    return _leaf(x)\n"
        "def user(x):\n    return _called(x)\n")
    trees = {"planted.py": planted}
    _, called = scan(trees)
    assert sorted(n for n in _compiled_only_kernels(trees) if n in called) == ["_called"]


def test_a_python_call_of_a_compiled_only_kernel_is_a_type_error_naming_it():
    from fbl.kernels.algebra import _cross_k
    from fbl.kernels.euler import _euler_k

    with pytest.raises(TypeError, match="fbl.kernels.algebra._cross_k is a compiled-only kernel"):
        _cross_k((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    with pytest.raises(TypeError, match="_euler_k"):
        _euler_k(np.eye(3), (2, 1, 0))


def test_compiled_only_takes_no_inline_or_parallel_option():
    from fbl.kernels.jit import compiled_only

    for bad in ({"inline": "always"}, {"parallel": True}):
        with pytest.raises(ValueError, match="inline or parallel"):
            compiled_only(**bad)
