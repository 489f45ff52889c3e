"""Open-loop physics probes: the scene under prescribed joint references, for tests and
measurements (drop, bounce, tilt and slide experiments), sharing the env's physics."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from dnpr.envs.physics import ObjectParams, Scene


def run_probe(scene: Scene, params: ObjectParams, qpos0, q_ref, qd_ref):
    """Simulate one scene from ``qpos0`` [13] tracking references [T, 6] at the physics rate.

    Returns per-physics-step box position [T, 3], box rotation [T, 3, 3], tray position
    [T, 3], tray rotation [T, 3, 3] and the smallest box/tray contact distance [T].
    """
    model = scene.apply_params(scene.model, params)
    data = scene.data0.replace(qpos=qpos0, ctrl=scene.pd_ctrl(q_ref[0], qd_ref[0]))
    data = mjx.kinematics(model, data)

    def sub(d, ref):
        d = scene.substep(model, d, *ref)
        p_o, R_o = scene.box_pose(d)
        p_t, R_t = scene.tray_pose(d)
        return d, (p_o, R_o, p_t, R_t, d._impl.contact.dist)

    _, out = jax.lax.scan(sub, data, (q_ref, qd_ref))
    return out
