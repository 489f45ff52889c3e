"""Does choosing a plan by simulating it on the model carry over to the true box?

    python scripts/verify_choice.py [--target roll-180] [--n 64] [--ensemble 2] [--truths 4]
                                    [--seed 2468] [--json OUT.json]

A planner given an object model can simulate each candidate plan on that model before
returning one. Where the model is the truth that choice is an oracle, so it is measured
here only on true boxes that differ from the model as a user's measurements would
(``table4.ERRORS``: mass x U(0.95, 1.05), friction and restitution +-0.05 / +-0.1,
placement +-1 cm per tray axis). N boxes of Table I's sizes and masses with the paper's
real contact (mu = e = 0.25) are planned by each candidate: the target's routes in the
shipped bank (its low-friction route and its main one), each at its picked q5 and at
+-0.1 rad inside the route's trained q5 range. Every plan is executed on the model itself,
on E boxes drawn around it (what a planner could simulate: its own draws of the error),
and on T other boxes drawn around it (the truth, never seen by a choice). Printed:

- each candidate's success on the truths (the first, the low route at its q5, is what
  ``dnpr.plan`` returns);
- the choice by the model alone (the first candidate that succeeds on the model, else the
  first), and by the model and the E draws (the most successes, ties to the earlier),
  each on the truths;
- how often some candidate succeeds on the model (the oracle's rate, not a result).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from table4 import draw_true  # noqa: E402  (the user's measurement error, one place)

from dnpr import targets  # noqa: E402
from dnpr.envs import sample_params  # noqa: E402
from dnpr.planning.evaluate import REAL_CONTACT, with_object_ranges  # noqa: E402
from dnpr.planning.policies import planning_env, resolve  # noqa: E402
from dnpr.planning.simulate import compiled_plan_and_simulate  # noqa: E402


def candidates(bank, target: str):
    """[(label, route, q5)]: the low-friction route first, at its q5 and +-0.1 rad, then
    the main route the same way (each inside the route's trained q5 range)."""
    out = []
    for kind, mu in (("low", REAL_CONTACT), ("main", 1.0)):
        r = bank.route(target, mu)
        if any(r is c[1] for c in out):
            continue
        lo, hi = r.env.cfg.randomization.q5
        for dq in (0.0, -0.1, 0.1):
            q5 = r.q5 + dq
            if lo <= q5 <= hi:
                out.append((f"{kind} q5 {q5:.2f}", r, q5))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default=None, help="bank (default: shipped)")
    ap.add_argument("--target", default="roll-180", choices=targets.TARGETS)
    ap.add_argument("--n", type=int, default=64, help="models")
    ap.add_argument("--ensemble", type=int, default=2, help="draws a choice may simulate")
    ap.add_argument("--truths", type=int, default=4, help="true boxes per model")
    ap.add_argument("--seed", type=int, default=2468)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if min(args.n, args.truths) < 1 or args.ensemble < 0:
        ap.error("--n and --truths must be >= 1, --ensemble >= 0")
    t0 = time.perf_counter()
    bank = resolve(args.policy)
    i = targets.TARGETS[args.target]
    cands = candidates(bank, args.target)
    key = jax.random.PRNGKey(args.seed)
    # the real contact's objects as `dnpr eval --ranges real` draws them (mu = e = 0.25)
    env_cfg = planning_env(with_object_ranges(bank.route(args.target).cfg, "real").env).cfg
    model = jax.vmap(lambda k: sample_params(k, env_cfg))(
        jax.random.split(jax.random.fold_in(key, 0), args.n))
    model = model.replace(target=jnp.full((args.n,), i, jnp.int32))
    k_draw = args.ensemble + args.truths
    rep = jax.tree.map(lambda a: jnp.repeat(a, 1 + k_draw, axis=0), model)
    drawn = draw_true(jax.random.fold_in(key, 1), rep)
    first = jnp.arange(args.n) * (1 + k_draw)
    true = jax.tree.map(lambda d, m: d.at[first].set(m), drawn, model)  # slot 0: the model
    ok = np.zeros((len(cands), args.n, 1 + k_draw), bool)
    for c, (label, r, q5) in enumerate(cands):
        plan_model = rep.replace(q5=jnp.full(rep.q5.shape, q5, jnp.float32))
        t_true = true.replace(q5=plan_model.q5)
        res = compiled_plan_and_simulate(r.env, r.chain)(r.policy, plan_model, t_true)
        ok[c] = np.asarray(jax.device_get(res.success)).reshape(args.n, 1 + k_draw)
        print(f"{label:>16}: model {ok[c, :, 0].mean():.3f}, truths "
              f"{ok[c, :, 1 + args.ensemble:].mean():.3f}", flush=True)
    truths = ok[:, :, 1 + args.ensemble:]
    pick_model = np.where(ok[:, :, 0].any(0), ok[:, :, 0].argmax(0), 0)
    votes = ok[:, :, :1 + args.ensemble].sum(-1)
    pick_ens = votes.argmax(0)
    rows = np.arange(args.n)
    out = {
        "target": args.target, "n": args.n, "ensemble": args.ensemble, "truths": args.truths,
        "seed": args.seed, "device": jax.devices()[0].device_kind,
        "candidates": {lab: {"model": float(ok[c, :, 0].mean()),
                             "truths": float(truths[c].mean())}
                       for c, (lab, _, _) in enumerate(cands)},
        "shipped_on_truths": float(truths[0].mean()),
        "chosen_by_model_on_truths": float(truths[pick_model, rows].mean()),
        "chosen_by_ensemble_on_truths": float(truths[pick_ens, rows].mean()),
        "some_candidate_on_model": float(ok[:, :, 0].any(0).mean()),
    }
    se = np.sqrt(0.25 / (args.n * args.truths))
    print(f"{args.target}, {args.n} real-contact models x {args.truths} truths (+-{se:.3f} at "
          f"most, one standard error): shipped {out['shipped_on_truths']:.3f}, chosen by "
          f"the model {out['chosen_by_model_on_truths']:.3f}, by the model and "
          f"{args.ensemble} draws {out['chosen_by_ensemble_on_truths']:.3f}; some "
          f"candidate succeeds on the model for {out['some_candidate_on_model']:.3f} "
          f"({out['device']}, {time.perf_counter() - t0:.0f} s)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
