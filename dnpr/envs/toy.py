"""A tiny pure-JAX continuous-control task: a 2-D point mass that must reach a goal.

Proves the PPO learner learns independently of the robot (tests/test_ppo_learning.py).
Same interface as the reorientation env: ``reset(key)``, ``step(state, action)``,
``observation_size``, ``action_size``; episodes truncate after ``episode_length`` steps and
terminate when the mass leaves the arena. Auto-resets like the real env.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dnpr.envs.base import State, TrainingEnv


class PointMass(TrainingEnv):
    """Double integrator in the plane, action = acceleration in [-1, 1]^2."""

    action_size = 2
    observation_size = {"actor": 6, "critic": 7}

    def __init__(self, episode_length: int = 50, dt: float = 0.1, arena: float = 3.0):
        self.episode_length = episode_length
        self.dt = dt
        self.arena = arena

    def _obs(self, pos, vel, goal, step):
        actor = jnp.concatenate([pos, vel, goal - pos])
        t = step.astype(jnp.float32)[None] / self.episode_length
        return {"actor": actor, "critic": jnp.concatenate([actor, t])}

    def _init(self, key):
        k1, k2, k3 = jax.random.split(key, 3)
        pos = jax.random.uniform(k1, (2,), minval=-1.0, maxval=1.0)
        goal = jax.random.uniform(k2, (2,), minval=-1.0, maxval=1.0)
        step = jnp.zeros((), jnp.int32)
        data = {"pos": pos, "vel": jnp.zeros(2), "goal": goal}
        return data, self._obs(pos, data["vel"], goal, step), step, k3

    def reset(self, key: jax.Array) -> State:
        data, obs, step, key = self._init(key)
        zero = jnp.zeros(())
        info = {
            "terminated": zero,
            "truncated": zero,
            "final_obs": obs,
            "step": step,
            "key": key,
        }
        return State(data, obs, zero, zero, {"dist": jnp.linalg.norm(data["goal"] - data["pos"])}, info)

    def step(self, state: State, action: jax.Array, signals=None) -> State:
        del signals
        a = jnp.clip(action, -1.0, 1.0)
        vel = state.data["vel"] + a * self.dt
        pos = state.data["pos"] + vel * self.dt
        goal = state.data["goal"]
        dist = jnp.linalg.norm(goal - pos)
        reward = -dist - 0.01 * jnp.sum(a**2)
        step = state.info["step"] + 1
        terminated = (jnp.max(jnp.abs(pos)) > self.arena).astype(jnp.float32)
        truncated = (step >= self.episode_length).astype(jnp.float32) * (1 - terminated)
        done = jnp.maximum(terminated, truncated)
        obs = self._obs(pos, vel, goal, step)
        # auto-reset
        key, k_reset = jax.random.split(state.info["key"])
        data0, obs0, step0, _ = self._init(k_reset)
        data = {"pos": pos, "vel": vel, "goal": goal}
        pick = lambda new, old: jnp.where(done > 0, new, old)
        data = jax.tree.map(pick, data0, data)
        next_obs = jax.tree.map(pick, obs0, obs)
        info = {
            "terminated": terminated,
            "truncated": truncated,
            "final_obs": obs,
            "step": jnp.where(done > 0, step0, step),
            "key": key,
        }
        return State(data, next_obs, reward, done, {"dist": dist}, info)
