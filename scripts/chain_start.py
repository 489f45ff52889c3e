"""Where the first half of a chained 180 leaves the box, and what that costs the second.

  python scripts/chain_start.py [--bank checkpoints/bank] [--target roll-180] [--n 64]
                                [--ranges authors] [--seed 24680]

For n objects of the ranges at the route's q5, in deployment mode (mean actions, open
loop): the chained plan executed whole, its first half alone, and a fresh half turn of the
box as the second half plans it (relabelled, centred, aligned). ``--ranges real`` takes
the route a box modelled at mu 0.25 takes (a bank's low-friction route, if it has one).
Prints the three success rates, the chain's rate where both halves succeed alone, and the
box's start of the second half on the tray (yaw about the normal, offset along the tray's
x and y) split by the chain's outcome.
"""

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.envs.physics import sample_params
from dnpr.planning import policies
from dnpr.planning.chain import RETURN_STEPS
from dnpr.planning.evaluate import RANGES, REAL_CONTACT, with_object_ranges
from dnpr.planning.simulate import plan_and_simulate


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bank", default=None, help="bank directory (default: the shipped one)")
    ap.add_argument("--target", default="roll-180", choices=list(targets.HALF_TURNS))
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--ranges", default="authors", choices=RANGES)
    ap.add_argument("--seed", type=int, default=24680)
    args = ap.parse_args()
    # the real contact's boxes are all modelled at mu 0.25: the route dnpr.plan takes for them
    mu = REAL_CONTACT if args.ranges == "real" else None
    r = policies.resolve(args.bank).route(args.target, mu)
    if r.chain is not True:
        raise SystemExit(f"{args.target} is not chained in this bank (its route: {r.how})")
    env = policies.planning_env(with_object_ranges(r.cfg, args.ranges).env)
    n = args.n
    keys = jax.random.split(jax.random.PRNGKey(args.seed), n)
    p = jax.vmap(lambda k: sample_params(k, env.cfg))(keys)
    p = p.replace(target=jnp.full(n, targets.target_index(args.target), jnp.int32),
                  q5=jnp.full(n, r.q5, jnp.float32))
    half = p.replace(target=jnp.asarray(targets.HALF_INDEX)[p.target])
    turned = half.replace(size=jax.vmap(targets.turned_size)(p.size, half.target))

    @jax.jit
    def run(pol):
        return (plan_and_simulate(pol, env, p, p, chained=True),
                plan_and_simulate(pol, env, half, half),
                plan_and_simulate(pol, env, turned, turned))

    oc, o1, o2 = jax.device_get(run(r.policy))
    k = o1.q.shape[1] - 1 + RETURN_STEPS  # the knot where the second half starts
    Rt = np.asarray(oc.tray_rot[:, k])
    on_tray = np.einsum("nji,njk->nik", Rt, np.asarray(oc.box_rot[:, k]))
    yaw = np.degrees(np.arctan2(on_tray[:, 1, 0], on_tray[:, 0, 0]))  # box x about the normal
    off = np.einsum("nji,nj->ni", Rt, np.asarray(oc.box_pos[:, k] - oc.tray_pos[:, k])) * 100
    c, s1, s2 = (np.asarray(o.success) for o in (oc, o1, o2))
    print(f"{args.target}, {n} {args.ranges}-range objects, q5 {r.q5:.2f}: chained {c.mean():.3f}, "
          f"first half alone {s1.mean():.3f}, second half fresh (relabelled, centred) "
          f"{s2.mean():.3f}; if independent {s1.mean() * s2.mean():.3f}")
    both = s1 & s2
    print(f"chained where both halves succeed alone: {c[both].mean():.3f} of {int(both.sum())}")
    print("the second half's start on the tray, where both halves succeed alone:")
    for name, sel in (("chain succeeds", both & c), ("chain fails", both & ~c)):
        if sel.any():
            print(f"  {name:15s} {int(sel.sum()):4d}: |yaw| median {np.median(np.abs(yaw[sel])):.1f}, "
                  f"90th pct {np.percentile(np.abs(yaw[sel]), 90):.1f} deg; offset x median "
                  f"{np.median(off[sel, 0]):.1f} cm, y median {np.median(off[sel, 1]):.1f} cm, "
                  f"|y| 90th pct {np.percentile(np.abs(off[sel, 1]), 90):.1f} cm")


if __name__ == "__main__":
    main()
