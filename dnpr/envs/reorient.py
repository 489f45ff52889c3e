"""The reorientation MDP of the paper (section III-A) as pure functions over MJX.

``env = ReorientEnv(cfg)``; ``state = env.reset(key)``; ``state = env.step(state, action)``;
both jittable and vmappable (``reset_batch``/``step_batch`` for training). Actions are six
normalized joint accelerations at 20 Hz, integrated by eq. (1) (``dnpr.control``) into the
actor's own q, qd estimates, which are also the PD targets of the simulated arm.

Observations (Table II; rotations as their first two columns):
  actor  [29] = t, a_last(6), target euler(3), size(3), mass, mu_s, mu_k, e, q(6), qd(6)
  critic [59] = actor, p_EE(3), R_EE(6), v_EE(6), p_O(3), R_O(6), v_O(6)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import control, targets
from dnpr.config import EnvConfig
from dnpr.envs import physics, ur5e
from dnpr.envs.base import State
from dnpr.envs.physics import ObjectParams

ACTOR_OBS = 29
CRITIC_OBS = 59
ACTION_SIZE = 6


def rot6(R):
    """First two columns of a rotation matrix [..., 3, 3] -> [..., 6]."""
    return jnp.concatenate([R[..., :, 0], R[..., :, 1]], -1)


def kernel(x, a, b):
    """Logistic kernel K(x) = 1 / (exp(a x) + b + exp(-a x)) (paper, after Allshire et al.)."""
    ax = jnp.clip(a * x, -50.0, 50.0)
    return 1.0 / (jnp.exp(ax) + b + jnp.exp(-ax))


def orientation_reward(R_obj, R_goal):
    """r_Ori = sum of per-axis cosine similarities = trace(R_obj^T R_goal), in [-1, 3]."""
    return jnp.sum(R_obj * R_goal, axis=(-2, -1))


def rotation_reward(R_obj, R_prev, axis):
    """r_Rot = sum_i (R_t[:, i] x R_{t-1}[:, i]) . U: ~ 2 x (angle turned about -U)."""
    return jnp.sum(jnp.cross(R_obj, R_prev, axis=-2) * axis[..., :, None], axis=(-2, -1))


def resting_offset(R_obj, size, normal):
    """Half-extent of the box along ``normal``: its centre's height when lying on the tray."""
    return 0.5 * jnp.sum(jnp.abs(normal @ R_obj) * size, -1)


def success_measures(rc, params: ObjectParams, R_obj, p_obj, p_ee, R_ee):
    """The paper's success test: (r_Ori, d_p, alpha) with alpha = r_Ori > th and d_p < th.

    d_p is the distance of the box centre from where it would rest, centred, on the tray
    in its current orientation (tray top + half-extent along the tray normal).
    """
    R_goal = jnp.asarray(targets.TARGET_ROTATION)[params.target]
    r_ori = orientation_reward(R_obj, R_goal)
    normal = R_ee[:, 2]
    d_p = jnp.linalg.norm(p_obj - (p_ee + normal * resting_offset(R_obj, params.size, normal)))
    alpha = (r_ori > rc.ori_threshold) & (d_p < rc.dist_threshold)
    return r_ori, d_p, alpha


class ReorientEnv:
    """UR5e + tray throws and catches a randomized cuboid to a target orientation."""

    action_size = ACTION_SIZE
    observation_size = {"actor": ACTOR_OBS, "critic": CRITIC_OBS}

    def __init__(self, cfg: EnvConfig | None = None):
        self.cfg = cfg or EnvConfig()
        self.scene = physics.get_scene(self.cfg)
        self._q_lo = jnp.asarray(ur5e.JOINT_RANGE[:, 0], jnp.float32)
        self._q_hi = jnp.asarray(ur5e.JOINT_RANGE[:, 1], jnp.float32)

    # ------------------------------------------------------------------ observation
    def actor_obs(self, step, last_action, params: ObjectParams, q, qd):
        """The 29-d actor observation from the object model and the internal estimates only."""
        t = jnp.asarray(step, jnp.float32)[None] / self.cfg.episode_length
        euler = jnp.asarray(targets.TARGET_EULER)[params.target]
        model = jnp.concatenate(
            [params.size, params.mass[None], params.friction[None], params.friction[None],
             params.restitution[None]]
        )
        return jnp.concatenate([t, last_action, euler, model, q, qd])

    def _obs(self, data, step, last_action, params, q, qd):
        actor = self.actor_obs(step, last_action, params, q, qd)
        p_ee, R_ee = self.scene.tray_pose(data)
        p_o, R_o = self.scene.box_pose(data)
        critic = jnp.concatenate(
            [actor, p_ee, rot6(R_ee), self.scene.tray_velocity(data), p_o, rot6(R_o),
             self.scene.box_velocity(data)]
        )
        return {"actor": actor, "critic": critic}

    # ------------------------------------------------------------------ reset
    def model_for(self, params: ObjectParams):
        return self.scene.apply_params(self.scene.model, params)

    @physics.at_physics_precision
    def reset_with(self, params: ObjectParams, key=None) -> State:
        """Start an episode for a given object model and target (deterministic)."""
        key = jax.random.PRNGKey(0) if key is None else key
        data = self.scene.initial_data(self.model_for(params), params)
        q = self.scene.home_q(params.q5)
        zeros6 = jnp.zeros(6)
        step = jnp.zeros((), jnp.int32)
        obs = self._obs(data, step, zeros6, params, q, zeros6)
        zero = jnp.zeros(())
        info = {
            "params": params,
            "q": q,
            "qd": zeros6,
            "qdd": zeros6,
            "step": step,
            "key": key,
            "terminated": zero,
            "truncated": zero,
            "final_obs": obs,
        }
        metrics = {k: zero for k in self.metric_names}
        return State(data, obs, zero, zero, metrics, info)

    def reset(self, key) -> State:
        """Start an episode with an object, target and q5 drawn from Table I."""
        k_params, k_state = jax.random.split(key)
        return self.reset_with(physics.sample_params(k_params, self.cfg), k_state)

    # ------------------------------------------------------------------ action
    def command(self, params: ObjectParams, q, qd, qdd_prev, action):
        """The action -> (qdd, q, qd) of eq. (1) under this env's settings: one function for
        the env and the planner."""
        c = self.cfg
        return control.command(q, qd, qdd_prev, action, c.action_scale, c.max_jerk_step,
                               c.ctrl_dt, self.scene.home_q(params.q5), c.hold_kp, c.hold_kd,
                               c.action_delta)

    # ------------------------------------------------------------------ reward
    metric_names = (
        "live", "ori", "rot", "pos", "success", "joint_pos", "joint_vel", "action",
        "action_rate", "is_success", "ori_similarity", "distance", "reg_signal",
        "dropped", "out_of_range", "diverged", "group",
    )
    episode_groups = tuple(t.name for t in targets.TARGET_LIST)
    """The trainer reports success and episode length per target (metric ``group``)."""
    _reg_terms = ("joint_pos", "joint_vel", "action", "action_rate")

    def reward_terms(self, params, R_o, R_prev, p_o, p_ee, R_ee, q, qd, a, a_prev):
        """Raw Table III terms (unweighted) and the success measures, as a dict of scalars."""
        rc = self.cfg.reward
        U = jnp.asarray(targets.TARGET_AXIS)[params.target]
        r_ori, d_p, alpha = success_measures(rc, params, R_o, p_o, p_ee, R_ee)
        alpha = alpha.astype(jnp.float32)
        dist_xy = jnp.linalg.norm((p_o - p_ee)[:2])
        k_ori = kernel(3.0 - r_ori, rc.kernel_a, rc.kernel_b)
        k_pos = kernel(dist_xy, rc.kernel_a, rc.kernel_b)
        succ = alpha * k_ori * k_pos
        return {
            "live": jnp.ones(()),
            "ori": r_ori,
            "rot": rotation_reward(R_o, R_prev, U),
            "pos": -dist_xy,
            "success": succ,
            "joint_pos": -jnp.linalg.norm(q - self.scene.home_q(params.q5)),
            "joint_vel": -jnp.linalg.norm(qd),
            "action": -jnp.linalg.norm(a),
            "action_rate": -jnp.linalg.norm(a - a_prev),
            "is_success": alpha,
            "ori_similarity": r_ori / 3.0,
            "distance": d_p,
            "reg_signal": succ * (2.0 + rc.kernel_b) ** 2,  # success kernel scaled to [0, 1]
        }

    def total_reward(self, terms, reg_scale):
        rc = self.cfg.reward
        total = 0.0
        for name in ("live", "ori", "rot", "pos", "success"):
            total = total + getattr(rc, name) * terms[name]
        for name in self._reg_terms:
            total = total + reg_scale * getattr(rc, name) * terms[name]
        return total

    # ------------------------------------------------------------------ step
    def _check_action(self, action):
        if jnp.shape(action) != (ACTION_SIZE,):
            raise ValueError(
                f"action must have shape ({ACTION_SIZE},) per env, got {jnp.shape(action)}"
            )
        if not isinstance(action, jax.core.Tracer) and not np.all(np.isfinite(action)):
            raise ValueError(f"action contains NaN or inf: {np.asarray(action)}")

    @physics.at_physics_precision
    def step(self, state: State, action, reg_scale=1.0) -> State:
        """Advance 50 ms. ``reg_scale`` in [0, 1] scales the regularization penalties
        (the trainer passes the mean success, paper III-A-4). Auto-resets on done."""
        self._check_action(action)
        cfg, info = self.cfg, state.info
        params = info["params"]
        model = self.model_for(params)
        a_prev = info["qdd"] / cfg.action_scale
        qdd, q, qd = self.command(params, info["q"], info["qd"], info["qdd"], action)
        _, R_prev = self.scene.box_pose(state.data)
        data = self.scene.step(model, state.data, info["q"], info["qd"], qdd)
        step = info["step"] + 1
        a = qdd / cfg.action_scale
        p_ee, R_ee = self.scene.tray_pose(data)
        p_o, R_o = self.scene.box_pose(data)
        terms = self.reward_terms(params, R_o, R_prev, p_o, p_ee, R_ee, q, qd, a, a_prev)
        reward = self.total_reward(terms, reg_scale)
        finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        dropped = jnp.abs(p_ee[2] - p_o[2]) > cfg.drop_height
        # the planned q (the PD targets) has no limits, only the simulated joints do: a plan
        # that leaves the UR5e's ranges ends the episode, so every trained plan stays executable
        out_of_range = jnp.any(q < self._q_lo) | jnp.any(q > self._q_hi)
        terminated = (dropped | out_of_range | ~finite).astype(jnp.float32)
        truncated = (step >= cfg.episode_length).astype(jnp.float32) * (1.0 - terminated)
        done = jnp.maximum(terminated, truncated)
        # a diverged env (rare: deep penetration at a violent catch) ends its episode; its
        # NaNs must not reach the learner, nor the batch means (reg_scale) through metrics
        sanitize = lambda x: jnp.where(finite, x, 0.0)
        reward = sanitize(reward)
        terms = jax.tree.map(sanitize, terms)
        # why episodes end (fractions of steps in the trainer's metrics)
        terms["dropped"] = (dropped & finite).astype(jnp.float32)
        terms["out_of_range"] = (out_of_range & finite).astype(jnp.float32)
        terms["diverged"] = (~finite).astype(jnp.float32)
        terms["group"] = params.target.astype(jnp.float32)
        obs = jax.tree.map(sanitize, self._obs(data, step, a, params, q, qd))

        key, k_reset = jax.random.split(info["key"])
        fresh = self.reset(k_reset)
        cont = State(
            data=data,
            obs=obs,
            reward=reward,
            done=done,
            metrics=terms,
            info={**info, "q": q, "qd": qd, "qdd": qdd, "step": step},
        )
        pick = lambda new, old: jnp.where(done > 0, new, old)
        nxt = jax.tree.map(pick, fresh, cont)
        return nxt.replace(
            reward=reward,
            done=done,
            metrics=terms,
            info={**nxt.info, "key": key, "terminated": terminated, "truncated": truncated,
                  "final_obs": obs},
        )

    # ------------------------------------------------------------------ batched
    def reset_batch(self, key, num_envs: int) -> State:
        return jax.vmap(self.reset)(jax.random.split(key, num_envs))

    def step_batch(self, state: State, action, reg_scale=1.0) -> State:
        return jax.vmap(self.step, in_axes=(0, 0, None))(state, action, reg_scale)
