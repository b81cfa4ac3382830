"""``fbl simulate``: integrate one model open loop under a logged rotor-speed table.

The table (CSV: header ``t`` then one column per rotor, speeds in rad/s) is
held constant between rows (zero-order hold, :class:`fbl.inputs.TableInput`).
The model (N-E eqs. 2-3, E-L eq. 4 or c-E-L eq. 32) starts at rest at the
origin, level, or at ``--initial``, at the table's first time, and runs on the
grid ``t_k = t_0 + k h`` up to the last grid point not after the table's last
row.  The output CSV has columns

    t, x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi, p, q, r

(s; inertial position m and velocity m/s; Euler angles rad and their rates
rad/s; body rates ``[p, q, r] = W(eta) eta_dot`` rad/s, eq. 9), written
atomically.  A run that stops early (singular attitude, non-finite state,
runaway) writes the rows up to the stop, prints the reason on stderr and
exits with status 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from fbl import kinematics as kin
from fbl.errors import ParameterError
from fbl.inputs import read_rotor_csv, table_input
from fbl.integrators import INTEGRATORS
from fbl.kinematics import SEQUENCES
from fbl.models import MODELS, make_model
from fbl.openloop import STATE_NAMES, atomic_write, integrate
from fbl.vehicle import PRESETS, load_vehicle

COLUMNS = ("t",) + STATE_NAMES + ("p", "q", "r")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="integrate one model open loop under a rotor-speed CSV table",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter,
                       description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--vehicle", default="paper-x", help="preset (" + ", ".join(PRESETS) + ") or a .toml file")
    p.add_argument("--model", required=True, choices=MODELS, help="ne (Newton-Euler), el (literature E-L), "
                   "cel (corrected E-L)")
    p.add_argument("--rotor-speeds", required=True, type=Path, metavar="FILE.csv",
                   help="CSV: header 't' then one column per rotor [rad/s]; zero-order hold between rows")
    p.add_argument("--step", type=float, default=1e-3, metavar="H", help="integration step [s]")
    p.add_argument("--integrator", choices=INTEGRATORS, default="ode3", help="fixed-step method")
    p.add_argument("--out", required=True, type=Path, metavar="FILE.csv", help="output CSV")
    p.add_argument("--initial", default=None, metavar="x,y,z,vx,vy,vz,phi,theta,psi,dphi,dtheta,dpsi",
                   help="initial generalized state (m, m/s, rad, rad/s); default at rest at the origin, level")
    p.add_argument("--sequence", default="ZYX", type=str.upper, choices=SEQUENCES, metavar="SEQ",
                   help="Euler sequence of eta")
    p.set_defaults(func=run)


def parse_initial(text: str | None) -> np.ndarray:
    """The ``--initial`` string as a (12,) array."""
    if text is None:
        return np.zeros(12)
    parts = [s.strip() for s in text.split(",")]
    if len(parts) != 12:
        raise ParameterError("--initial", text, "12 comma-separated numbers " + ",".join(STATE_NAMES))
    try:
        q0 = np.array([float(s) for s in parts])
    except ValueError:
        raise ParameterError("--initial", text, "12 comma-separated numbers " + ",".join(STATE_NAMES)) from None
    if not np.all(np.isfinite(q0)):
        raise ParameterError("--initial", text, "finite numbers")
    return q0


def trajectory_csv(t: np.ndarray, q: np.ndarray, sequence: str) -> str:
    """CSV text with :data:`COLUMNS` for times t (K,) and generalized states q (K, 12)."""
    body = np.einsum("kij,kj->ki", kin.W(q[:, 6:9], sequence), q[:, 9:12])
    rows = np.column_stack([t, q, body])
    lines = [",".join(COLUMNS)]
    lines += [",".join(repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    vehicle = load_vehicle(args.vehicle)
    t_tab, w_tab = read_rotor_csv(args.rotor_speeds)
    src = str(args.rotor_speeds)
    if w_tab.shape[1] != vehicle.n_rotors:
        raise ParameterError(f"{src}: rotor columns", w_tab.shape[1],
                             f"{vehicle.n_rotors} columns, one per rotor of vehicle {vehicle.name!r}")
    u = table_input(t_tab, w_tab, source=src)
    h = float(args.step)
    if not (np.isfinite(h) and h > 0):
        raise ParameterError("--step", args.step, "a positive step [s]")
    span = float(t_tab[-1] - t_tab[0])
    n = int(np.floor(span / h + 1e-9))
    if n < 1:
        raise ParameterError("--step", h, f"a step no longer than the table's span {span} s")
    if abs(n * h - span) > 1e-9 * max(1.0, span):
        print(f"fbl simulate: note: the table spans {span:g} s, not a multiple of the step; "
              f"the run ends at t = {t_tab[0] + n * h:g} s", file=sys.stderr)
    model = make_model(args.model, vehicle, args.sequence)
    res = integrate(model, u, parse_initial(args.initial), n * h, h, args.integrator, t0=float(t_tab[0]))
    tr = res.member(0)
    atomic_write(args.out, trajectory_csv(tr.t, tr.q, model.sequence))
    if tr.status != "completed":
        print(f"fbl simulate: stopped early: {tr.reason}; wrote {len(tr.t)} rows to {args.out}", file=sys.stderr)
        return 1
    return 0
