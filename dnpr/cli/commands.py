"""The planning commands (plan, replay, sweep, plot-curves, demo) and the helpers the
commands share."""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
import warnings

from dnpr import console
from dnpr.console import EXIT_CODES_HELP, EXIT_FAILED, EXIT_OK, refuse
from dnpr.targets import TARGETS

TARGET_HELP = "target rotation: " + ", ".join(TARGETS)
POLICY_HELP = ("policy export or bank directory (default: the shipped one; a bank plans each "
               "target with its own policy)")
VIEWER_EXTRA = 'pip install -e ".[viewer]"'  # the spelling that works from a clone (README)


def _refused(command: str, error: Exception):
    """Exit (status 2) with the API's error, its advice in the CLI's words."""
    refuse(f"dnpr {command}", str(error).replace("allow_extrapolation=True",
                                                 "--allow-extrapolation"))


def _need_meshcat(command: str, flag: str) -> None:
    """A replay needs meshcat, an optional extra: refuse before any work without it."""
    if importlib.util.find_spec("meshcat") is None:
        refuse(f"dnpr {command}", f"{flag} writes a meshcat replay, and meshcat is not "
                                  f"installed: {VIEWER_EXTRA}")


def _warnings_as_lines() -> None:
    """The planner's warnings (extrapolation, a target the policy has not solved), one line."""
    warnings.formatwarning = lambda msg, cat, *_, **__: f"warning ({cat.__name__}): {msg}\n"


def _simulate(plan):
    """``dnpr.simulate(plan)`` announced on stderr; prints the outcome; returns it."""
    import dnpr

    t0 = console.stage("simulating the plan open loop in MJX (compiling the simulation, "
                       "first call only)")
    outcome = dnpr.simulate(plan)
    console.done("simulated", t0)
    print(f"simulated open loop: {outcome.summary()}")
    return outcome


def _failed(command: str, outcome) -> int:
    """The exit status for a simulated plan: 0 if it succeeded, else 1 (said on stderr)."""
    if bool(outcome.success):
        return EXIT_OK
    print(f"dnpr {command}: the plan failed in simulation (exit status {EXIT_FAILED})",
          file=sys.stderr)
    return EXIT_FAILED


def _replay_html(source, path: str, fps: int = 60) -> None:
    from dnpr import viewer

    t0 = console.stage("writing the replay (meshcat)")
    print(f"replay: {viewer.save_html(source, path, fps=fps)}")
    console.done("replay written", t0)


def demo(argv):
    """Roll out the env with random actions and print a summary (the env smoke job)."""
    ap = console.parser("dnpr demo", demo.__doc__)
    ap.add_argument("--envs", type=int, default=4, help="number of parallel envs")
    ap.add_argument("--steps", type=int, default=20, help="50 ms control steps to roll out")
    ap.add_argument("--seed", type=int, default=0, help="seed of the objects and actions")
    args = ap.parse_args(argv)
    for flag in ("envs", "steps"):
        if getattr(args, flag) < 1:
            ap.error(f"--{flag} must be at least 1, got {getattr(args, flag)}")

    import jax
    import numpy as np

    from dnpr import targets
    from dnpr.envs import make

    env = make()
    t0 = time.perf_counter()
    console.stage("compiling the env's reset and step (first call only)")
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
    """Plan one box with the shipped (or a given) policy; optionally save it, export the
    servoJ trajectory, simulate it open loop and write a replay."""
    from dnpr.planning.plans import npz_path

    ap = console.parser("dnpr plan", plan.__doc__, EXIT_CODES_HELP)
    console.add_object_options(ap, {"restitution": 0.0})
    ap.add_argument("--target", required=True, choices=list(TARGETS), metavar="TARGET",
                    help=TARGET_HELP)
    ap.add_argument("--q5", type=float, default=None,
                    help="initial wrist-2 angle [rad] (default: the one that suits the "
                         "target, from the policy's per-q5 evaluation: the centre of its "
                         "best q5 bin; without one, pi/2 for pitch and 0 for roll and yaw)")
    ap.add_argument("--policy", default=None, help=POLICY_HELP)
    ap.add_argument("--out", default=None, help="save the plan (.npz; default: not saved)")
    ap.add_argument("--csv", default=None,
                    help="write the servoJ trajectory at 500 Hz (.csv; default: not written)")
    ap.add_argument("--override-limits", action="store_true",
                    help="write --csv even where the plan exceeds a UR5e limit")
    ap.add_argument("--simulate", action="store_true", help="execute the plan open loop in MJX")
    ap.add_argument("--html", default=None,
                    help="simulate and write the replay, one HTML file (default: none)")
    ap.add_argument("--allow-extrapolation", action="store_true",
                    help="plan for an object or q5 outside the trained ranges (warns)")
    console.add_quiet(ap)
    args = ap.parse_args(argv)
    console.set_quiet(args.quiet)
    if args.out is not None and os.path.isdir(args.out):  # else numpy would write OUT.npz beside it
        refuse("dnpr plan", f"--out {args.out}: is a directory")
    out = npz_path(args.out) if args.out else args.out  # '' stays '': refused as empty
    console.check_outputs("dnpr plan", {"--out": out, "--csv": args.csv, "--html": args.html})
    if args.html:
        _need_meshcat("plan", "--html")

    import dnpr
    from dnpr.agents.policy import PolicyLoadError

    _warnings_as_lines()
    try:
        obj = dnpr.ObjectModel(tuple(args.size), args.mass, args.friction, args.restitution)
        t0 = console.stage("planning (compiling the planner, first call only)")
        p = dnpr.plan(obj, args.target, policy=args.policy, q5=args.q5,
                      allow_extrapolation=args.allow_extrapolation)
    except (ValueError, FileNotFoundError, PolicyLoadError) as e:
        _refused("plan", e)
    print(f"{p.summary()}\n(planned in {time.perf_counter() - t0:.2f} s, compile included)")
    if out:
        print(f"saved {p.save(out)}")
    if args.csv:
        try:
            print(f"servoJ trajectory: {p.to_servoj_csv(args.csv, 500, args.override_limits)}")
        except dnpr.LimitError as e:
            refuse("dnpr plan", str(e), EXIT_FAILED)
        except OSError as e:  # the folder went away or filled up since the check
            refuse("dnpr plan", f"--csv {args.csv}: could not be written ({e.strerror or e})")
    if not (args.simulate or args.html):
        return EXIT_OK
    o = _simulate(p)
    if args.html:
        _replay_html((p, o), args.html)
    return _failed("plan", o)


def replay(argv):
    """Replay a saved plan in meshcat: simulate it open loop in MJX (default) and write one
    self-contained HTML file that opens in a browser with no server."""
    ap = console.parser("dnpr replay", replay.__doc__, EXIT_CODES_HELP)
    ap.add_argument("plan", help="a plan saved by `dnpr plan --out` (.npz)")
    ap.add_argument("--html", default="replay.html", help="output HTML")
    ap.add_argument("--simulate", action=argparse.BooleanOptionalAction, default=True,
                    help="simulate the plan and replay the simulation; --no-simulate "
                         "replays the planned arm motion alone")
    ap.add_argument("--fps", type=console.positive(int), default=60,
                    help="animation frames per second (a multiple of 20)")
    ap.add_argument("--joints", default=None, help="also plot q, qd, qdd to this PNG")
    ap.add_argument("--ori", default=None,
                    help="also plot the orientation error to this PNG (needs the simulation)")
    console.add_quiet(ap)
    args = ap.parse_args(argv)
    console.set_quiet(args.quiet)
    if args.ori and not args.simulate:
        refuse("dnpr replay", "--ori plots the simulation, which --no-simulate leaves out")
    console.check_outputs("dnpr replay", {"--html": args.html, "--joints": args.joints,
                                          "--ori": args.ori}, figures=("--joints", "--ori"))
    _need_meshcat("replay", "--html")

    from dnpr import viewer
    from dnpr.planning.plans import Plan

    try:
        p = Plan.load(args.plan)
        viewer.animation_frames(p, None, args.fps, viewer.scene_model())  # a bad --fps, before the work
    except (FileNotFoundError, ValueError) as e:
        refuse("dnpr replay", str(e))
    if args.simulate:
        from dnpr.planning.api import execution_problem

        if (problem := execution_problem(p)) is not None:
            refuse("dnpr replay", f"{args.plan} {problem}; or replay it with --no-simulate")
    print(p.summary())
    source, status = p, EXIT_OK
    if args.simulate:
        o = _simulate(p)
        source, status = (p, o), _failed("replay", o)
        if args.ori:
            print(f"orientation error plot: {viewer.plot_orientation_error(o, p, args.ori)}")
    _replay_html(source, args.html, args.fps)
    if args.joints:
        print(f"joint plot: {viewer.plot_joints(p, args.joints)}")
    return status


def plot_curves(argv):
    """Plot a training run's learning curves (Fig. 3) from its metrics.csv; several runs
    (e.g. a reward and its ablations) side by side in the paper's four panels, with the
    table of their values at the end."""
    ap = console.parser("dnpr plot-curves", plot_curves.__doc__)
    ap.add_argument("runs", nargs="+", metavar="RUN_DIR[=LABEL]",
                    help="training run directories (or their metrics.csv); with several, "
                         "LABEL names each line (default: the directory's name)")
    ap.add_argument("--out", default=None,
                    help="PNG (default: curves.png beside metrics.csv; needed for several runs)")
    args = ap.parse_args(argv)
    runs = {}
    for spec in args.runs:
        run, _, label = spec.partition("=") if len(args.runs) > 1 else (spec, "", "")
        csv = run if os.path.isfile(run) else os.path.join(run, "metrics.csv")
        if not os.path.isfile(csv):
            ap.error(f"no metrics.csv at {csv} (a training run directory holds one)")
        runs[label or os.path.basename(os.path.normpath(os.path.dirname(csv)))] = csv
    if len(args.runs) > 1 and args.out is None:
        ap.error("--out is needed to compare several runs")
    if len(runs) < len(args.runs):
        ap.error("two runs have one label: give each its own (RUN_DIR=LABEL)")
    console.check_outputs("dnpr plot-curves", {"--out": args.out}, figures=("--out",))
    from dnpr.plots import FIG3, compare_runs, read_metrics
    from dnpr.plots import plot_curves as pc

    for csv in runs.values():
        try:
            read_metrics(csv)
        except ValueError as e:
            refuse("dnpr plot-curves", str(e))
    if len(args.runs) == 1:
        print(pc(args.runs[0], args.out))
        return EXIT_OK
    rows = compare_runs(runs, args.out)
    keys = [k for k, _ in FIG3] + ["episode_success"]
    print(f"{'run':>20} {'env steps [M]':>14} " + " ".join(f"{k.split('/')[-1]:>15}" for k in keys))
    for r in rows:
        print(f"{r['run']:>20} {r['env_steps_M']:>14.1f} "
              + " ".join(f"{r.get(k, float('nan')):>15.4g}" for k in keys))
    print(args.out)
    return EXIT_OK


def sweep(argv):
    """Fig. 4: success against mass/friction/restitution errors and placement/COM offsets,
    around one ground-truth object."""
    ap = console.parser("dnpr sweep", sweep.__doc__)
    console.add_object_options(ap, {"size": (0.1, 0.08, 0.06), "mass": 0.2, "friction": 0.5,
                                    "restitution": 0.25}, role="true box")
    ap.add_argument("--targets", nargs="+", default=None, choices=list(TARGETS), metavar="TARGET",
                    help=f"targets to sweep (default: all six: {', '.join(TARGETS)})")
    ap.add_argument("--points", type=console.positive(int), default=7,
                    help="error values per kind, evenly spaced; the nominal (no error) is "
                         "always swept too")
    ap.add_argument("--policy", default=None, help=POLICY_HELP)
    ap.add_argument("--png", default="sweep.png", help="plot of the sweep")
    ap.add_argument("--allow-extrapolation", action="store_true",
                    help="sweep around an object outside the trained ranges (warns)")
    console.add_quiet(ap)
    args = ap.parse_args(argv)
    console.set_quiet(args.quiet)
    if args.points < 1:
        ap.error(f"--points must be at least 1, got {args.points}")
    console.check_outputs("dnpr sweep", {"--png": args.png}, figures=("--png",))

    import dnpr
    from dnpr.agents.policy import PolicyLoadError
    from dnpr.planning.sweep import default_errors
    from dnpr.plots import plot_sweep

    _warnings_as_lines()
    t0 = time.perf_counter()
    try:
        obj = dnpr.ObjectModel(tuple(args.size), args.mass, args.friction, args.restitution)
        names = args.targets or list(dnpr.TARGETS)
        res = dnpr.sweep([obj], names, policy=args.policy, errors=default_errors([obj], args.points),
                         allow_extrapolation=args.allow_extrapolation, progress=True)
    except (ValueError, FileNotFoundError, PolicyLoadError) as e:
        _refused("sweep", e)
    for kind, r in res.items():
        print(f"{kind:>12}: " + "  ".join(f"{e:+.3g}:{s:.2f}" for e, s in zip(r["errors"], r["success"])))
    print(f"{time.perf_counter() - t0:.1f} s; plot: {plot_sweep(res, args.png, f'{obj} on {names}')}")
