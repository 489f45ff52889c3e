"""The jitted training functions of a run: ``make_train(cfg, env, mesh)`` assembles the PPO
steps of ``dnpr.agents.ppo`` (rollout, GAE, epochs of minibatch steps, metrics) into
``init(key)`` and ``train_chunk(state)``, the latter ``cfg.updates_per_chunk`` whole updates
inside one ``jit`` (a ``lax.scan`` over updates), so the host only syncs between chunks.

Data parallelism: a 1-D ``Mesh`` named 'data' over the devices; the env batch axis (env
states, per-env counters, rollout data) is sharded, parameters/optimizer state replicated.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from dnpr.agents.networks import Networks
from dnpr.agents.policy import Policy, make_policy
from dnpr.agents.ppo import TrainState, init_state, learner, update
from dnpr.config import TrainConfig, validate


class TrainFns(NamedTuple):
    """What ``make_train`` returns. ``chunk(n)`` jits an n-update chunk (cached)."""

    init: Callable[[jax.Array], TrainState]
    train_chunk: Callable[[TrainState], tuple[TrainState, dict]]
    chunk: Callable[[int], Callable]
    policy: Callable[[TrainState], Policy]
    abstract_state: Any  # TrainState of ShapeDtypeStruct with this mesh's shardings
    state_shardings: Any
    networks: Networks
    mesh: Mesh


def default_mesh() -> Mesh:
    return Mesh(np.asarray(jax.devices()), ("data",))


def make_train(cfg: TrainConfig, env, mesh: Mesh | None = None) -> TrainFns:
    """The jitted ``init(key)`` and ``train_chunk(state)`` for ``env`` on ``mesh`` (default:
    every device). The caller owns what it returns: building it again (a resumed run in the
    same process) compiles again, which JAX's persistent cache makes cheap where enabled."""
    mesh = default_mesh() if mesh is None else mesh
    validate(cfg, num_devices=mesh.size)  # ConfigError naming num_envs if not divisible
    lrn = learner(cfg, env, mesh)
    init = functools.partial(init_state, lrn)
    # Shardings: env-batch leaves over 'data', everything else replicated.
    abstract = jax.eval_shape(init, jax.random.PRNGKey(0))
    replicated, data = NamedSharding(mesh, P()), NamedSharding(mesh, P("data"))
    shardings = jax.tree.map(lambda _: replicated, abstract).replace(
        env_state=jax.tree.map(lambda _: data, abstract.env_state),
        episode_length=data,
        episode_return=data,
    )
    abstract_state = jax.tree.map(
        lambda a, s: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=s), abstract, shardings
    )

    @functools.lru_cache(maxsize=None)  # one compiled chunk per length, for this caller
    def chunk(n: int):
        def run_chunk(ts):
            return jax.lax.scan(functools.partial(update, lrn), ts, None, length=n)

        # No buffer donation: the driver may still be checkpointing the previous state.
        return jax.jit(run_chunk, in_shardings=(shardings,), out_shardings=(shardings, replicated))

    return TrainFns(
        init=jax.jit(init, out_shardings=shardings),
        train_chunk=chunk(cfg.updates_per_chunk),
        chunk=chunk,
        policy=lambda ts: make_policy(cfg.ppo, env.action_size, ts.params.actor, ts.actor_stats),
        abstract_state=abstract_state,
        state_shardings=shardings,
        networks=lrn.networks,
        mesh=mesh,
    )
