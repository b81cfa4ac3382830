"""No numba kernel that Python calls takes more than :data:`MAX_POSITIONAL` positional arguments (issue 29, item 3:
"kernels take named bundles").

A kernel is a function decorated with numba's ``njit`` or ``jit`` (or ``fbl.kernels.jit.compiled_only``).  It is
*Python-called* when its name is read
(an ``ast.Name`` or an attribute, in Load context) inside the body of a function of the packages that is not itself
a kernel: a direct call (``_control_b(...)``), a kernel handed on (``FusedLoop(_run_block, ...)``) or picked
(``return _run_block_serial if ... else _run_block``).  Such a kernel takes its arrays and constants in the named
bundles of :mod:`fbl.kernels.handover` and :mod:`fbl.kernels.layout` (``VehicleArrays``, ``KernelGains``,
``LoopState``, ``LoopConfig`` ...), at most :data:`MAX_POSITIONAL` positional arguments and no ``*args``.  Kernels
called only from other kernels may take more (numba's literal specialisation of the fused loop's default copy
needs loose ``ax``, ``method`` and ``model`` inside).

Read with :mod:`ast`, without importing the package (no numba compile); the name match is by name across the
packages, so a kernel shares the rule with any same-named kernel that Python calls (stricter, never looser).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("fbl", "plants", "sweeps", "trajectories")
MAX_POSITIONAL = 12


def _is_jit(decorator: ast.expr) -> bool:
    """Whether ``decorator`` is numba's ``njit`` / ``jit`` or :func:`fbl.kernels.jit.compiled_only` (bare, called,
    or as an attribute such as ``numba.njit``)."""
    d = decorator.func if isinstance(decorator, ast.Call) else decorator
    name = d.id if isinstance(d, ast.Name) else d.attr if isinstance(d, ast.Attribute) else ""
    return name in ("njit", "jit", "compiled_only")


def _positional(node: ast.FunctionDef) -> int | None:
    """The positional arguments of ``node``; None for ``*args`` (unbounded)."""
    if node.args.vararg is not None:
        return None
    return len(node.args.posonlyargs) + len(node.args.args)


def _loaded_names(node: ast.AST) -> set[str]:
    """The names read in ``node``: ``ast.Name`` ids and attribute names in Load context."""
    out: set[str] = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load):
            out.add(n.id)
        elif isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Load):
            out.add(n.attr)
    return out


def scan(trees: dict[str, ast.Module]) -> tuple[dict[str, list[tuple[str, int | None]]], set[str]]:
    """The kernels of ``trees`` (``path -> module``): name -> [(path, positional count or None)], and the names
    read inside the bodies of the functions that are not kernels."""
    kernels: dict[str, list[tuple[str, int | None]]] = {}
    called: set[str] = set()

    def visit(node: ast.AST, path: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                if isinstance(child, ast.FunctionDef) and any(_is_jit(d) for d in child.decorator_list):
                    kernels.setdefault(child.name, []).append((path, _positional(child)))
                else:
                    for stmt in child.body:
                        called.update(_loaded_names(stmt))
                visit(child, path)
            else:
                visit(child, path)

    for path, tree in trees.items():
        visit(tree, path)
    return kernels, called


def offenders(trees: dict[str, ast.Module]) -> list[str]:
    """The Python-called kernels of ``trees`` over the rule, as ``path:name (count)``."""
    kernels, called = scan(trees)
    out = []
    for name in sorted(kernels.keys() & called):
        for path, k in kernels[name]:
            if k is None or k > MAX_POSITIONAL:
                out.append(f"{path}:{name} ({'*args' if k is None else k} positional)")
    return out


def package_trees(root: Path = ROOT) -> dict[str, ast.Module]:
    """Every module of :data:`PACKAGES` under ``root``, parsed: relative path -> module."""
    trees = {}
    for pkg in PACKAGES:
        for file in sorted((root / pkg).rglob("*.py")):
            rel = file.relative_to(root).as_posix()
            trees[rel] = ast.parse(file.read_text(encoding="utf-8"), filename=rel)
    return trees


def test_no_python_called_kernel_takes_more_than_twelve_positional_arguments():
    bad = offenders(package_trees())
    assert not bad, (f"kernels called from Python with more than {MAX_POSITIONAL} positional arguments or *args; "
                     "hand them the named bundles of fbl/kernels/handover.py (KernelGains, LoopState, LoopConfig, "
                     "RotorConfig, LoopOutputs ...) and fbl/kernels/layout.py (VehicleArrays):\n"
                     + "\n".join(f"  {b}" for b in bad))


def test_the_package_has_python_called_kernels():
    """The scan sees the kernels it guards (a scan that found none would pass vacuously)."""
    kernels, called = scan(package_trees())
    for name in ("_run_block", "_run_block_serial", "_run_block_default", "_run_block_default_serial",
                 "_mj_run_share", "_control_b", "_advance_rotor_b", "_advance_b"):
        assert name in kernels and name in called, name


_PLANTED = '''
from numba import njit
import numba

@njit(cache=True)
def _wide(a, b, c, d, e, f, g, h, i, j, k, l, m):
    return _inner(a, b, c, d, e, f, g, h, i, j, k, l, m, 0)

@numba.jit(nopython=True)
def _inner(a, b, c, d, e, f, g, h, i, j, k, l, m, n):
    return a

@njit
def _splat(*args):
    return 0

@njit
def _twelve(a, b, c, d, e, f, g, h, i, j, k, l):
    return a

def run(mod):
    pick = _splat if mod else mod._wide
    return pick, _twelve, Loop(_wide)
'''


def test_scan_finds_planted_offenders():
    """A 13-argument kernel read by name or attribute and a ``*args`` kernel are reported; a kernel only other
    kernels call (``_inner``) and one of 12 arguments are not."""
    assert offenders({"planted.py": ast.parse(_PLANTED)}) == ["planted.py:_splat (*args positional)",
                                                             "planted.py:_wide (13 positional)"]
