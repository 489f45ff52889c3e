"""The arm-only tracking simulator with the PD gains as traced model fields.

The model is the scene's own MJCF (``ur5e.scene_mjcf``: same links, armature, torque
limits, gravity compensation, tray, integrator and rate) with the box and its contact
pairs removed, and contacts and constraints disabled: an empty tray on a free arm. With no
constraint rows MJX skips its solver loop, so reverse-mode AD works through this scan
(it does not through the full scene's contacts).

Gains enter the ``general`` actuators as scene_mjcf writes them: gainprm[0] = kp,
biasprm[1] = -kp, biasprm[2] = -kd (force = kp ctrl - kp q - kd qd); the control is
``physics.pd_ctrl``'s (the scene's), ctrl = q_ref + kd/kp qd_ref. Both are per-env arrays,
so a population of gains is one vmapped simulation.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from dnpr.config import EnvConfig
from dnpr.envs import ur5e
from dnpr.envs.physics import at_physics_precision, batched, pd_ctrl  # pd_ctrl: the scene's
from dnpr.sysid.motions import Excitation
from dnpr.sysid.logs import TrackingLog


def set_gains(model: mjx.Model, kp, kd) -> mjx.Model:
    """Write per-joint kp, kd [6] into the actuators (the fields scene_mjcf derives)."""
    kp, kd = jnp.asarray(kp), jnp.asarray(kd)
    return model.tree_replace({
        "actuator_gainprm": model.actuator_gainprm.at[:, 0].set(kp),
        "actuator_biasprm": model.actuator_biasprm.at[:, 1].set(-kp).at[:, 2].set(-kd),
    })


def arm_mjcf_model(cfg: EnvConfig) -> mujoco.MjModel:
    """The scene's MjModel without the box, contacts or constraints."""
    spec = mujoco.MjSpec.from_string(ur5e.scene_mjcf(cfg))
    for pair in list(spec.pairs):
        spec.delete(pair)
    spec.delete(spec.body("box"))
    spec.option.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT
                                 | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return spec.compile()


class ArmModel:
    """Compiled arm-only model for one EnvConfig (physics rate, integrator, gains)."""

    def __init__(self, cfg: EnvConfig):
        self.cfg = cfg
        self.mj_model = arm_mjcf_model(cfg)
        if self.mj_model.nv != 6 or self.mj_model.nu != 6:
            raise AssertionError("arm-only model must have 6 dofs and 6 actuators")
        self.model = mjx.put_model(self.mj_model)
        self.data0 = mjx.put_data(self.mj_model, mujoco.MjData(self.mj_model))
        self.dt = cfg.physics_dt

    @at_physics_precision
    def simulate(self, kp, kd, q0, qd0, q_ref, qd_ref):
        """Track (q_ref, qd_ref) [K, 6] from (q0, qd0): the state after each physics step.

        Step k applies the targets of time t_{k+1}, as ``Scene.step`` does (its sub-tick
        targets end each step). Returns q, qd, tau [K, 6] (tau: the actuator torque as
        clipped by the joint's torque limit); pure, jit/vmap/grad-able.
        """
        model = set_gains(self.model, kp, kd)
        data = self.data0.replace(qpos=jnp.asarray(q0, jnp.float32),
                                  qvel=jnp.asarray(qd0, jnp.float32))

        def body(d, ref):
            d = d.replace(ctrl=pd_ctrl(ref[0], ref[1], kp, kd))
            d = mjx.step(model, d)
            return d, (d.qpos, d.qvel, d.qfrc_actuator)

        _, out = jax.lax.scan(body, data, (jnp.asarray(q_ref, jnp.float32),
                                               jnp.asarray(qd_ref, jnp.float32)))
        return out


@functools.lru_cache(maxsize=4)
def get_arm(cfg: EnvConfig) -> ArmModel:
    return ArmModel(cfg)


@functools.lru_cache(maxsize=4)
def _batched_simulate(cfg: EnvConfig):
    arm = get_arm(cfg)
    return jax.jit(batched(arm.simulate, in_axes=(0, 0, None, None, None, None)))


def batched_simulate(cfg: EnvConfig, kp, kd, q0, qd0, q_ref, qd_ref, pad_to: int = 0):
    """Simulate gains kp, kd [B, 6] in one vmapped call -> q, qd, tau [B, K, 6] (numpy).

    The batch is padded to ``pad_to`` rows (repeating the last): jit compiles once per
    batch shape, so synthesis and identification can share one compiled program.
    """
    kp, kd = np.atleast_2d(np.asarray(kp, np.float32)), np.atleast_2d(np.asarray(kd, np.float32))
    b = len(kp)
    if pad_to > b:
        kp = np.concatenate([kp, np.repeat(kp[-1:], pad_to - b, 0)])
        kd = np.concatenate([kd, np.repeat(kd[-1:], pad_to - b, 0)])
    return tuple(np.asarray(x)[:b] for x in _batched_simulate(cfg)(kp, kd, q0, qd0, q_ref, qd_ref))


def synthesize_log(excitation: Excitation, kp, kd, key=None, q_noise: float = 2e-6,
                   qd_noise: float = 1e-3, cfg: EnvConfig | None = None,
                   pad_to: int = 0) -> TrackingLog:
    """A log as the robot would record it, made by the simulator with hidden gains.

    The excitation is sampled at the physics rate; the simulated joints get Gaussian
    sensor noise (q_noise [rad], qd_noise [rad/s]; ``key`` a PRNG key, default 0). The
    default noise is an assumption, not a UR measurement: 2e-6 rad is the quantization of
    a ~20-bit joint encoder, 1e-3 rad/s its difference at 500 Hz. kp, kd:
    [6] or [B, 6] for B logs at once (then a list of logs is returned); ``pad_to``: as
    ``batched_simulate`` (pass the identification's population size to reuse its compile).
    """
    cfg = cfg or EnvConfig()
    kp, kd = np.asarray(kp, np.float32), np.asarray(kd, np.float32)
    single = kp.ndim == 1
    kp, kd = np.atleast_2d(kp), np.atleast_2d(kd)
    t, q_cmd, qd_cmd, _ = excitation.resample(1.0 / cfg.physics_dt)
    q, qd, _ = batched_simulate(cfg, kp, kd, q_cmd[0], qd_cmd[0], q_cmd[1:], qd_cmd[1:], pad_to)
    key = jax.random.PRNGKey(0) if key is None else key
    kq, kqd = jax.random.split(key)
    q = np.concatenate([np.broadcast_to(q_cmd[0], (len(kp), 1, 6)), np.asarray(q)], 1)
    qd = np.concatenate([np.broadcast_to(qd_cmd[0], (len(kp), 1, 6)), np.asarray(qd)], 1)
    q = q + q_noise * np.asarray(jax.random.normal(kq, q.shape))
    qd = qd + qd_noise * np.asarray(jax.random.normal(kqd, qd.shape))
    logs = [TrackingLog(t, q_cmd, q[i].astype(np.float64), qd[i].astype(np.float64), qd_cmd)
            for i in range(len(kp))]
    return logs[0] if single else logs
