"""How the compiled MuJoCo loop's flights are handed to threads (fbl.sim.fused._FlightShares): every flight of a
block is flown exactly once, each thread on its own slot of the per-thread tables, shares of consecutive flights;
a failure in a worker thread is raised in the caller; one thread flies the whole batch as one share."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from fbl.sim.fused import _FlightShares


class _Recorder:
    def __init__(self, fail_in_workers: bool = False) -> None:
        self.shares, self.lock, self.fail = [], threading.Lock(), fail_in_workers

    def __call__(self, k0, n_ticks, refs, *args) -> None:
        share = args[-1]
        if self.fail:
            if share.slot != 0:
                raise RuntimeError("kernel failed")
            time.sleep(0.02)  # the calling thread is slow, so that a worker takes shares
        with self.lock:
            self.shares.append((share, threading.get_ident()))


@pytest.mark.parametrize(("n", "threads"), [(1, 2), (6, 2), (7, 3), (512, 2)])
def test_every_flight_is_flown_once_and_each_thread_keeps_its_slot(n, threads):
    rec = _Recorder()
    _FlightShares(rec, n, threads)(0, 10, np.zeros((1, 1, 18)), "state")
    flown = sorted(p for s, _ in rec.shares for p in range(s.lo, s.hi))
    assert flown == list(range(n))
    assert all(s.n_flights == n for s, _ in rec.shares)
    slot_of = {}
    for s, ident in rec.shares:
        assert slot_of.setdefault(ident, s.slot) == s.slot  # a thread never changes slot
    assert len(set(slot_of.values())) == len(slot_of) <= min(n, threads)  # no two threads share one


def test_one_thread_flies_the_batch_as_one_share():
    rec = _Recorder()
    _FlightShares(rec, 9, 1)(0, 10, np.zeros((1, 1, 18)))
    assert [(s.lo, s.hi, s.slot) for s, _ in rec.shares] == [(0, 9, 0)]


def test_a_failure_in_a_worker_thread_is_raised_in_the_caller():
    with pytest.raises(RuntimeError, match="kernel failed"):
        _FlightShares(_Recorder(fail_in_workers=True), 8, 2)(0, 10, np.zeros((1, 1, 18)))
