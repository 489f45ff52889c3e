"""Why a policy's plans fail: joint-range exits of the plans and, in simulation, when the
box is lost, when it first reaches the success state, and whether it ends there.

    python scripts/diagnose_policy.py [--policy DIR] [--plans 512] [--sims 24] [--seed 7]
"""

import argparse

import jax
import numpy as np

from dnpr import targets
from dnpr.envs import sample_params, ur5e
from dnpr.planning.api import resolve_policy
from dnpr.planning.planner import compiled_planner
from dnpr.planning.simulate import compiled_plan_and_simulate


def first(mask):
    """Index of the first True along the last axis, -1 where none."""
    return np.where(mask.any(-1), mask.argmax(-1), -1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", default=None,
                    help="policy export dir (default: the shipped bank's yaw policy)")
    ap.add_argument("--plans", type=int, default=512)
    ap.add_argument("--sims", type=int, default=24)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    policy, env = resolve_policy(args.policy, None if args.policy else "yaw-90")
    T = env.cfg.episode_length
    draw = lambda n: jax.vmap(lambda k: sample_params(k, env.cfg))(
        jax.random.split(jax.random.PRNGKey(args.seed), n))
    lo, hi = ur5e.JOINT_RANGE[:, 0], ur5e.JOINT_RANGE[:, 1]

    params = draw(args.plans)
    _, q, qd = compiled_planner(env, T, True)(policy, params)
    q = np.asarray(q)
    exits = first(((q < lo) | (q > hi)).any(-1))
    print(f"plans: {args.plans}; leaving a joint range: {(exits >= 0).mean():.0%} "
          f"(median step {np.median(exits[exits >= 0]) if (exits >= 0).any() else '-'}); "
          f"at the speed limit: {(np.abs(np.asarray(qd)) > 3.14).any((1, 2)).mean():.0%}")
    tg = np.asarray(params.target)
    for i, t in enumerate(targets.TARGET_LIST):
        s = tg == i
        print(f"  {t.name:>10}: leaving a range {(exits[s] >= 0).mean():.0%}")

    params = draw(args.sims)
    out = compiled_plan_and_simulate(env)(policy, params, params)
    dz = np.abs(np.asarray(out.box_pos)[..., 2] - np.asarray(out.tray_pos)[..., 2])
    lost = first(dz > env.cfg.drop_height)
    succ = jax.vmap(jax.vmap(lambda p, a, b, c, d: env.success_measures(p, a, b, c, d)["alpha"],
                             in_axes=(None, 0, 0, 0, 0)))(
        params, out.box_rot, out.box_pos, out.tray_pos, out.tray_rot)
    first_succ = first(np.asarray(succ))
    tray_z = np.asarray(out.tray_pos)[..., 2]
    print(f"simulated: {args.sims}; box lost: {(lost >= 0).mean():.0%} (median step "
          f"{np.median(lost[lost >= 0]) if (lost >= 0).any() else '-'}); success at the end: "
          f"{np.asarray(out.success).mean():.0%}; tray z range {tray_z.min():.2f}..{tray_z.max():.2f} m")
    print(f"{'target':>10} {'lost@':>6} {'1st success@':>13} {'success':>8}")
    tg = np.asarray(params.target)
    for i in range(args.sims):
        print(f"{targets.TARGET_LIST[tg[i]].name:>10} {lost[i]:>6} {first_succ[i]:>13} "
              f"{bool(out.success[i])!s:>8}")


if __name__ == "__main__":
    main()
