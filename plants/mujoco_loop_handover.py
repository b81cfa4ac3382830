"""What the MuJoCo plant hands its compiled closed loop (:func:`fbl.sim.fused.run_fused_mujoco`).

:class:`MujocoLoop` holds the addresses the compiled tick (:mod:`fbl.kernels.mujoco_loop`) works on: the C
functions ``mj_step``, ``mj_setState``, ``mj_getState`` of the MuJoCo library the bindings load (:func:`c_api`),
the plant's ``mjModel``, a per-thread ``mjData`` and its arrays, and the batch's state rows.  The warnings that mark
a simulation diverged (:data:`BAD_WARNINGS`) and the singular-W threshold of an observation (:data:`DET_EPS`) are
defined here once, for the plant's step-by-step path and the compiled loop alike.
"""

from __future__ import annotations

import ctypes
import glob
import os
from typing import NamedTuple

import mujoco
import numpy as np

from fbl.kernels.handover import MujocoHandover

__all__ = ["MujocoLoop", "c_api", "BAD_WARNINGS", "DET_EPS", "STATE_SPEC"]

#: |det W| below this counts as exactly singular in observe(): eta_dot is NaN there.
DET_EPS = 1e-12
BAD_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)


#: the state rows of ``mujoco.batch.Batch`` (its module docstring: each simulation is its mjSTATE_INTEGRATION row)
STATE_SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)


class MujocoLoop(NamedTuple):
    """What the MuJoCo plant hands the compiled closed loop (:func:`fbl.sim.fused.run_fused_mujoco`).

    fns : (3,) int64, the C addresses of ``mj_step``, ``mj_setState``, ``mj_getState``
    model : int, the address of the plant's ``mjModel``
    data : (T, 7) int64, per numba thread: the address of its own ``mjData`` and of that data's qpos, qvel,
        ctrl, act, actuator_force and warning statistics (columns :data:`fbl.kernels.mujoco_loop.D_DATA` ...)
    state : (nsim, nstate) float64, the batch's live state rows (``Batch.state``), read and written back
    rows : (B,) int64, the members' rows
    spec : int, the state rows' ``mjtState`` signature
    warn : (k,) int64, the warnings that mark a simulation diverged (``BAD_WARNINGS``)
    dims : (nq, nv, nu, na)
    k_f : float, the thrust coefficient (``ctrl = k_f w^2``)
    spin, lumped, set_act : bool, spinning rotor bodies; one lumped body; a lagged motor's filter state is set
        to ``k_f w^2`` of the hinge speed every tick (per-rotor bodies only, as :meth:`MujocoPlant.step`)
    force_limit : float, the servo torque limit [N m] (inf: none)
    det_eps : float, |det W| below which eta_dot is NaN (:meth:`MujocoPlant.observe`)
    fresh : bool, the plant's observation is current (just reset)
    observed : (B, 12), the plant's last observation (the members' eta are unwrapped near it)
    substeps : int, MuJoCo steps per control tick
    keepalive : the per-thread ``MjData`` (held while the loop runs)
    """

    fns: np.ndarray
    model: int
    data: np.ndarray
    state: np.ndarray
    rows: np.ndarray
    spec: int
    warn: np.ndarray
    dims: tuple
    k_f: float
    spin: bool
    lumped: bool
    set_act: bool
    force_limit: float
    det_eps: float
    fresh: bool
    observed: np.ndarray
    substeps: int
    keepalive: object

    def kernel_tuple(self) -> MujocoHandover:
        """The ``mj`` argument of :func:`fbl.kernels.mujoco_loop._mj_member_ticks`."""
        nq, nv, nu, na = (int(x) for x in self.dims)
        return MujocoHandover(self.fns, int(self.model), self.data, self.state, self.rows, int(self.spec), self.warn,
                              nq, nv, nu, na, float(self.k_f), bool(self.spin), bool(self.lumped),
                              bool(self.set_act), float(self.force_limit), float(self.det_eps), bool(self.fresh))


C_API: dict = {}


def c_api() -> dict | None:
    """The C addresses of mj_step, mj_setState, mj_getState in the MuJoCo library the bindings load, and the
    byte offset of ``mjData.warning`` (found by writing marks through the bindings; checked twice); None if
    the library cannot be found."""
    if "fns" in C_API:
        return C_API["fns"]
    fns = None
    names = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*"))
                   + glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*.dylib")))
    try:
        lib = ctypes.CDLL(names[0]) if names else None
    except OSError:  # pragma: no cover - depends on the installation
        lib = None
    if lib is not None:
        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='.1'/></body>"
                                           "</worldbody></mujoco>")
        d = mujoco.MjData(m)
        watched = max(int(w) for w in BAD_WARNINGS) < len(d.warning)  # the kernel reads these counters
        offsets = [-1, -1]
        d.warning[1].number = 0x5A17C0DE  # warning[1].number lies 8 + 4 bytes past warning[0]
        for start in range(0, WARN_SCAN, 1024):  # read forward in small pieces: never past the struct's end
            raw = np.frombuffer(ctypes.string_at(d._address + start, 1024), dtype=np.int32)
            hit = np.flatnonzero(raw == 0x5A17C0DE)
            if hit.size:
                offsets[0] = start + int(hit[0]) * 4 - 12
                break
        d.warning[1].number = 0x1234ABCD  # checked with a second mark at the same place
        if offsets[0] >= 0 and ctypes.c_int32.from_address(d._address + offsets[0] + 12).value == 0x1234ABCD:
            offsets[1] = offsets[0]
        d.warning[1].number = 0
        if offsets[0] >= 0 and offsets[0] == offsets[1] and watched:
            addr = [ctypes.cast(getattr(lib, f), ctypes.c_void_p).value for f in ("mj_step", "mj_setState",
                                                                                  "mj_getState")]
            fns = {"fns": np.array(addr, dtype=np.int64), "warning_offset": offsets[0], "lib": lib}
    C_API["fns"] = fns
    return fns


#: bytes of mjData scanned for the warning statistics (they lie about 160 kB in, MuJoCo 4.1)
WARN_SCAN = 1 << 18
