"""Does a plan's success hang on how slow an impact must be to stop bouncing?

PhysX (the authors' simulator, IsaacLab's default ``bounce_threshold_velocity`` 0.5 m/s)
applies no restitution to a contact whose relative normal speed is below its bounce
threshold. Here ``EnvConfig.plastic_speed`` (0.2 m/s, with a penetration under
``plastic_penetration``) plays that part: a slower, shallow box/tray contact is critically
damped. This plans each of N Table I objects once with one policy (mean actions, q5 drawn
from Table I or fixed) and simulates the same plans at each threshold, then prints the
success and drop rates, success by restitution bin and by friction bin, and by friction
among the boxes with e < 0.5 (the authors' code's range).

  python scripts/bounce_threshold.py --policy checkpoints/bank/pitch-90 --target pitch-90 \
      --n 256 --q5 1.37 --speeds 0.2 0.5
"""

from __future__ import annotations

import argparse
import dataclasses

import jax
import numpy as np

from dnpr import envs, targets
from dnpr.envs import sample_params
from dnpr.planning import policies
from dnpr.planning.evaluate import with_object_ranges
from dnpr.planning.simulate import plan_and_simulate


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="checkpoints/bank/pitch-90")
    ap.add_argument("--target", default="pitch-90", choices=list(targets.TARGETS))
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--seed", type=int, default=24680)
    ap.add_argument("--q5", type=float, default=None, help="fixed q5 [rad] (default: drawn)")
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.2, 0.5])
    args = ap.parse_args()
    route = policies.resolve(args.policy).route(targets.target_index(args.target))
    cfg = with_object_ranges(route.cfg, "table1")
    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.n)
    params = jax.vmap(lambda k: sample_params(k, cfg.env))(keys)
    params = params.replace(target=np.full(args.n, targets.target_index(args.target), np.int32))
    if args.q5 is not None:
        params = params.replace(q5=np.full(args.n, args.q5, np.float32))
    e, mu = np.asarray(params.restitution), np.asarray(params.friction)
    edges = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    bins = np.clip(np.digitize(e, edges) - 1, 0, 3)
    mu_edges = np.linspace(cfg.env.randomization.friction[0], cfg.env.randomization.friction[1], 4)
    mu_bins = np.clip(np.digitize(mu, mu_edges) - 1, 0, 2)
    rate = lambda ok, b, k: f"{ok[b == k].mean():.2f}" if (b == k).any() else "-"
    print(f"{args.policy} on {args.target}, {args.n} Table I objects (seed {args.seed}), "
          f"{'q5 drawn' if args.q5 is None else f'q5 {args.q5}'}; trained at plastic_speed "
          f"{route.cfg.env.plastic_speed}")
    print(f"{'plastic_speed':>13} {'success':>8} {'drops':>6}   success by restitution "
          + " ".join(f"[{a:.2f},{b:.2f})" for a, b in zip(edges[:-1], edges[1:]))
          + "   by friction " + " ".join(f"[{a:.2f},{b:.2f})" for a, b in
                                       zip(mu_edges[:-1], mu_edges[1:]))
          + "   e < 0.5 by friction")
    for s in args.speeds:
        env = envs.make(dataclasses.replace(route.env.cfg, plastic_speed=s))
        run = jax.jit(lambda pol, p: plan_and_simulate(pol, env, p, p, None, route.chain))
        out = jax.device_get(run(route.policy, params))
        ok, drop = np.asarray(out.success, bool), np.asarray(out.terminated, bool)
        by_e = " ".join(f"{rate(ok, bins, k):>11}" for k in range(4))
        by_mu = " ".join(f"{rate(ok, mu_bins, k):>11}" for k in range(3))
        low = e < 0.5
        by_mu_low = " ".join(f"{rate(ok[low], mu_bins[low], k):>5}" for k in range(3))
        print(f"{s:>13.2f} {ok.mean():>8.3f} {drop.mean():>6.3f}   {by_e}   {by_mu}   "
              f"{by_mu_low}", flush=True)


if __name__ == "__main__":
    main()
