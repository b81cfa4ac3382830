"""The fused closed loop: controller, analytic plant and detector in one numba kernel.

:func:`fbl.sim.closed_loop.fly` uses it automatically when the plant offers it
(``plant.fused_loop``, :class:`plants.base.FusedLoop`: the :class:`~plants.analytic.AnalyticPlant` does)
and every compensation is built in (the per-tick
records of ``record=True`` are written by the kernel too).  The kernel (:mod:`fbl.kernels.loop`) runs the
same per-vehicle kernels as the step-by-step loop (:func:`fbl.kernels.control._control_k`,
:func:`fbl.kernels.integrate._advance_rw_into_k`, the conversions of :mod:`fbl.kernels.dynamics`)
in the same order, so the two paths give bit-identical results; it only
removes the Python work between ticks and spreads the batch over the cores
(``numba.prange``, members handed out one at a time; members that diverged
are skipped, i.e. dropped from the batch).  Nothing is allocated per tick.
The reference is tabulated block by block (``block`` ticks at a time,
:func:`reference_table`), so memory stays bounded whatever the horizon.

The analytic plant with rotor dynamics (:class:`plants.rotors.RotorPlant`) offers the same kernel with its
rotor states (:func:`fbl.kernels.rotors._advance_rotor_k` between ticks).  The MuJoCo plant offers its model
and per-thread ``mjData`` instead (:meth:`plants.mujoco_plant.MujocoPlant.compiled_loop`):
:func:`run_fused_mujoco` flies each member's ticks in :mod:`fbl.kernels.mujoco_loop`, which calls MuJoCo's
``mj_step`` from the compiled tick on the member's ``Batch`` state row (bit-identical with ``Batch.step``).
"""

from __future__ import annotations

import itertools
import threading
from typing import Protocol

import numba
import numpy as np

from fbl.errors import ParameterError
from fbl.kernels.dynamics import _convert_b
from fbl.kernels.handover import (
    ActuatorConstants,
    FlightShare,
    KernelGains,
    LoopConfig,
    LoopOutputs,
    LoopState,
    MujocoOutputs,
    PlantModel,
    RotorConfig,
    Status,
)
from fbl.kernels.layout import REF_SIZE, STATE_SIZE, VehicleArrays
from fbl.kernels.loop import _run_block, block_kernel

__all__ = ["run_fused", "run_fused_mujoco", "reference_table", "Progress"]


class Progress(Protocol):
    """What the loops tell of their progress: anything with ``update(n)`` (a tqdm bar)."""

    def update(self, n: int) -> object:
        """Told that ``n`` more ticks were flown.

        Parameters
        ----------
        n : int
            Ticks flown since the last call.
        """


def _plain(a: np.ndarray) -> np.ndarray:
    """``a`` as a writable C-contiguous float array (numba compiles read-only arrays as a separate signature)."""
    a = np.asarray(a, dtype=float)
    return a if a.flags.c_contiguous and a.flags.writeable else np.array(a, order="C")


def _from_q(model: int, q0: np.ndarray, ax: np.ndarray) -> np.ndarray:
    return _convert_b(model, np.ascontiguousarray(q0, dtype=float), ax, False)


def _handover(controller, detector, n_ticks: int, substeps: int, record_every: int,
              mujoco: bool, twins: bool = False) -> tuple[KernelGains, VehicleArrays, LoopConfig,
                                                          LoopOutputs | MujocoOutputs]:
    """The named hand-overs of both fused loops: gains (with the compensation codes), vehicle, the loop's scalars
    and the output arrays (with ``twins``, for the flights and then their twins; the records are the flights'
    only)."""
    from fbl.dynamics import kinematics as kin

    veh = controller.vehicle
    B = controller.batch_size
    Bf, B = B, 2 * B if twins else B
    h = controller.period
    cs = controller.kernel_state()
    tpw = max(1, int(round(detector.window / h)))
    n_windows = max(1, n_ticks // tpw)  # whole windows only, as fbl.sim.detector.Envelope
    va = veh.kernel_arrays()
    vehicle = VehicleArrays(float(va.mass), float(va.gravity), _plain(va.J), _plain(va.A), _plain(va.A_pinv),
                            float(va.j_r), _plain(va.dirs))
    cfg = LoopConfig.make(h, substeps, cs.lo, cs.hi, cs.limit, kin.SINGULAR_TOL, detector.error_bound, tpw,
                          ActuatorConstants(*cs.actuator), detector.early_constants(), record_every)
    n_rec = n_ticks // record_every + 1 if record_every > 0 else 0
    arrays = (np.zeros(B, np.int64), np.full(B, n_ticks, np.int64), np.zeros(B), np.full((B, 3, n_windows), np.nan),
              np.zeros(B), np.full(B, np.nan), np.zeros(B, np.int64), np.full((n_rec, Bf, 3), np.nan),
              np.full((n_rec, Bf, STATE_SIZE), np.nan), np.full((n_rec, Bf, 3), np.nan),
              np.full((n_rec, Bf, veh.n_rotors), np.nan))
    outs: LoopOutputs | MujocoOutputs = (
        MujocoOutputs(*arrays, np.zeros(B, np.bool_), np.zeros(B, np.bool_)) if mujoco else LoopOutputs(*arrays))
    kp, ki, kd, kp_pos, kd_pos = (_plain(_twice(g, twins)) for g in cs.gains)
    gains = KernelGains(kp, ki, kd, kp_pos, kd_pos, _twice(cs.compensation, twins))
    return gains, vehicle, cfg, outs


def _twice(a: np.ndarray, twins: bool) -> np.ndarray:
    """``a`` (B, ...) for the flights, then again for their twins (``twins``), C-contiguous; else ``a`` itself."""
    return np.ascontiguousarray(np.concatenate([a, a])) if twins else a


def _loop_state(x: np.ndarray, cs, twins: bool) -> LoopState:
    """The arrays the kernel advances (:class:`~fbl.kernels.handover.LoopState`): the plant's ``x`` and the
    controller's integral state and previous rotor speeds, its own arrays or (``twins``) copies for the flights and
    their twins, given back by :func:`_give_back`."""
    return LoopState(x, _twice(cs.xi, twins), _twice(cs.last_w, twins))


def _give_back(cs, state: LoopState) -> None:
    """Leave the controller where the kernel left its flights (its own arrays, the twins' rows dropped)."""
    if state.xi is not cs.xi:
        n = cs.xi.shape[0]
        cs.xi[...] = state.xi[:n]
        cs.last_w[...] = state.last_w[:n]


def _fly_blocks(run_block, args: tuple, trajectory, n_ticks: int, h: float, block: int, status: np.ndarray,
                progress: Progress | None) -> None:
    """Fly the kernel ``run_block(k0, n_ticks, refs, *args)`` block by block until every member stopped."""
    for k0 in range(0, n_ticks + 1, block):
        ks = range(k0, min(k0 + block, n_ticks + 1))
        refs = reference_table(trajectory, np.array(ks) * h)
        # members are handed to the threads one at a time (dynamic scheduling): the ones that diverged
        # (dropped: skipped) and the ones still flying are spread evenly whatever their order in the batch
        with numba.parallel_chunksize(1):
            run_block(k0, n_ticks, refs, *args)
        if progress is not None:
            progress.update(min(len(ks), n_ticks - k0))
        if np.all(status != Status.COMPLETED):
            break


class _FlightShares:
    """A kernel of shares (``kernel(k0, n_ticks, refs, *args, share)``: :func:`fbl.kernels.mujoco_loop._mj_run_share`)
    called as a block kernel: the block's ``n_flights`` flights
    handed out in shares of :attr:`chunk` consecutive flights (one flight, up to 32 shares per thread, so that the
    hand-outs cost nothing beside a block of a thousand ticks) to up to ``n_threads`` threads (this one and
    ``n_threads - 1`` more, each with its own slot of the per-thread tables), so that the flights still flying are
    spread evenly whatever the order of the ones that stopped.  The kernel runs without the GIL.  An interrupt
    (Ctrl-C) lets each thread finish the share it flies, then stops handing out.  Which thread flies a flight does not
    change its numbers (a flight's state is its own; the MuJoCo loop loads it into the thread's ``mjData``)."""

    def __init__(self, kernel, n_flights: int, n_threads: int) -> None:
        self.kernel, self.n = kernel, int(n_flights)
        self.threads = max(1, min(int(n_threads), self.n))
        self.chunk = max(1, -(-self.n // (32 * self.threads)))

    def __call__(self, k0: int, n_ticks: int, refs: np.ndarray, *args) -> None:
        n = self.n
        if self.threads == 1:
            self.kernel(k0, n_ticks, refs, *args, FlightShare(n, 0, n, 0))
            return
        handed, chunk = itertools.count(0, self.chunk), self.chunk  # next() is atomic under the GIL
        stop = threading.Event()
        failed: list[BaseException] = []

        def fly_shares(slot: int) -> None:
            while not stop.is_set():
                p = next(handed)
                if p >= n:
                    return
                self.kernel(k0, n_ticks, refs, *args, FlightShare(n, p, min(p + chunk, n), slot))

        def worker(slot: int) -> None:
            try:
                fly_shares(slot)
            except BaseException as exc:  # noqa: BLE001 - raised again in the calling thread
                failed.append(exc)
                stop.set()

        workers = [threading.Thread(target=worker, args=(slot,), daemon=True) for slot in range(1, self.threads)]
        for w in workers:
            w.start()
        try:
            fly_shares(0)
        finally:
            stop.set()
            for w in workers:
                w.join()
        if failed:
            raise failed[0]


def _outcome(outs: LoopOutputs | MujocoOutputs, cfg: LoopConfig, n_ticks: int, last: int, n: int) -> dict:
    """What :func:`fbl.sim.closed_loop.fly` reads of a fused flight (``last``: the last tick any member flew; ``n``
    the flights: their twins' status, stop tick and value are ``twin_status``, ``twin_stop_tick``,
    ``twin_stop_value``)."""
    out = {"status": outs.status[:n], "stop_tick": outs.stop_tick[:n], "stop_value": outs.stop_value[:n],
           "envelope": outs.envelope[:n], "max_error": outs.max_error[:n], "final_error": outs.final_error[:n],
           "clipped": outs.clipped[:n], "tpw": cfg.ticks_per_window}
    if outs.status.shape[0] > n:
        out.update(twin_status=outs.status[n:], twin_stop_tick=outs.stop_tick[n:], twin_stop_value=outs.stop_value[n:])
    if cfg.record_every > 0:  # a tick's time is recorded where some member was still flying at its start
        ks = np.arange(outs.rec_e.shape[0]) * cfg.record_every
        out["record"] = (np.where(ks <= last, ks * cfg.h, np.nan), outs.rec_e, outs.rec_q, outs.rec_p, outs.rec_w)
    return out


def reference_table(trajectory, times: np.ndarray) -> np.ndarray:
    """The packed references (K, Bt, 18) of ``trajectory`` at ``times`` (K,), Bt its batch size.

    A trajectory may offer ``tabulate(times) -> (K, Bt, 18)``, the rows of
    :meth:`~trajectories.reference.Reference.packed` at every time in one
    vectorised call; otherwise it is called once per time.  Both closed loops
    take their references from here, so they see the same numbers either way.

    Parameters
    ----------
    trajectory : Trajectory
        The reference (:mod:`trajectories`).
    times : ndarray, shape (K,)
        Times [s].

    Returns
    -------
    ndarray, shape (K, Bt, 18)
    """
    times = np.asarray(times, dtype=float)
    tab = getattr(trajectory, "tabulate", None)
    if tab is None:
        return np.ascontiguousarray(np.stack([trajectory(float(t)).packed() for t in times]))
    out = np.ascontiguousarray(tab(times), dtype=float)
    if out.ndim != 3 or out.shape[0] != times.size or out.shape[2] != REF_SIZE:
        raise ParameterError("trajectory.tabulate", out.shape,
                             f"an array ({times.size}, B, {REF_SIZE}) of packed references")
    return out


def run_fused(plant, controller, trajectory, n_ticks: int, q0: np.ndarray, detector, block: int = 1000,
              progress: Progress | None = None, record_every: int = 0, twin_q0: np.ndarray | None = None) -> dict:
    """Run the whole flight in the fused kernel the plant offers; returns what :func:`~fbl.sim.closed_loop.fly` reads.

    The kernel is ``plant.fused_loop`` (:class:`plants.base.FusedLoop`); the plant takes back its advanced state
    (``plant.set_model_state``) and the controller is left where the kernel stopped (its ``kernel_state``).

    Parameters
    ----------
    plant : AnalyticPlant
        A plant that offers ``fused_loop`` (the analytic plant).
    controller : Controller
        With built-in compensations only, reset (as :func:`~fbl.sim.closed_loop.fly` leaves it).
    trajectory : Trajectory
        The reference, batch 1 or B.
    n_ticks : int
        Control ticks to fly (duration x rate).
    q0 : ndarray, shape (B, 12)
        Initial generalized state.
    detector : DetectorSettings
        The stability detector's settings.
    block : int, default 1000
        Ticks per tabulated block of the reference (bounds memory).
    progress : Progress, optional
        Anything with ``update(n)``, told the ticks flown.
    record_every : int, default 0
        Record every this many ticks; 0: no records.
    twin_q0 : ndarray, shape (B, 12), optional
        The initial states of the flights' twins (:mod:`fbl.sim.detector`): each flight is flown beside its twin
        and judged on its deviation from it; None: on its own tracking error.

    Returns
    -------
    dict
        The per-member outcome arrays (status, envelope, errors, records).
    """
    from fbl.dynamics import kinematics as kin

    twins = twin_q0 is not None
    veh = controller.vehicle
    B = controller.batch_size
    h = controller.period
    loop = plant.fused_loop(h)
    ax = kin.axes(controller.sequence)
    if loop.rotors is None:
        x = _from_q(loop.model, np.asarray(q0, dtype=float), ax)
        if twins:
            x = np.ascontiguousarray(np.concatenate([x, _from_q(loop.model, np.asarray(twin_q0, dtype=float), ax)]))
        rot = RotorConfig(False, _plain(veh.kernel_arrays().J), 1.0, 0.0, True)  # unused by the kernel
    else:  # the plant's own state (airframe and rotor speeds, as reset); the twins' as the plant resets them
        x = _plain(plant.model_state())
        if twins:
            plant.reset(twin_q0)
            x_twin = np.array(plant.model_state(), dtype=float)
            plant.reset(q0)
            x = np.ascontiguousarray(np.concatenate([x, x_twin]))
        Ja, tau_r, u_max, ideal = loop.rotors
        rot = RotorConfig(True, _plain(Ja), float(tau_r), float(u_max), bool(ideal))
    gains, vehicle, cfg, outs = _handover(controller, detector, n_ticks, loop.substeps, record_every, False, twins)
    cs = controller.kernel_state()
    state = _loop_state(x, cs, twins)
    run_block = loop.run_block
    if run_block is _run_block:  # the default's own compiled copy, or the generic one; one flight in this thread
        run_block = block_kernel(loop.method, loop.model, ax, B)
    _fly_blocks(run_block, (state, PlantModel(loop.method, loop.model, ax), gains, vehicle, cfg, rot, outs, B),
                trajectory, n_ticks, h, block, outs.status[:B], progress)
    _give_back(cs, state)
    plant.set_model_state(x[:B], n_ticks * h)
    out = _outcome(outs, cfg, n_ticks, int(np.max(outs.stop_tick[:B])) if B else -1, B)
    out["x"] = x[:B]
    return out


def run_fused_mujoco(plant, controller, trajectory, n_ticks: int, q0: np.ndarray, detector, block: int = 1000,
                     progress: Progress | None = None, record_every: int = 0,
                     twin_q0: np.ndarray | None = None) -> dict:
    """Fly the whole flight on the MuJoCo plant in the compiled loop (:mod:`fbl.kernels.mujoco_loop`).

    Returns what :func:`run_fused` returns (``x`` aside); the plant takes back its bookkeeping
    (:meth:`~plants.mujoco_plant.MujocoPlant.finish_compiled`) and, as the step-by-step loop leaves them, the plant
    and the controller keep only the members still flying at the last tick.

    Parameters
    ----------
    plant : MujocoPlant
        Reset to the flight's initial state, offering ``compiled_loop``.
    controller : Controller
        With built-in compensations only.
    trajectory : Trajectory
        The reference, batch 1 or B.
    n_ticks : int
        Control ticks to fly (duration x rate).
    q0 : ndarray, shape (B, 12)
        Initial generalized state (the plant is already there).
    detector : DetectorSettings
        The stability detector's settings.
    block : int, default 1000
        Ticks per tabulated block of the reference (bounds memory).
    progress : Progress, optional
        Anything with ``update(n)``, told the ticks stepped.
    record_every : int, default 0
        Record every this many ticks; 0: no records.
    twin_q0 : ndarray, shape (B, 12), optional
        The initial states of the flights' twins, as :func:`run_fused` (their MuJoCo states are those the plant
        resets to, kept in an array of their own: the plant's batch holds the flights only).

    Returns
    -------
    dict
        The per-member outcome arrays (status, envelope, errors, records).
    """
    from fbl.dynamics import kinematics as kin
    from fbl.kernels.mujoco_loop import _mj_run_share

    twins = twin_q0 is not None
    B = controller.batch_size
    h = controller.period
    if twins:  # the twins' MuJoCo states and observations at reset, then the flights' as fly() left them
        plant.reset(twin_q0)
        at_twin = plant.compiled_loop(h)
        twin_state = np.array(at_twin.state[at_twin.rows], dtype=float, order="C")
        twin_observed = np.array(at_twin.observed, dtype=float)
        plant.reset(q0)
    loop = plant.compiled_loop(h)
    ax = kin.axes(controller.sequence)
    gains, vehicle, cfg, outs = _handover(controller, detector, n_ticks, loop.substeps, record_every, True, twins)
    assert isinstance(outs, MujocoOutputs)
    cs = controller.kernel_state()
    mj = loop.kernel_tuple()
    qprev = np.array(loop.observed, dtype=float, order="C")  # the observation at reset, then each tick's
    if twins:
        qprev = np.ascontiguousarray(np.concatenate([qprev, twin_observed]))
        mj_twin = mj._replace(state=twin_state, rows=np.concatenate([np.zeros(B, np.int64), np.arange(B)]))
    else:
        mj_twin = mj
    state = _loop_state(qprev, cs, twins)
    # the flights on up to numba's thread count of threads, each on an mjData of its own (one per numba thread)
    run_block = _FlightShares(_mj_run_share, B, min(numba.get_num_threads(), mj.data.shape[0]))
    _fly_blocks(run_block, (state, ax, gains, vehicle, cfg, mj, mj_twin, outs), trajectory, n_ticks, h, block,
                outs.status[:B], progress)
    _give_back(cs, state)
    last = int(np.max(outs.stop_tick[:B])) if B else 0
    keep = np.flatnonzero(outs.stop_tick[:B] == last)
    plant.finish_compiled(keep, qprev[:B], outs.diverged[:B], outs.sat_last[:B], last * loop.substeps)
    controller.keep(keep)
    out = _outcome(outs, cfg, n_ticks, last, B)
    out["q_stop"] = qprev[:B]
    return out
