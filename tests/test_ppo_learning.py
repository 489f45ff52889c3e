"""PPO learns the PointMass task (independent of the robot env).

Measured on a 2-core CPU (jax 0.10.2), 256 evaluation episodes of 50 steps:
  uniform random actions   return ~ -64
  zero action (stand still) return ~ -52
  PPO after 40 updates x 64 envs x 32 steps (82k env steps): -10.6 .. -11.1 over seeds
  0-4, in ~10 s of CPU wall time including ~7 s of compilation.
The threshold -25 sits far from both baselines and well below the learned returns.
"""

import time

import jax
import jax.numpy as jnp
import pytest

from dnpr.training.builder import make_train
from dnpr.config import load_config
from dnpr.envs.toy import PointMass

THRESHOLD = -25.0


def evaluate(env, action_fn, key, num_episodes=256):
    """Mean undiscounted return of one episode per env (rewards after a done are masked)."""

    @jax.jit
    def episode(key):
        k_reset, k_act = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))

        def step(carry, k):
            state, ret, alive = carry
            state = jax.vmap(env.step)(state, action_fn(k, state.obs["actor"]))
            return (state, ret + alive * state.reward, alive * (1.0 - state.done)), None

        init = (state, jnp.zeros(num_episodes), jnp.ones(num_episodes))
        (_, ret, _), _ = jax.lax.scan(step, init, jax.random.split(k_act, env.episode_length))
        return jnp.mean(ret)

    return float(episode(key))


def point_mass_config(seed=0, rho=0.0, log_std=0.0, updates=40):
    """The learning test's run: 64 envs x 32 steps."""
    return load_config(None, [
        f"seed={seed}", f"ppo.noise_rho={rho}", f"ppo.init_log_std={log_std}", "num_envs=64",
        f"num_updates={updates}", f"updates_per_chunk={updates}",
        "ppo.horizon=32", "ppo.actor_hidden=[64,64]", "ppo.critic_hidden=[64,64]",
        "ppo.gamma=0.95",  # dense reward, 50-step episodes: a short horizon suffices
    ])


# AR(1) noise of rho 0.9 at the default std 1 wanders the mass too far to learn from in 40
# updates (-28 with the loss recomputing eps_{t-1}, -30 without); at std 0.37 it learns as
# i.i.d. noise does.
@pytest.mark.parametrize("seed,rho,log_std", [(0, 0.0, 0.0), (0, 0.9, -1.0)])
def test_ppo_learns_point_mass(seed, rho, log_std):
    env = PointMass()
    cfg = point_mass_config(seed, rho, log_std)
    key = jax.random.PRNGKey(123)
    random_return = evaluate(
        env, lambda k, o: jax.random.uniform(k, (o.shape[0], env.action_size), minval=-1, maxval=1),
        key,
    )
    start = time.time()
    fns = make_train(cfg, env)
    state, metrics = fns.train_chunk(fns.init(jax.random.PRNGKey(cfg.seed)))
    policy = fns.policy(state)
    learned_return = evaluate(env, lambda k, o: policy.mean_action(o), key)
    elapsed = time.time() - start
    print(f"random {random_return:.1f}, learned {learned_return:.1f}, {elapsed:.1f} s")
    assert random_return < THRESHOLD - 20.0  # the threshold really separates the two
    assert learned_return > THRESHOLD, (learned_return, random_return)
    assert elapsed < 120.0
    # Training-time episodes improve too (stochastic policy, last vs first updates).
    assert float(metrics["episode_return"][-1]) > float(jnp.nanmean(metrics["episode_return"][:5]))
