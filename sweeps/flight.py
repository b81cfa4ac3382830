"""One closed-loop flight, recorded in full, and its files: the flight study.

:func:`fly_one` flies a single configuration (vehicle, plant, trajectory,
gains, compensation) with :func:`fbl.sim.closed_loop.fly`, recording every control
tick, including the commanded rotor speeds and, on a plant that simulates its rotors
(``mujoco``, ``mujoco`` lumped excepted, and ``analytic-rotors``: those with ``rotor_speeds_actual``), the
rotors' actual (servo-lagged) speeds.  :func:`write_flight` writes the plots
(:mod:`sweeps.flight_plots`, where the plot functions are), ``flight.csv`` and ``summary.json`` atomically.
The video of a flight (offscreen rendering, ffmpeg) is :mod:`sweeps.video`.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fbl.control.controller import Controller, Gains
from fbl.errors import FblError, ParameterError
from fbl.io.results import atomic_write, provenance, to_jsonable, write_json
from fbl.sim.closed_loop import FlightResult, fly, initial_state
from fbl.sim.setup import FlightSetup
from sweeps.flight_plots import save_flight_plots

__all__ = ["Flight", "fly_one", "write_flight", "flight_csv", "PHYSICAL_FACTOR"]

#: Without a ``max_rotor_speed``, commanded rotor speeds above this many times the hover speed are reported as
#: outside the physical range (thrust ~ omega^2: 9 x the hover thrust, far beyond any multirotor's motors).
PHYSICAL_FACTOR = 3.0


def _reports_rotor_speeds(plant: object) -> bool:
    """Whether ``plant`` reports its rotors' actual speeds: it has ``rotor_speeds_actual`` and the method answers
    (a lumped MuJoCo plant has the method but no per-rotor speeds: it raises :class:`FblError`)."""
    if not hasattr(plant, "rotor_speeds_actual"):
        return False
    try:
        plant.rotor_speeds_actual()
    except FblError:
        return False
    return True


class _RecordingPlant:
    """A plant wrapper that records, at every ``step``, the commanded rotor speeds and (if the
    plant has ``rotor_speeds_actual``) the actual ones, both at the tick's start time."""

    #: it must see every step: the plant's whole-flight kernels (fbl.sim.fused) are not offered through it
    fused_loop = None
    compiled_loop = None

    def __init__(self, plant: object) -> None:
        self._plant = plant
        self.commanded: list[np.ndarray] = []
        self.actual: list[np.ndarray] | None = [] if hasattr(plant, "rotor_speeds_actual") else None

    def __getattr__(self, name: str):
        return getattr(self._plant, name)

    @property
    def batch_size(self) -> int:
        return self._plant.batch_size

    def reset(self, q0: np.ndarray) -> None:
        self.commanded.clear()
        if self.actual is not None:
            self.actual.clear()
        self._plant.reset(q0)

    def step(self, rotor_speeds: np.ndarray, dt: float) -> None:
        self.commanded.append(np.array(rotor_speeds, dtype=float)[0])
        if self.actual is not None:
            self.actual.append(np.array(self._plant.rotor_speeds_actual(), dtype=float)[0])
        self._plant.step(rotor_speeds, dt)

    def observe(self) -> np.ndarray:
        return self._plant.observe()

    def keep(self, index: np.ndarray) -> None:
        self._plant.keep(index)


@dataclass
class Flight:
    """One recorded flight.

    Attributes
    ----------
    setup : FlightSetup
    comp : str
        Compensation (``el``, ``cel``, ``none``).
    gains : dict
        ``kp, ki, kd, kp_pos, kd_pos``.
    trajectory_name : str
    result : FlightResult
        With ``t`` (K,) [s], ``e_eta`` (K, 1, 3) [rad], ``q`` (K, 1, 12), ``p_ref`` (K, 1, 3) [m] at every tick.
    w_cmd : (K - 1, n) [rad/s]
        Commanded rotor speeds of each tick (held until the next).
    w_act : (K - 1, n) [rad/s] or None
        The rotors' actual speeds at each tick's start (plants with ``rotor_speeds_actual`` only).
    """

    setup: FlightSetup
    comp: str
    gains: dict
    trajectory_name: str
    result: FlightResult
    w_cmd: np.ndarray
    w_act: np.ndarray | None

    @property
    def n_valid(self) -> int:
        """Number of recorded ticks up to the last finite state."""
        ok = np.all(np.isfinite(self.result.q[:, 0, :]), axis=1)
        return int(np.argmin(ok)) if not ok.all() else int(ok.size)

    def rotor_speed_range(self) -> dict:
        """Whether the commanded rotor speeds stayed in a physical range: the vehicle's ``max_rotor_speed``, or
        without one :data:`PHYSICAL_FACTOR` x its largest hover speed (thrust ~ omega^2: 9 x the hover thrust).

        ``{"max_commanded_rad_s", "limit_rad_s", "limit", "within"}`` (``limit`` says where the number comes
        from); a verdict of a flight outside it is that of a vehicle that could not fly it.
        """
        v = self.setup.vehicle
        w = self.w_cmd[np.all(np.isfinite(self.w_cmd), axis=1)] if self.w_cmd.size else self.w_cmd
        peak = float(np.max(np.abs(w))) if w.size else float("nan")
        if v.max_rotor_speed is not None:
            limit, source = float(v.max_rotor_speed), f"max_rotor_speed of vehicle {v.name!r}"
        else:
            hover = float(np.max(v.hover_speeds()))
            limit = PHYSICAL_FACTOR * hover
            source = (f"{PHYSICAL_FACTOR:g} x the hover speed {hover:.6g} rad/s; vehicle {v.name!r} has no "
                      "max_rotor_speed")
        return {"max_commanded_rad_s": to_jsonable(peak), "limit_rad_s": limit, "limit": source,
                "within": bool(np.isfinite(peak) and peak <= limit)}

    def warnings(self) -> list[str]:
        """What the verdict does not say: commanded rotor speeds outside the physical range."""
        rs = self.rotor_speed_range()
        if rs["within"] or rs["max_commanded_rad_s"] is None:
            return []
        return [f"commanded rotor speeds reached {rs['max_commanded_rad_s']:.6g} rad/s, above {rs['limit_rad_s']:.6g} "
                f"rad/s = {rs['limit']}: no real vehicle flies this, whatever the verdict"]

    def summary(self) -> dict:
        """The JSON summary of the flight (verdict, errors, gains, plant, rotor-speed range and warnings)."""
        r = self.result
        return {"plant": self.setup.plant, "vehicle": self.setup.vehicle.name, "comp": self.comp,
                "trajectory": self.trajectory_name, "duration_s": self.setup.duration, **self.gains,
                "stable": bool(r.stable[0]), "growth_rate_per_s": to_jsonable(r.growth_rate[0]),
                "status": r.status[0], "reason": r.reason[0], "t_end_s": float(r.t_end[0]),
                "max_error_rad": float(r.max_error[0]), "final_error_rad": to_jsonable(r.final_error[0]),
                "clipped_ticks": int(r.clipped_ticks[0]), "saturated": bool(r.saturated[0]),
                "verdict": r.verdict[0], "summary": r.summary(0), "rotor_speeds": self.rotor_speed_range(),
                "warnings": self.warnings()}


def fly_one(setup: FlightSetup, comp: str, gains: Gains | None = None, trajectory_name: str = "helix",
            progress: object | None = None) -> Flight:
    """Fly one configuration (``gains``: one set, default :class:`Gains`) on ``setup`` and record every tick (see
    :class:`Flight`)."""
    from plants import make_plant

    gains = Gains() if gains is None else gains
    if gains.batch_size != 1:
        raise ParameterError("gains", gains.batch_size, "one set of gains (batch size 1)")
    ctrl = Controller(setup.vehicle, gains, comp, setup.sequence, setup.rate, allocation=setup.allocation)
    plant = make_plant(setup.plant, setup.vehicle, 1, setup.sequence, setup.plant_step, setup.integrator)
    # a plant that reports its rotors' speeds is wrapped to record them too; the others (the analytic N-E plant,
    # so that the recorded flight runs in the fused kernel; a lumped MuJoCo plant) are not: fly() records the
    # commanded speeds itself
    recorder = _RecordingPlant(plant) if _reports_rotor_speeds(plant) else None
    q0 = initial_state(setup.trajectory, setup.vehicle.mass, setup.vehicle.gravity, setup.sequence,
                       setup.start, setup.kick)
    res = fly(recorder or plant, ctrl, setup.trajectory, setup.duration, q0, record=True, record_every=1,
              detector=setup.detector, progress=progress)
    n = setup.vehicle.n_rotors
    if recorder is not None:
        w_cmd = np.array(recorder.commanded).reshape(-1, n)
        w_act = None if recorder.actual is None else np.array(recorder.actual).reshape(-1, n)
    else:  # the ticks whose commands were flown: up to the first that was not (the last tick, or a stop)
        w = res.rotor_speeds[:, 0]
        flown = np.isfinite(w).all(axis=1)
        w_cmd, w_act = w[: int(np.argmin(flown)) if not flown.all() else len(w)], None
    recorded = {name: float(a.flat[0]) if np.all(a == a.flat[0]) else a[0].tolist()  # a number where it is one
                for name, a in ((name, np.asarray(v)) for name, v in vars(gains).items())}
    return Flight(setup, comp, recorded, trajectory_name, res, w_cmd, w_act)


# --------------------------------------------------------------------------------------------- CSV
def flight_csv(f: Flight, every: int = 1) -> str:
    """The flight as CSV text: one row per ``every`` ticks up to the last finite state.

    Columns: ``t`` [s]; ``x, y, z`` [m]; ``vx, vy, vz`` [m/s]; ``phi, theta, psi`` [rad];
    ``phi_dot, theta_dot, psi_dot`` [rad/s]; ``x_ref, y_ref, z_ref`` [m];
    ``e_phi, e_theta, e_psi`` [rad]; ``w1_cmd ..`` [rad/s] the speeds commanded at
    that tick (empty on the last row); on MuJoCo ``w1_act ..`` [rad/s] the actual speeds.
    """
    if every < 1:
        raise ParameterError("every", every, "an integer >= 1")
    r, n = f.result, f.w_cmd.shape[1]
    head = ["t", "x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot",
            "x_ref", "y_ref", "z_ref", "e_phi", "e_theta", "e_psi", *(f"w{i + 1}_cmd" for i in range(n))]
    if f.w_act is not None:
        head += [f"w{i + 1}_act" for i in range(n)]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for k in range(0, f.n_valid, every):
        row = [f"{r.t[k]:.6g}", *(f"{v:.9g}" for v in r.q[k, 0]), *(f"{v:.9g}" for v in r.p_ref[k, 0]),
               *(f"{v:.9g}" for v in r.e_eta[k, 0])]
        for arr in (f.w_cmd, f.w_act):
            if arr is not None:
                row += [f"{v:.9g}" for v in arr[k]] if k < len(arr) else [""] * n
        w.writerow(row)
    return buf.getvalue()


def write_flight(f: Flight, out: str | Path, config: dict, csv_every: int = 10,
                 video: dict | None = None) -> list[Path]:
    """Write attitude_error, path3d, rotor_speeds (PNG + PDF), flight.csv and summary.json into ``out``.

    The figures are :func:`sweeps.flight_plots.save_flight_plots`'s (each line at most 2000 points);
    the CSV has every ``csv_every``-th tick; ``video``: the record of :func:`sweeps.video.render_video`, kept
    in summary.json.
    """
    out = Path(out)
    paths = save_flight_plots(f, out)
    paths.append(atomic_write(out / "flight.csv", flight_csv(f, csv_every)))
    paths.append(write_json(out / "summary.json", {**f.summary(), "csv_every_ticks": csv_every, "config": config,
                                                   "setup": f.setup.as_dict(), "provenance": provenance()}
                             | ({"video": video} if video is not None else {})))
    return paths


