"""Which joints turn the tray about which of its own axes, at the home pose, per q5.

    python scripts/tray_jacobian.py [--q5 0 0.785 1.571]

Prints the tray-top site's rotational Jacobian in the tray frame (the targets' frame,
dnpr/targets.py: rows X along the tray, Y, Z its normal; one column per joint), the tray
centre's speed per unit joint speed (the lever arm that can launch a box), and the largest
tray turn rate about its X (roll) and Y (pitch) with every joint at the UR5e speed limit
(sum of |J_row| * MAX_JOINT_SPEED). MuJoCo C on the default scene (dnpr/envs/ur5e.py); a
second. Joints 2-4 turn the tray about world Y: its pitch axis at q5 = pi/2, its roll axis
at q5 = 0 (BUILD_NOTES "Targets and frames").
"""

import argparse
import math

import mujoco
import numpy as np

from dnpr.config import EnvConfig
from dnpr.envs import ur5e


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q5", type=float, nargs="+", default=[0.0, math.pi / 4, math.pi / 2])
    args = ap.parse_args(argv)
    m = mujoco.MjModel.from_xml_string(ur5e.scene_mjcf(EnvConfig()))
    d = mujoco.MjData(m)
    site = m.site("tray_top").id
    np.set_printoptions(precision=3, suppress=True)
    for q5 in args.q5:
        d.qpos[:6] = EnvConfig().home
        d.qpos[4] = q5
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        R = d.site_xmat[site].reshape(3, 3)  # the tray frame
        jr, jp = R.T @ jacr[:, :6], jacp[:, :6]
        rate = np.abs(jr).sum(axis=1) * ur5e.MAX_JOINT_SPEED
        print(f"q5 = {q5:.3f} rad: tray centre {d.site_xpos[site]} m, points along "
              f"{d.site_xmat[site].reshape(3, 3)[:, 0]}")
        print("  rad/s of tray turn per rad/s of joint (rows tray X, Y, Z; joints 1-6):")
        for axis, row in zip("XYZ", jr):
            print(f"    {axis}: {row}")
        print(f"  m/s of tray-centre speed per rad/s of joint: {np.linalg.norm(jp, axis=0)}")
        print(f"  largest turn rate at {ur5e.MAX_JOINT_SPEED:.2f} rad/s per joint: about the tray's "
              f"X (roll) {rate[0]:.2f}, about its Y (pitch) {rate[1]:.2f} rad/s")


if __name__ == "__main__":
    main()
