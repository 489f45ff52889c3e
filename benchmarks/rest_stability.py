"""Does a box placed on the held tray come to rest? Peak box angular speed over the last
10 physics steps of 1 s (MuJoCo C engine, same MJCF), per restitution and scene variant.

  python benchmarks/rest_stability.py

A table for the open defect in BUILD_NOTES.md (underdamped contacts keep a resting box
rocking); 0.0 means at rest.
"""

import dataclasses

import mujoco
import numpy as np

from dnpr.config import EnvConfig
from dnpr.envs import ur5e
from dnpr.envs.physics import BOX_ANGULAR, BOX_QPOS, get_scene, restitution_to_solref

SIZE = np.array([0.08, 0.12, 0.07])
MASS = 0.2


def final_spin(cfg, e, q5=0.0, secs=1.0, tc=0.02, freeze_arm=False, damped_friction=False):
    scene = get_scene(EnvConfig())
    m = mujoco.MjModel.from_xml_string(ur5e.scene_mjcf(cfg))
    d = mujoco.MjData(m)
    k = m.pair("box_tray").id
    m.pair_friction[k, :2] = 0.3
    m.pair_solref[k] = np.asarray(restitution_to_solref(e, tc))
    if damped_friction:  # restitution only on the normal; friction rows critically damped
        m.pair_solreffriction[k] = np.asarray(restitution_to_solref(0.0, tc))
    b, g = m.body("box").id, m.geom("box").id
    m.body_mass[b] = MASS
    m.geom_size[g], m.geom_rbound[g] = SIZE / 2, np.linalg.norm(SIZE / 2)
    m.body_inertia[b] = MASS / 12 * (SIZE @ SIZE - SIZE**2)
    q = ur5e.Q_HOME.copy()
    q[4] = q5
    d.qpos[:6], d.ctrl[:] = q, q
    mujoco.mj_kinematics(m, d)
    d.qpos[BOX_QPOS] = np.r_[d.site_xpos[scene.tray_site] + [0, 0, SIZE[2] / 2], 1, 0, 0, 0]
    spins = []
    for _ in range(int(secs / m.opt.timestep)):
        mujoco.mj_step(m, d)
        if freeze_arm:
            d.qpos[:6], d.qvel[:6] = q, 0.0
        spins.append(np.abs(d.qvel[BOX_ANGULAR]).max())
    return max(spins[-10:])


def main():
    base = EnvConfig()
    es = (0.0, 0.3, 0.5, 0.7, 0.9)
    variants = [
        ("120 Hz (default)", base, {}),
        ("120 Hz, arm frozen", base, {"freeze_arm": True}),
        ("120 Hz, q5 = pi/2", base, {"q5": np.pi / 2}),
        ("120 Hz, contact tc 0.03", base, {"tc": 0.03}),
        ("120 Hz, no gravity compensation", dataclasses.replace(base, gravity_compensation=False), {}),
        ("120 Hz, damped friction rows", base, {"damped_friction": True}),
        ("120 Hz, damped friction, q5 = pi/2", base, {"damped_friction": True, "q5": np.pi / 2}),
        ("240 Hz", dataclasses.replace(base, substeps=12), {}),
        ("480 Hz", dataclasses.replace(base, substeps=24), {}),
    ]
    print(f"{'variant':>34} " + " ".join(f"e={e:<5}" for e in es) + "   [rad/s]")
    for name, cfg, kw in variants:
        print(f"{name:>34} " + " ".join(f"{final_spin(cfg, e, **kw):7.3f}" for e in es))


if __name__ == "__main__":
    main()
