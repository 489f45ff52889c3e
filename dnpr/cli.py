"""Command line: ``python -m dnpr plan|replay|eval|train|plot-curves|ship|demo ...``."""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings


def _refused(command: str, error: Exception):
    """Exit with the API's error, its advice in the CLI's words."""
    sys.exit(f"dnpr {command}: "
             + str(error).replace("allow_extrapolation=True", "--allow-extrapolation"))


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


def plan(argv):
    """Plan one box with the shipped (or a given) policy; optionally simulate and export."""
    ap = argparse.ArgumentParser(prog="dnpr plan", description=plan.__doc__)
    ap.add_argument("--size", type=float, nargs=3, required=True, metavar=("W", "L", "H"),
                    help="box size [m]")
    ap.add_argument("--mass", type=float, required=True, help="[kg]")
    ap.add_argument("--friction", type=float, nargs="+", required=True, metavar="MU",
                    help="mu, or mu_s mu_k (equal)")
    ap.add_argument("--restitution", type=float, default=0.0)
    ap.add_argument("--target", required=True, help="pitch-90 pitch-180 roll-90 roll-180 yaw-90 yaw+90")
    ap.add_argument("--q5", type=float, default=0.0, help="initial wrist-2 angle [rad]")
    ap.add_argument("--policy", default=None, help="policy export dir (default: shipped)")
    ap.add_argument("--out", default=None, help="save the plan (.npz)")
    ap.add_argument("--csv", default=None, help="servoJ trajectory at 500 Hz (.csv)")
    ap.add_argument("--override-limits", action="store_true", help="export even over UR5e limits")
    ap.add_argument("--simulate", action="store_true", help="execute the plan open loop in MJX")
    ap.add_argument("--allow-extrapolation", action="store_true")
    ap.add_argument("--html", default=None, help="simulate and save a replay (one HTML file)")
    args = ap.parse_args(argv)
    if len(args.friction) > 2:
        ap.error(f"--friction takes mu or mu_s mu_k, got {len(args.friction)} values")

    import numpy as np

    import dnpr
    from dnpr.agents.policy import PolicyLoadError

    # the planner's warnings (extrapolation, a target the policy has not solved) as one line
    warnings.formatwarning = lambda msg, cat, *_, **__: f"warning ({cat.__name__}): {msg}\n"
    fr = args.friction[0] if len(args.friction) == 1 else tuple(args.friction[:2])
    try:
        obj = dnpr.ObjectModel(tuple(args.size), args.mass, fr, args.restitution)
        t0 = time.perf_counter()
        p = dnpr.plan(obj, args.target, policy=args.policy, q5=args.q5,
                      allow_extrapolation=args.allow_extrapolation)
    except (ValueError, FileNotFoundError, PolicyLoadError) as e:
        _refused("plan", e)
    print(f"{p.summary()}\n(planned in {time.perf_counter() - t0:.2f} s, compile included)")
    if args.out:
        print(f"saved {p.save(args.out)}")
    if args.csv:
        try:
            print(f"servoJ trajectory: {p.to_servoj_csv(args.csv, 500, args.override_limits)}")
        except dnpr.LimitError as e:
            sys.exit(f"dnpr plan: {e}")
    if args.simulate or args.html:
        o = dnpr.simulate(p)
        print(f"simulated open loop: success={bool(o.success)}, final orientation error "
              f"{np.degrees(float(o.ori_error)):.1f} deg, d_p {float(o.distance):.3f} m, "
              f"dropped={bool(o.terminated)}")
        if args.html:
            from dnpr import viewer

            print(f"replay: {viewer.save_html((p, o), args.html)}")


def evaluate(argv):
    from dnpr.planning import evaluate as ev

    ev.main(argv)


def plot_curves(argv):
    ap = argparse.ArgumentParser(prog="dnpr plot-curves")
    ap.add_argument("run_dir", help="a training run directory (or its metrics.csv)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    csv = args.run_dir if os.path.isfile(args.run_dir) else os.path.join(args.run_dir, "metrics.csv")
    if not os.path.isfile(csv):
        ap.error(f"no metrics.csv at {csv} (a training run directory holds one)")
    from dnpr.plots import plot_curves as pc

    print(pc(args.run_dir, args.out))


def sweep(argv):
    """Fig. 4: success against mass/friction/restitution errors and placement/COM offsets."""
    ap = argparse.ArgumentParser(prog="dnpr sweep", description=sweep.__doc__)
    ap.add_argument("--size", type=float, nargs=3, default=(0.1, 0.08, 0.06))
    ap.add_argument("--mass", type=float, default=0.2)
    ap.add_argument("--friction", type=float, default=0.5)
    ap.add_argument("--restitution", type=float, default=0.25)
    ap.add_argument("--targets", nargs="+", default=None, help="default: all six")
    ap.add_argument("--points", type=int, default=7, help="error values per kind")
    ap.add_argument("--policy", default=None)
    ap.add_argument("--png", default="sweep.png")
    ap.add_argument("--allow-extrapolation", action="store_true",
                    help="sweep around an object outside the trained ranges (warns)")
    args = ap.parse_args(argv)

    import dnpr
    from dnpr.agents.policy import PolicyLoadError
    from dnpr.planning.sweep import default_errors
    from dnpr.plots import plot_sweep

    if args.points < 1:
        ap.error(f"--points must be at least 1, got {args.points}")
    t0 = time.perf_counter()
    try:
        obj = dnpr.ObjectModel(tuple(args.size), args.mass, args.friction, args.restitution)
        names = args.targets or list(dnpr.TARGETS)
        res = dnpr.sweep([obj], names, policy=args.policy, errors=default_errors([obj], args.points),
                         allow_extrapolation=args.allow_extrapolation)
    except (ValueError, FileNotFoundError, PolicyLoadError) as e:
        _refused("sweep", e)
    for kind, r in res.items():
        print(f"{kind:>12}: " + "  ".join(f"{e:+.3g}:{s:.2f}" for e, s in zip(r["errors"], r["success"])))
    print(f"{time.perf_counter() - t0:.1f} s; plot: {plot_sweep(res, args.png, f'{obj} on {names}')}")


def replay(argv):
    from dnpr import viewer

    viewer.main(argv)


def train(argv):
    from dnpr import train as train_mod

    return train_mod.main(argv)


def ship(argv):
    from dnpr import ship as ship_mod

    ship_mod.main(argv)


def sysid(argv):
    """System identification: gains from a tracking log, box friction from a slide."""
    from dnpr.sysid.cli import main as sysid_main

    return sysid_main(argv)


COMMANDS = {"plan": plan, "replay": replay, "demo": demo, "train": train, "eval": evaluate,
            "sweep": sweep, "plot-curves": plot_curves, "sysid": sysid, "ship": ship}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        print(f"usage: python -m dnpr {{{','.join(COMMANDS)}}} [args]")
        sys.exit(0 if argv and argv[0] in ("-h", "--help") else 2)
    return COMMANDS[argv[0]](argv[1:])  # an exit status (train's 130 when interrupted) or None
