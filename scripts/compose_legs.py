"""Roll turns composed of the bank's yaw and pitch plans, against the roll routes, on the
same objects (BUILD_NOTES "Banks").

    python scripts/compose_legs.py --n 64 --ranges authors [--q5 1.37] [--policy BANK]
        [--friction-bins 0.1 0.2 0.3 0.4 1]

In the tray frame R_x(-90) = R_z(-90) R_y(-90) R_z(+90) and R_x(180) = R_z(-90) R_y(180)
R_z(+90), so roll-90 is the legs yaw+90, pitch-90, yaw-90 and roll-180 yaw+90, pitch-90,
pitch-90, yaw-90 (each leg's rotation applied to the box as the previous one left it;
``chain.Legs`` checks the products against the targets' rotations). The legs are planned
as a bank's composed route plans them (``policies.compose``, ``chain.plan_legs``): each by
its route from the model alone, for the box relabelled as it then lies (``targets.
turned_size``), joined by the chained plans' return home (``chain.RETURN_STEPS``), all
legs at one q5; the whole plan is executed open loop in MJX and judged as the roll target
(the turn relative to the tray). The roll specialist (the bank's roll-90 route) plans the
same objects at its own q5: roll-90 directly, roll-180 as two roll-90s.
Per friction bin too.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.envs.physics import sample_params
from dnpr.planning import policies
from dnpr.planning.evaluate import FRICTION_BIN_EDGES, RANGES, with_object_ranges
from dnpr.planning.simulate import plan_and_simulate
from dnpr.robot.objects import q5_bin

LEGS = {"roll-90": ("yaw+90", "pitch-90", "yaw-90"),
        "roll-180": ("yaw+90", "pitch-90", "pitch-90", "yaw-90")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default=None, help="bank (default: the shipped one)")
    ap.add_argument("--n", type=int, default=64, help="objects per roll target")
    ap.add_argument("--seed", type=int, default=24680)
    ap.add_argument("--ranges", choices=RANGES, default="authors")
    ap.add_argument("--q5", type=float, default=None,
                    help="every leg's q5 (default: the pitch route's)")
    ap.add_argument("--friction-bins", type=float, nargs="+", default=None,
                    help="friction bin edges of the split (default: the evaluation's)")
    args = ap.parse_args()
    bank = policies.resolve(args.policy)
    direct = {n: (r.policy, r.cfg, r.chain) for n, r in bank.routes.items()}
    q5 = bank.route("pitch-90").q5 if args.q5 is None else args.q5
    env_sim = bank.route("pitch-90").env
    cfg = with_object_ranges(bank.route("roll-90").cfg, args.ranges).env
    params = jax.vmap(lambda k: sample_params(k, cfg))(
        jax.random.split(jax.random.PRNGKey(args.seed), args.n))
    print(f"{args.n} objects ({args.ranges} ranges), legs at q5 {q5:.2f}, the roll "
          "specialist at its own q5; 2-core CPU times include compiling")
    for goal, legs in LEGS.items():
        goal_i = targets.TARGETS[goal]
        obj = params.replace(target=jnp.full(args.n, goal_i, jnp.int32))
        t = time.time()
        try:  # the legs' product, their homes and ranges checked as a bank's are
            leg_policies, _, how = policies.compose(goal, legs, direct)
        except ValueError as e:
            raise SystemExit(str(e)) from None
        composed = jax.jit(lambda pol, p: plan_and_simulate(pol, env_sim, p, p, None, how))
        a = jax.device_get(composed(leg_policies, obj.replace(q5=jnp.full(args.n, q5,
                                                                           jnp.float32))))
        t_a = time.time() - t
        r = bank.route("roll-90")  # the roll specialist: roll-90 directly, roll-180 chained
        chained = goal in targets.HALF_TURNS
        t = time.time()
        own = obj.replace(q5=jnp.full(args.n, r.q5, jnp.float32))
        b = jax.device_get(jax.jit(lambda p: plan_and_simulate(
            r.policy, r.env, p, p, None, chained))(own))
        t_b = time.time() - t
        se = lambda s: np.sqrt(s.mean() * (1 - s.mean()) / len(s))
        sa, sb = np.asarray(a.success, float), np.asarray(b.success, float)
        print(f"{goal}: composed {' + '.join(legs)} {sa.mean():.3f} +- {se(sa):.3f} "
              f"({a.q.shape[-2] - 1} steps, {t_a:.0f} s); the roll specialist "
              f"({'chained' if chained else 'directly'}) "
              f"{sb.mean():.3f} +- {se(sb):.3f} "
              f"({t_b:.0f} s); both succeed {np.mean(sa * sb):.3f}, dropped "
              f"{np.mean(a.terminated):.3f} / {np.mean(b.terminated):.3f}")
        e = FRICTION_BIN_EDGES if args.friction_bins is None else args.friction_bins
        b_mu = q5_bin(np.asarray(obj.friction), e)
        for i in range(len(e) - 1):  # the evaluation's friction bins, or those asked for
            m = b_mu == i
            if m.any():
                print(f"  friction [{e[i]:.2f}, {e[i + 1]:.2f}): composed {sa[m].mean():.3f}, "
                      f"roll specialist {sb[m].mean():.3f} ({m.sum()} objects)")


if __name__ == "__main__":
    main()
