"""Does exploring around a trained policy ever reach the success state? Per target and std.

A continuation of a run (``--resume``) learns from what its noisy rollouts find. This runs
the first episode of Table I objects (PRNGKey(seed)) in the training env under the policy
(default: the shipped one) with its std floored at each ``--sigmas`` value (0: the mean
action), exactly as ``ppo.min_log_std = log(sigma)`` would sample it, and prints per target
and sigma: the share of episodes that end in the success state (the training metric
``episode_success``), the share that pass through it at some step, drops and joint-range
ends, and the mean length. A std that finds no success for a target gives PPO no sparse
reward for it to build on (the dense terms still shape it).

  python scripts/policy_exploration.py --sigmas 0 0.1 0.2 --envs 16 --targets pitch-90 roll-90
"""

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.agents.policy import load_policy
from dnpr.envs import make
from dnpr.planning.api import SHIPPED_POLICY


def first_episodes(env, policy, log_floor, key, steps):
    """log_floor [N]: each env's log-std floor (-inf: no noise, the mean action)."""
    n = log_floor.shape[0]
    k0, k1 = jax.random.split(key)
    s = env.reset_batch(k0, n)
    tgt = s.info["params"].target

    def body(c, k):
        s, alive, ever, end_ok, drop, oor, length = c
        mean, log_std = policy.distribution(s.obs["actor"])
        std = jnp.exp(jnp.maximum(log_std, log_floor[:, None]))
        noise = jnp.isfinite(log_floor)[:, None].astype(mean.dtype)  # sigma 0: the mean
        a = jnp.clip(mean + std * noise * jax.random.normal(k, mean.shape), -1.0, 1.0)
        nxt = env.step_batch(s, a, 0.25)
        m = nxt.metrics
        ok = m["is_success"] > 0
        ends = alive * nxt.done
        c = (nxt, alive * (1 - nxt.done), jnp.maximum(ever, alive * ok),
             end_ok + ends * nxt.info["truncated"] * ok, drop + alive * m["dropped"],
             oor + alive * m["out_of_range"], length + alive)
        return c, None

    z = jnp.zeros(n)
    (_, _, ever, end_ok, drop, oor, length), _ = jax.lax.scan(
        body, (s, jnp.ones(n), z, z, z, z, z), jax.random.split(k1, steps))
    return tgt, ever, end_ok, drop, oor, length


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", default=SHIPPED_POLICY)
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.0, 0.1, 0.2])
    ap.add_argument("--envs", type=int, default=16, help="episodes per sigma")
    ap.add_argument("--targets", nargs="+", default=["pitch-90", "roll-90"])
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    policy, cfg = load_policy(args.policy)
    names = [t.name for t in targets.TARGET_LIST]
    weights = [1.0 if n in args.targets else 0.0 for n in names]
    if sum(weights) == 0:
        ap.error(f"--targets: none of {args.targets} is one of {', '.join(names)}")
    rnd = dataclasses.replace(cfg.env.randomization, target_weights=tuple(weights))
    env = make(dataclasses.replace(cfg.env, randomization=rnd))
    # sigma 0: the mean action (floor -inf and no noise); else log(sigma)
    floors = np.concatenate([np.full(args.envs, np.log(s) if s > 0 else -np.inf)
                             for s in args.sigmas]).astype(np.float32)
    t = time.perf_counter()
    f = jax.jit(lambda fl, key: first_episodes(env, policy, fl, key, cfg.env.episode_length))
    tgt, ever, end_ok, drop, oor, length = (
        np.asarray(x) for x in f(jnp.asarray(floors), jax.random.PRNGKey(args.seed)))
    print(f"policy {args.policy}, {args.envs} Table I episodes per sigma, seed {args.seed} "
          f"({time.perf_counter() - t:.0f} s with compile); columns: episodes, ending in "
          f"success, passing through it, dropped, out of joint range, mean length")
    for j, sigma in enumerate(args.sigmas):
        sl = slice(j * args.envs, (j + 1) * args.envs)
        for i, name in enumerate(names):
            m = tgt[sl] == i
            if not m.any():
                continue
            g = lambda x: x[sl][m]
            print(f"sigma {sigma:5.2f} {name:>10}: n {m.sum():3d}  end {g(end_ok).mean():5.1%}  "
                  f"any {g(ever).mean():5.1%}  drop {np.minimum(g(drop), 1).mean():5.1%}  "
                  f"range {np.minimum(g(oor), 1).mean():5.1%}  length {g(length).mean():5.1f}",
                  flush=True)


if __name__ == "__main__":
    main()
