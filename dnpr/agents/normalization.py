"""Running mean/variance of a stream of batches (parallel Welford merge, float32).

Used for actor observations, critic observations and value targets. Pure functions on a
``RunningStats`` pytree:

    stats = init((obs_dim,))           # mean 0, var 1, count 0
    stats = update(stats, batch)       # batch [..., *shape]: all leading axes are samples
    y = normalize(stats, x, clip=5.0)  # (x - mean) / sqrt(var + eps), optionally clipped
    x = denormalize(stats, y)

Merging uses Chan et al.'s parallel formula, so the result equals the mean/variance of all
samples seen so far regardless of how they were split into batches (up to float error).
Under ``jit`` with a sharded batch the means are global, so every device holds the same stats.
"""

from __future__ import annotations

from typing import Optional, Sequence

import jax
import jax.numpy as jnp
from flax import struct

EPS = 1e-8
OBS_CLIP = 5.0
"""Clip of normalized observations (as RL-Games): bounds outliers fed to the networks."""


@struct.dataclass
class RunningStats:
    """mean [*shape], var [*shape] (population variance), count [] (samples seen)."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array


def init(shape: Sequence[int] | int = ()) -> RunningStats:
    """Empty stats. var starts at 1 so ``normalize`` is the identity before any data."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    return RunningStats(
        mean=jnp.zeros(shape, jnp.float32),
        var=jnp.ones(shape, jnp.float32),
        count=jnp.zeros((), jnp.float32),
    )


def update(stats: RunningStats, batch: jax.Array) -> RunningStats:
    """Merge ``batch`` [..., *shape] (every leading axis is a sample axis) into ``stats``."""
    ndim = stats.mean.ndim
    x = jnp.asarray(batch, jnp.float32)
    x = x.reshape((-1,) + x.shape[x.ndim - ndim :])
    n = jnp.asarray(x.shape[0], jnp.float32)
    b_mean = jnp.mean(x, axis=0)
    b_var = jnp.mean((x - b_mean) ** 2, axis=0)  # two-pass: stable for large offsets
    total = stats.count + n
    delta = b_mean - stats.mean
    mean = stats.mean + delta * (n / total)
    # With count 0 the old var (1) is weighted by 0, so the first batch replaces it exactly.
    m2 = stats.var * stats.count + b_var * n + delta**2 * (stats.count * n / total)
    return RunningStats(mean=mean, var=m2 / total, count=total)


def normalize(stats: RunningStats, x: jax.Array, clip: Optional[float] = None) -> jax.Array:
    y = (x - stats.mean) / jnp.sqrt(stats.var + EPS)
    return y if clip is None else jnp.clip(y, -clip, clip)


def denormalize(stats: RunningStats, y: jax.Array) -> jax.Array:
    return y * jnp.sqrt(stats.var + EPS) + stats.mean
