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
