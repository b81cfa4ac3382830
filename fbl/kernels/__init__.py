"""The kernel layer: the numba-compiled kernels and their small-vector algebra, in one place.

Everything here is ``@njit``-compiled and works on one vehicle (or a batch of plain
arrays) with tuples and numpy arrays only: no Python objects, no allocation in the
per-tick kernels.  A module here imports only numpy, numba and other ``fbl.kernels``
modules; the layers above (:mod:`fbl.dynamics`, :mod:`fbl.control`, :mod:`plants`,
:mod:`fbl.sim`) wrap these kernels in their public, batch-first Python API and may
import the ``_``-names below from here (and only from here).

* :mod:`fbl.kernels.jit`: :func:`~fbl.kernels.jit.compiled_only`, the kernels only other kernels call (compiled
  without numba's CPython wrapper);
* :mod:`fbl.kernels.layout`: the packed layouts (state, reference row, desired attitude, vehicle arrays), named once;
* :mod:`fbl.kernels.algebra`: 3-vectors, 3 x 3 matrices and 12-entry states as tuples;
* :mod:`fbl.kernels.euler`: R(eta), W(eta) and their derivatives, solves and inverse (eqs. 8-10);
* :mod:`fbl.kernels.dynamics`: the N-E, E-L and c-E-L right-hand sides and the state conversions (eqs. 2-3, 12, 32);
* :mod:`fbl.kernels.integrate`: the Butcher tableaus and the fixed-step integration of one vehicle;
* :mod:`fbl.kernels.control`: compensation, flatness, the outer loop, the PID tick and the allocation;
* :mod:`fbl.kernels.handover`: what the layers above hand the kernels and get back, by name (named tuples, ids);
* :mod:`fbl.kernels.detector`: the detector's growth-rate fit and early-verdict rule;
* :mod:`fbl.kernels.loop`: the fused closed loop (controller, analytic plant and detector in one kernel);
* :mod:`fbl.kernels.rotors`: the analytic plant with rotor dynamics, one vehicle at a time (its step and the fused
  loop's);
* :mod:`fbl.kernels.mujoco_loop`: the compiled MuJoCo closed loop (MuJoCo's ``mj_step`` called from the tick);
* :mod:`fbl.kernels.tick_map`: the sampled loop's tick map in the linear engines' coordinates, the Floquet engine's
  passes over a period (the stencil, the tick Jacobians, the monodromy) and its model's monodromy.

What does not belong here: validation, Python objects and anything a user calls (the wrappers above), and
anything that imports a layer above this one.
"""
