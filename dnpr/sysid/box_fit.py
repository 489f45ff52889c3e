"""Box friction (and mass, where observable) from an observed slide under a known tray motion.

The full scene is simulated (``Scene.substep``: PD-tracked arm, contacts, the resting-
contact damping) for the known motion, with friction and mass as traced ``ObjectParams``
fields written by ``Scene.apply_params``. MuJoCo has one sliding coefficient: the friction
found is the env's mu, used as both mu_s and mu_k (``ObjectModel``).

Residuals: simulated minus observed box centre [m] and, if observed, orientation as
L (R_sim - R_obs) with L the box's half-diagonal (~ the corners' displacement), both over
the observation noise ``noise`` [m], at the observation times (the simulation's 120 Hz
states interpolated linearly; quaternions nlerp-ed).

The search and what it measured: ``dnpr.sysid.friction``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from dnpr.config import EnvConfig
from dnpr.envs.physics import ObjectParams, batched, get_scene
from dnpr.robot.objects import ObjectModel
from dnpr.sysid.observe import (BoxObservation, ObservationError, interpolate, interpolation,
                                quat_to_mat)

FRICTION_RANGE = (0.1, 1.0)
"""Population range of the friction (paper Table I)."""


@struct.dataclass
class BoxProblem:
    """Observation on the simulator's grid: interpolation i0, w [N]; pos [N, 3];
    rot [N, 3, 3] (identity rows where not observed); rot_weight [] (0: no orientation);
    lever [] m; noise [] m."""

    i0: jax.Array
    w: jax.Array
    pos: jax.Array
    rot: jax.Array
    rot_weight: jax.Array
    lever: jax.Array
    noise: jax.Array


def motion_arrays(motion):
    f = lambda x: jnp.asarray(np.asarray(x), jnp.float32)
    return f(motion.q), f(motion.qd), f(motion.qdd)


def check_motion(motion, cfg: EnvConfig):
    """The motion must be a 20 Hz plan starting at rest at home (as the simulator starts)."""
    scene = get_scene(cfg)
    if abs(float(motion.dt) - cfg.ctrl_dt) > 1e-9:
        raise ValueError(f"motion dt {motion.dt} s differs from the env's {cfg.ctrl_dt} s")
    q0 = np.asarray(scene.home_q(float(motion.q5)))
    if np.abs(np.asarray(motion.q[0]) - q0).max() > 1e-4 or np.abs(motion.qd[0]).max() > 1e-6:
        raise ValueError("the motion must start at rest at home (ur5e.Q_HOME with its q5)")


def box_trajectory(cfg: EnvConfig, params: ObjectParams, q, qd, qdd):
    """Box position and quaternion [T * substeps + 1, 7] at every physics tick from t = 0."""
    scene = get_scene(cfg)
    model = scene.apply_params(scene.model, params)
    d0 = scene.initial_data(model, params)
    read = lambda d: d.qpos[scene.box_qpos]  # the box's free joint: current, unlike xpos (a tick old)

    def ctrl_step(d, knot):
        def sub(d, ref):
            d = scene.substep(model, d, *ref)
            return d, read(d)

        return jax.lax.scan(sub, d, scene.ticks(*knot))

    _, y = jax.lax.scan(ctrl_step, d0, (q[:-1], qd[:-1], qdd))
    return jnp.concatenate([read(d0)[None], y.reshape(-1, 7)])


def residuals(prob: BoxProblem, y):
    """Normalized residuals [N, 12] of a simulated trajectory y [G, 7]."""
    s = interpolate(y, prob.i0, prob.w, jnp)
    r_pos = (s[:, :3] - prob.pos) / prob.noise
    r_rot = prob.rot_weight * prob.lever * (quat_to_mat(s[:, 3:], jnp) - prob.rot) / prob.noise
    return jnp.concatenate([r_pos, r_rot.reshape(-1, 9)], -1)


def with_theta(base: ObjectParams, theta) -> ObjectParams:
    """theta = (log friction, log mass) -> params."""
    return base.replace(friction=jnp.exp(theta[0]), mass=jnp.exp(theta[1]))


@functools.lru_cache(maxsize=8)
def compiled_programs(cfg: EnvConfig):
    """One batched simulation and one forward-mode Jacobian program per config, both over
    theta = (log friction, log mass) (one program whether or not the mass is fit)."""
    traj = lambda base, theta, q, qd, qdd: box_trajectory(cfg, with_theta(base, theta), q, qd, qdd)

    def res(theta, base, prob, q, qd, qdd):
        r = residuals(prob, traj(base, theta, q, qd, qdd))
        return r, r

    return {
        "batch": jax.jit(batched(traj, in_axes=(None, 0, None, None, None))),
        "jac": jax.jit(jax.jacfwd(res, has_aux=True)),
    }


def simulate_boxes(cfg: EnvConfig, base: ObjectParams, motion, friction, mass=None,
                   pad_to: int = 0) -> np.ndarray:
    """Trajectories [B, G, 7] for frictions [B] (and masses [B], default base's) in one
    vmapped call, padded to ``pad_to`` rows (jit compiles once per batch shape)."""
    friction = np.atleast_1d(np.asarray(friction, np.float64))
    mass = np.broadcast_to(float(base.mass) if mass is None else mass, friction.shape)
    theta = np.log(np.stack([friction, mass], 1))
    b = len(theta)
    if pad_to > b:
        theta = np.concatenate([theta, np.repeat(theta[-1:], pad_to - b, 0)])
    y = compiled_programs(cfg)["batch"](base, jnp.asarray(theta, jnp.float32), *motion_arrays(motion))
    return np.asarray(y)[:b]


def tick_times(motion, cfg: EnvConfig) -> np.ndarray:
    return np.arange(motion.qdd.shape[0] * cfg.substeps + 1) * cfg.physics_dt


def make_problem(obs: BoxObservation, motion, guess: ObjectModel, cfg: EnvConfig,
                 noise: float = 1e-3):
    """(BoxProblem, base ObjectParams): placement on the tray from the first observation."""
    obs.validate(motion.qdd.shape[0] * cfg.ctrl_dt)
    scene = get_scene(cfg)
    tray_pos, tray_rot = (np.asarray(x) for x in scene.home_tray_pose(float(motion.q5)))
    local = tray_rot.T @ (np.asarray(obs.pos[0]) - tray_pos)
    h = guess.size[2]
    if abs(local[2] - h / 2) > 0.01:
        raise ObservationError(
            f"the observed box does not start resting on the tray: its centre is "
            f"{local[2] * 100:.1f} cm above the tray top, half its height is {h * 50:.1f} cm")
    base = guess.to_params(0, float(motion.q5), placement=tuple(local[:2]))
    if obs.quat is not None:
        start = np.asarray(scene.initial_box_pose(base)[1], np.float64)
        q0 = np.asarray(obs.quat[0], np.float64) / np.linalg.norm(obs.quat[0])
        angle = np.degrees(2 * np.arccos(np.clip(abs(np.dot(q0, start)), 0.0, 1.0)))
        if angle > 5:
            raise ObservationError(f"the observed box starts rotated by {angle:.0f} deg from "
                                   "where the simulator starts it (aligned with the tray)")
    i0, w = interpolation(tick_times(motion, cfg), np.asarray(obs.t, np.float64))
    has_rot = obs.quat is not None
    rot = (quat_to_mat(np.asarray(obs.quat, np.float64)) if has_rot
           else np.tile(np.eye(3), (len(w), 1, 1)))
    f = lambda x: jnp.asarray(x, jnp.float32)
    prob = BoxProblem(jnp.asarray(i0), f(w), f(obs.pos), f(rot), f(1.0 if has_rot else 0.0),
                      f(0.5 * np.linalg.norm(guess.size)), f(noise))
    return prob, base


def population_losses(cfg, prob, base, motion, friction, mass=None, pad_to=0) -> np.ndarray:
    """Mean squared normalized residual for each candidate friction (and mass)."""
    y = simulate_boxes(cfg, base, motion, friction, mass, pad_to)
    r = jax.vmap(lambda yy: residuals(prob, yy))(jnp.asarray(y))
    loss = np.asarray(jnp.mean(r**2, axis=(1, 2)), np.float64)
    return np.where(np.isfinite(loss), loss, np.inf)


def _quat_mul(a, b):
    w1, v1, w2, v2 = a[..., :1], a[..., 1:], b[..., :1], b[..., 1:]
    return np.concatenate([w1 * w2 - np.sum(v1 * v2, -1, keepdims=True),
                           w1 * v2 + w2 * v1 + np.cross(v1, v2)], -1)


def synthesize_observation(motion, true_object: ObjectModel, key=None, noise: float = 1e-3,
                           hz: float = 60.0, placement=(0.0, 0.0), cfg: EnvConfig | None = None,
                           pad_to: int = 0) -> BoxObservation:
    """What a camera at ``hz`` would see of ``true_object`` under ``motion``, by the simulator.

    Gaussian noise: ``noise`` [m] per position coordinate, and a random rotation of
    noise / half-diagonal [rad] per axis (the corners move ~noise). ``pad_to``: as
    ``simulate_boxes`` (pass the identification's population size to share its compile).
    """
    cfg = cfg or EnvConfig()
    check_motion(motion, cfg)
    base = true_object.to_params(0, float(motion.q5), placement=tuple(placement))
    y = simulate_boxes(cfg, base, motion, [true_object.friction], pad_to=pad_to)[0]
    t = np.arange(0.0, motion.qdd.shape[0] * cfg.ctrl_dt + 1e-9, 1.0 / hz)
    i0, w = interpolation(tick_times(motion, cfg), t)
    s = interpolate(y.astype(np.float64), i0, w)
    key = jax.random.PRNGKey(0) if key is None else key
    kp, kr = jax.random.split(key)
    pos = s[:, :3] + noise * np.asarray(jax.random.normal(kp, (len(t), 3)), np.float64)
    half_angle = 0.5 * noise / (0.5 * np.linalg.norm(true_object.size))
    v = half_angle * np.asarray(jax.random.normal(kr, (len(t), 3)), np.float64)
    dq = np.concatenate([np.sqrt(np.maximum(1 - np.sum(v**2, -1, keepdims=True), 0)), v], -1)
    quat = _quat_mul(s[:, 3:], dq)
    return BoxObservation(t, pos, quat / np.linalg.norm(quat, axis=-1, keepdims=True))
