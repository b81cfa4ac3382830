"""The atlas on a periodic reference: the Floquet boundaries of every (peak tilt, K_p, K_d) cell, in chunks.

On a figure-eight, a fixed-heading circle or a lemniscate the closed loop is periodic, not a relative equilibrium,
and each cell's K_i boundary is the spectral-radius boundary of its monodromy along the loop's periodic orbit
(:func:`fbl.analysis.penalty.periodic_el_penalty`, :mod:`fbl.analysis.floquet`).  A cell costs about as much as
a few hundred helix cells, so the cells are cut into **chunks** (one peak tilt and up to ``chunk_size`` gain
pairs each, both compensations) and the chunks run through :func:`sweeps.distributed.run_chunks`: here, one
after the other or on ``processes`` local processes (the Floquet engine runs on one core), or as Dask tasks; each
finished chunk is stored in the checkpoint directory, so that an interrupted run resumes.  A chunk's cells are
fixed by the job (:class:`PeriodicAtlasJob`), not by where it runs: the assembled atlas is bit-identical
wherever and in whatever order its chunks ran.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fbl.analysis.linear_engine import STATUSES
from fbl.dynamics.vehicle import Vehicle

__all__ = ["PeriodicAtlasJob", "chunk_task", "run_periodic_cells", "DEFAULT_CHUNK_PAIRS", "PERIODIC_PATHS",
           "check_periodic_path", "PERIODIC_GRID"]

#: Gain pairs per chunk (x 2 compensations: 64 cells, one batch of the Floquet engine's search).
DEFAULT_CHUNK_PAIRS = 32
#: K_p and K_d points of a periodic path's default grid (the helix's is 32 x 32).
PERIODIC_GRID = 16
#: The periodic references the atlas maps (names of :data:`trajectories.registry.TRAJECTORIES`): tilt and heading
#: change along them, and each is set by its peak tilt and size.
PERIODIC_PATHS = ("lissajous", "circle-fixed-heading", "lemniscate")


def check_periodic_path(name: object) -> str:
    """Validate a periodic atlas's reference (one of :data:`PERIODIC_PATHS`); return it.

    Parameters
    ----------
    name : str
        The reference's name.
    """
    from fbl.errors import ParameterError

    if name not in PERIODIC_PATHS:
        raise ParameterError("trajectory", name, "helix (the default) or a periodic path: " + ", ".join(PERIODIC_PATHS))
    return str(name)


@dataclass(frozen=True)
class PeriodicAtlasJob:
    """The cells of a periodic atlas and everything that determines their boundaries (picklable).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    trajectory : str
        A periodic reference of :data:`trajectories.registry.TRAJECTORIES`.
    radius : float
        Its size [m].
    tilts : tuple of float
        Peak tilts [deg].
    kp, kd : tuple of float
        The M gain pairs [1/s^2], [1/s] (flat).
    options : tuple of (str, object)
        The keyword arguments of :func:`fbl.analysis.penalty.periodic_el_penalty` (plant, position gains, timing,
        sequence, allocation, rtol, yaw ratio).
    chunk_pairs : int
        Gain pairs per chunk.
    """

    vehicle: Vehicle
    trajectory: str
    radius: float
    tilts: tuple[float, ...]
    kp: tuple[float, ...]
    kd: tuple[float, ...]
    options: tuple[tuple[str, Any], ...]
    chunk_pairs: int = DEFAULT_CHUNK_PAIRS

    @property
    def blocks(self) -> int:
        """Chunks per peak tilt."""
        return math.ceil(len(self.kp) / self.chunk_pairs)

    @property
    def n_chunks(self) -> int:
        """Chunks in all: peak tilts x blocks."""
        return len(self.tilts) * self.blocks

    def pairs(self, i: int) -> tuple[int, slice]:
        """Chunk i's peak-tilt index and slice of the gain pairs."""
        t, b = divmod(int(i), self.blocks)
        return t, slice(b * self.chunk_pairs, min((b + 1) * self.chunk_pairs, len(self.kp)))

    def config(self) -> dict:
        """What determines the chunks' results (its hash names the checkpoint's chunk files)."""
        v = self.vehicle
        return {"kind": "fbl-periodic-atlas", "vehicle": v.name, "vehicle_parameters": v.as_dict(),
                "trajectory": self.trajectory, "radius_m": self.radius, "peak_tilts_deg": list(self.tilts),
                "kp": list(self.kp), "kd": list(self.kd), "options": dict(self.options),
                "chunk_pairs": self.chunk_pairs}


def chunk_task(job: PeriodicAtlasJob, i: int, progress: object | None = None) -> dict[str, np.ndarray]:
    """Chunk i of the job: ``ki`` (m, 2) [1/s^3], ``status`` (m, 2) as indices into
    :data:`fbl.analysis.linear_engine.STATUSES`, ``residual`` (m, 2) and ``period_ticks`` (m,), the same for all."""
    from fbl.analysis.penalty import periodic_el_penalty

    t, sl = job.pairs(i)
    p = periodic_el_penalty(job.vehicle, np.array(job.kp[sl]), np.array(job.kd[sl]), job.trajectory,
                            [job.tilts[t]], radius=job.radius, **dict(job.options))
    assert p.residual is not None and p.period_ticks is not None
    code = np.vectorize(STATUSES.index, otypes=[np.int8])(p.status[0])
    if progress is not None and hasattr(progress, "update"):
        progress.update(1)
    period = np.full(p.ki.shape[1], p.period_ticks[0], dtype=np.int64)  # per pair: a checkpoint's arrays share
    return {"ki": p.ki[0], "status": code, "residual": p.residual[0], "period_ticks": period}  # their length


def run_periodic_cells(job: PeriodicAtlasJob, *, client: Any = None, checkpoint: Any = None, resume: bool = False,
                       processes: int = 1, on_chunk: Callable[[int, dict], None] | None = None,
                       progress: object | None = None) -> dict[str, Any]:
    """Every chunk of the job (:func:`sweeps.distributed.run_chunks`), assembled.

    Parameters
    ----------
    job : PeriodicAtlasJob
        The cells.
    client, checkpoint, resume, on_chunk, progress
        As :func:`sweeps.distributed.run_chunks` (``progress`` advances by one per chunk).
    processes : int, default 1
        Local processes the chunks run on when ``client`` is None.

    Returns
    -------
    dict
        ``ki``, ``residual`` (T, M, 2) float, ``status`` (T, M, 2) str, ``period_ticks`` (T,) int, and ``run``
        (chunks computed and reused, scheduler).
    """
    from sweeps.distributed import run_chunks

    r = run_chunks(chunk_task, job, job.n_chunks, config=job.config(), client=client, checkpoint=checkpoint,
                   resume=resume, on_chunk=on_chunk, threads=1, progress=progress, processes=processes)
    T, M = len(job.tilts), len(job.kp)
    ki, res = np.zeros((T, M, 2)), np.zeros((T, M, 2))
    code = np.zeros((T, M, 2), dtype=np.int8)
    period = np.zeros(T, dtype=np.int64)
    for i, arrays in enumerate(r.results):
        t, sl = job.pairs(i)
        ki[t, sl], res[t, sl], code[t, sl] = arrays["ki"], arrays["residual"], arrays["status"]
        period[t] = int(np.asarray(arrays["period_ticks"]).ravel()[0])
    status = np.asarray(STATUSES, dtype=object)[code].astype(str)
    return {"ki": ki, "residual": res, "status": status, "period_ticks": period,
            "run": {"chunks": job.n_chunks, "chunks_computed": len(r.computed), "chunks_reused": len(r.reused),
                    "scheduler": r.scheduler, "processes": processes if client is None else None}}
