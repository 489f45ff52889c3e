"""``dnpr ship``: ship a run, or write a bank (``dnpr.shipping`` does the work)."""

from __future__ import annotations

import os

from dnpr.evalfile import SHIPPED_POLICY
from dnpr.shipping import dest_problem, report, ship, ship_bank


def main(argv=None):
    from dnpr import console

    ap = console.parser("dnpr ship", "Ship a trained run as the policy dnpr.plan uses by "
                        "default, after checking that the evaluation is of its arrays, the "
                        "latest checkpoint is the exported update and the configs agree.")
    ap.add_argument("run_dir", nargs="?", default=None,
                    help="training run directory (policy/, checkpoints/, metrics.csv); "
                         "leave out with --route")
    ap.add_argument("--eval", default=None,
                    help="dnpr eval --json output for RUN_DIR/policy (or for the bank as "
                         "--route writes it; then optional)")
    ap.add_argument("--route", action="append", default=[], metavar="TARGET=RUN|chain|legs:...",
                    help="write a bank instead: one per target, the run that plans it, "
                         "'chain' for a 180-degree target made as two of its half turn's "
                         "plans, or 'legs:T1,T2,...' for one composed of those targets' "
                         "plans (e.g. roll-180=legs:yaw+90,pitch-90,pitch-90,yaw-90); "
                         "TARGET:mu<X=RUN|chain|legs:...: the route of that target's boxes "
                         "modelled with friction under X (e.g. roll-180:mu<0.3=chain), its "
                         "half turn or legs by their own such routes where they have one")
    ap.add_argument("--dest", default=SHIPPED_POLICY,
                    help="the directory to write: a new one, or a dnpr policy or bank to "
                         "replace (anything else is refused). Default: the package's own "
                         "shipped bank, which dnpr.plan uses; the copy it replaces is kept "
                         "until the new one is complete")
    args = ap.parse_args(argv)
    from dnpr import console as con

    if (problem := dest_problem(args.dest)) is not None:
        con.refuse("dnpr ship", problem)
    from dnpr.agents.policy import PolicyLoadError
    from dnpr.training import CheckpointError

    if args.route:
        if args.run_dir is not None:
            ap.error("give RUN_DIR or --route, not both")
        bad = [r for r in args.route if "=" not in r]
        if bad:
            ap.error(f"--route {bad[0]}: expected TARGET=RUN, TARGET=chain or "
                     "TARGET=legs:T1,T2,...")
        if args.eval is not None and not os.path.exists(args.eval):
            ap.error(f"--eval {args.eval}: no such file")
        pairs = [r.split("=", 1) for r in args.route]
        named = [t for t, _ in pairs]
        twice = sorted({t for t in named if named.count(t) > 1})
        if twice:
            ap.error(f"--route {twice[0]} is given {named.count(twice[0])} times: one run (or "
                     "chain) per target")
        routes = dict(pairs)
        try:
            result = ship_bank(routes, args.dest, args.eval)
        except (ValueError, FileNotFoundError, PolicyLoadError) as e:
            con.refuse("dnpr ship", str(e))
        print(f"bank written to {args.dest}" + ("" if result is None else f":\n{report(result)}"))
        return con.EXIT_OK
    if args.run_dir is None or args.eval is None:
        ap.error("RUN_DIR and --eval are needed (or --route for a bank)")
    for flag, path in (("RUN_DIR", args.run_dir), ("--eval", args.eval)):
        if not os.path.exists(path):
            ap.error(f"{flag} {path}: no such file or directory")
    try:
        result = ship(args.run_dir, args.eval, args.dest)
    except (ValueError, FileNotFoundError, PolicyLoadError, CheckpointError) as e:
        con.refuse("dnpr ship", str(e))
    print(f"shipped {args.run_dir} -> {args.dest} (evaluated on {result['policy']['device']}, "
          f"n {result['mean']['n']}):\n{report(result)}\n"
          "left to the shipper: the README's account of the shipped policy, BUILD_NOTES.md, "
          "and `python -m pytest tests/test_shipped_policy.py tests/test_train_reorient.py`")
