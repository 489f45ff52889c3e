"""The environment state pytree shared by every env of the project."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class State:
    """One env's (or a batch's, with a leading axis) state; a frozen pytree.

    Fields:
      data: simulator state (``mjx.Data``) or, for toy envs, any pytree.
      obs: ``{"actor": [..., A], "critic": [..., C]}`` float32 observations.
      reward: [...] reward of the transition that produced this state.
      done: [...] float32, 1.0 when the episode ended at this transition (terminated or
        truncated); with auto-reset, ``obs`` is then already the next episode's first.
      metrics: dict of [...] floats: every raw reward term and success measures.
      info: the one open dict: ``terminated``, ``truncated`` ([...] float32),
        ``final_obs`` (the observations before an auto-reset, for bootstrapping on
        truncation), ``step``, PRNG ``key`` and env-specific entries.
    """

    data: Any
    obs: dict[str, jax.Array]
    reward: jax.Array
    done: jax.Array
    metrics: dict[str, jax.Array]
    info: dict[str, Any]

    def __getitem__(self, name: str):
        """Dict-style access: ``state["obs"]`` is ``state.obs``."""
        return getattr(self, name)


class Signals(NamedTuple):
    """The reward's batch signals: what the trainer computes from a rollout's metrics and
    passes to every env's next ``step`` (one value for the whole batch, not per env).

    scale: the regularization penalties' multiplier: the paper's mean success kernel
      (III-A-4), or the authors' rho. mean_step: the batch's mean episode step, which the
      authors' curriculum s follows; None for a reward without a curriculum. Each is []
      for the whole batch or [G] per episode group (the authors' ``reward.signals:
      per_target``, G = the targets), as the env's config says once.
    """

    scale: jax.Array
    mean_step: jax.Array | None = None

    def pack(self) -> jax.Array:
        """One float32 array, the layout checkpoints hold: scale [] alone, else
        [2] or [2, G] (rows scale, mean_step)."""
        if self.mean_step is None:
            return jnp.asarray(self.scale, jnp.float32)
        return jnp.stack([jnp.asarray(self.scale, jnp.float32),
                          jnp.asarray(self.mean_step, jnp.float32)])

    @classmethod
    def unpack(cls, packed) -> Signals:
        """Inverse of ``pack`` (a checkpoint's array: its shape says its layout)."""
        packed = jnp.asarray(packed)
        return cls(packed) if packed.ndim == 0 else cls(packed[0], packed[1])


class TrainingEnv:
    """What the PPO trainer asks of an env (``dnpr.agents.ppo``), declared once: its
    observation and action sizes, ``reset(key) -> State`` and ``step(state, action,
    signals) -> State`` of one env (the trainer vmaps them), and its training signals,
    whose defaults here say "none":

    - ``batch_signals(metrics)``: the ``Signals`` the trainer passes to ``step`` from a
      rollout's metrics, or None for the trainer's own (``Signals(scale)``: the mean
      ``reg_signal`` with ``reg_success_scale``, else 1); ``batch_signal_names`` name
      its fields in the logs. ``step``'s ``signals`` None: outside training (full
      penalties, a curriculum done);
    - ``episode_groups``: names of the values of ``metrics["group"]`` (e.g. the targets),
      which the trainer logs success and length for, one by one.
    """

    observation_size: dict[str, int]
    action_size: int
    episode_groups: tuple[str, ...] = ()
    batch_signal_names: tuple[str, ...] = ()

    def reset(self, key: jax.Array) -> State:
        raise NotImplementedError

    def step(self, state: State, action: jax.Array, signals: Signals | None = None) -> State:
        raise NotImplementedError

    def batch_signals(self, metrics: dict) -> Signals | None:
        return None
