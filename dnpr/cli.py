"""Command line: ``python -m dnpr demo|train ...``."""

from __future__ import annotations

import argparse
import sys
import time


def demo(argv):
    """Roll out the env with random actions and print a summary (the env smoke job)."""
    ap = argparse.ArgumentParser(prog="dnpr demo", description=demo.__doc__)
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    import jax
    import numpy as np

    from dnpr import targets
    from dnpr.envs import make

    env = make()
    t0 = time.perf_counter()
    state = jax.jit(env.reset_batch, static_argnums=1)(jax.random.PRNGKey(args.seed), args.envs)
    step = jax.jit(env.step_batch)
    key = jax.random.PRNGKey(args.seed + 1)
    total = np.zeros(args.envs)
    for _ in range(args.steps):
        key, k = jax.random.split(key)
        action = 0.3 * jax.random.normal(k, (args.envs, env.action_size))
        state = step(state, action, 1.0)
        total += np.asarray(state.reward)
    p = state.info["params"]
    print(f"{args.envs} envs x {args.steps} steps ({args.steps * 0.05:.1f} s) of random "
          f"accelerations in {time.perf_counter() - t0:.1f} s (compile included)")
    print(f"{'env':>3} {'target':>9} {'size [cm]':>17} {'mass':>5} {'mu':>5} {'e':>5} "
          f"{'return':>8} {'ori sim':>7} {'dist [m]':>8}")
    for i in range(args.envs):
        size = " ".join(f"{100 * x:4.1f}" for x in np.asarray(p.size[i]))
        print(f"{i:>3} {targets.TARGET_LIST[int(p.target[i])].name:>9} {size:>17} "
              f"{float(p.mass[i]):5.2f} {float(p.friction[i]):5.2f} {float(p.restitution[i]):5.2f} "
              f"{total[i]:8.2f} {float(state.metrics['ori_similarity'][i]):7.3f} "
              f"{float(state.metrics['distance'][i]):8.3f}")


def train(argv):
    from dnpr import train as train_mod

    train_mod.main(argv)


COMMANDS = {"demo": demo, "train": train}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        print(f"usage: python -m dnpr {{{','.join(COMMANDS)}}} [args]")
        sys.exit(0 if argv and argv[0] in ("-h", "--help") else 2)
    COMMANDS[argv[0]](argv[1:])
