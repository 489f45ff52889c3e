"""The environment state pytree shared by every env of the project."""

from __future__ import annotations

from typing import Any

import jax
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


class TrainingEnv:
    """What the PPO trainer asks of an env (``dnpr.agents.ppo``), declared once: its
    observation and action sizes, ``reset(key) -> State`` and ``step(state, action,
    reg_scale) -> State`` of one env (the trainer vmaps them), and its training signals,
    whose defaults here say "none":

    - ``batch_signals(metrics)``: what the trainer passes to ``step`` as ``reg_scale`` from
      a rollout's metrics, or None for the trainer's own (the mean ``reg_signal`` with
      ``reg_success_scale``, else 1); ``batch_signal_names`` name its rows in the logs;
    - ``episode_groups``: names of the values of ``metrics["group"]`` (e.g. the targets),
      which the trainer logs success and length for, one by one.
    """

    observation_size: dict[str, int]
    action_size: int
    episode_groups: tuple[str, ...] = ()
    batch_signal_names: tuple[str, ...] = ()

    def reset(self, key: jax.Array) -> State:
        raise NotImplementedError

    def step(self, state: State, action: jax.Array, reg_scale=1.0) -> State:
        raise NotImplementedError

    def batch_signals(self, metrics: dict) -> jax.Array | None:
        return None
