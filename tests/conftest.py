"""Shared, session-scoped env and compiled functions: MJX compiles slowly on a CPU.

One XLA compilation cache per test run (JAX's persistent cache, in a temporary folder
the run removes at its end), shared by the pytest-xdist workers and the processes tests
start (the notebook's kernel, the two-process run): a program that two of them need, the
env's step or the planner, compiles once. Each run starts it empty, so a run's time still
counts every distinct compile. A JAX_COMPILATION_CACHE_DIR already set is used as it is
(and kept).
"""

import os
import shutil
import tempfile

import jax
import pytest

from dnpr.envs import make

_CACHE = "JAX_COMPILATION_CACHE_DIR"


def pytest_addoption(parser):
    parser.addoption("--emulate-tf32", action="store_true",
                     help="round every float32 matrix product's operands to TensorFloat-32, "
                          "as an NVIDIA GPU's default precision does (tests/tf32.py): the "
                          "physics tests under a GPU's arithmetic, on a CPU")


def pytest_configure(config):
    if config.getoption("--emulate-tf32"):
        import tf32  # tests/tf32.py: the emulation is a test option, not part of the package

        tf32.emulate()
    if not hasattr(config, "workerinput") and _CACHE not in os.environ:
        # the controller, before xdist starts its workers (they inherit the environment)
        config._dnpr_jax_cache = os.environ[_CACHE] = tempfile.mkdtemp(prefix="dnpr-jax-")
    jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE])


def pytest_unconfigure(config):
    path = getattr(config, "_dnpr_jax_cache", None)
    if path:
        shutil.rmtree(path, ignore_errors=True)
        os.environ.pop(_CACHE, None)


@pytest.fixture(scope="session")
def env():
    return make()


@pytest.fixture(scope="session")
def reset_batch(env):
    return jax.jit(env.reset_batch, static_argnums=1)


@pytest.fixture(scope="session")
def step_batch(env):
    return jax.jit(env.step_batch)
