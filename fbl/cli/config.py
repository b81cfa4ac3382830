"""Configuration files (TOML) for every ``fbl`` command, merged into its argparse options.

Every subcommand accepts ``--config FILE.toml``.  The file holds option values
under their long names (``kp = 400.0``, ``plant-step = 1e-3`` or
``plant_step = 1e-3``): keys at the top level apply to whichever command
reads the file (and are ignored by a command that has no such option), keys
in a table named after a command apply to that command only and win over the
top level::

    # shared by every command that has these options
    vehicle = "paper-x"
    kp = 400.0
    kd = 40.0
    quiet = true

    [fig3]
    plant = "analytic"
    duration = 4.0
    ki = [8e3, 15.5e3, 16e3]

    [boundary]
    comp = "el"

A table named after another command is not used by this one (one file can
configure several commands).  When the file has tables for other commands but
none for the command being run, the command says so on stderr (``note: ...
table [sweep] applies to 'fbl sweep' only``), so a table meant for it but
named after another command is never ignored silently.

Flags given on the command line override the file.  The merged
configuration is what a command sees as its options, so it is what the
commands write next to their results (``config`` in their JSON, with
``config`` the file's path).  Values are checked like command-line values
(type, choices, number of values); a problem raises :class:`ConfigError`
naming the file, the line and the field.  Relative paths in the file are
taken relative to the current directory, like on the command line.
"""

from __future__ import annotations

import argparse
import re
import tomllib
from pathlib import Path
from typing import Any

from fbl.io.reading import ConfigError
from fbl.io.reading import read_text as _read

__all__ = ["ConfigError", "load_config", "config_for", "parse_args", "add_config_option", "line_of", "HelpFormatter",
           "CommandParser"]


_TOML_POS = re.compile(r"\(at line (\d+), column (\d+)\)")


def load_config(path: str | Path) -> dict[str, Any]:
    """Parse a TOML configuration file; syntax errors name the file, line and column."""
    text = _read(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = _TOML_POS.search(msg)
        line = int(m.group(1)) if m else None
        problem = _TOML_POS.sub("", msg).strip()
        if m:
            problem += f" (column {m.group(2)})"
        raise ConfigError(path, f"invalid TOML: {problem}", line) from exc


def line_of(text: str, key: str, table: str | None = None) -> int | None:
    """The 1-based line where ``key`` is assigned (inside ``[table]`` if given), or None."""
    current: str | None = None
    pat = re.compile(r'^\s*(?:"' + re.escape(key) + r'"|\'' + re.escape(key) + r"'|" + re.escape(key) + r")\s*=")
    for i, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        m = re.match(r"^\[\s*([^\]]+?)\s*\]", s)
        if m and not s.startswith("[["):
            current = m.group(1).strip().strip('"').strip("'")
            if table is not None and current == table and key == "":
                return i
            continue
        if current == table and pat.match(raw):
            return i
    return None


# ------------------------------------------------------------ argparse side
def _shown(value: Any) -> str:
    """A default as a user would type it: ``0.0``, not ``np.float64(0.0)``; lists space-separated."""
    if isinstance(value, (list, tuple)):
        return " ".join(_shown(v) for v in value)
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "item") and not isinstance(value, str):  # numpy scalars
        value = value.item()
    return str(value)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` only where it says something: not for None, False, a flag or help that states its
    default."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (default is None or default is False or default is argparse.SUPPRESS or "default" in text
                or isinstance(default, (list, tuple)) and not default or action.nargs == 0):  # nargs 0: a flag
            return text
        return text + " (default: " + _shown(default).replace("%", "%%") + ")"


class OptionGroup:
    """A titled group of a :class:`CommandParser`'s options (``--help`` lists them together); what is added to it
    is recorded in the parser's :attr:`~CommandParser.options` too."""

    def __init__(self, parser: CommandParser, title: str) -> None:
        self.parser = parser
        self.group = argparse.ArgumentParser.add_argument_group(parser, title)

    def add_argument(self, *flags: str, **kwargs: Any) -> argparse.Action:
        """``add_argument`` of the group, recorded (:meth:`CommandParser.add_argument`)."""
        action = self.group.add_argument(*flags, **kwargs)
        self.parser.record(action, kwargs.get("action"))
        return action


class CommandParser(argparse.ArgumentParser):
    """The parser of ``fbl`` and of each command: it keeps the options it was given (:attr:`options`, in the
    order declared) and its subcommands (:attr:`commands`), so that a configuration file is checked and merged
    against them without argparse's private lists; its help shows defaults (:class:`HelpFormatter`)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.options: list[argparse.Action] = []  # before argparse's __init__ adds -h through add_argument
        self.kinds: dict[str, str] = {}
        self.commands: dict[str, CommandParser] = {}
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def add_argument(self, *flags: str, **kwargs: Any) -> argparse.Action:
        """``ArgumentParser.add_argument``, the action recorded in :attr:`options`."""
        action = super().add_argument(*flags, **kwargs)
        self.record(action, kwargs.get("action"))
        return action

    def record(self, action: argparse.Action, kind: object) -> None:
        """Keep ``action`` in :attr:`options` and what ``action=`` declared it (:attr:`kinds`, by dest)."""
        self.options.append(action)
        self.kinds[action.dest] = kind if isinstance(kind, str) else "store"

    def group(self, title: str) -> OptionGroup:
        """A titled group of options (``add_argument_group``), recorded like the others."""
        return OptionGroup(self, title)

    def has_option(self, flag: str) -> bool:
        """Whether an option spelled ``flag`` was added."""
        return any(flag in a.option_strings for a in self.options)


def add_config_option(parser: CommandParser) -> None:
    """Add ``--config FILE.toml`` to a (sub)command's parser."""
    if parser.has_option("--config"):
        return
    g = parser.group("configuration")
    g.add_argument("--config", type=Path, default=None, metavar="FILE.toml",
                   help="TOML file of option values (top-level keys, or a [command] table); "
                        "flags on the command line override it")


def _options(parser: CommandParser) -> dict[str, argparse.Action]:
    """Config keys (dest names, with '-' and '_' both accepted) -> actions of a command."""
    return {a.dest: a for a in parser.options if a.dest not in (argparse.SUPPRESS, "help", "version", "config")}


def _normal(key: str) -> str:
    return key.replace("-", "_")


def _convert_one(action: argparse.Action, value: Any) -> Any:
    if isinstance(value, (dict, list)):
        raise TypeError("a single value")
    if action.type is None:
        if not isinstance(value, str):
            raise TypeError("a string")
        return value
    if action.type is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError("a number")
        return float(value)
    if action.type is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError("an integer")
        return value
    if isinstance(value, bool):
        raise TypeError("not a boolean")
    convert = action.type
    if not callable(convert):
        raise TypeError("a value of a known type")
    return convert(value if isinstance(value, str) else str(value))


def _convert(action: argparse.Action, kind: str, value: Any) -> Any:
    """A TOML value as argparse would have produced it from the command line for an option declared with
    ``action=kind`` (raises TypeError/ValueError)."""
    if kind in ("store_true", "store_false"):
        if not isinstance(value, bool):
            raise TypeError("true or false")
        return value
    nargs = action.nargs
    if nargs in ("+", "*") or isinstance(nargs, int):
        items = value if isinstance(value, list) else [value]
        if isinstance(nargs, int) and len(items) != nargs:
            raise ValueError(f"exactly {nargs} values, got {len(items)}")
        if nargs == "+" and not items:
            raise ValueError("at least one value")
        out = [_convert_one(action, v) for v in items]
        if action.choices is not None:
            for v in out:
                if v not in action.choices:
                    raise ValueError(f"values among {', '.join(map(str, action.choices))}")
        return out
    if kind == "append":
        items = value if isinstance(value, list) else [value]
        return [_convert_one(action, v) for v in items]
    out = _convert_one(action, value)
    if action.choices is not None and out not in action.choices:
        raise ValueError(f"one of {', '.join(map(str, action.choices))}")
    return out


def config_for(path: str | Path, command: str, parser: CommandParser,
               all_commands: dict[str, CommandParser] | None = None) -> dict[str, Any]:
    """The option values (dest -> value) the file gives ``command``, validated against its parser.

    Top-level keys no command knows, tables not named after a command, and keys
    of a command's table that the command does not have are errors; top-level
    keys that only other commands know are ignored.
    """
    data = load_config(path)
    text = _read(path)
    commands = all_commands or {command: parser}
    known_anywhere = {_normal(k) for p in commands.values() for k in _options(p)}
    opts = {_normal(k): a for k, a in _options(parser).items()}
    merged: dict[str, Any] = {}
    origin: dict[str, tuple[str | None, str]] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            if key not in commands:
                raise ConfigError(path, f"unknown table [{key}]: expected a command name ({', '.join(commands)})",
                                  line_of(text, "", key) or _table_line(text, key), key)
            continue
        k = _normal(key)
        if k not in known_anywhere:
            raise ConfigError(path, "unknown option: no fbl command has it", line_of(text, key), key)
        if k in opts:
            merged[k] = value
            origin[k] = (None, key)
    table = data.get(command)
    if isinstance(table, dict):
        for key, value in table.items():
            k = _normal(key)
            if k not in opts:
                raise ConfigError(path, f"unknown option of 'fbl {command}' (it has: "
                                  + ", ".join(sorted(o.replace("_", "-") for o in opts)) + ")",
                                  line_of(text, key, command), f"{command}.{key}")
            merged[k] = value
            origin[k] = (command, key)
    out: dict[str, Any] = {}
    for k, value in merged.items():
        action = opts[k]
        table_name, key = origin[k]
        try:
            out[action.dest] = _convert(action, parser.kinds.get(action.dest, "store"), value)
        except (TypeError, ValueError) as exc:
            shown = key if table_name is None else f"{table_name}.{key}"
            raise ConfigError(path, f"expected {exc} (for {'/'.join(action.option_strings) or action.dest}), "
                              f"got {value!r}", line_of(text, key, table_name), shown) from None
    return out


def other_tables_note(path: str | Path, command: str, commands: dict[str, CommandParser]) -> str | None:
    """A note when the file has tables for other commands and none for ``command`` (else None)."""
    data = load_config(path)
    others = [k for k, v in data.items() if isinstance(v, dict) and k != command and k in commands]
    if not others or isinstance(data.get(command), dict):
        return None
    tables = ", ".join(f"[{k}]" for k in others)
    return (f"{path}: no [{command}] table; {tables} {'applies' if len(others) == 1 else 'apply'} only to "
            + ", ".join(f"'fbl {k}'" for k in others) + f" and {'is' if len(others) == 1 else 'are'} not used here "
            f"(top-level keys apply to every command)")


def _table_line(text: str, table: str) -> int | None:
    for i, raw in enumerate(text.splitlines(), start=1):
        if re.match(r"^\s*\[\s*[\"']?" + re.escape(table) + r"[\"']?\s*\]", raw):
            return i
    return None


def _command_of(parser: CommandParser, argv: list[str]) -> str | None:
    """The subcommand named first in argv (None when another token comes before it: the top level has no options
    but -h and --version)."""
    return argv[0] if argv and argv[0] in parser.commands else None


def parse_args(parser: CommandParser, argv: list[str] | None = None) -> argparse.Namespace:
    """``parser.parse_args(argv)`` with ``--config FILE.toml`` merged in: the file's values are parsed under the
    flags (so flags on the command line override them, and options the command requires may come from the file).
    A malformed file exits like a bad flag (status 2), naming file, line and field.
    """
    import sys

    argv = list(sys.argv[1:] if argv is None else argv)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config", type=Path, default=None)
    known, _ = pre.parse_known_args(argv)
    command = _command_of(parser, argv)
    if known.config is None or command is None:
        return parser.parse_args(argv)
    sub = parser.commands[command]
    try:
        values = config_for(known.config, command, sub, parser.commands)
    except ConfigError as exc:
        sub.exit(2, f"{sub.prog}: error: {exc}\n")
    note = other_tables_note(known.config, command, parser.commands)
    if note:
        print(f"{sub.prog}: note: {note}", file=sys.stderr)
    # the command's parser fills in what the flags leave out of a namespace that holds the file's values; an
    # option it requires is not required of the flags when the file gives it
    supplied = [a for a in sub.options if a.required and a.dest in values]
    try:
        for a in supplied:
            a.required = False
        return sub.parse_args(argv[1:], namespace=argparse.Namespace(command=command, **values))
    finally:
        for a in supplied:
            a.required = True
