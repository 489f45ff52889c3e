"""Offline motion planning (paper III-B-2): the actor rolls itself out with ``lax.scan``,
recursively updating its own joint position/velocity estimates with eq. (1) — the env's
own observation function and action step (``env.command``), called, not copied. No
simulator is involved.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from dnpr.envs.physics import ObjectParams
from dnpr.envs.reorient import ReorientEnv


def rollout(env: ReorientEnv, params: ObjectParams, act, xs):
    """Integrate a plan from home at rest: (qdd [T, 6], q [T+1, 6], qd [T+1, 6]) at 20 Hz.

    ``act(q, qd, qdd_prev, x) -> action`` (normalized, as the policy's) is called once per
    element ``x`` of ``xs`` (a ``lax.scan`` over its leading axis); each action goes through
    ``env.command``, the env's own eq. (1) step. Row 0 of q, qd is the home pose at rest;
    qdd[t] is held over (t, t+1] * 50 ms.
    """
    q0 = env.scene.home_q(params.q5)
    zeros = jnp.zeros_like(q0)

    def body(carry, x):
        q, qd, qdd_prev = carry
        qdd, q, qd = env.command(params, q, qd, qdd_prev, act(q, qd, qdd_prev, x))
        return (q, qd, qdd), (qdd, q, qd)

    _, (qdd, q, qd) = jax.lax.scan(body, (q0, zeros, zeros), xs)
    return qdd, jnp.concatenate([q0[None], q]), jnp.concatenate([zeros[None], qd])


def plan_params(policy, env: ReorientEnv, params: ObjectParams, steps: int | None = None,
                key=None):
    """Plan for one object with the actor: ``rollout`` of its actions on its own estimates.

    The mean action is used unless a PRNG ``key`` is given (then actions are sampled, as in
    training). Pure and jittable; vmap it over ``params``, jvp/jacfwd it over model fields.
    """
    cfg = env.cfg
    T = cfg.episode_length if steps is None else steps
    keys = jax.random.split(jax.random.PRNGKey(0) if key is None else key, T)

    def act(q, qd, qdd_prev, x):
        step, k = x
        obs = env.actor_obs(step, qdd_prev / cfg.action_scale, params, q, qd)
        return policy.mean_action(obs) if key is None else policy.sample_action(k, obs)

    return rollout(env, params, act, (jnp.arange(T), keys))


@functools.lru_cache(maxsize=16)
def compiled_planner(env: ReorientEnv, steps: int, batched: bool):
    """One jitted planner per (env, horizon, batched); jit itself caches per input shape."""
    fn = lambda policy, params: plan_params(policy, env, params, steps)
    if batched:
        fn = jax.vmap(fn, in_axes=(None, 0))
    return jax.jit(fn)
