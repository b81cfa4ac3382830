"""A budget before any work: how much memory and how many member-steps a request needs, and whether it fits.

Every command that flies a batch estimates, before the first flight, the bytes its arrays will hold and the
member-steps (members x control ticks) it will integrate (:func:`flight_bytes`, :func:`sweep_bytes`), and
:func:`check_budget` refuses, with a :class:`~fbl.errors.ParameterError` naming the option, the estimate, the
limit and how to lower it, what cannot fit in memory.  A request killed by the kernel's out-of-memory killer
at 23 GB takes other users' work down with it on a shared machine; refused in a millisecond it takes nothing.

The limit (:func:`memory_limit`) is half the memory the kernel reports as available (``MemAvailable`` in
``/proc/meminfo``, else ``os.sysconf``; :data:`FALLBACK_AVAILABLE` where neither answers), or the bytes set
in the environment variable :data:`LIMIT_ENV` (``FBL_MEMORY_LIMIT=2G``) if that is lower.  The estimates
count the arrays that grow with the request (8 bytes per float); the interpreter's and the kernels' fixed
cost (a few hundred MB) is not in them, which is what the half of the available memory leaves room for.
"""

from __future__ import annotations

import math
import numbers
import os
import re

from fbl.errors import ParameterError

__all__ = ["LIMIT_ENV", "FALLBACK_AVAILABLE", "MAX_GRID_POINTS", "available_memory", "memory_limit", "fmt_bytes",
           "flight_bytes", "sweep_bytes", "check_budget", "check_count"]

#: Environment variable that lowers the memory limit [bytes; suffixes K, M, G, T allowed].
LIMIT_ENV = "FBL_MEMORY_LIMIT"
#: Available memory [bytes] assumed when the system does not say (4 GiB).
FALLBACK_AVAILABLE = 4 * 2**30
#: The most points one grid axis of a command may have (a K_i grid of 10^6 points is 10^6 flights per
#: compensation: beyond any study the package makes, and a typo such as ``1000000000`` for ``100``).
MAX_GRID_POINTS = 10**6

#: Bytes one member of a flight holds whatever its length: plant and controller state, gains, reference,
#: detector scalars (about 60 arrays of a few floats each, with numpy's per-array overhead).
MEMBER_BYTES = 16 * 1024
#: Bytes one run of a sweep keeps after it flew: eight result fields (floats and two short strings) in the
#: chunk, again in the concatenated dataset, once more in runs.csv's text and in the configuration's K_i list.
SWEEP_RUN_BYTES = 1024

_SUFFIX = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def available_memory() -> int:
    """Memory the kernel can give without swapping [bytes]: ``MemAvailable``, else free pages, else a fixed bound."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return FALLBACK_AVAILABLE


def memory_limit() -> int:
    """The most bytes a request may need: half of :func:`available_memory`, or ``$FBL_MEMORY_LIMIT`` if lower."""
    limit = available_memory() // 2
    raw = os.environ.get(LIMIT_ENV, "").strip()
    if raw:
        m = re.fullmatch(r"(\d+(?:\.\d+)?)\s*([KMGT]?)i?B?", raw, flags=re.IGNORECASE)
        if m is None:
            raise ParameterError(LIMIT_ENV, raw, "a number of bytes, optionally with K, M, G or T (e.g. 2G)")
        limit = min(limit, int(float(m.group(1)) * _SUFFIX[m.group(2).upper()]))
    return limit


def fmt_bytes(n: float) -> str:
    """``n`` bytes as a short human-readable size (``1.5 GiB``).

    Parameters
    ----------
    n : float
        Bytes.

    Returns
    -------
    str
    """
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"  # pragma: no cover


def flight_bytes(batch: float, n_ticks: float, *, windows: float = 0, record_width: int = 0, record_every: int = 1,
                 delay_ticks: float = 0, n_rotors: int = 4) -> float:
    """Bytes one batched flight holds at its peak.

    Parameters
    ----------
    batch : float
        Members flown together.
    n_ticks : float
        Control ticks of the flight.
    windows : float, default 0
        Detector windows (the envelope holds 3 floats per window and member).
    record_width : int, default 0
        Floats recorded per member and recorded tick (0: nothing recorded).
    record_every : int, default 1
        A tick in every ``record_every`` is recorded.
    delay_ticks : float, default 0
        Output delay in ticks (the delay line holds ``n_rotors`` floats per tick and member).
    n_rotors : int, default 4
        Rotors of the vehicle.

    Returns
    -------
    float
        Bytes (a float: the product of absurd requests overflows no integer type).
    """
    per_member = MEMBER_BYTES + 8.0 * (3 * windows + n_rotors * (delay_ticks + 1))
    if record_width:
        per_member += 8.0 * record_width * (float(n_ticks) / max(int(record_every), 1) + 1)
    return float(batch) * per_member


def sweep_bytes(runs: float, chunk_size: int, n_ticks: float, windows: float) -> float:
    """Bytes of a sweep of ``runs`` runs flown ``chunk_size`` at a time (one chunk flying, every result kept).

    Parameters
    ----------
    runs : float
        Runs of the whole sweep (plants x compensations x K_p x K_i).
    chunk_size : int
        Runs per batched flight.
    n_ticks : float
        Control ticks per run.
    windows : float
        Detector windows per run.

    Returns
    -------
    float
        Bytes.
    """
    return float(runs) * SWEEP_RUN_BYTES + flight_bytes(min(float(runs), float(chunk_size)), n_ticks,
                                                        windows=windows)


def check_budget(option: str, value: object, need: float, how: str, *, member_steps: float | None = None) -> None:
    """Refuse a request whose estimated memory ``need`` [bytes] exceeds :func:`memory_limit`.

    Parameters
    ----------
    option : str
        The option (or parameter) that makes the request large, as the user spelled it.
    value : object
        Its value.
    need : float
        The estimate [bytes] (:func:`flight_bytes`, :func:`sweep_bytes`).
    how : str
        How to lower it (``"use fewer K_i points"``).
    member_steps : float, optional
        Members x ticks the request integrates, stated in the message.

    Raises
    ------
    ParameterError
        One line: the option, its value, the estimate, the limit and ``how``.
    """
    limit = memory_limit()
    if not (math.isfinite(need) and need <= limit):
        steps = f", {member_steps:.3g} member-steps" if member_steps is not None else ""
        raise ParameterError(option, value, f"a request that fits in memory: it needs about {fmt_bytes(need)}"
                             f"{steps}, the limit is {fmt_bytes(limit)} (half the available memory, or "
                             f"${LIMIT_ENV})", how)


def check_count(name: str, value: object, low: int = 1, high: int = MAX_GRID_POINTS) -> int:
    """``value`` as an int in [low, high] (a float must be integral), else :class:`ParameterError`.

    Parameters
    ----------
    name : str
        The option, as the user spelled it.
    value : object
        The count.
    low : int, default 1
        The least count.
    high : int, default MAX_GRID_POINTS
        The largest count.

    Returns
    -------
    int
    """
    ok = (not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(float(value))
          and float(value).is_integer() and low <= float(value) <= high)
    if not ok:
        raise ParameterError(name, value, f"an integer in [{low}, {high:g}]")
    return int(value)  # type: ignore[call-overload]
