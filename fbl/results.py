"""Writing results that can be trusted and reused.

* :func:`atomic_write` writes a file through a temporary file in the same
  folder and :func:`os.replace`, so nothing is ever left half-written.
* :func:`provenance` records the package and dependency versions, the git
  commit (and whether the tree was dirty) and the platform; every result file
  carries it next to its configuration.
* :func:`results_dir` makes a fresh directory name so two runs never overwrite each other.
* :func:`to_jsonable` turns numpy values into plain JSON, mapping non-finite
  numbers to ``None`` (JSON has no NaN, and a NaN must never be shown as a number).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import subprocess
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["atomic_write", "write_json", "provenance", "results_dir", "to_jsonable", "save_figure"]

_DEPENDENCIES = ("numpy", "scipy", "control", "mujoco", "matplotlib", "numba")


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then ``os.replace``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a result file gets the usual permissions
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def to_jsonable(obj: Any) -> Any:
    """Plain-JSON form of ``obj``: numpy scalars and arrays to lists, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return atomic_write(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True, text=True,
                             timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def provenance() -> dict:
    """Versions, git commit and platform of this run (goes into every result file)."""
    from fbl import __version__

    versions = {"fbl": __version__}
    for name in _DEPENDENCIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    commit = _git("rev-parse", "HEAD")
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "versions": versions,
        "python": platform.python_version(),
        "git_commit": commit,
        "git_dirty": bool(dirty) if dirty is not None else None,
        "platform": platform.platform(),
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def results_dir(base: str | Path, label: str) -> Path:
    """A new directory ``base/label-YYYYmmdd-HHMMSS[-N]`` that did not exist before."""
    base = Path(base)
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    for n in range(1000):
        path = base / (f"{label}-{stamp}" + (f"-{n}" if n else ""))
        try:
            path.mkdir(parents=True, exist_ok=False)
            return path
        except FileExistsError:
            continue
    raise FileExistsError(f"could not make a fresh results directory under {base}")


def save_figure(fig: Any, path: str | Path, formats: tuple[str, ...] = ("png", "pdf")) -> list[Path]:
    """Save a matplotlib figure as PNG and PDF (atomically); returns the paths written."""
    import io

    out = []
    path = Path(path)
    for fmt in formats:
        buf = io.BytesIO()
        meta = {"CreationDate": None} if fmt == "pdf" else None  # reproducible bytes
        fig.savefig(buf, format=fmt, dpi=150, bbox_inches="tight", metadata=meta)
        out.append(atomic_write(path.with_suffix("." + fmt), buf.getvalue()))
    return out
