"""Throughput at the machine's limit: MuJoCo batch stepping against our closed loops, and the Ki sweep.

One run, one machine, one process:

(a) ``mujoco_raw``: our MuJoCo vehicle (:class:`plants.mujoco_plant.MujocoPlant`'s
    model and its ``mujoco.batch.Batch``) stepped with a constant control, one
    ``Batch.step`` call per 1 ms tick, as a 1 kHz closed loop has to call it:
    the limit for (b).  ``mujoco_raw_one_call`` is the same work in a single
    ``step(nstep=ticks)`` call (no per-tick Python at all), for reference.
(b) ``mujoco_closed_loop``: :func:`fbl.sim.closed_loop.fly` on the MuJoCo plant.
(c) ``analytic_closed_loop``: :func:`fbl.sim.closed_loop.fly` on the analytic N-E
    plant (the fused kernel of :mod:`fbl.sim.fused`).
(d) ``sweep_wall_s``: the wall time of the default Fig. 3-style K_i sweep
    (:func:`sweeps.stability_map.stability_map`: 256 K_i x {el, cel} on the
    helix, 20 s at 1 kHz, one batched flight of 512 runs) on each plant.

``extra.analytic_closed_loop_pretabulated`` repeats (c) with the reference
evaluated at every tick before the timing (``extra.reference_us_per_tick`` is
what that evaluation costs per tick; the built-in trajectories tabulate
vectorised, so it is well under a microsecond): the closed loop without any
reference evaluation.  ``extra.mujoco_sweep_raw_floor_s`` is the time raw
``Batch`` stepping alone needs for the MuJoCo sweep's member-steps (at the best
rate measured at B >= 64), the floor under (d) on MuJoCo before runs are dropped.
(d) flies with early verdicts (:func:`fbl.sim.detector.early_decision`; members stop once their verdict is
certain) and, on MuJoCo, the lumped-rotor model, as ``fbl sweep`` does; ``extra.sweep_wall_s_<plant>_full_horizon``
is the same sweep flown in full (and per rotor), ``extra.sweep_verdict_differences_<plant>`` the number of runs
whose verdicts differ between the two (must be 0) and ``extra.sweep_member_steps_flown_fraction_<plant>`` the
share of the member-steps the early verdicts left to fly.
``steps_per_s.analytic_rotors_closed_loop`` is (c) on the analytic plant with rotor dynamics
(:mod:`plants.rotors`, plant kind ``analytic-rotors``, reaction allocation; the fused kernel too),
``extra.analytic_rotors_to_analytic`` its ratio to (c).  (a) and (b) are measured for both MuJoCo plant kinds:
one spinning body per rotor (``mujoco_raw``, ``mujoco_closed_loop``) and one lumped body
(``mujoco_lumped_raw``, ``mujoco_lumped_closed_loop``), each closed loop against its own raw stepping.
(e) The main job: ``fbl fig3`` (six 20 s flights, B = 6 on MuJoCo, with its default files: fig3.png, fig2.png,
runs.csv, summary.json) timed as a whole process (``extra.fig3_process_wall_s``), beside its physics floor
(``extra.fig3_physics_floor_s``: raw per-tick ``Batch.step`` of its member-steps, 6 x 20 s at 1 kHz on the same
model, measured in the same run) and its import floor (``extra.import_floor_s``: a process that only imports what
the command imports, its figure worker's matplotlib included, and builds its parser).
(e') ``fbl fly --plant analytic`` (one flight of the same horizon) as a whole process with its default files
(three PNGs, flight.csv, summary.json: ``extra.fly_process_wall_s``) and without files
(``extra.fly_no_files_wall_s``), beside its physics floor (``extra.fly_physics_floor_s``: the same flight in this
process, its kernels warm), its import floor (``extra.fly_import_floor_s``: a process that imports what the command
imports and builds its parser) and its kernel floor (``extra.fly_kernel_floor_s``: those imports and one tick of
the flight, which adds numba's one-time start in a process and the loads of the cached kernels the flight calls);
``extra.fly_to_floors`` and ``extra.fly_to_kernel_floor`` are the process's wall over each floor plus physics.
(f) The default atlas of the vehicle (:func:`sweeps.atlas.atlas`: 4 tilts x ``atlas_n`` x ``atlas_n`` gains x 2
compensations, in the process, its kernels warm) on the N-E plant and on the plant with rotor dynamics:
``extra.atlas_wall_s`` = {"analytic": s, "analytic-rotors": s}, ``extra.atlas_cells`` the boundaries.
(g) One Floquet boundary on a periodic reference (:func:`bench_floquet`: the 0.2 m figure-eight at 10 deg, E-L
and c-E-L at 400/40 on the N-E plant): ``extra.floquet_cell_s`` per boundary, its period in ticks, the orbits it
solved and the wall per member-tick (``floquet``; off with ``--no-floquet`` and ``--quick``).

(a)-(c) are simulated steps per second (members x ticks / wall time) at each
batch size ((a) and (b) the medians of ``repeats`` raw / closed-loop pairs measured in turn, the ratio the median
of the pairs' ratios, so that a change of the machine's load moves both sides of a pair); every closed-loop
member flies a stable gain (K_i = 8e3) so none drops out of the batch during the measurement, and half of them use each
compensation.  Each measurement is preceded by an untimed warm-up (numba
cache loading, MuJoCo model compilation).  Peak memory is the process's
maximum resident set size (``resource.getrusage``), which covers the C
allocations of MuJoCo and numba as well as numpy's; it is recorded after each
phase, the largest flights (1024 members on each plant) included.

The machine may be shared, so every figure comes with the load average before
and after and the process CPU time of each measurement (CPU seconds per wall
second above the thread count means other work was competing).
"""

from __future__ import annotations

import os
import platform
import resource
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from fbl.errors import ParameterError

__all__ = ["BenchSettings", "TARGETS", "run_bench", "bench_floquet", "cpu_name", "format_report"]

#: The issue's targets on the 2-core machine.
TARGETS = {
    "mujoco_ratio_at_256": 0.5,
    "mujoco_ratio_at_1": 0.7,
    "mujoco_ratio_at_6_and_more": 0.9,
    "analytic_rotors_to_analytic": 0.5,
    "fig3_to_floors": 1.5,
    "fly_to_floors": 1.5,
    "analytic_steps_per_s_at_256": 2.0e6,
    "sweep_wall_s_analytic": 30.0,
    "sweep_wall_s_mujoco": 60.0,
    "peak_memory_mib": 1024.0,
    "cold_start_s_fig3": 20.0,
    "cold_to_warm_atlas_fly": 2.0,
}


#: sweep plants of the benchmark -> (plant, integrator): ``mujoco-euler`` is the MuJoCo plant on MuJoCo's
#: semi-implicit Euler integrator, about 3.5x cheaper per step than RK4 but first order (its boundary is shown
#: beside RK4's so that the bias can be read off); ``mujoco-lumped`` the MuJoCo plant with one equivalent
#: spinning body instead of one per rotor (the same dynamics, cheaper)
SWEEP_PLANTS = {"analytic": ("analytic", "rk4"), "mujoco": ("mujoco", "rk4"), "mujoco-euler": ("mujoco", "euler"),
                "mujoco-lumped": ("mujoco-lumped", "rk4")}


@dataclass
class BenchSettings:
    """What to measure.

    ``work`` is the number of member-steps each throughput measurement aims at:
    a batch of B flies ``max(min_ticks, work // B)`` ticks, capped at ``max_ticks``.
    """

    batch_sizes: tuple[int, ...] = (1, 6, 64, 256, 1024)
    work: int = 256_000
    min_ticks: int = 100
    max_ticks: int = 4000
    sweep_ki: int = 256
    sweep_range: tuple[float, float] = (8e3, 20e3)
    sweep_duration: float = 20.0
    sweep_plants: tuple[str, ...] = ("analytic", "mujoco", "mujoco-lumped", "mujoco-euler")
    mujoco: bool = True
    vehicle: str = "paper-x"
    rate: float = 1000.0
    fig3_duration: float = 20.0
    repeats: int = 3
    atlas_n: int = 32
    cold_start: bool = True
    floquet: bool = True

    @classmethod
    def quick(cls, **overrides) -> BenchSettings:
        """A smoke run of a few seconds (tiny batches, short sweep)."""
        base: dict[str, Any] = dict(batch_sizes=(1, 4), work=400, min_ticks=20, max_ticks=200, sweep_ki=4,
                                    sweep_duration=0.2, fig3_duration=0.0, repeats=1, atlas_n=2,
                                    cold_start=False, floquet=False)
        return cls(**(base | overrides))

    def __post_init__(self) -> None:
        bs = tuple(int(b) for b in self.batch_sizes)
        if not bs or any(b < 1 for b in bs):
            raise ParameterError("batch_sizes", self.batch_sizes, "batch sizes >= 1")
        self.batch_sizes = bs
        bad = [k for k in self.sweep_plants if k not in SWEEP_PLANTS]
        if bad:
            raise ParameterError("sweep_plants", bad, "plants among " + ", ".join(SWEEP_PLANTS))
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or self.repeats < 1:
            raise ParameterError("repeats", self.repeats, "an integer >= 1 (raw / closed-loop pairs per batch size)")
        if isinstance(self.atlas_n, bool) or not isinstance(self.atlas_n, int) or not 0 <= self.atlas_n <= 256:
            raise ParameterError("atlas_n", self.atlas_n, "an integer in [0, 256] (K_p and K_d points; 0: no atlas)")
        if not (self.fig3_duration >= 0):
            raise ParameterError("fig3_duration", self.fig3_duration, "a flight time >= 0 s (0: no fig3 timing)")
        if self.sweep_ki < 0 or self.sweep_duration <= 0:
            raise ParameterError("sweep", (self.sweep_ki, self.sweep_duration), "sweep_ki >= 0 (0: no sweep) and a "
                                 "duration > 0 s")

    def ticks(self, B: int) -> int:
        return int(min(self.max_ticks, max(self.min_ticks, self.work // B)))


def cpu_name() -> str:
    """The CPU model from /proc/cpuinfo (platform.processor() elsewhere)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _peak_rss_mib() -> float:
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return kib / (1024.0 * 1024.0) if sys.platform == "darwin" else kib / 1024.0


def _loadavg() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


@dataclass
class _Timer:
    wall: float = 0.0
    cpu: float = 0.0
    _w: float = field(default=0.0, repr=False)
    _c: float = field(default=0.0, repr=False)

    def __enter__(self) -> _Timer:
        self._w, self._c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.wall = time.perf_counter() - self._w
        self.cpu = time.process_time() - self._c


def _mujoco_available() -> bool:
    try:
        import mujoco.batch  # noqa: F401
    except ImportError:
        return False
    return True


def _q0(vehicle, trajectory) -> np.ndarray:
    from fbl.sim.closed_loop import initial_state

    return initial_state(trajectory, vehicle.mass, vehicle.gravity, kick=(0.02, 0.02, 0.02))


def _raw_mujoco(vehicle, B: int, ticks: int, q0: np.ndarray, rotors: str = "each") -> dict:
    """Constant-control Batch stepping of the plant's own model: per-tick calls and one call."""
    from plants.mujoco_plant import MujocoPlant

    plant = MujocoPlant(vehicle, B, rotors=rotors)
    plant.reset(np.broadcast_to(q0, (B, 12)))  # hover rotor speeds: the control the Batch holds
    batch = plant.mj_batch  # the plant's mujoco.batch.Batch, stepped directly (read-only use of the plant)
    nstep = int(round(1.0 / (1000.0 * plant.plant_step))) or 1
    batch.step(nstep=nstep)  # warm-up
    with _Timer() as t1:
        for _ in range(ticks):
            batch.step(nstep=nstep)
    plant.reset(np.broadcast_to(q0, (B, 12)))
    with _Timer() as t2:
        batch.step(nstep=ticks * nstep)
    steps = B * ticks
    return {"per_tick": steps / t1.wall, "one_call": steps / t2.wall, "cpu_per_wall": t1.cpu / t1.wall,
            "nthread": plant.nthread}


class _Pretabulated:
    """``trajectory`` evaluated at every tick before the timing starts, served through ``tabulate(times)``.

    Measures the closed loop without the cost of evaluating the reference in
    Python, i.e. what a vectorised ``tabulate`` in the trajectory would give
    (see :func:`fbl.sim.fused.reference_table`).  Uses no equation of its own.
    """

    def __init__(self, trajectory, ticks: int, rate: float) -> None:
        from fbl.sim.fused import reference_table

        self.batch_size = trajectory.batch_size
        self._rate = rate
        with _Timer() as t:
            self._table = reference_table(trajectory, np.arange(ticks + 1) / rate)
        self.us_per_tick = t.wall / (ticks + 1) * 1e6

    def __call__(self, t: float):  # pragma: no cover - the loops use tabulate
        raise AssertionError("a pretabulated trajectory is read through tabulate()")

    def tabulate(self, times: np.ndarray) -> np.ndarray:
        return self._table[np.rint(np.asarray(times) * self._rate).astype(np.int64)]


def _closed_loop(kind: str, vehicle, B: int, ticks: int, q0: np.ndarray, trajectory, rate: float) -> dict:
    from fbl.control.controller import Controller, Gains
    from fbl.sim.closed_loop import fly
    from plants import make_plant

    comps = ["el" if i % 2 == 0 else "cel" for i in range(B)]
    ctrl = Controller(vehicle, Gains(ki=np.full(B, 8e3)), comps, rate=rate)
    plant = make_plant(kind, vehicle, B)
    with _Timer() as t:
        res = fly(plant, ctrl, trajectory, ticks / rate, q0)
    return {"steps_per_s": B * ticks / t.wall, "cpu_per_wall": t.cpu / t.wall,
            "completed": int(sum(s == "completed" for s in res.status))}


def _process_wall(argv: list[str], cache_dir: str | None = None) -> float:
    """Wall time [s] of ``python argv`` as a process (this interpreter, this package on its path); with
    ``cache_dir``, numba's caches there (``NUMBA_CACHE_DIR``) instead of beside the sources."""
    import subprocess

    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    t = time.perf_counter()
    subprocess.run([sys.executable, *argv], check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


#: what ``fbl fig3`` imports before it flies: the command line (its parser), the batch and the plant, the figures
_IMPORTS = ("import fbl.cli.app as a; a.build_parser(); import sweeps.fig3, plants.mujoco_plant, "
            "fbl.sim.closed_loop, matplotlib.figure")


def _fig3(settings: BenchSettings, vehicle, q0: np.ndarray) -> dict:
    """(e): ``fbl fig3`` as a process with its default files, its physics floor and its import floor."""
    import tempfile

    ticks = int(round(settings.fig3_duration * settings.rate))
    raw = _raw_mujoco(vehicle, 6, ticks, q0)  # 6 flights x the horizon, raw per-tick stepping
    floor = 6 * ticks / raw["per_tick"]
    imports = min(_process_wall(["-c", _IMPORTS]) for _ in range(2))
    with tempfile.TemporaryDirectory() as tmp:
        argv = ["-m", "fbl.cli", "fig3", "--quiet", "--duration", f"{settings.fig3_duration:g}", "--vehicle",
                settings.vehicle, "--out", os.path.join(tmp, "fig3")]
        _process_wall(argv)  # warm-up: numba's caches and the files' directory, outside the timing
        wall = _process_wall(argv)
    return {"fig3_process_wall_s": wall, "fig3_physics_floor_s": floor, "import_floor_s": imports,
            "fig3_to_floors": wall / (floor + imports), "fig3_member_steps": 6 * ticks}


#: what ``fbl fly`` imports before it flies: the command line (its parser), the recorded flight, its files and figures
_FLY_IMPORTS = ("import fbl.cli.app as a; a.build_parser(); import fbl.sim.recorded, sweeps.flight, "
                "sweeps.flight_plots, plants.analytic, matplotlib.figure")
#: ... and then one tick of the flight: numba's one-time start in a process (its target's registries, which import
#: scipy.linalg for its BLAS check) and the loads of the cached kernels the flight calls
_FLY_KERNEL_START = _FLY_IMPORTS + ("; from fbl.dynamics.presets import preset; from fbl.sim.setup import FlightSetup; "
                                    "from trajectories.shapes import Helix; fbl.sim.recorded.fly_one(FlightSetup("
                                    "preset('{vehicle}'), Helix(), duration=0.001), 'cel')")


def _fly(settings: BenchSettings, vehicle) -> dict:
    """(e'): ``fbl fly --plant analytic`` (one flight of ``fig3_duration``) as a process, with its default files and
    without files, beside its physics floor (the same flight in this process, warm), its import floor and its
    kernel floor (the imports and one tick: numba's start in a process)."""
    import tempfile

    from fbl.sim.recorded import fly_one
    from fbl.sim.setup import FlightSetup
    from trajectories.shapes import Helix

    setup = FlightSetup(vehicle, Helix(), duration=settings.fig3_duration, rate=settings.rate)
    fly_one(setup, "cel")  # warm
    physics = []
    for _ in range(3):
        with _Timer() as t:
            fly_one(setup, "cel")
        physics.append(t.wall)
    imports = min(_process_wall(["-c", _FLY_IMPORTS]) for _ in range(2))
    kernel = min(_process_wall(["-c", _FLY_KERNEL_START.format(vehicle=settings.vehicle)]) for _ in range(2))
    base = ["-m", "fbl.cli", "fly", "--quiet", "--plant", "analytic", "--duration", f"{settings.fig3_duration:g}",
            "--vehicle", settings.vehicle, "--rate", f"{settings.rate:g}"]
    with tempfile.TemporaryDirectory() as tmp:
        argv = base + ["--out", os.path.join(tmp, "fly")]
        _process_wall(argv)  # warm-up: numba's caches and the files' directory, outside the timing
        wall = min(_process_wall(argv) for _ in range(2))
    no_files = min(_process_wall(base + ["--no-files"]) for _ in range(2))
    floor = min(physics)
    return {"fly_process_wall_s": wall, "fly_no_files_wall_s": no_files, "fly_physics_floor_s": floor,
            "fly_import_floor_s": imports, "fly_kernel_floor_s": kernel, "fly_to_floors": wall / (imports + floor),
            "fly_to_kernel_floor": wall / (kernel + floor)}


#: the commands whose first run ``extra.cold_start_s`` times (name -> the command line after ``fbl``)
COLD_START_COMMANDS = {
    "fig3": ["fig3", "--no-files", "--quiet"],
    "atlas": ["atlas", "--no-files", "--quiet"],
    "fly": ["fly", "--no-files", "--quiet"],
}


def _cold_start(settings: BenchSettings) -> dict:
    """(f): each of :data:`COLD_START_COMMANDS` (for the bench's vehicle) as a process twice, with numba's caches
    in a fresh empty directory: the first run compiles every kernel it calls (what the first run on a machine
    pays, but for Python's own bytecode caches), the second loads them (a warm run)."""
    import tempfile

    cold: dict[str, float] = {}
    warm: dict[str, float] = {}
    for name, args in COLD_START_COMMANDS.items():
        argv = ["-m", "fbl.cli", *args, "--vehicle", settings.vehicle]
        with tempfile.TemporaryDirectory() as cache:
            cold[name] = _process_wall(argv, cache_dir=cache)
            warm[name] = _process_wall(argv, cache_dir=cache)
    return {"cold_start_s": cold, "warm_run_s": warm,
            "cold_to_warm": {name: cold[name] / warm[name] for name in cold}}


def _sweep(kind: str, settings: BenchSettings, vehicle, trajectory, early: bool = True, lumped: bool = True) -> dict:
    from fbl.control.controller import Gains
    from fbl.sim.setup import FlightSetup
    from sweeps.stability_map import stability_map

    plant, integrator = SWEEP_PLANTS[kind]
    setup = FlightSetup(vehicle=vehicle, trajectory=trajectory, duration=settings.sweep_duration, plant_name=plant,
                        rate=settings.rate, integrator=integrator)
    ki = np.linspace(*settings.sweep_range, settings.sweep_ki)
    with _Timer() as t:
        m = stability_map(setup, float(Gains.kp), ki, float(Gains.kd), ("el", "cel"), early=early, lumped=lumped)
    b = m.boundary()
    runs = int(2 * ki.size)
    return {"wall_s": t.wall, "cpu_per_wall": t.cpu / t.wall, "runs": runs, "early": early, "lumped": lumped,
            "member_steps": int(runs * round(settings.sweep_duration * settings.rate)),
            "member_steps_flown_fraction": (float(np.sum(m.t_end) / (runs * settings.sweep_duration))
                                            if m.t_end is not None else None),
            "decided_early": int(np.sum(m.decided_early)) if m.decided_early is not None else 0,
            "stable": {c: int(m.stable[i, 0].sum()) for i, c in enumerate(m.comps)},
            "grid_boundary_ki": {c: float(b[i, 0]) for i, c in enumerate(m.comps)},
            "verdict": np.asarray(m.verdict).ravel().tolist() if m.verdict is not None else None}


def _differences(a: dict, b: dict) -> int | None:
    """Runs whose verdicts differ between two sweeps of the same grid."""
    if a.get("verdict") is None or b.get("verdict") is None:
        return None
    return int(sum(x != y for x, y in zip(a["verdict"], b["verdict"], strict=True)))


def run_bench(settings: BenchSettings | None = None, log=None) -> dict:
    """Run the benchmark; returns the JSON-able report (see the module docstring)."""
    from fbl.dynamics.vehicle_toml import load_vehicle
    from trajectories.shapes import Helix

    s = settings if settings is not None else BenchSettings()
    say = log if log is not None else (lambda msg: None)
    vehicle = load_vehicle(s.vehicle)
    traj = Helix()
    q0 = _q0(vehicle, traj)
    mj = s.mujoco and _mujoco_available()
    load0, t_start = _loadavg(), time.perf_counter()
    memory: dict[str, float] = {"start": _peak_rss_mib()}
    t = _BenchTables(len(s.batch_sizes))

    # warm-up: numba's compiled kernels (one member flies a kernel of its own, several the parallel one) and
    # MuJoCo's model, outside every timing
    for kind in ("analytic", "analytic-rotors") + (("mujoco", "mujoco-lumped") if mj else ()):
        for B in (1, 2):
            _closed_loop(kind, vehicle, B, 5, q0, traj, s.rate)
    for i, B in enumerate(s.batch_sizes):
        _bench_analytic(t, i, B, s, vehicle, q0, traj, say)
        if mj:
            _bench_mujoco(t, i, B, s, vehicle, q0, traj, say)
        memory[f"B={B}"] = _peak_rss_mib()
    extra = t.extra
    if mj and s.fig3_duration > 0:
        say(f"fbl fig3 ({s.fig3_duration:g} s, with its files) as a process, its physics and import floors ...")
        extra |= _fig3(s, vehicle, q0)
        say(f"fbl fig3: {extra['fig3_process_wall_s']:.2f} s; physics floor {extra['fig3_physics_floor_s']:.2f} s, "
            f"import floor {extra['import_floor_s']:.2f} s")
    if s.fig3_duration > 0:
        say(f"fbl fly ({s.fig3_duration:g} s on the analytic plant, with and without its files) as a process, its "
            "physics, import and kernel floors ...")
        extra |= _fly(s, vehicle)
        say(f"fbl fly: {extra['fly_process_wall_s']:.2f} s ({extra['fly_no_files_wall_s']:.2f} s without files); "
            f"physics floor {extra['fly_physics_floor_s']:.3f} s, import floor {extra['fly_import_floor_s']:.2f} s, "
            f"kernel floor {extra['fly_kernel_floor_s']:.2f} s")
    if s.cold_start:
        say("first runs (numba's caches empty) and second runs of " + ", ".join(COLD_START_COMMANDS)
            + " as processes ...")
        extra |= _cold_start(s)
        cold, warm = extra["cold_start_s"], extra["warm_run_s"]
        say("first run / second run: " + ", ".join(f"{k} {cold[k]:.1f} / {warm[k]:.1f} s" for k in cold))
    if s.atlas_n > 0:
        _bench_atlas(extra, s, vehicle, say)
    if s.floquet:
        extra |= bench_floquet(vehicle, s.rate)
        say(f"Floquet boundary on a {extra['floquet_period_ticks']}-tick figure-eight: "
            f"{extra['floquet_cell_s']:.1f} s per cell, {extra['floquet_us_per_cell_tick']:.0f} us per cell and tick")
    sweep_wall, sweeps = _bench_sweeps(extra, memory, s, vehicle, traj, mj, say)
    return _bench_report(t, s, sweep_wall, sweeps, memory, load0, t_start)


class _BenchTables:
    """The benchmark's measurements per batch size as they are taken: steps per second, the raw-to-closed-loop
    ratios of each pair (``pair_ratio``) and everything else (``extra``)."""

    def __init__(self, n: int) -> None:
        self.sps: dict[str, list[float | None]] = {
            "mujoco_raw": [None] * n, "mujoco_closed_loop": [None] * n, "mujoco_lumped_raw": [None] * n,
            "mujoco_lumped_closed_loop": [None] * n, "analytic_closed_loop": [None] * n,
            "analytic_rotors_closed_loop": [None] * n}
        self.extra: dict[str, Any] = {
            "mujoco_raw_one_call": [None] * n, "cpu_per_wall": {k: [None] * n for k in self.sps}, "ticks": [],
            "analytic_closed_loop_pretabulated": [None] * n, "reference_us_per_tick": None,
            "analytic_rotors_to_analytic": [None] * n, "fig3_process_wall_s": None, "fig3_physics_floor_s": None,
            "import_floor_s": None, "fig3_to_floors": None,
            "fly_process_wall_s": None}
        self.pair_ratio: dict[str, list[float | None]] = {"mujoco_closed_loop": [None] * n,
                                                          "mujoco_lumped_closed_loop": [None] * n}


def _bench_analytic(t: _BenchTables, i: int, B: int, s: BenchSettings, vehicle, q0: np.ndarray, traj,
                    say: Callable[[str], None]) -> None:
    """Batch size ``B`` (the ``i``-th): the analytic closed loop (the reference computed per tick, and tabulated in
    advance) and the analytic plant with rotor dynamics."""
    sps, extra = t.sps, t.extra
    ticks = s.ticks(B)
    extra["ticks"].append(ticks)
    r = _closed_loop("analytic", vehicle, B, ticks, q0, traj, s.rate)
    sps["analytic_closed_loop"][i] = r["steps_per_s"]
    extra["cpu_per_wall"]["analytic_closed_loop"][i] = r["cpu_per_wall"]
    pre = _Pretabulated(traj, ticks, s.rate)
    rp = _closed_loop("analytic", vehicle, B, ticks, q0, pre, s.rate)
    extra["analytic_closed_loop_pretabulated"][i] = rp["steps_per_s"]
    extra["reference_us_per_tick"] = pre.us_per_tick
    # the analytic plant with rotor dynamics (the fused kernel with the rotor states)
    rr = _closed_loop("analytic-rotors", vehicle, B, ticks, q0, traj, s.rate)
    sps["analytic_rotors_closed_loop"][i] = rr["steps_per_s"]
    extra["cpu_per_wall"]["analytic_rotors_closed_loop"][i] = rr["cpu_per_wall"]
    extra["analytic_rotors_to_analytic"][i] = rr["steps_per_s"] / r["steps_per_s"]
    say(f"B={B:5d} analytic-rotors closed loop {rr['steps_per_s']:12.4g} steps/s")
    say(f"B={B:5d} analytic closed loop {r['steps_per_s']:12.4g} steps/s ({ticks} ticks); reference "
        f"tabulated in advance {rp['steps_per_s']:12.4g}")


def _bench_mujoco(t: _BenchTables, i: int, B: int, s: BenchSettings, vehicle, q0: np.ndarray, traj,
                  say: Callable[[str], None]) -> None:
    """Batch size ``B`` (the ``i``-th) on both MuJoCo models: raw ``mujoco.batch`` stepping and the closed loop in
    turn, ``s.repeats`` pairs (a load change moves both of a pair), their medians."""
    sps, extra, pair_ratio = t.sps, t.extra, t.pair_ratio
    ticks = s.ticks(B)
    for kind, rotors, raw_key, loop_key in (("mujoco", "each", "mujoco_raw", "mujoco_closed_loop"),
                                            ("mujoco-lumped", "lumped", "mujoco_lumped_raw",
                                             "mujoco_lumped_closed_loop")):
        pairs = []  # raw and closed loop in turn: a load change moves both of a pair
        for _ in range(s.repeats):
            raw = _raw_mujoco(vehicle, B, ticks, q0, rotors=rotors)
            r = _closed_loop(kind, vehicle, B, ticks, q0, traj, s.rate)
            pairs.append((raw, r))
        sps[raw_key][i] = float(np.median([p[0]["per_tick"] for p in pairs]))
        sps[loop_key][i] = float(np.median([p[1]["steps_per_s"] for p in pairs]))
        pair_ratio[loop_key][i] = float(np.median([p[1]["steps_per_s"] / p[0]["per_tick"] for p in pairs]))
        extra["cpu_per_wall"][raw_key][i] = float(np.median([p[0]["cpu_per_wall"] for p in pairs]))
        extra["cpu_per_wall"][loop_key][i] = float(np.median([p[1]["cpu_per_wall"] for p in pairs]))
        if kind == "mujoco":
            extra["mujoco_raw_one_call"][i] = float(np.median([p[0]["one_call"] for p in pairs]))
            extra.setdefault("mujoco_nthread", []).append(pairs[0][0]["nthread"])
        say(f"B={B:5d} {kind} raw {sps[raw_key][i]:12.4g} steps/s, closed loop {sps[loop_key][i]:12.4g} "
            f"(median of {s.repeats} pairs; ratio {pair_ratio[loop_key][i]:.2f})")


def _bench_atlas(extra: dict, s: BenchSettings, vehicle, say: Callable[[str], None]) -> None:
    """The default atlas (4 tilts x n x n gains x 2 compensations) timed on both linearised plants."""
    from sweeps.atlas import atlas, default_gain_ranges

    kp, kd, _ = default_gain_ranges(vehicle, s.rate, s.atlas_n, s.atlas_n)
    extra["atlas_cells"] = 4 * s.atlas_n * s.atlas_n * 2
    extra["atlas_wall_s"] = {}
    for kind in ("analytic", "analytic-rotors"):
        extra["atlas_wall_s"][kind] = atlas(vehicle, kp=kp, kd=kd, plant=kind, rate=s.rate).wall_s
        say(f"atlas of {vehicle.name} on {kind}: {extra['atlas_cells']} boundaries in "
            f"{extra['atlas_wall_s'][kind]:.1f} s")


def bench_floquet(vehicle, rate: float = 1000.0, radius: float = 0.2, peak_tilt_deg: float = 10.0) -> dict:
    """What one Floquet boundary costs (issue 31's atlas on periodic references is built of them): E-L and c-E-L on
    the figure-eight of ``radius`` [m] (the registry's ``lissajous``) at ``peak_tilt_deg`` on the N-E plant, at
    the paper's 400/40.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    rate : float, default 1000
        Control rate [Hz].
    radius : float, default 0.2
        The figure-eight's size [m] (half-widths radius / 2.5, radius / 5).
    peak_tilt_deg : float, default 10
        Its peak tilt [deg] (the period rounded to a whole 20 ms).

    Returns
    -------
    dict
        ``floquet_cell_s`` (wall per boundary), ``floquet_period_ticks``, ``floquet_orbits_per_cell`` (exact orbits
        solved), ``floquet_us_per_cell_tick`` (wall per boundary and tick of the period: a cost that does not
        depend on how the engine spends it; two cells per call, so a batch's fixed costs are in it).
    """
    from fbl.analysis.floquet import floquet_boundaries, period_ticks
    from fbl.analysis.linear_engine import Group, LoopSettings
    from trajectories.registry import TrajectorySpec

    ref = TrajectorySpec(name="lissajous", radius=radius, peak_tilt=peak_tilt_deg).build()
    settings = LoopSettings.of(vehicle, rate=rate)
    P = period_ticks(ref, rate)
    groups = [Group(ref, c, np.array([400.0]), np.array([40.0])) for c in ("el", "cel")]  # type: ignore[arg-type]
    t0 = time.perf_counter()
    fb = floquet_boundaries(settings, groups, P, rtol=1e-3)
    wall = time.perf_counter() - t0
    return {"floquet_cell_s": wall / 2, "floquet_period_ticks": P, "floquet_orbits_per_cell": fb.evaluations / 2,
            "floquet_us_per_cell_tick": 1e6 * wall / (2 * P)}


def _bench_sweeps(extra: dict, memory: dict, s: BenchSettings, vehicle, traj, mj: bool,
                  say: Callable[[str], None]) -> tuple[dict[str, float | None], dict[str, dict]]:
    """The K_i sweep timed on each plant of ``s.sweep_plants`` (the analytic and MuJoCo ones also without early
    verdicts); (the sweep wall times of the targets' two plants, every sweep's report)."""
    sweep_wall: dict[str, float | None] = {"analytic": None, "mujoco": None}
    sweeps: dict[str, dict] = {}
    if s.sweep_ki <= 0:
        return sweep_wall, sweeps
    for kind in s.sweep_plants:
        if kind.startswith("mujoco") and not mj:
            continue
        say(f"sweep on {kind}: {s.sweep_ki} K_i x 2 compensations x {s.sweep_duration:g} s ...")
        sweeps[kind] = _sweep(kind, s, vehicle, traj)
        if kind in sweep_wall:
            sweep_wall[kind] = sweeps[kind]["wall_s"]
        else:  # the schema's sweep_wall_s holds the two plants of the targets
            extra[f"sweep_wall_s_{kind.replace('-', '_')}"] = sweeps[kind]["wall_s"]
        memory[f"sweep {kind}"] = _peak_rss_mib()
        say(f"sweep on {kind}: {sweeps[kind]['wall_s']:.1f} s, "
            f"{100 * sweeps[kind]['member_steps_flown_fraction']:.1f} % of the member-steps flown")
        if kind in ("analytic", "mujoco"):  # the same sweep without early verdicts (and, MuJoCo, per rotor)
            full = _sweep(kind, s, vehicle, traj, early=False, lumped=False)
            diff = _differences(sweeps[kind], full)
            extra[f"sweep_wall_s_{kind}_full_horizon"] = full["wall_s"]
            extra[f"sweep_verdict_differences_{kind}"] = diff
            extra[f"sweep_member_steps_flown_fraction_{kind}"] = sweeps[kind]["member_steps_flown_fraction"]
            sweeps[f"{kind}-full-horizon"] = full
            say(f"sweep on {kind}, full horizon{' and per rotor' if kind == 'mujoco' else ''}: "
                f"{full['wall_s']:.1f} s; verdicts that differ: {diff}")
    return sweep_wall, sweeps


def _bench_report(t: _BenchTables, s: BenchSettings, sweep_wall: dict, sweeps: dict, memory: dict,
                  load0: Any, t_start: float) -> dict:
    """The JSON-able report of the measurements, with the machine, the settings and the targets met."""
    import numba

    sps, extra, pair_ratio = t.sps, t.extra, t.pair_ratio

    def ratio(key: str) -> list:
        return [None if (a is None or r is None) else a / r for a, r in zip(sps[key], sps["mujoco_raw"], strict=True)]

    # the floor under the MuJoCo sweep: its member-steps at the best raw Batch stepping rate measured (B >= 64),
    # i.e. the physics alone with no controller and no run dropped
    raw_big: list[float] = [r for B, r in zip(s.batch_sizes, sps["mujoco_raw"], strict=True)
                            if B >= 64 and r is not None]
    if "mujoco" in sweeps and raw_big:
        extra["mujoco_sweep_raw_floor_s"] = sweeps["mujoco"]["member_steps"] / max(raw_big)
    report = {
        "batch_sizes": list(s.batch_sizes),
        "steps_per_s": sps,
        "ratio_to_raw": {"mujoco_closed_loop": pair_ratio["mujoco_closed_loop"],
                         "mujoco_lumped_closed_loop": pair_ratio["mujoco_lumped_closed_loop"],
                         "analytic_closed_loop": ratio("analytic_closed_loop")},
        "sweep_wall_s": sweep_wall,
        "peak_memory_mib": _peak_rss_mib(),
        "cpu": cpu_name(),
        "threads": int(numba.get_num_threads()),
        "cpu_count": os.cpu_count(),
        "load_average": {"before": load0, "after": _loadavg()},
        "wall_s": time.perf_counter() - t_start,
        "memory_after_phase_mib": memory,
        "sweeps": sweeps,
        "extra": extra,
        "settings": asdict(s),
        "targets": TARGETS,
    }
    report["meets"] = _meets(report)
    return report


def _meets(r: dict) -> dict:
    """Which targets the report meets (None where it did not measure the quantity)."""
    bs = r["batch_sizes"]
    i = bs.index(256) if 256 in bs else None
    ratio = r["ratio_to_raw"]["mujoco_closed_loop"][i] if i is not None else None
    ana = r["steps_per_s"]["analytic_closed_loop"][i] if i is not None else None
    sw = r["sweep_wall_s"]
    full = r["settings"]["sweep_ki"] == 256 and r["settings"]["sweep_duration"] == 20.0
    both = [x for key in ("mujoco_closed_loop", "mujoco_lumped_closed_loop")
            for B, x in zip(bs, r["ratio_to_raw"][key], strict=True) if x is not None and B >= 6]
    at1 = [x for key in ("mujoco_closed_loop", "mujoco_lumped_closed_loop")
           for B, x in zip(bs, r["ratio_to_raw"][key], strict=True) if x is not None and B == 1]
    rot = [x for x in r["extra"]["analytic_rotors_to_analytic"] if x is not None]
    f3, fl = r["extra"].get("fig3_to_floors"), r["extra"].get("fly_to_floors")
    cold, ctw = r["extra"].get("cold_start_s"), r["extra"].get("cold_to_warm")
    return {
        "cold_start_s_fig3": None if not cold else cold["fig3"] <= TARGETS["cold_start_s_fig3"],
        "cold_to_warm_atlas_fly": None if not ctw
        else max(ctw["atlas"], ctw["fly"]) <= TARGETS["cold_to_warm_atlas_fly"],
        "mujoco_ratio_at_256": None if ratio is None else ratio >= TARGETS["mujoco_ratio_at_256"],
        "mujoco_ratio_at_1": min(at1) >= TARGETS["mujoco_ratio_at_1"] if at1 else None,
        "mujoco_ratio_at_6_and_more": min(both) >= TARGETS["mujoco_ratio_at_6_and_more"] if both else None,
        "analytic_rotors_to_analytic": min(rot) >= TARGETS["analytic_rotors_to_analytic"] if rot else None,
        "fig3_to_floors": None if f3 is None else f3 <= TARGETS["fig3_to_floors"],
        "fly_to_floors": None if fl is None else fl <= TARGETS["fly_to_floors"],
        "analytic_steps_per_s_at_256": None if ana is None else ana >= TARGETS["analytic_steps_per_s_at_256"],
        "sweep_wall_s_analytic": None if (sw["analytic"] is None or not full)
        else sw["analytic"] <= TARGETS["sweep_wall_s_analytic"],
        "sweep_wall_s_mujoco": None if (sw["mujoco"] is None or not full)
        else sw["mujoco"] <= TARGETS["sweep_wall_s_mujoco"],
        "peak_memory_mib": r["peak_memory_mib"] <= TARGETS["peak_memory_mib"],
    }


def _fmt(x, spec: str = ".3g") -> str:
    if x is not None:
        return format(x, spec)
    width = spec.split(".")[0]
    return "-".rjust(int(width)) if width.isdigit() else "-"


def format_report(r: dict) -> str:
    """The human-readable table of a report."""
    lines = [f"fbl bench on {r['cpu']} ({r['cpu_count']} CPUs, {r['threads']} numba threads), "
             f"load average {r['load_average']['before']} -> {r['load_average']['after']}",
             f"{'B':>6} {'mujoco raw':>11} {'loop':>11} {'ratio':>5} {'lumped raw':>11} {'loop':>11} {'ratio':>5}"
             f" {'analytic loop':>13} {'ratio':>6} {'rotor plant':>11} {'/N-E':>5} {'pretabulated':>12}"]
    sps, rat, ex = r["steps_per_s"], r["ratio_to_raw"], r["extra"]
    for i, B in enumerate(r["batch_sizes"]):
        lines.append(f"{B:6d} {_fmt(sps['mujoco_raw'][i], '11.4g')} {_fmt(sps['mujoco_closed_loop'][i], '11.4g')} "
                     f"{_fmt(rat['mujoco_closed_loop'][i], '5.2f')} {_fmt(sps['mujoco_lumped_raw'][i], '11.4g')} "
                     f"{_fmt(sps['mujoco_lumped_closed_loop'][i], '11.4g')} "
                     f"{_fmt(rat['mujoco_lumped_closed_loop'][i], '5.2f')} "
                     f"{_fmt(sps['analytic_closed_loop'][i], '13.4g')} {_fmt(rat['analytic_closed_loop'][i], '6.1f')} "
                     f"{_fmt(sps['analytic_rotors_closed_loop'][i], '11.4g')} "
                     f"{_fmt(ex['analytic_rotors_to_analytic'][i], '5.2f')} "
                     f"{_fmt(ex['analytic_closed_loop_pretabulated'][i], '12.4g')}")
    lines.append("(simulated steps per second; ratios to raw MuJoCo batch stepping of the same model; the rotor "
                 "plant beside the N-E plant; the reference costs "
                 f"{_fmt(ex['reference_us_per_tick'], '.0f')} us per tick to evaluate)")
    if ex.get("fig3_process_wall_s") is not None:
        lines.append(f"fbl fig3 with its files: {ex['fig3_process_wall_s']:.2f} s as a process; physics floor "
                     f"{ex['fig3_physics_floor_s']:.2f} s ({ex['fig3_member_steps']} member-steps of raw stepping), "
                     f"import floor {ex['import_floor_s']:.2f} s: {ex['fig3_to_floors']:.2f} x their sum")
    if ex.get("fly_process_wall_s") is not None:
        lines.append(f"fbl fly with its files: {ex['fly_process_wall_s']:.2f} s as a process "
                     f"({ex['fly_no_files_wall_s']:.2f} s without); physics floor {ex['fly_physics_floor_s']:.3f} s, "
                     f"import floor {ex['fly_import_floor_s']:.2f} s ({ex['fly_to_floors']:.2f} x their sum), "
                     f"kernel floor {ex['fly_kernel_floor_s']:.2f} s ({ex['fly_to_kernel_floor']:.2f} x)")
    if ex.get("cold_start_s"):
        lines.append("first run (numba's caches empty) / second run, as processes: " + ", ".join(
            f"fbl {k} {ex['cold_start_s'][k]:.1f} / {ex['warm_run_s'][k]:.1f} s" for k in ex["cold_start_s"]))
    if ex.get("atlas_wall_s"):
        lines.append(f"atlas of {r['settings']['vehicle']} ({ex['atlas_cells']} boundaries): "
                     + ", ".join(f"{k} plant {v:.1f} s" for k, v in ex["atlas_wall_s"].items()))
    for kind, sw in r["sweeps"].items():
        lines.append(f"K_i sweep on {kind}: {sw['wall_s']:.1f} s for {sw['runs']} runs x "
                     f"{r['settings']['sweep_duration']:g} s; stable {sw['stable']}")
    if ex.get("mujoco_sweep_raw_floor_s") is not None:
        lines.append(f"(raw MuJoCo Batch stepping alone needs {ex['mujoco_sweep_raw_floor_s']:.1f} s for the "
                     "sweep's member-steps at the best measured rate, before any run is dropped)")
    lines.append(f"peak memory {r['peak_memory_mib']:.0f} MiB; targets met: "
                 + ", ".join(f"{k}={v}" for k, v in r["meets"].items()))
    return "\n".join(lines)
