"""Robustness of the shipped plans per direction: deployment-mode success when the true box
differs from the model by +-5% mass or +-0.05 friction (BUILD_NOTES "Training runs").

    python scripts/robustness.py [--policy DIR] [--n 64] [--seed 97531] [--json OUT.json]

For each target, N objects are drawn from Table I (the seed is none that training or the
shipped evaluation uses) and planned at the q5 ``dnpr.plan`` picks for the target, from
the nominal model, by the target's own route (a bank: its policy, a 180-degree target
possibly as two half turns); each plan is executed open loop on the nominal box and on
boxes of mass x 0.95 and x 1.05 and of friction -0.05 and +0.05 (at least 0.01). One batch
per (route, variant): the plans are made once per variant as ``dnpr sweep`` makes them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.config import RandomizationConfig
from dnpr.envs import sample_params
from dnpr.planning.policies import resolve
from dnpr.planning.simulate import route_batches, simulate_batches

VARIANTS = {"nominal": ("mass", 1.0, 0.0), "mass -5%": ("mass", 0.95, 0.0),
            "mass +5%": ("mass", 1.05, 0.0), "friction -0.05": ("friction", 1.0, -0.05),
            "friction +0.05": ("friction", 1.0, 0.05)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default=None, help="policy export or bank (default: shipped)")
    ap.add_argument("--n", type=int, default=64, help="objects per target")
    ap.add_argument("--seed", type=int, default=97531)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    bank = resolve(args.policy)
    table1 = RandomizationConfig()
    t0 = time.perf_counter()
    out = {}
    for i, name in enumerate(targets.TARGETS):
        cfg = dataclasses.replace(bank.route(name).env.cfg, randomization=table1)
        keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(args.seed), i), args.n)
        model = jax.vmap(lambda k: sample_params(k, cfg))(keys)
        routes = bank.routes_for(np.full(args.n, i), model.friction)  # as dnpr.plan's
        model = model.replace(target=jnp.full((args.n,), i, jnp.int32),
                              q5=jnp.asarray([r.q5 for r in routes], jnp.float32))
        batches = route_batches(routes, args.n)
        row = {}
        for label, (field, scale, shift) in VARIANTS.items():
            v = getattr(model, field) * scale + shift
            true = model.replace(**{field: jnp.maximum(v, 0.01)})
            row[label] = float(np.mean(simulate_batches(batches, model, true,
                                                        args.n)["success"]))
        r = bank.route(name)
        out[name] = row
        print(f"{name:>10} q5 {r.q5:.2f} {'' if r.how == 'directly' else r.how:8} "
              + "  ".join(f"{k} {v:.3f}" for k, v in row.items()), flush=True)
    print(f"{args.n} objects per target, seed {args.seed}, {jax.devices()[0].device_kind}, "
          f"{time.perf_counter() - t0:.1f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"n": args.n, "seed": args.seed, "device": jax.devices()[0].device_kind,
                       "success": out}, f, indent=1)


if __name__ == "__main__":
    main()
