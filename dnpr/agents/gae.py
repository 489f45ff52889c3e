"""Generalized advantage estimation over time-major rollouts.

Shapes: every argument is ``[T, B]`` (T rollout steps, B envs), float32; gamma/lam scalars.

Step t is the transition (s_t, a_t) -> (r_t, s_{t+1}). With auto-resetting envs the state
after a ``done`` step is already the next episode's first, so the caller passes
``next_values[t]``: V of the next state *of the same episode*, i.e. V(info["final_obs"]) when
step t ended the episode and V(s_{t+1}) otherwise.

  * ``terminated[t] = 1``: the episode really ended (e.g. the object fell); the future is worth
    0, so the TD target does not bootstrap.
  * truncated (``done[t] = 1`` but ``terminated[t] = 0``): the time limit cut the episode; the
    future still has value, so the target bootstraps with V(final_obs).
  * ``done[t] = 1`` (either case) stops the backward recursion: the advantage of step t must
    not include the next episode's TD errors.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminated: jax.Array,
    done: jax.Array,
    gamma: float,
    lam: float,
) -> tuple[jax.Array, jax.Array]:
    """Returns ``(advantages, returns)``, both [T, B]; ``returns = advantages + values``."""
    deltas = rewards + gamma * next_values * (1.0 - terminated) - values
    carry_scale = gamma * lam * (1.0 - done)

    def backward(next_adv, x):
        delta, scale = x
        adv = delta + scale * next_adv
        return adv, adv

    _, advantages = jax.lax.scan(
        backward, jnp.zeros_like(values[0]), (deltas, carry_scale), reverse=True
    )
    return advantages, advantages + values
