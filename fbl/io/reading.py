"""Reading the files the package reads back, with errors that name the file, the line and the field.

:func:`read_text` reads a text file (a configuration, a result); :func:`load_result` reads a JSON result
file written by an ``fbl`` command.  Both raise :class:`ConfigError` (an :class:`fbl.errors.FblError`)
naming the file, the line and the field; the command line's TOML configuration (:mod:`fbl.cli.config`)
raises the same error.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from fbl.errors import FblError, ParameterError

__all__ = ["ConfigError", "read_text", "load_result", "track_inputs", "note_input", "check_not_input"]

#: The files read by the commands now running (innermost last): resolved path -> what it was read as.
_INPUTS: list[dict[str, str]] = []


@contextmanager
def track_inputs() -> Iterator[dict[str, str]]:
    """Within this context every file read through :func:`note_input` is an input, and :func:`check_not_input`
    (called by every writer, :func:`fbl.io.results.atomic_write`) refuses to write over one.

    The command line runs each command inside one (:func:`fbl.cli.app.main`); outside it (the Python API, a
    notebook that reads a result and later writes it again) nothing is tracked.
    """
    _INPUTS.append({})
    try:
        yield _INPUTS[-1]
    finally:
        _INPUTS.pop()


def _key(path: str | Path) -> str:
    return os.path.realpath(os.fspath(path))  # links resolved: a link to an input is that input


def note_input(path: str | Path, what: str = "an input") -> None:
    """Record ``path`` as read by the running command (nothing outside :func:`track_inputs`)."""
    if _INPUTS:
        _INPUTS[-1].setdefault(_key(path), what)


def check_not_input(path: str | Path, name: str = "output") -> None:
    """Raise :class:`ParameterError` naming ``name`` if ``path`` (links resolved) is a file the running command
    read: no command writes over its own input."""
    if _INPUTS:
        what = _INPUTS[-1].get(_key(path))
        if what is not None:
            raise ParameterError(name, str(path), "a file other than the command's inputs",
                                 f"it is the file read as {what}; writing it would replace that input")


class ConfigError(FblError, ValueError):
    """A configuration or result file is malformed; the message names the file, the line and the field."""

    def __init__(self, path: str | Path, problem: str, line: int | None = None, field: str | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.field = field
        where = self.path + (f", line {line}" if line is not None else "")
        what = f"field '{field}': " if field else ""
        super().__init__(f"{where}: {what}{problem}")


def read_text(path: str | Path) -> str:
    """The UTF-8 text of ``path``; a file that cannot be read or decoded raises :class:`ConfigError`."""
    p = Path(path)
    note_input(p, "a configuration or result file")
    try:
        return p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(p, f"cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(p, f"cannot be read as UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                             f"{exc.start}): it looks binary or is in another encoding") from None


def load_result(path: str | Path, required: tuple[str, ...] = ()) -> dict[str, Any]:
    """Read a JSON result file written by an ``fbl`` command.

    Malformed JSON raises :class:`ConfigError` naming the file, the line and
    the column; a missing ``required`` field (dotted paths such as
    ``"config.kp"`` reach into nested objects) names the field and the line of
    its parent object where it can be found.
    """
    text = read_text(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(path, f"invalid JSON: {exc.msg} (column {exc.colno})", exc.lineno) from exc
    if not isinstance(data, dict):
        raise ConfigError(path, f"expected a JSON object at the top level, got {type(data).__name__}", 1)
    for dotted in required:
        node: Any = data
        parts = dotted.split(".")
        for depth, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                parent = ".".join(parts[:depth])
                line = _json_key_line(text, parts[depth - 1]) if depth else 1
                raise ConfigError(path, "missing" + (f" (in '{parent}')" if parent else ""), line, dotted)
            node = node[part]
    return data


def _json_key_line(text: str, key: str) -> int | None:
    needle = json.dumps(key) + ":"
    for i, raw in enumerate(text.splitlines(), start=1):
        if needle in raw.replace('": ', '":'):
            return i
    return None
