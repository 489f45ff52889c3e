"""Does exploration around a policy ever reach success? i.i.d. against AR(1) noise.

Rolls a policy's mean plus Gaussian noise (std sigma per normalized action, i.i.d. or AR(1)
of correlation rho, as ``ppo.noise_rho``) in the env from Table I objects with the target
fixed, and prints the fraction of episodes that reach the success state at any step
before the box is lost (what PPO needs to see to learn a direction), that end in it, and
the mean length before a loss.

  python scripts/noise_discovery.py --targets pitch-90 roll-90 --sigmas 0.03 0.1 \\
      --rhos 0 0.9 --envs 48 [--policy DIR] [--seed 5]
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.agents.networks import ar1_step
from dnpr.envs import sample_params
from dnpr.planning.api import resolve_policy


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", nargs="+", default=["pitch-90", "roll-90"])
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.03, 0.1])
    ap.add_argument("--rhos", type=float, nargs="+", default=[0.0, 0.9])
    ap.add_argument("--envs", type=int, default=48)
    ap.add_argument("--policy", default=None, help="policy export dir (default: shipped)")
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    policy, env = resolve_policy(args.policy)
    n, T = args.envs, env.cfg.episode_length
    _, log_std = policy.distribution(jnp.zeros(env.observation_size["actor"]))
    print(f"policy std per joint: {np.round(np.exp(np.asarray(log_std)), 3)}")

    @jax.jit
    def run(target, sigma, rho, key):
        k_obj, k_eps0, k_noise = jax.random.split(key, 3)
        params = jax.vmap(lambda k: sample_params(k, env.cfg))(jax.random.split(k_obj, n))
        params = params.replace(target=jnp.full((n,), target, jnp.int32))
        state = jax.vmap(env.reset_with)(params)

        def body(c, k):
            s, eps, alive, reached, length = c
            eps = ar1_step(eps, jax.random.normal(k, eps.shape), rho)
            mean, _ = policy.distribution(s.obs["actor"])
            nxt = env.step_batch(s, mean + sigma * eps, 1.0)
            ok = nxt.metrics["is_success"] > 0
            lost = nxt.info["terminated"] > 0
            reached = reached | (alive & ok)
            c = (nxt, eps, alive & ~lost & ~(nxt.done > 0), reached, length + alive)
            return c, ok & alive

        eps0 = jax.random.normal(k_eps0, (n, env.action_size))
        init = (state, eps0, jnp.ones(n, bool), jnp.zeros(n, bool), jnp.zeros(n))
        (_, _, alive, reached, length), ok = jax.lax.scan(
            body, init, jax.random.split(k_noise, T))
        return reached, ok[-1], length

    for name in args.targets:
        tgt = targets.TARGETS[name]
        for sigma in args.sigmas:
            for rho in args.rhos:
                t = time.perf_counter()
                reached, end, length = (np.asarray(x) for x in run(
                    tgt, sigma, rho, jax.random.PRNGKey(args.seed)))
                print(f"{name:>9} sigma {sigma:<5} rho {rho:<4}: reach success "
                      f"{reached.mean():5.1%}, end in it {end.mean():5.1%}, length "
                      f"{length.mean():5.1f} of {T} ({time.perf_counter() - t:.0f} s)",
                      flush=True)


if __name__ == "__main__":
    main()
