"""The clipped PPO objective (RL-Games style), as pure functions.

``ppo_loss(params, batch, networks, cfg)`` evaluates the networks on a minibatch and calls
``ppo_loss_terms``, which holds all the arithmetic on plain arrays (tested by hand).

loss = actor_loss + 0.5 * value_coef * value_loss - entropy_coef * entropy
       + bounds_coef * bounds_loss
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from dnpr.agents.networks import (
    Networks, Params, ar1_conditional, gaussian_entropy, gaussian_kl, gaussian_log_prob,
)


@struct.dataclass
class Batch:
    """A (mini)batch of N samples; observations already normalized.

    obs_actor [N, O_a], obs_critic [N, O_c]: normalized observations.
    actions [N, A]: the sampled (unclipped) actions.
    log_probs [N]: log pi_old(a|s).
    means [N, A], log_stds [N, A]: the behaviour Gaussian (for the analytic KL).
    values [N]: V_old(s), normalized value units.
    returns [N]: GAE value targets, normalized value units.
    advantages [N]: GAE advantages (raw units; optionally normalized per minibatch here).
    Under AR(1) exploration noise (``PPOConfig.noise_rho`` > 0; all None for i.i.d. noise):
    noise_prev [N, A]: the noise eps_{t-1} the action followed; means/log_stds/log_probs are
      those of the distribution given it (``ar1_conditional``).
    noise_fresh [N]: 1 where eps_{t-1} was a restart draw (a constant of the loss), 0 where
      it was the previous step's noise, which ``ppo_loss`` recomputes under the new policy
      from prev_obs_actor [N, O_a] (normalized) and prev_actions [N, A]: the action
      sequence's density is the product of these conditionals only so (holding the stored
      eps_{t-1} fixed instead smears each step's gradient over the next ~1/(1 - rho) steps).
    """

    obs_actor: jax.Array
    obs_critic: jax.Array
    actions: jax.Array
    log_probs: jax.Array
    means: jax.Array
    log_stds: jax.Array
    values: jax.Array
    returns: jax.Array
    advantages: jax.Array
    noise_prev: jax.Array | None = None
    noise_fresh: jax.Array | None = None
    prev_obs_actor: jax.Array | None = None
    prev_actions: jax.Array | None = None


def _explained_variance(pred: jax.Array, target: jax.Array) -> jax.Array:
    var = jnp.var(target)
    return jnp.where(var > 0, 1.0 - jnp.var(target - pred) / jnp.maximum(var, 1e-12), 0.0)


def ppo_loss_terms(
    mean: jax.Array, log_std: jax.Array, values: jax.Array, batch: Batch, cfg
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """PPO loss from the new policy (mean/log_std [N, A]) and new values [N].

    ``cfg`` is a ``PPOConfig`` (clip_eps, value_coef, entropy_coef, bounds_coef, bounds,
    normalize_advantages). Returns the scalar loss and a dict of scalar diagnostics.
    """
    adv = batch.advantages
    if cfg.normalize_advantages:
        adv = (adv - jnp.mean(adv)) / (jnp.std(adv) + 1e-8)

    # the new policy's distribution of the stored actions, given the noise they followed
    rho = cfg.noise_rho if batch.noise_prev is not None else 0.0
    mean_c, log_std_c = ar1_conditional(mean, log_std, batch.noise_prev, rho)
    log_prob = gaussian_log_prob(batch.actions, mean_c, log_std_c)
    ratio = jnp.exp(log_prob - batch.log_probs)
    eps = cfg.clip_eps
    surrogate = jnp.maximum(-adv * ratio, -adv * jnp.clip(ratio, 1.0 - eps, 1.0 + eps))
    actor_loss = jnp.mean(surrogate)

    # Value clipping around the old prediction (RL-Games clip_value), normalized units.
    v_clipped = batch.values + jnp.clip(values - batch.values, -eps, eps)
    value_loss = jnp.mean(
        jnp.maximum((values - batch.returns) ** 2, (v_clipped - batch.returns) ** 2)
    )

    entropy = jnp.mean(gaussian_entropy(log_std))
    # Penalize the mean beyond +-bounds: stops it drifting where the env clip hides it.
    excess = jnp.maximum(mean - cfg.bounds, 0.0) ** 2 + jnp.minimum(mean + cfg.bounds, 0.0) ** 2
    bounds_loss = jnp.mean(jnp.sum(excess, axis=-1))

    loss = (
        actor_loss
        + 0.5 * cfg.value_coef * value_loss
        - cfg.entropy_coef * entropy
        + cfg.bounds_coef * bounds_loss
    )
    kl = jnp.mean(gaussian_kl(batch.means, batch.log_stds, mean_c, log_std_c))
    metrics = {
        "loss": loss,
        "actor_loss": actor_loss,
        "value_loss": value_loss,
        "bounds_loss": bounds_loss,
        "entropy": entropy,
        "approx_kl": jax.lax.stop_gradient(kl),
        "clip_fraction": jnp.mean((jnp.abs(ratio - 1.0) > eps).astype(jnp.float32)),
        "explained_variance": _explained_variance(values, batch.returns),
    }
    return loss, metrics


def ppo_loss(
    params: Params, batch: Batch, networks: Networks, cfg
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Evaluate the networks on ``batch`` and return ``ppo_loss_terms``; differentiable in
    ``params``. Under ``jit`` with a batch sharded over devices the means are global, so the
    gradient is the data-parallel average."""
    mean, log_std = networks.apply_actor(params.actor, batch.obs_actor)
    values = networks.apply_critic(params.critic, batch.obs_critic)
    if cfg.noise_rho > 0.0 and batch.prev_obs_actor is not None:
        # eps_{t-1} = (a_{t-1} - mean(s_{t-1})) / std under these params, where it followed on
        mean_p, log_std_p = networks.apply_actor(params.actor, batch.prev_obs_actor)
        eps = (batch.prev_actions - mean_p) * jnp.exp(-log_std_p)
        batch = batch.replace(noise_prev=jnp.where(batch.noise_fresh[:, None] > 0,
                                                   batch.noise_prev, eps))
    return ppo_loss_terms(mean, log_std, values, batch, cfg)
