"""Chunked sweeps: run the chunks of a sweep locally or on Dask, checkpoint them, resume.

A sweep is ``n_chunks`` independent tasks ``task(payload, i) -> {name: array}``
(``task`` a module-level function, ``payload`` picklable: the sweep's
specification).  :func:`run_chunks` runs the chunks that are missing

* **locally**, one after the other in this process (each chunk is one batched
  flight, which already spreads its members over every core: the fused numba
  kernel of :mod:`fbl.sim.fused` with ``prange``, the compiled MuJoCo loop on as many Python threads), or
* **on Dask** when given a ``dask.distributed.Client`` or a scheduler address
  (``"tcp://HOST:PORT"``): one task per chunk, results gathered as they finish.

Each finished chunk is written at once, atomically, to the checkpoint
directory (by this process, not by the workers, so workers need no shared
filesystem) as ``chunk-IIIII-HHHHHHHHHHHH.npz`` (chunk index, configuration
hash), next to ``manifest.json`` (configuration, hash, number of chunks).  With
``resume=True`` the chunks already there are read back and only the missing
ones are run; a checkpoint made with another configuration is refused with the
fields that differ.  Results are returned in chunk order whatever the order they
finished in, so a sweep assembled from them does not depend on where or in what
order its chunks ran.

Dask is optional (``pip install "fbl[dask]"``); nothing here imports it until a
client or address is given.
"""

from __future__ import annotations

import hashlib
import json
import re
import threading
import uuid
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fbl.errors import FblError, ParameterError
from fbl.io.dataset import Dataset, DatasetError, load_dataset
from fbl.io.results import provenance, to_jsonable, write_json

__all__ = ["ChunkRun", "CheckpointError", "config_hash", "run_chunks", "connect", "connect_scheduler_file",
           "chunk_path", "MANIFEST", "worker_info", "DEFAULT_CHUNK_SIZE"]

MANIFEST = "manifest.json"
#: runs per chunk (one batched flight, one Dask task, one checkpoint file) unless told otherwise
DEFAULT_CHUNK_SIZE = 1024
_FORMAT = "fbl-sweep-checkpoint"
_CHUNK_RE = re.compile(r"^chunk-(\d{5,})-([0-9a-f]{12})\.npz$")
#: one chunk at a time per process: a chunk already uses every core, and this keeps a worker
#: started with several threads from oversubscribing them.
_TASK_LOCK = threading.Lock()


class CheckpointError(FblError):
    """A checkpoint directory cannot be used (missing, another configuration, already holds a sweep)."""


def config_hash(config: dict) -> str:
    """12 hex digits of the SHA-256 of the canonical JSON of ``config``."""
    text = json.dumps(to_jsonable(config), sort_keys=True, allow_nan=False, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def chunk_path(directory: str | Path, index: int, digest: str) -> Path:
    return Path(directory) / f"chunk-{index:05d}-{digest}.npz"


@dataclass
class ChunkRun:
    """Outcome of :func:`run_chunks`: ``results[i]`` is chunk i's arrays."""

    results: list[dict[str, np.ndarray]]
    computed: list[int] = field(default_factory=list)
    reused: list[int] = field(default_factory=list)
    scheduler: str = "local"
    workers: dict = field(default_factory=dict)
    digest: str = ""
    chunk_commits: list = field(default_factory=list)
    dask_version: str | None = None


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _differences(old: dict, new: dict) -> list[str]:
    a, b = _flatten(to_jsonable(old)), _flatten(to_jsonable(new))
    diffs = []
    for k in sorted(set(a) | set(b)):
        if a.get(k, "<absent>") != b.get(k, "<absent>"):
            def short(v):
                s = json.dumps(v) if not isinstance(v, str) else v
                return s if len(s) <= 60 else s[:57] + "..."
            diffs.append(f"{k}: checkpoint {short(a.get(k, '<absent>'))}, now {short(b.get(k, '<absent>'))}")
    return diffs


def _open_checkpoint(directory: Path, config: dict, digest: str, n_chunks: int, resume: bool) -> None:
    manifest = directory / MANIFEST
    if not resume:
        if manifest.exists():
            raise CheckpointError(f"{directory} already holds a sweep checkpoint ({MANIFEST}); resume it "
                                  "(--resume / resume=True) or choose another directory")
        write_json(manifest, {"format": _FORMAT, "config_hash": digest, "n_chunks": n_chunks, "config": config,
                              "provenance": provenance()})
        return
    if not manifest.exists():
        raise CheckpointError(f"nothing to resume in {directory}: no {MANIFEST} (was the sweep started with "
                              "a checkpoint/output directory?)")
    try:
        old = json.loads(manifest.read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{manifest}: unreadable ({exc})") from None
    if not isinstance(old, dict) or old.get("format") != _FORMAT:
        raise CheckpointError(f"{manifest}: not an fbl sweep checkpoint manifest")
    if old.get("config_hash") != digest or old.get("n_chunks") != n_chunks:
        diffs = _differences(old.get("config", {}), config) or [f"n_chunks: checkpoint {old.get('n_chunks')}, "
                                                                 f"now {n_chunks}"]
        raise CheckpointError(f"cannot resume {directory}: it holds a sweep with another configuration "
                              f"(hash {old.get('config_hash')}, now {digest}); differing fields:\n  "
                              + "\n  ".join(diffs))


def _read_chunk(path: Path, index: int, digest: str) -> tuple[dict[str, np.ndarray], Any] | None:
    try:
        ds = load_dataset(path)
    except DatasetError as exc:
        warnings.warn(f"checkpoint chunk {path} is unreadable and will be recomputed: {exc}", stacklevel=3)
        return None
    if ds.attrs.get("chunk") != index or ds.attrs.get("config_hash") != digest:
        warnings.warn(f"checkpoint chunk {path} does not belong to this sweep and will be recomputed", stacklevel=3)
        return None
    return {k: ds[k] for k in ds.data_vars}, ds.attrs.get("git_commit")


def _write_chunk(directory: Path, index: int, digest: str, arrays: dict[str, np.ndarray], commit: Any) -> None:
    lengths = {np.shape(a)[0] if np.ndim(a) else -1 for a in arrays.values()}
    if len(lengths) != 1 or -1 in lengths:
        raise FblError(f"chunk {index}: expected arrays of one common leading length, got lengths {sorted(lengths)}")
    coords: dict[str, np.ndarray] = {"run": np.arange(lengths.pop())}
    data = {}
    for k, a in arrays.items():
        extra = tuple(f"{k}_{j}" for j in range(1, np.ndim(a)))
        coords.update({d: np.arange(n) for d, n in zip(extra, np.shape(a)[1:], strict=True)})
        data[k] = (("run",) + extra, a)
    Dataset(data, coords, {"chunk": index, "config_hash": digest, "git_commit": commit}).save(
        chunk_path(directory, index, digest))


def _call(task: Callable, payload: Any, index: int, threads: int | None,
          progress: object | None = None) -> dict[str, np.ndarray]:
    """Run one chunk (on a worker or here), one at a time per process."""
    with _TASK_LOCK:
        before = None
        if threads is not None:
            import numba

            before = numba.get_num_threads()
            numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
        try:
            return task(payload, index) if progress is None else task(payload, index, progress=progress)
        finally:
            if before is not None:
                numba.set_num_threads(before)


def worker_info() -> dict:
    """What a worker runs (fbl version, git commit, key dependency versions), for the result's attributes."""
    p = provenance()
    return {"versions": p["versions"], "python": p["python"], "git_commit": p["git_commit"],
            "git_dirty": p["git_dirty"]}


def _client_class() -> type:
    """``dask.distributed.Client``, or :class:`FblError` naming the optional dask extra when it is not installed."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise FblError('a Dask scheduler needs the optional dask extra: pip install "fbl[dask]" '
                       "(dask and distributed)") from exc
    return Client


def connect(scheduler: Any, timeout: float = 20.0):
    """``(client, owned)``: a ``dask.distributed.Client`` given, or one connected to the address given."""
    Client = _client_class()
    if isinstance(scheduler, Client):
        return scheduler, False
    if not isinstance(scheduler, str) or "://" not in scheduler:
        raise ParameterError("scheduler", scheduler, "a dask.distributed.Client or an address like tcp://HOST:PORT")
    try:
        return Client(scheduler, timeout=timeout), True
    except (OSError, TimeoutError) as exc:
        raise FblError(f"could not connect to the Dask scheduler at {scheduler}: {exc}") from None


def connect_scheduler_file(path: str | Path, timeout: float = 20.0):
    """A ``dask.distributed.Client`` to the scheduler described by ``path``.

    ``path`` is the JSON file ``dask scheduler --scheduler-file PATH`` (or a
    dask-jobqueue cluster) writes; its ``address`` field names the scheduler.
    """
    Client = _client_class()
    path = Path(path)
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        address = info["address"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ParameterError("--scheduler-file", str(path), "the JSON file a Dask scheduler wrote "
                             "(dask scheduler --scheduler-file FILE), with its address", str(exc)) from None
    try:
        return Client(scheduler_file=str(path), timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise FblError(f"could not connect to the Dask scheduler at {address} (from {path}): {exc}") from None


def run_chunks(task: Callable[[Any, int], dict[str, np.ndarray]], payload: Any, n_chunks: int, *,
               config: dict, client: Any = None, checkpoint: str | Path | None = None, resume: bool = False,
               on_chunk: Callable[[int, dict[str, np.ndarray]], None] | None = None,
               threads: int | None = None, progress: object | None = None, chunk_units: int = 1,
               wait_for_workers: float = 60.0, processes: int = 1) -> ChunkRun:
    """Run chunks ``0 .. n_chunks - 1`` of a sweep; results in chunk order.

    ``config`` is everything that determines the chunks' results (its hash names
    the chunk files and guards resumes).  ``client``: None (run here), a
    ``dask.distributed.Client`` or a scheduler address.  ``checkpoint``: a
    directory where each finished chunk is stored at once; ``resume=True``
    reuses the chunks already stored there (same configuration only).
    ``on_chunk(i, arrays)`` is called here after chunk i is stored (an
    exception from it, e.g. ``KeyboardInterrupt``, stops the sweep; finished
    chunks stay stored).  ``threads`` caps the numba threads a chunk uses;
    ``progress`` (an object with ``update(n)``, e.g. tqdm) is handed to the task when
    it runs here (``task(payload, i, progress=progress)``), and advanced by
    ``chunk_units`` per chunk reused or finished on Dask.
    ``wait_for_workers`` [s] is how long to wait for a first Dask worker.
    ``processes``: without a client, the chunks run on that many local processes (spawned, each given
    ``threads`` numba threads and one BLAS thread; for tasks that use one core, such as the Floquet engine's); the
    results are the same as in this process, chunk by chunk, and in chunk order.
    """
    if not (isinstance(n_chunks, int) and n_chunks >= 1):
        raise ParameterError("n_chunks", n_chunks, "an integer >= 1")
    if resume and checkpoint is None:
        raise ParameterError("resume", resume, "a checkpoint directory to resume from")
    digest = config_hash(config)
    results: list[dict[str, np.ndarray] | None] = [None] * n_chunks
    commits: list[Any] = [None] * n_chunks
    run = ChunkRun([], digest=digest)
    directory = Path(checkpoint) if checkpoint is not None else None
    if directory is not None:
        directory.mkdir(parents=True, exist_ok=True)
        _open_checkpoint(directory, config, digest, n_chunks, resume)
        if resume:
            for i in range(n_chunks):
                path = chunk_path(directory, i, digest)
                if path.exists():
                    got = _read_chunk(path, i, digest)
                    if got is not None:
                        results[i], commits[i] = got
                        run.reused.append(i)
    missing = [i for i in range(n_chunks) if results[i] is None]
    if progress is not None and run.reused:
        progress.update(chunk_units * len(run.reused))
    here = provenance()["git_commit"] if directory is not None or (client is not None and missing) else None

    def finished(i: int, arrays: dict[str, np.ndarray], commit: Any) -> None:
        results[i], commits[i] = arrays, commit
        if directory is not None:
            _write_chunk(directory, i, digest, arrays, commit)
        run.computed.append(i)
        if on_chunk is not None:
            on_chunk(i, arrays)

    if not (isinstance(processes, int) and processes >= 1):
        raise ParameterError("processes", processes, "an integer >= 1")
    if client is None and processes > 1 and len(missing) > 1:
        _run_local_processes(task, payload, missing, threads, processes, finished, here, progress, chunk_units)
    elif client is None:
        for i in missing:
            finished(i, _call(task, payload, i, threads, progress), here)
    elif missing:
        client, owned = connect(client)
        futures = []
        try:
            run.scheduler = str(client.scheduler.address)
            try:
                client.wait_for_workers(1, timeout=wait_for_workers)
            except TimeoutError:
                raise FblError(f"the Dask scheduler at {run.scheduler} has no workers (waited "
                               f"{wait_for_workers:g} s); start some with: dask worker {run.scheduler}") from None
            run.workers = client.run(worker_info)
            commit = _common_commit(run.workers)
            if commit is not None and here is not None and commit != here:
                warnings.warn(f"the Dask workers run fbl at git commit {commit}, this process at {here}",
                              stacklevel=2)
            import distributed

            run.dask_version = distributed.__version__
            token = uuid.uuid4().hex[:8]  # fresh keys: never collide with the cancelled tasks of an interrupted run
            futures = [client.submit(_call, task, payload, i, threads, key=f"fbl-chunk-{digest}-{token}-{i}",
                                     pure=False) for i in missing]
            index = {f.key: i for f, i in zip(futures, missing, strict=True)}
            for fut in distributed.as_completed(futures):
                arrays = fut.result()
                finished(index[fut.key], arrays, commit)
                if progress is not None:
                    progress.update(chunk_units)
                fut.release()
        finally:
            for f in futures:
                if not f.done():
                    f.cancel()
            if owned:
                client.close()
    run.results = results  # type: ignore[assignment]
    run.chunk_commits = sorted({str(c) for c in commits if c is not None})
    return run


#: The environment of spawned local workers: one BLAS thread each (the processes are the parallelism).
_WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _run_local_processes(task: Callable, payload: Any, missing: list[int], threads: int | None, processes: int,
                         finished: Callable[[int, dict[str, np.ndarray], Any], None], here: Any,
                         progress: object | None, chunk_units: int) -> None:
    """The missing chunks on ``processes`` spawned local processes, each stored as it finishes; Ctrl-C cancels
    the chunks not started and stops the workers."""
    import multiprocessing
    import os
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    saved = {k: os.environ.get(k) for k in _WORKER_ENV}
    os.environ.update(_WORKER_ENV)  # read by the spawned interpreters when they import numpy
    try:
        pool = ProcessPoolExecutor(max_workers=min(processes, len(missing)),
                                   mp_context=multiprocessing.get_context("spawn"))
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    try:
        pending = {pool.submit(_call, task, payload, i, threads): i for i in missing}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: pending[f]):
                i = pending.pop(fut)
                finished(i, fut.result(), here)
                if progress is not None and hasattr(progress, "update"):
                    progress.update(chunk_units)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            proc.terminate()
        raise
    pool.shutdown(wait=True)


def _common_commit(workers: dict) -> str | None:
    commits = {w.get("git_commit") for w in workers.values()}
    return commits.pop() if len(commits) == 1 else None
