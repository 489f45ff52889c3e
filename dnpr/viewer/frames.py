"""The animation's frames: joints and box pose at the frame rate, from a plan or an outcome.

Between the 20 Hz knots the joints are interpolated linearly, the box position linearly and
its rotation by slerp; a bare plan is resampled from eq. (1) and its box shown at rest.
"""

from __future__ import annotations

import numpy as np

from dnpr.envs.ur5e import matrix_from_quat as mat_from_quat
from dnpr.envs.ur5e import quat_from_matrix as quat_from_mat
from dnpr.envs.physics import make_params
from dnpr.viewer.sources import scene_for


def _slerp(q0, q1, u):
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(d)
    return (np.sin((1 - u) * th) * q0 + np.sin(u * th) * q1) / np.sin(th)


def _interp_knots(t_knot, t, pos, rot):
    """Positions (linear) and rotations (slerp) at times t from knots at t_knot."""
    idx = np.clip(np.searchsorted(t_knot, t, side="right") - 1, 0, len(t_knot) - 2)
    u = np.clip((t - t_knot[idx]) / (t_knot[idx + 1] - t_knot[idx]), 0.0, 1.0)
    p = pos[idx] + u[:, None] * (pos[idx + 1] - pos[idx])
    quats = [quat_from_mat(R) for R in rot]
    R = np.stack([mat_from_quat(_slerp(quats[i], quats[i + 1], ui)) for i, ui in zip(idx, u)])
    return p, R


def animation_frames(plan, outcome, fps, model):
    """Frame times [F], joints [F, 6], box pose ([F, 3], [F, 3, 3]) and the final tray pose."""
    import mujoco

    dt = plan.dt if plan is not None else 0.05
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer)) or fps <= 0:
        raise ValueError(f"fps={fps!r} must be a positive number of frames per second, a "
                         f"whole multiple of the {1 / dt:g} Hz control rate ({1 / dt:g}, "
                         f"{2 / dt:g}, ...)")
    n = round(fps * dt)
    if n < 1 or abs(n - fps * dt) > 1e-6:
        raise ValueError(f"fps={fps} must be a whole multiple of the {1 / dt:g} Hz control rate")
    data = mujoco.MjData(model)
    site = model.site("tray_top").id
    if outcome is not None:
        q_k = np.asarray(outcome.q, float)
        T = q_k.shape[0] - 1
        t_knot = np.arange(T + 1) * dt
        t = np.arange(T * n + 1) / fps
        q = np.stack([np.interp(t, t_knot, q_k[:, j]) for j in range(6)], -1)
        box_p, box_R = _interp_knots(t_knot, t, np.asarray(outcome.box_pos, float),
                                     np.asarray(outcome.box_rot, float))
        tray_end = (np.asarray(outcome.tray_pos[-1], float), np.asarray(outcome.tray_rot[-1], float))
        return t, q, (box_p, box_R), tray_end, True
    t, q, _, _ = plan.resample(fps)
    q = np.asarray(q, float)

    def tray(qj):
        data.qpos[:6] = qj
        mujoco.mj_kinematics(model, data)
        return np.array(data.site_xpos[site]), np.array(data.site_xmat[site]).reshape(3, 3)

    # the box at its start pose, centred on the tray (physics.Scene.initial_box_pose)

    start, quat = (np.asarray(x, float) for x in scene_for(plan).initial_box_pose(
        make_params(plan.object.size, plan.object.mass, plan.object.friction,
                    plan.object.restitution, plan.q5)))
    box_p = np.repeat(start[None], len(t), 0)
    box_R = np.repeat(mat_from_quat(quat)[None], len(t), 0)
    return np.asarray(t), q, (box_p, box_R), tray(q[-1]), False
