"""Robot-ready output: limit checks against the UR5e and servoJ trajectories at 500 Hz.

The torque estimate is MuJoCo's inverse dynamics of the arm model (the same MJCF as the
simulator) with the planned object added to the tray as a rigid load, at every tick.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dnpr.config import EnvConfig
from dnpr.envs import ur5e

# ur_rtde servoJ(q, speed, acceleration, time, lookahead_time, gain): e-Series, 500 Hz
SERVOJ_LOOKAHEAD = 0.1  # s (valid 0.03-0.2)
SERVOJ_GAIN = 300  # (valid 100-2000)


class LimitError(ValueError):
    """A plan exceeds a UR5e limit; the message names the joint, the time and the value."""


def torque_estimate(t, q, qd, qdd, size, mass, cfg: EnvConfig | None = None):
    """Joint torques [N, 6] for the trajectory (q, qd, qdd [N, 6]), box rigidly on the tray."""
    m = mujoco.MjModel.from_xml_string(ur5e.scene_mjcf(cfg or EnvConfig()))
    d = mujoco.MjData(m)
    tray, site = m.body("tray").id, m.site("tray_top").id
    # lump the box into the tray body (its centre h/2 above the surface, along flange y)
    box_local = m.site_pos[site] + np.array([0.0, 0.5 * size[2], 0.0])
    total = m.body_mass[tray] + mass
    m.body_ipos[tray] = (m.body_mass[tray] * m.body_ipos[tray] + mass * box_local) / total
    m.body_mass[tray] = total
    m.body_gravcomp[:] = 0.0  # the controller's gravity compensation is joint torque too
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # the free box must not touch
    tau = np.zeros((len(t), 6))
    for i in range(len(t)):
        d.qpos[:6], d.qvel[:6], d.qacc[:6] = q[i], qd[i], qdd[i]
        mujoco.mj_inverse(m, d)
        tau[i] = d.qfrc_inverse[:6]
    return tau


def non_finite(t, q, qd, qdd) -> list[str]:
    """The first NaN or infinite value of each of q, qd, qdd [N, 6], naming joint and time."""
    out = []
    for name, v in (("q", q), ("qd", qd), ("qdd", qdd)):
        v = np.asarray(v)
        bad = np.argwhere(~np.isfinite(v))
        if bad.size:
            i, j = bad[0]
            out.append(f"non-finite {name}: joint {ur5e.JOINT_NAMES[j]} at t={t[i]:.3f} s is {v[i, j]}")
    return out


def check_limits(t, q, qd, qdd, size, mass, cfg: EnvConfig | None = None,
                 tol: float = 1e-6) -> list[str]:
    """Every UR5e limit the trajectory breaks, as 'joint NAME at t=.. s: value .. > limit ..',
    after any NaN or infinite value (which breaks every limit)."""
    problems = non_finite(t, q, qd, qdd)
    if problems:  # the inverse dynamics of a NaN says nothing more
        return problems

    def report(kind, values, limit_lo, limit_hi, unit):
        over = (values < limit_lo - tol) | (values > limit_hi + tol)
        for j in range(6):
            idx = np.flatnonzero(over[:, j])
            if idx.size:
                i = idx[np.argmax(np.abs(values[idx, j]))]
                problems.append(
                    f"{kind}: joint {ur5e.JOINT_NAMES[j]} at t={t[i]:.3f} s is {values[i, j]:.3f} "
                    f"{unit}, limit [{np.ravel(limit_lo)[j if np.size(limit_lo) > 1 else 0]:.3f}, "
                    f"{np.ravel(limit_hi)[j if np.size(limit_hi) > 1 else 0]:.3f}]"
                )

    report("joint range", q, ur5e.JOINT_RANGE[:, 0], ur5e.JOINT_RANGE[:, 1], "rad")
    report("joint speed", qd, -ur5e.MAX_JOINT_SPEED, ur5e.MAX_JOINT_SPEED, "rad/s")
    tau = torque_estimate(t, q, qd, qdd, size, mass, cfg)
    report("torque", tau, -ur5e.TORQUE_LIMIT, ur5e.TORQUE_LIMIT, "Nm")
    return problems


def export_servoj(path, t, q, qd, qdd, size, mass, hz, override_limits: bool = False,
                  what: str = "plan") -> str:
    """Check a trajectory with a box (size, mass) on the tray against the UR5e limits,
    refuse it (LimitError naming the first problems) unless ``override_limits``, and write
    its servoJ CSV."""
    bad = non_finite(t, q, qd, qdd)
    if bad:  # nothing can execute a NaN: not a limit an override may waive
        raise LimitError(f"{what} cannot be executed, override_limits or not: " + "; ".join(bad))
    problems = check_limits(t, q, qd, qdd, size, mass)
    if problems and not override_limits:
        raise LimitError(f"{what} exceeds UR5e limits: " + "; ".join(problems[:6]))
    write_servoj_csv(path, t, q, qd, hz, what)
    return path


def write_servoj_csv(path, t, q, qd, hz, what: str = "plan"):
    """One row per tick: t, q1..q6, qd1..qd6; servoJ parameters in the '#' header, which
    names ``what`` the trajectory is (a plan, an excitation, a slide motion)."""
    header = (
        f"# dnpr {what} for UR e-Series servoJ at {hz:g} Hz: "
        f"servoJ(q, speed=0, acceleration=0, time={1.0 / hz:.6f}, "
        f"lookahead_time={SERVOJ_LOOKAHEAD}, gain={SERVOJ_GAIN})\n"
        "t," + ",".join(f"q{j + 1}" for j in range(6)) + "," + ",".join(f"qd{j + 1}" for j in range(6))
    )
    np.savetxt(path, np.column_stack([t, q, qd]), delimiter=",", header=header, comments="",
               fmt="%.9f")
