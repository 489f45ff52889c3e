"""Shared, session-scoped env and compiled functions: MJX compiles slowly on a CPU."""

import jax
import pytest

from dnpr.envs import make


@pytest.fixture(scope="session")
def env():
    return make()


@pytest.fixture(scope="session")
def reset_batch(env):
    return jax.jit(env.reset_batch, static_argnums=1)


@pytest.fixture(scope="session")
def step_batch(env):
    return jax.jit(env.step_batch)
