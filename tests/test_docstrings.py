"""The public API is documented in numpydoc form: every parameter of every public function, class and method.

Modelled on python-control's ``control/tests/docstrings_test.py`` (which walks the package with :mod:`inspect`);
here the source is read with :mod:`ast`, so the check needs neither numba nor MuJoCo and takes a fraction of a
second.  Public means: the names in a module's ``__all__`` (or, without one, its top-level names not starting
with ``_``), and the methods and properties of those classes not starting with ``_``.  For each, the docstring
must exist; for a function or method every parameter of its signature (``self``/``cls`` aside, ``*args`` and
``**kwargs`` as ``*args``/``**kwargs``) must have an entry ``name : type`` (or ``name``) in a numpydoc
``Parameters`` section; for a class the parameters of ``__init__`` -- or, for a dataclass, its fields -- must be
in the class docstring's ``Parameters`` (or ``Attributes``) section.  A function or method without parameters
needs no section.

Scope: the library layers of issue 12, in order of importance -- :mod:`fbl.dynamics`, :mod:`fbl.control`,
:mod:`fbl.sim`, :mod:`fbl.analysis`, :mod:`fbl.testing`, :mod:`trajectories`, :mod:`plants`.  Not covered:
:mod:`fbl.io`, :mod:`fbl.errors`, :mod:`fbl.cli` and :mod:`sweeps` (file formats, the command line and the
studies behind it, not an API a user calls to build a controller or a flight).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCOPE = ("fbl/dynamics", "fbl/control", "fbl/sim", "fbl/analysis", "fbl/testing", "trajectories", "plants")
SECTION = re.compile(r"^(?P<indent>[ \t]*)(?P<title>Parameters|Attributes|Other Parameters)\n(?P=indent)-{3,}\n",
                     re.MULTILINE)
HEADER = re.compile(r"^[ \t]*[A-Z][A-Za-z ]+\n[ \t]*-{3,}\n", re.MULTILINE)


def scope_files() -> list[Path]:
    out = []
    for entry in SCOPE:
        path = ROOT / entry
        out += [path] if path.is_file() else sorted(path.rglob("*.py"))
    return out


def documented(doc: str) -> set[str]:
    """The names a numpydoc docstring documents in its Parameters / Other Parameters / Attributes sections."""
    names: set[str] = set()
    for m in SECTION.finditer(doc):
        body = doc[m.end():]
        nxt = HEADER.search(body)
        body = body[: nxt.start()] if nxt else body
        indent = len(m.group("indent"))
        for line in body.splitlines():
            if not line.strip() or len(line) - len(line.lstrip()) != indent:
                continue  # a description line (indented deeper) or a blank
            head = line.strip().split(" : ")[0]
            names.update(n.strip() for n in head.split(","))
    return names


def _params(fn: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> list[str]:
    """The parameters a docstring must document: all but ``self``/``cls`` and ``_``-names."""
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    static = "staticmethod" in {ast.unparse(d) for d in fn.decorator_list}
    if method and not static and names and names[0] in ("self", "cls"):
        names = names[1:]
    names = [n for n in names if not n.startswith("_")]
    if a.vararg:
        names.append("*" + a.vararg.arg)
    if a.kwarg:
        names.append("**" + a.kwarg.arg)
    return names


def _is_dataclass(cls: ast.ClassDef) -> bool:
    return any("dataclass" in ast.unparse(d) for d in cls.decorator_list)


def _fields(cls: ast.ClassDef) -> list[str]:
    out = []
    for stmt in cls.body:
        if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name) \
                and "ClassVar" not in ast.unparse(stmt.annotation) and not stmt.target.id.startswith("_"):
            if stmt.value is not None and "field(" in ast.unparse(stmt.value) and "init=False" in ast.unparse(
                    stmt.value):
                continue
            out.append(stmt.target.id)
    return out


def _public_names(tree: ast.Module) -> set[str] | None:
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            return set(ast.literal_eval(node.value))
    return None


def _check_function(fn, qual: str, method: bool, problems: list[str]) -> None:
    doc = ast.get_docstring(fn)
    if not doc:
        problems.append(f"{qual}: no docstring")
        return
    missing = [p for p in _params(fn, method) if p not in documented(doc) and p.lstrip("*") not in documented(doc)]
    if missing:
        problems.append(f"{qual}: parameters not in a numpydoc Parameters section: {', '.join(missing)}")


def file_problems(path: Path) -> list[str]:
    """Every undocumented public object or parameter of the module at ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    public = _public_names(tree)
    mod = ".".join((path.relative_to(ROOT) if path.is_relative_to(ROOT) else Path(path.name)).with_suffix("").parts)
    problems: list[str] = []
    for node in tree.body:
        name = getattr(node, "name", None)
        if name is None or (name not in public if public is not None else name.startswith("_")):
            continue
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            _check_function(node, f"{mod}.{name}", False, problems)
        elif isinstance(node, ast.ClassDef):
            doc = ast.get_docstring(node)
            if not doc:
                problems.append(f"{mod}.{name}: no docstring")
            init = next((s for s in node.body if isinstance(s, ast.FunctionDef) and s.name == "__init__"), None)
            params = _params(init, True) if init is not None else _fields(node) if _is_dataclass(node) else []
            missing = [p for p in params if doc and p not in documented(doc) and p.lstrip("*") not in documented(doc)]
            if missing:
                problems.append(f"{mod}.{name}: parameters not in a numpydoc Parameters section: {', '.join(missing)}")
            for stmt in node.body:
                if isinstance(stmt, ast.FunctionDef | ast.AsyncFunctionDef) and not stmt.name.startswith("_"):
                    decorators = {ast.unparse(d) for d in stmt.decorator_list}
                    if any(d.endswith((".setter", ".deleter")) for d in decorators):
                        continue
                    _check_function(stmt, f"{mod}.{name}.{stmt.name}", True, problems)
    return problems


def test_reader_parses_numpydoc():
    """The section reader finds numpydoc entries and nothing else (so the test below can fail)."""
    doc = ("Summary.\n\nParameters\n----------\nx, y : float\n    Position [m].\n    z : not an entry\n"
           "*args\n    Passed on.\n\nReturns\n-------\nw : float\n    Not a parameter.\n")
    assert documented(doc) == {"x", "y", "*args"}
    assert documented("Summary mentioning x : float in prose.") == set()


def test_file_problems_finds_planted_gaps(tmp_path):
    """file_problems reports each planted gap (so the test below can fail) and passes the documented objects."""
    planted = tmp_path / "planted.py"
    planted.write_text(
        '__all__ = ["bare", "half", "Box", "Spec", "ok"]\n\n'
        "def bare(x):\n    pass\n\n"
        'def half(x, y):\n    """Half.\n\n    Parameters\n    ----------\n    x : float\n        [m].\n    """\n\n'
        'class Box:\n    """A box."""\n\n    def __init__(self, w):\n        pass\n\n'
        '    def grow(self, k):\n        """Grow."""\n\n'
        "@dataclass\nclass Spec:\n    \"\"\"A spec.\"\"\"\n\n    n: int\n\n"
        'def ok(x):\n    """Fine.\n\n    Parameters\n    ----------\n    x : float\n        [m].\n    """\n\n'
        "def hidden(z):\n    pass\n")
    assert file_problems(planted) == [
        "planted.bare: no docstring",
        "planted.half: parameters not in a numpydoc Parameters section: y",
        "planted.Box: parameters not in a numpydoc Parameters section: w",
        "planted.Box.grow: parameters not in a numpydoc Parameters section: k",
        "planted.Spec: parameters not in a numpydoc Parameters section: n",
    ]


@pytest.mark.parametrize("path", [str(p.relative_to(ROOT)) for p in scope_files()])
def test_public_api_documented(path: str) -> None:
    problems = file_problems(ROOT / path)
    assert not problems, "\n".join(problems)
