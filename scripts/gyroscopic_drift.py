"""Energy of a torque-free tumbling box: MuJoCo C against MJX, with and without
``physics.gyroscopic_correction`` (BUILD_NOTES.md, "Physics settings").

  python scripts/gyroscopic_drift.py [--spins 20 50 100] [--seconds 1]

A free box (0.0554, 0.0858, 0.0784) m, 0.159 kg, no gravity, spinning near its intermediate
axis at 120 Hz; prints rotational energy at the end over the start for each engine.
"""

import argparse

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from dnpr.envs.physics import gyroscopic_correction

XML = """<mujoco><option timestep="{dt}" gravity="0 0 0" integrator="{integrator}"/>
<worldbody><body><freejoint/><geom type="box" size="0.0277 0.0429 0.0392" mass="0.159"/>
</body></worldbody></mujoco>"""
AXIS = np.array([0.1, 1.0, 0.1]) / np.linalg.norm([0.1, 1.0, 0.1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--spins", type=float, nargs="+", default=[20.0, 50.0, 100.0])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--dt", type=float, default=1 / 120)
    args = ap.parse_args()
    steps = int(round(args.seconds / args.dt))
    m = mujoco.MjModel.from_xml_string(XML.format(dt=args.dt, integrator="implicitfast"))
    inertia = m.body_inertia[1]
    energy = lambda w: 0.5 * float(np.sum(inertia * np.asarray(w) ** 2))
    mm = mjx.put_model(m)

    def mjx_run(correct):
        def step(_, d):
            if correct:
                d = d.replace(qfrc_applied=d.qfrc_applied.at[3:6].set(
                    gyroscopic_correction(mm, d, 1, slice(3, 6))))
            return mjx.step(mm, d)
        return jax.jit(lambda d: jax.lax.fori_loop(0, steps, step, d))

    runs = {"MJX implicitfast": mjx_run(False), "MJX + correction": mjx_run(True)}
    print(f"energy after {args.seconds} s / at the start, dt {args.dt:.5f} s")
    print(f"{'spin rad/s':>10} {'C implicitfast':>15} {'C Euler':>8}" +
          "".join(f" {k:>17}" for k in runs))
    for w0 in args.spins:
        row = []
        for integrator in ("implicitfast", "Euler"):
            mc = mujoco.MjModel.from_xml_string(XML.format(dt=args.dt, integrator=integrator))
            d = mujoco.MjData(mc)
            d.qvel[3:6] = w0 * AXIS
            for _ in range(steps):
                mujoco.mj_step(mc, d)
            row.append(energy(d.qvel[3:6]) / energy(w0 * AXIS))
        d0 = mjx.put_data(m, mujoco.MjData(m))
        d0 = d0.replace(qvel=jnp.asarray(np.r_[0, 0, 0, w0 * AXIS], jnp.float32))
        for fn in runs.values():
            row.append(energy(fn(d0).qvel[3:6]) / energy(w0 * AXIS))
        print(f"{w0:>10.0f} {row[0]:>15.4f} {row[1]:>8.4f}" + "".join(f" {r:>17.4f}" for r in row[2:]))


if __name__ == "__main__":
    main()
