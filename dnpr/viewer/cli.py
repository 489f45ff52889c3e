"""``python -m dnpr replay PLAN.npz --html replay.html``: simulate a saved plan, save its replay."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from dnpr.viewer.export import save_html
from dnpr.viewer.plots import plot_joints, plot_orientation_error


def main(argv=None) -> None:
    """``python -m dnpr replay PLAN.npz --html replay.html [--no-simulate] [--joints PNG]``."""
    ap = argparse.ArgumentParser(prog="dnpr replay", description=(
        "Replay a saved plan in meshcat: simulate it open loop in MJX (default) and write one "
        "self-contained HTML file that opens in a browser with no server."))
    ap.add_argument("plan", help="a plan saved by `dnpr plan --out` (.npz)")
    ap.add_argument("--html", default="replay.html", help="output HTML (default replay.html)")
    ap.add_argument("--simulate", action=argparse.BooleanOptionalAction, default=True,
                    help="simulate the plan and replay the simulation (default); "
                         "--no-simulate replays the planned arm motion alone")
    ap.add_argument("--fps", type=int, default=60, help="animation frames per second (multiple of 20)")
    ap.add_argument("--joints", default=None, help="also plot q, qd, qdd to this PNG")
    ap.add_argument("--ori", default=None, help="also plot the orientation error to this PNG")
    args = ap.parse_args(argv)

    from dnpr.planning.api import Plan

    try:
        plan = Plan.load(args.plan)
    except (FileNotFoundError, ValueError) as e:
        sys.exit(f"dnpr replay: {e}")
    print(plan.summary())
    source = plan
    if args.simulate:
        import dnpr

        outcome = dnpr.simulate(plan)
        print(f"simulated open loop: success={bool(outcome.success)}, final orientation error "
              f"{np.degrees(float(outcome.ori_error)):.1f} deg, d_p {float(outcome.distance):.3f} m, "
              f"dropped={bool(outcome.terminated)}")
        source = (plan, outcome)
        if args.ori:
            print(f"orientation error plot: {plot_orientation_error(outcome, plan, args.ori)}")
    elif args.ori:
        print("--ori needs the simulation: left out with --no-simulate")
    try:
        print(f"replay: {save_html(source, args.html, fps=args.fps)}")
    except (FileNotFoundError, ValueError) as e:
        sys.exit(f"dnpr replay: {e}")
    if args.joints:
        print(f"joint plot: {plot_joints(plan, args.joints)}")



