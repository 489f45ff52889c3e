"""Actor and critic MLPs (Flax linen) plus the diagonal-Gaussian helpers PPO needs.

The actor maps (normalized) actor observations ``[..., obs_actor]`` to the mean
``[..., action_size]`` of a Gaussian with a state-independent log standard deviation
(one learned parameter per action dimension, as RL-Games' ``fixed_sigma``). The critic maps
(normalized) critic observations ``[..., obs_critic]`` to a scalar value ``[...]`` in
*normalized* value units (see ``normalization``).
"""

from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "elu": nn.elu,
    "gelu": nn.gelu,
    "relu": nn.relu,
    "tanh": jnp.tanh,
    "silu": nn.silu,
}


def activation_fn(name: str) -> Callable[[jax.Array], jax.Array]:
    if name not in ACTIVATIONS:
        raise ValueError(
            f"ppo.activation: unknown activation '{name}' (valid: {sorted(ACTIVATIONS)})"
        )
    return ACTIVATIONS[name]


class MLP(nn.Module):
    """Hidden layers with ``activation`` and a linear output of width ``out``."""

    hidden: Sequence[int]
    activation: str
    out: int
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = activation_fn(self.activation)
        # Orthogonal init (gain sqrt 2) keeps activations well scaled through deep MLPs.
        for width in self.hidden:
            x = act(nn.Dense(width, kernel_init=nn.initializers.orthogonal(math.sqrt(2.0)))(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_scale))(x)


class Actor(nn.Module):
    """obs [..., O] -> (mean [..., A], log_std [..., A])."""

    hidden: Sequence[int]
    activation: str
    action_size: int
    init_log_std: float = 0.0
    min_log_std: float | None = None

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        # Small output gain: initial means near 0, so early exploration is set by log_std.
        mean = MLP(tuple(self.hidden), self.activation, self.action_size, out_scale=0.01)(obs)
        log_std = self.param(
            "log_std", nn.initializers.constant(self.init_log_std), (self.action_size,)
        )
        if self.min_log_std is not None:  # a floor, not a reset: the parameter is kept
            log_std = jnp.maximum(log_std, self.min_log_std)
        return mean, jnp.broadcast_to(log_std, mean.shape)


class Critic(nn.Module):
    """obs [..., O] -> value [...] (normalized units)."""

    hidden: Sequence[int]
    activation: str

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return MLP(tuple(self.hidden), self.activation, 1, out_scale=1.0)(obs)[..., 0]


@struct.dataclass
class Params:
    """Network parameters: ``actor`` and ``critic`` Flax variable trees."""

    actor: Any
    critic: Any


class Networks(NamedTuple):
    """The two modules plus pure helpers; build with ``make_networks``."""

    actor: Actor
    critic: Critic
    obs_size: dict[str, int]
    action_size: int

    def init(self, key: jax.Array) -> Params:
        k_actor, k_critic = jax.random.split(key)
        return Params(
            actor=self.actor.init(k_actor, jnp.zeros((1, self.obs_size["actor"]))),
            critic=self.critic.init(k_critic, jnp.zeros((1, self.obs_size["critic"]))),
        )

    def apply_actor(self, actor_params, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        """[..., O_actor] -> (mean, log_std), each [..., A]."""
        return self.actor.apply(actor_params, obs)

    def apply_critic(self, critic_params, obs: jax.Array) -> jax.Array:
        """[..., O_critic] -> [...] normalized value."""
        return self.critic.apply(critic_params, obs)


def make_actor(ppo_cfg, action_size: int) -> Actor:
    return Actor(tuple(ppo_cfg.actor_hidden), ppo_cfg.activation, int(action_size),
                 ppo_cfg.init_log_std, ppo_cfg.min_log_std)


def make_networks(ppo_cfg, obs_size: dict[str, int], action_size: int) -> Networks:
    """Networks from ``cfg.ppo`` (hidden sizes, activation, initial log-std)."""
    activation_fn(ppo_cfg.activation)  # fail early on a bad name
    critic = Critic(tuple(ppo_cfg.critic_hidden), ppo_cfg.activation)
    obs_size = {"actor": int(obs_size["actor"]), "critic": int(obs_size["critic"])}
    return Networks(make_actor(ppo_cfg, action_size), critic, obs_size, int(action_size))


# ----------------------------------------------------------------------------------------
# Diagonal Gaussian. All functions reduce over the last (action) axis.

_LOG_2PI = math.log(2.0 * math.pi)


def gaussian_log_prob(x: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """log N(x; mean, exp(log_std)^2), [..., A] -> [...]."""
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * _LOG_2PI, axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    """Entropy of a diagonal Gaussian, [..., A] -> [...]."""
    return jnp.sum(log_std + 0.5 * (1.0 + _LOG_2PI), axis=-1)


def ar1_step(noise_prev: jax.Array, xi: jax.Array, rho) -> jax.Array:
    """One step of AR(1) exploration noise: eps_t = rho eps_{t-1} + sqrt(1 - rho^2) xi_t
    (xi_t ~ N(0, I)), stationary N(0, I) from a N(0, I) start; rho may be traced."""
    return rho * noise_prev + (1.0 - rho * rho) ** 0.5 * xi


def ar1_conditional(
    mean: jax.Array, log_std: jax.Array, noise_prev: jax.Array, rho: float
) -> tuple[jax.Array, jax.Array]:
    """The step's action distribution under AR(1) exploration noise, given the last noise.

    The rollout acts a_t = mean_t + std_t eps_t with eps_t = rho eps_{t-1} + sqrt(1 - rho^2)
    xi_t (xi_t ~ N(0, I), eps stationary N(0, I)); given eps_{t-1} (``noise_prev``), a_t is
    N(mean_t + std_t rho eps_{t-1}, std_t^2 (1 - rho^2)). Returns that (mean, log_std);
    rho = 0 returns the inputs (i.i.d. noise: plain PPO)."""
    if rho == 0.0:
        return mean, log_std
    return mean + jnp.exp(log_std) * (rho * noise_prev), log_std + 0.5 * math.log1p(-rho * rho)


def gaussian_kl(mean0, log_std0, mean1, log_std1) -> jax.Array:
    """KL(N0 || N1) of diagonal Gaussians, [..., A] -> [...] (RL-Games' policy_kl)."""
    var0, var1 = jnp.exp(2.0 * log_std0), jnp.exp(2.0 * log_std1)
    kl = log_std1 - log_std0 + (var0 + (mean0 - mean1) ** 2) / (2.0 * var1) - 0.5
    return jnp.sum(kl, axis=-1)
