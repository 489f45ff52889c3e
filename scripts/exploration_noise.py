"""How long the box survives under the initial policy, per target: actions N(0, sigma).

A fresh actor's mean is ~0 (output layer scaled 0.01), so its first rollouts are
Gaussian normalized accelerations of std exp(init_log_std): i.i.d., or AR(1) noise of
correlation --rho (``ppo.noise_rho``; stationary, restarted per episode). This runs them in the env
(Table I objects, PRNGKey(seed)) and prints the mean length of the first episode and its
return at reg_scale 0 (the paper's start) and 0.25 (a floor), per target.

  python scripts/exploration_noise.py --sigmas 0 0.2 --envs 48 [--hold KP KD] [--delta G]
      [--rho R]

--hold sets env.hold_kp/hold_kd (the feedback toward home of ``dnpr.control.command``),
--delta env.action_delta (the action changes the acceleration: the authors' draft, 0.2).
"""

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.agents.networks import ar1_step
from dnpr.config import EnvConfig
from dnpr.envs import make


def first_episode(env, sigma, key, n_envs, steps, rho=0.0):
    k0, k1 = jax.random.split(key)  # (as before --rho: i.i.d. figures reproduce)
    k2 = jax.random.fold_in(key, 7)
    s = env.reset_batch(k0, n_envs)
    tgt = s.info["params"].target

    def body(c, k):
        s, eps, alive, ret0, ret25, length = c
        eps = ar1_step(eps, jax.random.normal(k, (n_envs, 6)), rho)
        nxt = env.step_batch(s, sigma * eps, 0.0)
        r25 = jax.vmap(lambda t: env.total_reward(t, 0.25))(nxt.metrics)
        c = (nxt, eps, alive * (1 - nxt.done), ret0 + alive * nxt.reward,
             ret25 + alive * r25, length + alive)
        return c, None

    z = jnp.zeros(n_envs)
    eps0 = jax.random.normal(k2, (n_envs, 6))
    (_, _, _, r0, r25, length), _ = jax.lax.scan(
        body, (s, eps0, jnp.ones(n_envs), z, z, z), jax.random.split(k1, steps))
    return tgt, length, r0, r25


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.2])
    ap.add_argument("--envs", type=int, default=48)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--hold", type=float, nargs=2, default=(0.0, 0.0), metavar=("KP", "KD"))
    ap.add_argument("--delta", type=float, default=0.0)
    ap.add_argument("--rho", type=float, default=0.0)
    args = ap.parse_args()
    env = make(dataclasses.replace(EnvConfig(), hold_kp=args.hold[0], hold_kd=args.hold[1],
                                   action_delta=args.delta))
    steps = env.cfg.episode_length
    f = jax.jit(lambda sigma, key: first_episode(env, sigma, key, args.envs, steps, args.rho))
    for sigma in args.sigmas:
        t = time.perf_counter()
        tgt, length, r0, r25 = (np.asarray(x) for x in f(sigma, jax.random.PRNGKey(args.seed)))
        print(f"sigma {sigma}: episode length {length.mean():.1f} (of {steps}), return at "
              f"reg_scale 0: {r0.mean():.1f}, at 0.25: {r25.mean():.1f} "
              f"({time.perf_counter() - t:.0f} s)", flush=True)
        for i, tg in enumerate(targets.TARGET_LIST):
            m = tgt == i
            if m.any():
                print(f"  {tg.name:>10} n={m.sum():2d} length {length[m].mean():5.1f} "
                      f"return {r0[m].mean():7.1f} / {r25[m].mean():7.1f}", flush=True)


if __name__ == "__main__":
    main()
