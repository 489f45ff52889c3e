"""``dnpr eval``: deployment-mode evaluation from the command line
(``dnpr.planning.evaluate`` does the work)."""

from __future__ import annotations

import dataclasses
import os
import time

import jax
import numpy as np

from dnpr import console, evalfile, targets
from dnpr.agents.policy import PolicyLoadError
from dnpr.config import MATMUL_PRECISIONS, ConfigError, from_dict, to_dict
from dnpr.planning import policies
from dnpr.planning.evaluate import (OBJECT_RANGES, REAL_CONTACT, RANGES, evaluate,
                                    with_object_ranges)
from dnpr.evalfile import SHIPPED_POLICY


def _parser():
    ap = console.parser("dnpr eval", "Deployment-mode evaluation: plan for objects, targets "
                        "and initial wrist angles drawn from Table I (the policy's config "
                        "ranges) and execute each plan open loop in MJX; prints the success "
                        "per target and per q5 bin.", console.EXIT_CODES_HELP)
    ap.add_argument("--checkpoint", default=None,
                    help="policy export or bank directory (default: the shipped one)")
    ap.add_argument("--n", type=int, default=4096, help="number of objects drawn")
    ap.add_argument("--seed", type=int, default=12345,
                    help="seed of the draw (training never uses it)")
    ap.add_argument("--batch", type=int, default=1024,
                    help="objects planned and simulated per device call")
    ap.add_argument("--json", default=None, help="write the results here (default: not written)")
    ap.add_argument("--mean-only", action="store_true",
                    help="skip the sampled-action evaluation (one compile instead of two)")
    ap.add_argument("--matmul-precision", choices=MATMUL_PRECISIONS, default=None,
                    help="the physics' env.matmul_precision (default: the checkpoint "
                         "config's); 'default' on a GPU = TensorFloat-32 products")
    ap.add_argument("--targets", nargs="+", default=None, choices=list(targets.TARGETS),
                    help="evaluate only these targets (each drawn object gets one in turn; "
                         "default: the six, drawn uniformly)")
    ap.add_argument("--q5", choices=("drawn", "chosen"), default="drawn",
                    help="initial wrist-2 angle of each plan: drawn from the trained range "
                         "(Table I), or the one dnpr.plan picks for its target (read from "
                         "the evaluation beside the checkpoint)")
    ap.add_argument("--ranges", choices=("policy",) + RANGES, default=None,
                    help="where the objects are drawn from: the policy's training ranges, "
                         "the paper's Table I, the authors' code's (configs/authors.yaml), "
                         f"or 'real': Table I's sizes and masses with mu = e = {REAL_CONTACT} "
                         "(the paper's real boxes). Default: the policy's where every route "
                         "trained on the same ranges (one policy), else table1 (a bank of "
                         "specialists)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a dotted config override applied to every route's config before "
                         "the ranges (repeatable), e.g. env.plastic_speed=0.5: the same plans' "
                         "policies executed on other physics")
    console.add_quiet(ap)
    return ap


def _bank(ap, args):
    """(the bank to evaluate, its routes' configs edited as the flags ask; the fingerprint
    of its arrays), refused in one line before any work; fills in the default
    ``--ranges``."""
    for flag in ("n", "batch"):
        if getattr(args, flag) < 1:
            ap.error(f"--{flag} must be at least 1, got {getattr(args, flag)}")
    why = args.json is not None and console.output_problem(args.json)
    if why:  # found now, not after the whole evaluation has run
        ap.error(f"--json {args.json}: {why}")
    try:
        # the arrays alone ('drawn'): an evaluation beside them, even a corrupt one, is what
        # this command replaces, so it is not read; 'chosen' reads its q5 choice from it
        bank = policies.load_bank(os.path.abspath(args.checkpoint or SHIPPED_POLICY),
                                  with_evaluation=args.q5 == "chosen")
    except (FileNotFoundError, PolicyLoadError, policies.BankError) as e:
        ap.error(f"--checkpoint: {e}")
    if args.q5 == "chosen" and bank.evaluation is None:
        ap.error(f"--q5 chosen: {args.checkpoint or SHIPPED_POLICY} holds no evaluation of "
                 "its arrays to choose q5 from (evaluate it with --q5 drawn first)")

    own = {tuple(getattr(r.cfg.env.randomization, f) for f in OBJECT_RANGES)
           for r in bank.every_route}
    if args.ranges is None:
        args.ranges = "policy" if len(own) == 1 else "table1"
    ranged = [kv for kv in args.set if kv.split("=", 1)[0].rsplit(".", 1)[-1] in OBJECT_RANGES
              and ".randomization." in "." + kv.split("=", 1)[0]]
    if ranged and args.ranges != "policy":
        ap.error(f"--set {ranged[0]}: --ranges {args.ranges} replaces the object ranges; "
                 "give --ranges policy to draw from the ranges --set gives")
    elif args.ranges == "policy" and len(own) > 1:
        ap.error("--ranges policy: this bank's routes trained on different object ranges "
                 f"(e.g. q5 {sorted({r.cfg.env.randomization.q5 for r in bank.every_route})}"
                 f"): draw every target's objects from one set, --ranges {'|'.join(RANGES)}")

    def edit(cfg):
        if args.set:
            cfg = from_dict(to_dict(cfg), args.set)
        if args.matmul_precision:
            cfg = dataclasses.replace(cfg, env=dataclasses.replace(
                cfg.env, matmul_precision=args.matmul_precision))
        return cfg if args.ranges == "policy" else with_object_ranges(cfg, args.ranges)

    try:
        return bank.with_cfgs(edit), bank.fingerprint
    except ConfigError as e:
        ap.error(f"--set: {e}")


def _report(args, cfg, result, seconds: float) -> None:
    """The evaluation's tables: per target, its ranges' shipping bar, then per q5,
    restitution and friction bin."""
    mean, smp = result["mean"], result.get("sampled")
    col = lambda x: f"{'-':>17}" if x is None else f"{x:>17.3f}"  # sampled: not run -> "-"
    smp_rate = {} if smp is None else {n: v["success"] for n, v in smp["per_target"].items()}
    print(f"deployment-mode evaluation: {args.n} objects ({args.ranges} ranges), seed {args.seed}, "
          f"{jax.devices()[0].device_kind}, physics matmul precision "
          f"{cfg.env.matmul_precision}, {seconds:.1f} s")
    print(f"{'target':>10} {'n':>6} {'success(mean)':>14} {'success(sampled)':>17} {'drops':>7}")
    for name in targets.TARGETS:
        a = mean["per_target"][name]
        print(f"{name:>10} {a['n']:>6} {a['success']:>14.3f} {col(smp_rate.get(name))} "
              f"{a['drops']:>7.3f}")
    print(f"{'average':>10} {args.n:>6} {mean['success_mean_over_targets']:>14.3f} "
          f"{col(smp and smp['success_mean_over_targets'])} {mean['drop_rate']:>7.3f}")
    print(f"mean actions against {evalfile.bar_verdict(result)}")
    for split, unit in (("q5", " rad"), ("restitution", ""), ("friction", "")):
        edges = np.round(mean[f"{split}_bin_edges"], 2).tolist()
        print(f"mean-action success by {split} bin, edges {edges}{unit}:")
        for name in targets.TARGETS:
            print(f"{name:>10} " + " ".join(f"{x:6.3f}" for x in
                                            mean["per_target"][name][f"success_by_{split}"]))
    print(f"diverged simulations (counted as failures): {mean['diverged']} mean, "
          f"{smp['diverged'] if smp is not None else '-'} sampled")


def main(argv=None) -> int:
    """``dnpr eval``: exit 0 once the evaluation ran (its rates are the result)."""
    ap = _parser()
    args = ap.parse_args(argv)
    console.set_quiet(args.quiet)
    bank, fp = _bank(ap, args)
    cfg = next(iter(bank.routes.values())).cfg
    t0 = time.perf_counter()
    batch = min(args.batch, args.n)
    run = lambda sampled: evaluate(bank, None, args.n, args.seed, batch, sampled=sampled,
                                   progress=True, q5=args.q5, only=args.targets)
    mean = run(False)
    smp = None if args.mean_only else run(True)
    # which arrays were evaluated, on what: `dnpr ship` and the planner check the
    # fingerprint against the arrays beside the shipped copy of the JSON
    about = {"checkpoint": args.checkpoint or "shipped", "fingerprint": fp,
             "device": jax.devices()[0].device_kind,
             "physics_matmul_precision": cfg.env.matmul_precision,
             "object_ranges": args.ranges, "targets": args.targets or "all",
             "overrides": args.set}
    out = {"policy": about, "mean": mean, **({"sampled": smp} if smp is not None else {})}
    _report(args, cfg, out, time.perf_counter() - t0)
    if args.json:
        evalfile.write_eval(args.json, out)  # strict JSON: a rate of no runs is null, not NaN
    return console.EXIT_OK
