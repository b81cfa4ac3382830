"""Small-vector algebra of the kernel layer: 3-vectors, 3 x 3 matrices and 12-entry states as tuples.

Allocation-free: a 3-vector is a 3-tuple of floats, a 3 x 3 matrix a 3-tuple of
its rows, a state (:mod:`fbl.kernels.layout`) a 12-tuple.  The kernels never
touch the heap, so they cost the arithmetic only and inline into each other (and
into the fused closed loop) freely.  Used by every other kernel module and by the
plants' own kernels.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.kernels.jit import compiled_only


@compiled_only(cache=True, error_model="numpy")
def _v3(a):
    """The first three entries of an array (or tuple) as a 3-tuple."""
    return (a[0], a[1], a[2])


@compiled_only(cache=True, error_model="numpy")
def _at3(a, first: int):
    """Entries ``first .. first + 2`` of an array (or tuple) as a 3-tuple (a block of :mod:`fbl.kernels.layout`)."""
    return (a[first], a[first + 1], a[first + 2])


@njit(cache=True, error_model="numpy", inline="always")
def _join12(a, b, c, d):
    """The 12-tuple of four 3-vectors, in the order of a state's blocks (:mod:`fbl.kernels.layout`)."""
    return (a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2], d[0], d[1], d[2])


@compiled_only(cache=True, error_model="numpy")
def _m3(A: np.ndarray):
    """A 3 x 3 array as a tuple of its rows."""
    return ((A[0, 0], A[0, 1], A[0, 2]), (A[1, 0], A[1, 1], A[1, 2]), (A[2, 0], A[2, 1], A[2, 2]))


@compiled_only(cache=True, error_model="numpy")
def _store_v3(out: np.ndarray, a) -> None:
    out[0], out[1], out[2] = a[0], a[1], a[2]


@compiled_only(cache=True, error_model="numpy")
def _store_m3(out: np.ndarray, M) -> None:
    for i in range(3):
        r = M[i]
        out[i, 0], out[i, 1], out[i, 2] = r[0], r[1], r[2]


@compiled_only(cache=True, error_model="numpy")
def _add3(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@compiled_only(cache=True, error_model="numpy")
def _sub3(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@compiled_only(cache=True, error_model="numpy")
def _scale3(s: float, a):
    return (s * a[0], s * a[1], s * a[2])


@compiled_only(cache=True, error_model="numpy")
def _div3(a, s: float):
    return (a[0] / s, a[1] / s, a[2] / s)


@compiled_only(cache=True, error_model="numpy")
def _neg3(a):
    return (-a[0], -a[1], -a[2])


@compiled_only(cache=True, error_model="numpy")
def _dot3(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@compiled_only(cache=True, error_model="numpy")
def _cross_k(a, b):
    """a x b (paper eq. 1: S(a) b)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@compiled_only(cache=True, error_model="numpy")
def _mv3(M, v):
    """M v."""
    return (_dot3(M[0], v), _dot3(M[1], v), _dot3(M[2], v))


@compiled_only(cache=True, error_model="numpy")
def _mtv3(M, v):
    """M^T v."""
    return (M[0][0] * v[0] + M[1][0] * v[1] + M[2][0] * v[2],
            M[0][1] * v[0] + M[1][1] * v[1] + M[2][1] * v[2],
            M[0][2] * v[0] + M[1][2] * v[1] + M[2][2] * v[2])


@compiled_only(cache=True, error_model="numpy")
def _mt3(M):
    """M^T."""
    return ((M[0][0], M[1][0], M[2][0]), (M[0][1], M[1][1], M[2][1]), (M[0][2], M[1][2], M[2][2]))


@compiled_only(cache=True, error_model="numpy")
def _mm3(A, B):
    """A B."""
    Bt = _mt3(B)
    return ((_dot3(A[0], Bt[0]), _dot3(A[0], Bt[1]), _dot3(A[0], Bt[2])),
            (_dot3(A[1], Bt[0]), _dot3(A[1], Bt[1]), _dot3(A[1], Bt[2])),
            (_dot3(A[2], Bt[0]), _dot3(A[2], Bt[1]), _dot3(A[2], Bt[2])))


@compiled_only(cache=True, error_model="numpy")
def _col3(M, j: int):
    """Column j of M."""
    return (M[0][j], M[1][j], M[2][j])


@compiled_only(cache=True, error_model="numpy")
def _from_cols3(c0, c1, c2):
    """The matrix with columns c0, c1, c2."""
    return ((c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2]))


@compiled_only(cache=True, error_model="numpy")
def _det3_k(A) -> float:
    return (A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1])
            - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0])
            + A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]))


@compiled_only(cache=True, error_model="numpy")
def _solve3_k(A, b):
    """A^-1 b for a 3 x 3 A by Cramer's rule (no pivoting needed at this size; inf/nan if singular)."""
    d = _det3_k(A)
    r0, r1, r2 = A
    return (_det3_k(((b[0], r0[1], r0[2]), (b[1], r1[1], r1[2]), (b[2], r2[1], r2[2]))) / d,
            _det3_k(((r0[0], b[0], r0[2]), (r1[0], b[1], r1[2]), (r2[0], b[2], r2[2]))) / d,
            _det3_k(((r0[0], r0[1], b[0]), (r1[0], r1[1], b[1]), (r2[0], r2[1], b[2]))) / d)


@compiled_only(cache=True, error_model="numpy")
def _load12(a):
    """A (12,) state array (or tuple) as a 12-tuple."""
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11])


@compiled_only(cache=True, error_model="numpy")
def _store12(out: np.ndarray, t) -> None:
    for i in range(12):
        out[i] = t[i]


@compiled_only(cache=True, error_model="numpy")
def _axpy12(x, c: float, k):
    """x + c k for 12-tuples."""
    return (x[0] + c * k[0], x[1] + c * k[1], x[2] + c * k[2], x[3] + c * k[3], x[4] + c * k[4],
            x[5] + c * k[5], x[6] + c * k[6], x[7] + c * k[7], x[8] + c * k[8], x[9] + c * k[9],
            x[10] + c * k[10], x[11] + c * k[11])
