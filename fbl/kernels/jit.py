"""Kernels that only compiled code calls: compiled without numba's CPython wrapper (issue 30, the first run).

numba compiles a CPython wrapper beside every ``@njit`` function: the code that unboxes each Python argument
(every array and every field of a named tuple) and boxes the result.  A kernel that only other kernels call never
runs it, but pays for it on a first run: on ``fbl fig3`` (about 70 kernels) the wrappers were about 2 s of 22 s of
compilation.  :func:`compiled_only` compiles a kernel without one.  Numba would crash the process if such a kernel
were called from Python, so the dispatcher refuses that call with a :class:`TypeError` that names the kernel.

Which kernels are compiled-only is read from the source: a kernel whose name Python code reads (the packages and
the tests, ``tests/test_kernel_arity.py``'s scan) keeps its wrapper (``tests/test_compiled_only.py``).
"""

from __future__ import annotations

from typing import Any

from numba import njit
from numba.core.registry import CPUDispatcher

#: numba's njit, untyped here: its stubs do not name the ``no_cpython_wrapper`` option
_njit: Any = njit


class CompiledOnly(CPUDispatcher):
    """numba's CPU dispatcher of a kernel compiled without its CPython wrapper: compiled callers call it as any
    kernel; a call from Python raises :class:`TypeError` instead of jumping to the missing wrapper."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        f = self.py_func
        raise TypeError(f"{f.__module__}.{f.__qualname__} is a compiled-only kernel (fbl.kernels.jit.compiled_only): "
                        "it is called from other kernels, not from Python")


def compiled_only(**options: Any) -> Any:
    """``numba.njit(**options)`` without the CPython wrapper, for a kernel that only other kernels call.

    Parameters
    ----------
    **options
        numba's ``njit`` options (``cache``, ``error_model``, ``nogil`` ...); not ``inline`` (an inlined kernel is
        compiled into its callers and has no wrapper to save) nor ``parallel``.
    """
    if "inline" in options or "parallel" in options:
        raise ValueError(f"compiled_only takes no inline or parallel option, got {sorted(options)}")

    def decorate(f: Any) -> CompiledOnly:
        dispatcher = _njit(no_cpython_wrapper=True, **options)(f)
        dispatcher.__class__ = CompiledOnly  # same layout: numba's CPUDispatcher with a refusing __call__
        return dispatcher

    return decorate
