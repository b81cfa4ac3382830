"""Open-loop rotor-speed inputs u(t) [rad/s] for the model-equivalence study (paper Sec. 4.1).

An input is a callable object ``u(t)``: ``t`` a time [s] (float or array of
any shape) returns the rotor speeds with shape ``t.shape + (n,)`` [rad/s],
one column per rotor in the vehicle's rotor order.  Inputs carry ``name``
and ``n_rotors``; they are plain picklable objects, so a study can run its
models in worker processes.  An input may also define ``left_limit(t)`` (the
value just before ``t``); :func:`fbl.sim.openloop.integrate` uses it for a stage
evaluated at the very end of a step, which makes a zero-order-hold table
exact on a step grid aligned with the table rows (see :class:`TableInput`).

* :func:`paper_input`: the paper's input, printed in Sec. 4.1, 4 rotors only.
* :func:`bounded_input`: a zero-mean excitation about hover that keeps the
  attitude far from gimbal lock for the full 60 s (this package's design;
  the paper input makes the assumed vehicles tumble, see its docstring).
* :func:`table_input` / :func:`read_rotor_csv`: a logged rotor-speed table
  held constant between rows (zero-order hold).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError, check_finite
from fbl.io.reading import note_input

__all__ = [
    "RotorInput",
    "PaperInput",
    "BoundedInput",
    "TableInput",
    "INPUTS",
    "paper_input",
    "bounded_input",
    "table_input",
    "make_input",
    "read_rotor_csv",
    "BOUNDED_ALPHA",
    "BOUNDED_FREQUENCIES",
]

#: Angular-acceleration amplitude [rad/s^2] of :func:`bounded_input` about body x and y.
#: On the ``paper`` quad this is the torque of NOTES.md's +-0.5 rad/s differential,
#: ``m g L a / (w_h J_xx) = 1.2 * 9.81 * 0.225 * 0.5 / (476.05 * 0.0131) = 0.2124``.
BOUNDED_ALPHA = 0.21

#: Angular frequencies [rad/s] of the roll- and pitch-axis excitation of :func:`bounded_input`.
BOUNDED_FREQUENCIES = (0.7, 1.0)

#: Snap tolerance [s] of :class:`TableInput`: a time this close to a row time counts as that row time.
TABLE_TIME_TOL = 1e-9


@runtime_checkable
class RotorInput(Protocol):
    """What the integrators need from an input: ``u(t) -> t.shape + (n,)`` rotor speeds [rad/s]."""

    @property
    def name(self) -> str:
        """The input's name in results."""

    @property
    def n_rotors(self) -> int:
        """Rotors the input drives."""

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """Rotor speeds [rad/s] at time(s) ``t`` [s]."""


def _times(t: float | np.ndarray) -> np.ndarray:
    return np.asarray(t, dtype=float)


# ---------------------------------------------------------------------- paper
@dataclass(frozen=True)
class PaperInput:
    """``u = [475.9 + 0.1 sin t, 476.2 + 0.1 sin t, 476, 476.1]`` rad/s (paper Sec. 4.1, as printed).

    Parameters
    ----------
    name : str, default "paper"
        The input's name in results.
    n_rotors : int, default 4
        Rotors the input drives (the paper's is a quadrotor).
    """

    name: str = "paper"
    n_rotors: int = 4

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        t = _times(t)
        s = 0.1 * np.sin(t)
        const = np.ones_like(t)
        return np.stack([475.9 + s, 476.2 + s, 476.0 * const, 476.1 * const], axis=-1)


def paper_input(vehicle: Vehicle) -> PaperInput:
    """The paper's open-loop input (Sec. 4.1), applied in the vehicle's rotor order.

    The paper prints ``u = [475.9 + 0.1 sin t, 476.2 + 0.1 sin t, 476, 476.1]``
    rad/s for a quadrotor whose parameters and rotor numbering it does not
    publish.  On the package's assumed ``paper-x`` vehicle it has a constant
    torque imbalance, so the vehicle tumbles open loop.  Measured (ode3, 60 s,
    10 ms and 1 ms alike): the N-E roll winds up to 15.1 rad (2.4 turns) and
    theta peaks at 1.452 rad (|det W| = 0.119), the literature E-L roll to
    55 rad; no stopping condition of :func:`fbl.sim.openloop.integrate` fires, so
    the runs complete.  The integrator would stop a run that reached gimbal
    lock with a status and a reason instead of producing NaN.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle the input is for (its rotor order; 4 rotors).

    Returns
    -------
    PaperInput

    Raises
    ------
    ParameterError
        If the vehicle does not have exactly 4 rotors.
    """
    if vehicle.n_rotors != 4:
        raise ParameterError(
            "input paper", f"vehicle {vehicle.name!r} with {vehicle.n_rotors} rotors",
            "a 4-rotor vehicle (the paper's input lists 4 rotor speeds)",
            "use the bounded input for other rotor counts",
        )
    return PaperInput()


# -------------------------------------------------------------------- bounded
@dataclass(frozen=True)
class BoundedInput:
    """``w_i(t) = sqrt(w_h,i^2 + a_i cos(f_x t) + b_i cos(f_y t))`` [rad/s]; see :func:`bounded_input`.

    Parameters
    ----------
    hover_squared : ndarray, shape (n,)
        w_h,i^2 [rad^2/s^2], the hover speeds squared.
    roll_column : ndarray, shape (n,)
        a_i [rad^2/s^2]: ``A^+ [0, J [alpha, 0, 0]^T]``, the w^2 of the roll excitation's torque.
    pitch_column : ndarray, shape (n,)
        b_i [rad^2/s^2]: ``A^+ [0, J [0, alpha, 0]^T]``, the same for pitch.
    frequencies : tuple of 2 float
        (f_x, f_y) [rad/s].
    alpha : float
        Angular acceleration amplitude [rad/s^2] of the torque.
    name : str, default "bounded"
        The input's name in results.
    """

    hover_squared: np.ndarray  # (n,) rad^2/s^2
    roll_column: np.ndarray  # (n,) rad^2/s^2, a_i
    pitch_column: np.ndarray  # (n,) rad^2/s^2, b_i
    frequencies: tuple[float, float]
    alpha: float
    name: str = "bounded"
    n_rotors: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_rotors", int(self.hover_squared.shape[0]))

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        t = _times(t)[..., None]
        fx, fy = self.frequencies
        w2 = self.hover_squared + self.roll_column * np.cos(fx * t) + self.pitch_column * np.cos(fy * t)
        return np.sqrt(w2)


def bounded_input(vehicle: Vehicle, alpha: float = BOUNDED_ALPHA,
                  frequencies: tuple[float, float] = BOUNDED_FREQUENCIES) -> BoundedInput:
    """A zero-mean attitude excitation about hover, safe for a 60 s open-loop run.

    Design.  The rotor speeds realise, through the vehicle's allocation
    ``[T, M]^T = A w^2`` (the minimum-norm inverse for n > 4), exactly the hover
    thrust ``T = m g``, zero yaw torque, and the body torque

        M(t) = J [alpha cos(f_x t), alpha cos(f_y t), 0]^T            [N m]

    with ``alpha = 0.21 rad/s^2`` and ``(f_x, f_y) = (0.7, 1.0) rad/s``:

        w^2(t) = w_h^2 + A^+ [0, M(t)]^T,   w = sqrt(w^2).

    It is zero-mean in the torque (hence in ``w^2 - w_h^2``); ``w - w_h`` is
    zero-mean to O(dw^2 / w_h).  A cosine torque applied from rest gives the
    bounded linearised attitude ``alpha / f^2 (1 - cos f t)`` with no secular
    drift (a sine torque would give a drift ``alpha t / f``), so the small-angle
    peaks are ``2 alpha / f^2``: 0.86 rad in roll and 0.42 rad in pitch,
    whatever the vehicle (the torque scales with J).  On the ``paper`` (plus)
    quad this equals NOTES.md's ``w_{1,3} = w_h -+ 0.5 cos t,
    w_{2,4} = w_h +- 0.5 cos 0.7 t`` to within 0.006 rad/s (alpha is 0.2124
    rounded to 0.21, and the sqrt adds O(0.5^2 / w_h)).

    Measured over 60 s (N-E model, ZYX, RK4 at 1 ms, from rest at the origin;
    ``tests/analysis/test_equivalence.py::test_bounded_input_stays_regular`` re-checks
    them with RK4 at 10 ms):

    =========  =========  ===========  =========  ===========  ====================
    preset     max |phi|  max |theta|  max |psi|  min |det W|  rotor speeds [rad/s]
    =========  =========  ===========  =========  ===========  ====================
    paper      0.894 rad  0.517 rad    0.313 rad  0.869        475.56 .. 476.54
    paper-x    0.894 rad  0.517 rad    0.313 rad  0.869        475.35 .. 476.75
    hexa       0.894 rad  0.517 rad    0.313 rad  0.869        519.17 .. 520.83
    crazyflie  0.894 rad  0.517 rad    0.313 rad  0.869        1787.95 .. 1789.15
    =========  =========  ===========  =========  ===========  ====================

    The attitude is the same for every vehicle to 4 digits (the torque scales
    with J; only the small rotor gyroscopic term differs); theta stays 1.05 rad
    (60 deg) away from the ZYX singularity at pi/2 and |omega| < 0.33 rad/s.
    The nonlinear peaks exceed the small-angle 0.86 / 0.42 rad through the
    roll-pitch coupling.  Open loop, the mean lean makes the vehicle travel
    about 8 km (and fall) in 60 s; that does not matter for the model comparison.

    Parameters
    ----------
    vehicle : Vehicle
    alpha : float
        Angular-acceleration amplitude [rad/s^2] about body x and y.
    frequencies : (float, float)
        Angular frequencies [rad/s] of the x- and y-axis excitation.

    Raises
    ------
    ParameterError
        If some rotor would need ``w^2 < 0`` (excitation too large for the vehicle).
    """
    alpha = float(check_finite("alpha", alpha))
    fx, fy = (float(f) for f in check_finite("frequencies", frequencies))
    h2 = vehicle.rotor_speeds_squared(np.array([vehicle.weight]), np.zeros((1, 3)))[0]
    J = vehicle.inertia
    zero = np.zeros(1)
    # A^+ maps [T, M] to w^2; the thrust part is zero, the torque is J alpha e_k.
    roll = vehicle.rotor_speeds_squared(zero, (alpha * J[:, 0])[None, :])[0]
    pitch = vehicle.rotor_speeds_squared(zero, (alpha * J[:, 1])[None, :])[0]
    lowest = float(np.min(h2 - np.abs(roll) - np.abs(pitch)))
    if lowest <= 0:
        raise ParameterError("alpha", alpha, f"an excitation keeping every w^2 > 0 on {vehicle.name}",
                             f"the lowest w^2 would be {lowest:.3g} rad^2/s^2")
    for arr in (h2, roll, pitch):
        arr.setflags(write=False)
    return BoundedInput(hover_squared=h2, roll_column=roll, pitch_column=pitch,
                        frequencies=(fx, fy), alpha=alpha)


# ---------------------------------------------------------------------- table
@dataclass(frozen=True)
class TableInput:
    """A rotor-speed table held constant between rows (zero-order hold).

    ``u(tau) = w[k]`` for ``t[k] <= tau < t[k+1]`` (right-continuous), and
    ``w[-1]`` after the last row.  ``left_limit(tau)`` is ``w[k-1]`` at a row
    time ``tau = t[k]`` (``w[k]`` between rows): the integrator uses it for a
    stage at the very end of a step (RK4's fourth stage), so that on a step
    grid aligned with the rows every step sees one held value.  Times within
    :data:`TABLE_TIME_TOL` of a row time count as that row time.  Evaluating
    before the first row raises :class:`ParameterError` (no extrapolation).

    Parameters
    ----------
    t : ndarray, shape (N,)
        Row times [s], strictly increasing.
    w : ndarray, shape (N, n)
        Rotor speeds [rad/s], >= 0.
    name : str, default "table"
        The input's name in results.
    source : str, default "<table>"
        Where the table comes from (a file name), for error messages.
    """

    t: np.ndarray  # (N,) s, strictly increasing
    w: np.ndarray  # (N, n) rad/s
    name: str = "table"
    source: str = "<table>"
    n_rotors: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_rotors", int(self.w.shape[1]))

    def _check(self, tau: np.ndarray) -> None:
        if np.any(tau < self.t[0] - TABLE_TIME_TOL):
            raise ParameterError(f"{self.source}: time", float(np.min(tau)),
                                 f"a time at or after the table's first row t = {self.t[0]} s "
                                 "(the table is not extrapolated backwards)")

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        tau = _times(t)
        self._check(tau)
        k = np.searchsorted(self.t, tau + TABLE_TIME_TOL, side="right") - 1
        return self.w[np.clip(k, 0, len(self.t) - 1)]

    def left_limit(self, t: float | np.ndarray) -> np.ndarray:
        """The held value just before ``t`` (``w[k-1]`` at a row time ``t[k]``).

        Parameters
        ----------
        t : float or ndarray
            Time(s) [s], not before the first row.

        Returns
        -------
        ndarray, shape (..., n)
            Rotor speeds [rad/s].
        """
        tau = _times(t)
        self._check(tau)
        k = np.searchsorted(self.t, tau - TABLE_TIME_TOL, side="left") - 1
        return self.w[np.clip(k, 0, len(self.t) - 1)]


def table_input(t: np.ndarray, w: np.ndarray, *, source: str = "<table>") -> TableInput:
    """A zero-order-hold input from a logged table.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Row times [s], finite and strictly increasing.
    w : ndarray, shape (N, n)
        Rotor speeds [rad/s], finite and >= 0.
    source : str, default "<table>"
        Where the table comes from, for error messages.

    Returns
    -------
    TableInput
    """
    t = check_finite(f"{source}: t", t)
    w = check_finite(f"{source}: rotor speeds", w)
    if t.ndim != 1 or t.size < 1:
        raise ParameterError(f"{source}: t", t, "a 1-D array with at least one time [s]")
    if w.ndim != 2 or w.shape[0] != t.size or w.shape[1] < 1:
        raise ParameterError(f"{source}: rotor speeds", w.shape, f"an array of shape ({t.size}, n)")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        k = int(np.argmin(np.diff(t) > 0))
        raise ParameterError(f"{source}: t", t[k + 1], f"strictly increasing times (row {k + 1} follows {t[k]})")
    if np.any(w < 0):
        raise ParameterError(f"{source}: rotor speeds", float(np.min(w)), "non-negative speeds [rad/s]")
    t = t.copy()
    w = w.copy()
    t.setflags(write=False)
    w.setflags(write=False)
    return TableInput(t=t, w=w, source=source)


def read_rotor_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a logged rotor-speed table: header ``t`` then one column per rotor.

    Format: comma-separated, first line a header whose first field is ``t``
    (time [s]) followed by one (non-empty, unique) name per rotor; then one row
    per sample with the same number of fields.  Times must be finite and
    strictly increasing; speeds [rad/s] finite and >= 0.  Blank lines are
    skipped.

    Parameters
    ----------
    path : str or Path
        The CSV file.

    Returns
    -------
    t : ndarray, shape (N,)
        Times [s].
    w : ndarray, shape (N, n)
        Rotor speeds [rad/s].

    Raises
    ------
    ParameterError
        Naming the file, the (1-based) line and the field of the first problem.
    """
    path = Path(path)
    src = str(path)
    note_input(path, "the rotor speeds")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"{src}", "<unreadable>", "a readable CSV file", exc.strerror or str(exc)) from None
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{src}", f"<byte {exc.object[exc.start]:#04x} at offset {exc.start}>",
                             "a text CSV file (UTF-8)", "it looks binary or is in another encoding") from None
    if "\0" in text:
        raise ParameterError(f"{src}", "<NUL byte>", "a text CSV file (UTF-8)", "it looks binary") from None
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines())) if any(f.strip() for f in r)]
    if not rows:
        raise ParameterError(f"{src}: line 1", "<empty file>", "a header line 't,<rotor 1>,...'")
    hline, header = rows[0]
    header = [h.strip() for h in header]
    if header[0] != "t":
        raise ParameterError(f"{src}: line {hline}, field 1", header[0], "the header 't' (time [s]) first")
    names = header[1:]
    if not names:
        raise ParameterError(f"{src}: line {hline}", ",".join(header), "at least one rotor column after 't'")
    for j, name in enumerate(names):
        if not name or name in header[:j + 1]:
            raise ParameterError(f"{src}: line {hline}, field {j + 2}", name,
                                 "a non-empty rotor column name, unique in the header")
    if len(rows) < 2:
        raise ParameterError(f"{src}: line {hline + 1}", "<no data>", "at least one data row after the header")
    data = np.empty((len(rows) - 1, len(header)))
    prev_t = -math.inf
    for k, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise ParameterError(f"{src}: line {line}", f"{len(row)} fields",
                                 f"{len(header)} fields like the header ({','.join(header)})")
        for j, (name, value) in enumerate(zip(header, row, strict=True)):
            where = f"{src}: line {line}, field {name}"
            try:
                v = float(value)
            except ValueError:
                raise ParameterError(where, value.strip(), "a number") from None
            if not math.isfinite(v):
                raise ParameterError(where, value.strip(), "a finite number")
            if j == 0:
                if v <= prev_t:
                    raise ParameterError(where, v, f"a time > {prev_t} s (times strictly increasing)")
                prev_t = v
            elif v < 0:
                raise ParameterError(where, v, "a non-negative rotor speed [rad/s]")
            data[k, j] = v
    return data[:, 0], data[:, 1:]


# ------------------------------------------------------------------- registry
INPUTS: dict[str, Callable[[Vehicle], RotorInput]] = {"paper": paper_input, "bounded": bounded_input}
"""Named open-loop inputs: name -> factory ``f(vehicle) -> input``."""


def make_input(name: str, vehicle: Vehicle) -> RotorInput:
    """The named input (``paper`` or ``bounded``) for ``vehicle``.

    Parameters
    ----------
    name : {"paper", "bounded"}
        :func:`paper_input` or :func:`bounded_input`.
    vehicle : Vehicle
        The vehicle the input is for (its rotor order; 4 rotors).

    Returns
    -------
    RotorInput
    """
    if name not in INPUTS:
        raise ParameterError("input", name, "one of " + ", ".join(INPUTS))
    return INPUTS[name](vehicle)
