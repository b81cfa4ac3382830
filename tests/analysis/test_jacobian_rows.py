"""The tick Jacobians of the Floquet search kept in reused rows (fbl.analysis.floquet._JacobianRows).

Facts checked: the model's compiled monodromy is the product of its own tick Jacobians ``J_k + t (J'_k - J_k) + r Z_k
X_k`` (docs/floquet.md), with the orbits read from rows of one array or from the arrays a user passes; a search's
cells are independent of the cells searched beside them and of the rows' earlier contents (the same boundaries bit
for bit at any chunk size and with a fresh or a reused pool), and a search gives back every row it took.
"""

from __future__ import annotations

import numpy as np
import pytest
from _periodic_paths import figure_eight

import fbl.analysis.floquet as fq
from fbl.analysis.linear_engine import Group, LoopSettings
from fbl.dynamics.presets import preset


def _product(model: fq.OrbitLinearization, ki: np.ndarray, P: int) -> np.ndarray:
    """The monodromy by the definition: the model's tick Jacobians multiplied in numpy, one tick after the other."""
    M = np.broadcast_to(np.eye(model.J.shape[2]), (ki.size, model.J.shape[2], model.J.shape[2])).copy()
    for k in range(P):
        M = model.jacobian(k, ki) @ M
    return M


@pytest.mark.parametrize("secant", [False, True])
def test_the_models_compiled_monodromy_is_the_product_of_its_tick_jacobians(secant):
    """Random tick Jacobians of 3 cells over 70 ticks (N = 23, the rotor plant's; the product rescaled twice):
    the kernel against numpy's product of :meth:`OrbitLinearization.jacobian`, at K_i below, at and above the
    reference (the affine part r Z X; with a secant, t (J' - J)).  Both sides round 70 products of 23-term sums: at
    most about 70 x 23 x 1.1e-16 = 1.8e-13 of the largest entry each (the factors' norms near 1), so 1e-12 with the
    rescaling's rounding (measured 2.0e-15 affine, 2.5e-15 secant)."""
    rng = np.random.default_rng(7)
    C, P, N = 3, 70, 23
    J = np.eye(N) + 0.05 * rng.standard_normal((C, P, N, N))
    ki_ref = np.array([100.0, 2.0e3, 5.0e4])
    sec = (J + 0.02 * rng.standard_normal((C, P, N, N)), 1.3 * ki_ref) if secant else None
    model = fq.OrbitLinearization(J, ki_ref, sec)
    for f in (0.7, 1.0, 1.6):
        ki = f * ki_ref
        M, ls = model.monodromy(np.arange(C), ki)
        want = _product(model, ki, P)
        got = M * np.exp(ls)[:, None, None]
        scale = np.abs(want).max(axis=(1, 2))[:, None, None]
        assert np.max(np.abs(got - want) / scale) < 1e-12
        if f != 1.0:  # the K_i does enter
            M0, ls0 = model.monodromy(np.arange(C), ki_ref)
            assert np.max(np.abs(M0 * np.exp(ls0)[:, None, None] - got) / scale) > 1e-3


def test_a_model_on_rows_of_a_pool_is_the_model_on_the_arrays_it_was_given():
    """The same orbits placed at scattered rows of a pool (the search's way) and passed as arrays (a user's): the
    same monodromy bit for bit, per cell, with and without its secant."""
    rng = np.random.default_rng(11)
    C, P, N = 4, 40, 23
    J = np.eye(N) + 0.05 * rng.standard_normal((C, P, N, N))
    J_b = J + 0.02 * rng.standard_normal((C, P, N, N))
    ki_ref, ki_b = np.array([1.0, 2.0, 3.0, 4.0]), np.array([1.5, np.nan, 3.3, 4.4])
    pool = fq._JacobianRows(12, P, N)
    rows_a, rows_b = pool.take(C), pool.take(C)
    order = rng.permutation(2 * C)  # scatter the orbits over the rows
    spread = np.concatenate([rows_a, rows_b])[order]
    rows_a, rows_b = spread[:C], spread[C:]
    pool.J[rows_a], pool.J[rows_b] = J, J_b
    on_rows = fq.OrbitLinearization.on_rows(pool.J, rows_a, ki_ref, rows_b, ki_b)
    given = fq.OrbitLinearization(J, ki_ref, (J_b, ki_b))
    ki = np.array([1.2, 2.5, 2.9, 5.0])
    for a, b in zip(on_rows.monodromy(np.arange(C), ki), given.monodromy(np.arange(C), ki), strict=True):
        np.testing.assert_array_equal(a, b)
    assert on_rows.row_b[1] == -1  # a NaN K'_i: the affine model


def test_a_pool_refuses_more_rows_than_it_has_free():
    pool = fq._JacobianRows(3, 2, 2)
    taken = pool.take(2)
    with pytest.raises(RuntimeError, match="2 rows asked, 1 free of 3"):
        pool.take(2)
    pool.give(taken[:1])
    assert pool.take(2).tolist() == [0, 2]  # the lowest free first


def test_the_boundaries_do_not_depend_on_the_chunk_nor_on_what_the_rows_held():
    """Eight cells (E-L and c-E-L, four gain pairs) on a figure-eight: searched one at a time, three and sixteen
    together, and again on the pool the last search left: the same boundaries, brackets and statuses bit for bit;
    every row given back after each search."""
    s = LoopSettings.of(preset("paper-x"), plant_name="analytic")
    P = 1000
    tr = figure_eight(P, 0.021)
    kp, kd = np.array([300.0, 400.0, 900.0, 2000.0]), np.array([30.0, 40.0, 15.0, 60.0])
    groups = [Group(tr, c, kp, kd) for c in ("el", "cel")]
    fq._POOLS.pool = None
    runs = [fq.floquet_boundaries(s, groups, P, chunk=chunk) for chunk in (16, 1, 3, 16)]
    assert fq._POOLS.pool._free.all()
    ref = runs[0]
    assert (ref.status == "ok").sum() >= 6
    for fb in runs[1:]:
        for name in ("ki", "lower", "upper", "residual"):
            np.testing.assert_array_equal(getattr(fb, name), getattr(ref, name))
        assert list(fb.status) == list(ref.status)


def test_each_thread_searches_on_its_own_pool():
    """Two searches at once in one process (a Dask worker with two threads) must not hand out each other's rows:
    the pool is per thread, and a thread's next search of the same shape gets its pool back."""
    import threading

    mine = fq._jacobian_rows(8, 5, 3)
    assert fq._jacobian_rows(8, 5, 3) is mine
    got = []
    t = threading.Thread(target=lambda: got.append(fq._jacobian_rows(8, 5, 3)))
    t.start()
    t.join()
    assert got[0] is not mine
    assert fq._jacobian_rows(8, 6, 3) is not mine  # another shape: a new pool
