"""The reorientation MDP of the paper (section III-A) as pure functions over MJX.

``env = ReorientEnv(cfg)``; ``state = env.reset(key)``; ``state = env.step(state, action)``;
both jittable and vmappable (``reset_batch``/``step_batch`` for training). Actions are six
normalized joint accelerations at 20 Hz, integrated by eq. (1) (``dnpr.control``) into the
actor's own q, qd estimates, which are also the PD targets of the simulated arm.

Observations (Table II; rotations as their first two columns):
  actor  [29] = t, a_last(6), target euler(3), size(3), mass, mu_s, mu_k, e, q(6), qd(6)
         [32] with ``EnvConfig.observe_start``: the box's start appended (placement x, y,
              start yaw, each over ``START_OBS_SCALE``)
  critic [59] = actor, p_EE(3), R_EE(6), v_EE(6), p_O(3), R_O(6), v_O(6)  (62 with the start)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import control, targets
from dnpr.config import EnvConfig
from dnpr.envs import physics, rewards, ur5e
from dnpr.envs.base import Signals, State, TrainingEnv
from dnpr.envs.physics import ObjectParams

ACTOR_OBS = 29
CRITIC_OBS = 59
ACTION_SIZE = 6
START_OBS = 3
"""Observation entries ``EnvConfig.observe_start`` appends to the actor's (and so inserts
into the critic's at index ACTOR_OBS): placement x, y and start yaw."""
START_OBS_SCALE = (0.05, 0.05, 0.5)
"""[m, m, rad]: the start's entries are divided by these, so the ranges a chained half
turn's start spans (a few cm, tens of degrees) observe near unit size."""


def rot6(R):
    """First two columns of a rotation matrix [..., 3, 3] -> [..., 6]."""
    return jnp.concatenate([R[..., :, 0], R[..., :, 1]], -1)


class ReorientEnv(TrainingEnv):
    """UR5e + tray throws and catches a randomized cuboid to a target orientation."""

    action_size = ACTION_SIZE
    observation_size = {"actor": ACTOR_OBS, "critic": CRITIC_OBS}
    """The paper's; an env with ``observe_start`` sets its own, START_OBS wider."""

    def __init__(self, cfg: EnvConfig | None = None):
        self.cfg = cfg or EnvConfig()
        extra = START_OBS if self.cfg.observe_start else 0
        self.observation_size = {"actor": ACTOR_OBS + extra, "critic": CRITIC_OBS + extra}
        self.scene = physics.get_scene(self.cfg)
        self._q_lo = jnp.asarray(ur5e.JOINT_RANGE[:, 0], jnp.float32)
        self._q_hi = jnp.asarray(ur5e.JOINT_RANGE[:, 1], jnp.float32)
        self._terms, self._total = rewards.VARIANTS[self.cfg.reward.variant]
        # the scope of the signals batch_signals makes: one per target, or the batch's
        self._per_target = (self.cfg.reward.variant, self.cfg.reward.signals) == (
            "authors", "per_target")

    # An env is its config: the compiled planners and simulators cached per env
    # (dnpr.planning) are keyed on its content, not on which object holds it.
    def __eq__(self, other):
        return type(other) is type(self) and other.cfg == self.cfg

    def __hash__(self):
        return hash((type(self), self.cfg))

    # ------------------------------------------------------------------ observation
    def actor_obs(self, step, last_action, params: ObjectParams, q, qd):
        """The 29-d actor observation from the object model and the internal estimates only
        (32-d with ``observe_start``: the model's start on the tray appended)."""
        t = jnp.asarray(step, jnp.float32)[None] / self.cfg.episode_length
        euler = jnp.asarray(targets.TARGET_EULER)[params.target]
        model = jnp.concatenate(
            [params.size, params.mass[None], params.friction[None], params.friction[None],
             params.restitution[None]]
        )
        parts = [t, last_action, euler, model, q, qd]
        if self.cfg.observe_start:
            yaw = jnp.zeros(()) if params.yaw is None else jnp.asarray(params.yaw, jnp.float32)
            start = jnp.concatenate([jnp.asarray(params.placement, jnp.float32), yaw[None]])
            parts.append(start / jnp.asarray(START_OBS_SCALE, jnp.float32))
        return jnp.concatenate(parts)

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

    def reset_for(self, key, signals: Signals | None) -> State:
        """``reset`` as the auto-reset of ``step`` does it: with ``randomization.
        follow_success`` > 0 (which the config allows only with per-target signals) the
        direction is drawn with ``physics.following_weights`` of the signals' per-target
        success; else, or outside training (``signals`` None), as ``reset``."""
        follow = self.cfg.randomization.follow_success
        if follow == 0 or signals is None:
            return self.reset(key)
        k_params, k_state, k_target = jax.random.split(key, 3)
        params = physics.sample_params(k_params, self.cfg)
        w = physics.following_weights(self.cfg.randomization.target_weights, follow,
                                      jnp.asarray(signals.scale, jnp.float32))
        target = physics.sample_target(k_target, w)
        return self.reset_with(params.replace(target=target), k_state)

    # ------------------------------------------------------------------ action
    def command(self, params: ObjectParams, q, qd, qdd_prev, action):
        """The action -> (qdd, q, qd) of eq. (1) under this env's settings: one function for
        the env and the planner."""
        c = self.cfg
        return control.command(q, qd, qdd_prev, action, c.action_scale, c.max_jerk_step,
                               c.ctrl_dt, self.scene.home_q(params.q5), c.hold_kp, c.hold_kd,
                               c.action_delta)

    # ------------------------------------------------------------------ reward
    episode_groups = tuple(t.name for t in targets.TARGET_LIST)
    """The trainer reports success and episode length per target (metric ``group``)."""

    @property
    def metric_names(self) -> tuple[str, ...]:
        terms = (rewards.AUTHORS_TERMS if self.cfg.reward.variant == "authors"
                 else rewards.PAPER_TERMS + rewards.PAPER_PENALTIES)
        return terms + rewards.DIAGNOSTICS + ("dropped", "out_of_range", "diverged", "group")

    def success_measures(self, params: ObjectParams, R_obj, p_obj, p_ee, R_ee):
        """The success test (``rewards.success_measures``) in this env's target frame."""
        return rewards.success_measures(self.cfg.reward,
                                        self.scene.goal_rotation(R_ee, params.target,
                                                                 params.yaw),
                                        params.size, R_obj, p_obj, p_ee, R_ee)

    def own_signals(self, signals: Signals | None, target):
        """This env's (penalty scale, curriculum factor s) from the batch ``signals``: its
        target's entries where they are per target (``reward.signals``), s = 1 without a
        mean step; outside training (None) full penalties and the curriculum done."""
        if signals is None:
            return jnp.ones(()), jnp.ones(())
        mine = ((lambda x: jnp.asarray(x, jnp.float32)[target]) if self._per_target
                else (lambda x: jnp.asarray(x, jnp.float32)))
        curr = (jnp.ones(()) if signals.mean_step is None
                else rewards.curriculum(mine(signals.mean_step), self.cfg.episode_length))
        return mine(signals.scale), curr

    def reward_terms(self, params, R_o, R_prev, p_o, p_ee, R_ee, q, qd, qdd, qdd_prev,
                     q_meas, step, signals: Signals | None, touchdown=0.0):
        """Raw reward terms of the configured variant and the diagnostics, as scalars;
        ``signals``: ``step``'s (see there); ``touchdown``: ``touchdown_speed``'s."""
        cfg = self.cfg
        frame = self.scene.target_frame(R_ee)
        U_local = jnp.asarray(targets.TARGET_AXIS)[params.target]
        rho, curr = self.own_signals(signals, params.target)
        s = self.success_measures(params, R_o, p_o, p_ee, R_ee)
        terms = self._terms(cfg.reward, rewards.RewardInputs(
            s=s, U=frame @ U_local,
            U_box=self.scene.start_axes(params.yaw).T @ U_local,  # U on the box's start axes
            R_target=(jnp.asarray(targets.TARGET_ROTATION)[params.target]
                      @ physics.start_rotation(params.yaw)),
            R_o=R_o, R_prev=R_prev, p_o=p_o, p_ee=p_ee, q=q, qd=qd, q_meas=q_meas,
            q0=self.scene.home_q(params.q5), qdd=qdd, qdd_prev=qdd_prev,
            a=qdd / cfg.action_scale, a_prev=qdd_prev / cfg.action_scale, rho=rho,
            curriculum=curr, touchdown=jnp.asarray(touchdown, jnp.float32)))
        return {
            **terms,
            "is_success": s["alpha"].astype(jnp.float32),
            "ori_similarity": s["r_ori"] / 3.0,
            "distance": s["d_p"],
            "episode_step": jnp.asarray(step, jnp.float32),
        }

    def touchdown_speed(self, before, after):
        """The box's approach speed toward the tray [m/s] if its contact with the tray began
        between the control steps' data ``before`` and ``after``, else 0; 0 without the
        touchdown penalty (``reward.touchdown``), which alone needs it. Read before the
        step (what the box brings, not what the contact left of it), so up to g x 50 ms
        under the speed of the impact itself."""
        if self.cfg.reward.touchdown == 0:
            return jnp.zeros(())
        pen0, approach0, _ = self.scene.tray_contact(before)
        pen1, _, _ = self.scene.tray_contact(after)
        return jnp.where((pen0 <= 0.0) & (pen1 > 0.0), approach0, 0.0)

    def total_reward(self, terms, signals: Signals | None, target=0):
        """The reward from ``reward_terms``' terms; ``target``: the env's (per-target
        signals)."""
        return self._total(self.cfg.reward, terms, self.own_signals(signals, target)[0])

    @property
    def batch_signal_names(self) -> tuple[str, ...]:
        """Names of ``batch_signals``' entries (the trainer logs them as signal/NAME)."""
        return ("rho", "mean_step") if self.cfg.reward.variant == "authors" else ()

    def batch_signals(self, metrics) -> Signals | None:
        """The ``Signals`` the trainer passes to ``step`` from a batch of metrics: None for
        the paper variant (the trainer's mean success kernel); for the authors' the batch
        means of the success signal (rho) and of the episode step, [] each, or with
        ``reward.signals: per_target`` those means over each target's envs [NUM_TARGETS]
        (the batch's where a target has none)."""
        if self.cfg.reward.variant != "authors":
            return None
        both = jnp.stack([metrics["reg_signal"], metrics["episode_step"]])
        whole = jnp.mean(both.reshape(2, -1), -1)
        if self.cfg.reward.signals == "batch":
            return Signals(whole[0], whole[1])
        onehot = (metrics["group"][..., None] == jnp.arange(targets.NUM_TARGETS)).astype(
            jnp.float32).reshape(-1, targets.NUM_TARGETS)
        count = jnp.sum(onehot, 0)
        per = both.reshape(2, -1) @ onehot / jnp.maximum(count, 1.0)
        per = jnp.where(count > 0, per, whole[:, None])
        return Signals(per[0], per[1])

    # ------------------------------------------------------------------ step
    def _check_action(self, action):
        if jnp.shape(action) != (ACTION_SIZE,):
            raise ValueError(
                f"action must have shape ({ACTION_SIZE},) per env, got {jnp.shape(action)}"
            )
        if not isinstance(action, jax.core.Tracer) and not np.all(np.isfinite(action)):
            raise ValueError(f"action contains NaN or inf: {np.asarray(action)}")

    @physics.at_physics_precision
    def step(self, state: State, action, signals: Signals | None = None) -> State:
        """Advance 50 ms; auto-resets on done. ``signals``: the trainer's batch signals
        (``Signals``: the paper variant's penalty scale in [0, 1], the mean success kernel
        of III-A-4; the authors' rho and mean episode step, ``batch_signals``); None
        outside training: full penalties, the curriculum done."""
        self._check_action(action)
        cfg, info = self.cfg, state.info
        params = info["params"]
        model = self.model_for(params)
        qdd, q, qd = self.command(params, info["q"], info["qd"], info["qdd"], action)
        _, R_prev = self.scene.box_pose(state.data)
        data = self.scene.step(model, state.data, info["q"], info["qd"], qdd)
        step = info["step"] + 1
        a = qdd / cfg.action_scale
        p_ee, R_ee = self.scene.tray_pose(data)
        p_o, R_o = self.scene.box_pose(data)
        terms = self.reward_terms(params, R_o, R_prev, p_o, p_ee, R_ee, q, qd, qdd, info["qdd"],
                                  self.scene.joints(data, q), step, signals,
                                  self.touchdown_speed(state.data, data))
        reward = self.total_reward(terms, signals, params.target)
        finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        dropped = jnp.abs(p_ee[2] - p_o[2]) > cfg.drop_height
        if cfg.drop_below is not None:  # the box fell off the tray's edge
            dropped = dropped | (p_o[2] < p_ee[2] - cfg.drop_below)
        # the planned q (the PD targets) has no limits, only the simulated joints do: a plan
        # that leaves the UR5e's ranges ends the episode, so every trained plan stays executable
        out_of_range = jnp.any(q < self._q_lo) | jnp.any(q > self._q_hi)
        terminated = (dropped | out_of_range | ~finite).astype(jnp.float32)
        truncated = (step >= cfg.episode_length).astype(jnp.float32) * (1.0 - terminated)
        done = jnp.maximum(terminated, truncated)
        # a diverged env (rare: deep penetration at a violent catch) ends its episode; its
        # NaNs must not reach the learner, nor the batch signals through metrics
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
        fresh = self.reset_for(k_reset, signals)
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
        return physics.batched(self.reset)(jax.random.split(key, num_envs))

    def step_batch(self, state: State, action, signals: Signals | None = None) -> State:
        return physics.batched(self.step, in_axes=(0, 0, None))(state, action, signals)
