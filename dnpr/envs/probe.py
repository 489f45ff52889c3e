"""Open-loop physics probes: the scene under prescribed joint references, for tests and
measurements (drop, bounce, tilt and slide experiments), sharing the env's physics."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dnpr.envs.physics import BOX_QVEL, ObjectParams, Scene, contacts


def run_probe(scene: Scene, params: ObjectParams, qpos0, q_ref, qd_ref, qvel0=None):
    """Simulate one scene from ``qpos0`` [13] (and ``qvel0`` [12], default at rest) tracking
    references [T, 6] at the physics rate.

    Returns per-physics-step box position [T, 3], box rotation [T, 3, 3], tray position
    [T, 3], tray rotation [T, 3, 3], the contact distances [T, ncon] and the box's
    velocity [T, 6] (linear in the world, angular in the box frame).
    """
    model = scene.apply_params(scene.model, params)
    qvel0 = jnp.zeros(scene.mj_model.nv) if qvel0 is None else qvel0
    data = scene.data0.replace(qpos=qpos0, qvel=qvel0,
                               ctrl=scene.pd_ctrl(q_ref[0], qd_ref[0]))
    data = scene.kinematics(model, data)

    def sub(d, ref):
        d = scene.substep(model, d, *ref)
        p_o, R_o = scene.box_pose(d)
        p_t, R_t = scene.tray_pose(d)
        return d, (p_o, R_o, p_t, R_t, contacts(d).dist, d.qvel[BOX_QVEL])

    _, out = jax.lax.scan(sub, data, (q_ref, qd_ref))
    return out
