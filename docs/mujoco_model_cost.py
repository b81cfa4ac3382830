"""What the MuJoCo vehicle model costs per step, and what a leaner (equivalent) model would save.

Times ``mujoco.batch.Batch.step`` (B = 256, 2 threads, ``nstep`` = 300 in one call, best of 3) for the MJCF
that :func:`plants.mujoco_plant.mjcf` generates and for variants made from it by text substitution:

* ``wrench actuators``: the four per-hub thrust/drag site actuators replaced by one thrust actuator at the
  centre-of-mass site and three body torques on the free joint (the same wrench about the centre of mass);
* ``lumped rotor``: additionally only one spinning rotor body and its servo kept.  A lumped model would put
  that one rotor at the centre of mass with ``n J_r`` about z and a servo of gain ``n kv`` commanded
  ``mean(d_i w_i)``: for identical rotors spinning about parallel axes that is the same multibody dynamics
  (the total rotor momentum and the servo reaction torque are sums of the same linear terms; an
  axisymmetric rotor's transverse inertia does not change as it spins), but per-rotor speeds are no longer
  observable.  Here only its cost is measured, so the kept body keeps rotor 0's hub and parameters;
* ``no visual geoms``: additionally the arm, disc and blade geoms (collision is off anyway) removed;
* ``free body``: no hinges and no actuators at all (the floor of any model of this airframe).

Only the timing is measured here; the variants are not part of the package.  Run:
``python docs/mujoco_model_cost.py`` (about a minute).
"""

from __future__ import annotations

import re
import time

import mujoco
import mujoco.batch

from fbl.vehicle import preset
from plants.mujoco_plant import mjcf


def steps_per_s(xml: str, B: int = 256, n: int = 300) -> float:
    m = mujoco.MjModel.from_xml_string(xml)
    b = mujoco.batch.Batch(m, B, 2)
    b.step(nstep=50)
    best = 0.0
    for _ in range(3):
        t = time.perf_counter()
        b.step(nstep=n)
        best = max(best, B * n / (time.perf_counter() - t))
    return best


def variants(integrator: str) -> dict[str, str]:
    veh = preset("paper-x")
    x = mjcf(veh, integrator=integrator)
    wrench = re.sub(r'    <motor [^>]*/>\n', '', x).replace("<actuator>", "<actuator>\n" + "\n".join(
        ['    <motor name="T" site="com" gear="0 0 1 0 0 0"/>']
        + [f'    <motor name="tau{i}" joint="root" gear="0 0 0 {" ".join("1" if j == i else "0" for j in range(3))}"/>'
           for i in range(3)]))
    lumped = re.sub(r'      <body name="rotor[1-9]".*?</body>\n', '', wrench, flags=re.S)
    lumped = re.sub(r'    <velocity name="spin[1-9]"[^>]*/>\n', '', lumped)
    no_geoms = re.sub(r'\s*<geom name="(disc|blade|arm)\d+"[^>]*/>', '', lumped)
    free = re.sub(r'\s*<(motor|velocity) [^>]*/>', '', mjcf(preset("paper-x-jr0"), integrator=integrator))
    return {"generated (plants.mujoco_plant.mjcf)": x, "wrench actuators": wrench, "+ lumped rotor": lumped,
            "+ no visual geoms": no_geoms, "free body (no hinges, no actuators)": free}


def main() -> None:
    print(f"{'model':40s} {'RK4':>10s} {'Euler':>10s}   (Batch steps per second, B = 256, 2 threads)")
    rk4, eul = variants("RK4"), variants("Euler")
    for name in rk4:
        print(f"{name:40s} {steps_per_s(rk4[name]) / 1e3:9.1f}k {steps_per_s(eul[name]) / 1e3:9.1f}k", flush=True)


if __name__ == "__main__":
    main()
