"""A Table IV analogue: the paper's six real configurations, planned from a user's model and
executed on true boxes that differ from it as a user's measurements would (README "Results").

    python scripts/table4.py [--policy DIR] [--n 10] [--seed 4242] [--json OUT.json]

The paper gives no sizes or masses for its real objects beyond the tea box's two masses, so
each configuration below is a box of that kind as a user would measure it (``OBJECTS``);
every model has the contact the paper fixed for its real boxes, mu = e = 0.25. Per
configuration and direction, one plan is made from the model (mean actions, the q5
``dnpr.plan`` picks, the target's own route) and executed open loop in MJX on N true boxes
drawn around it (``ERRORS``: mass x U(0.95, 1.05), friction + U(-0.05, 0.05), restitution
+ U(-0.1, 0.1), placement U(-1, 1) cm along each tray axis), as the paper's 10 real
attempts per cell. One batch per direction.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.envs.physics import make_params
from dnpr.planning.evaluate import REAL_CONTACT
from dnpr.planning.policies import resolve
from dnpr.planning.simulate import compiled_plan_and_simulate

OBJECTS = {  # name -> (w, l, h) [m] along the tray's x, y and normal, mass [kg]
    "Choco-Box": ((0.14, 0.09, 0.05), 0.15),
    "Choco-Box-R": ((0.14, 0.05, 0.09), 0.15),  # read as the same box set on its side
    "Tissue-Box": ((0.12, 0.12, 0.13), 0.10),
    "Wood-Blocks": ((0.10, 0.05, 0.05), 0.15),
    "Tea-Box [40g]": ((0.13, 0.07, 0.07), 0.04),  # under Table I's 50 g floor
    "Tea-Box [200g]": ((0.13, 0.07, 0.07), 0.20),
}
"""Assumed: the paper names its objects but not their dimensions."""

PAPER = {  # Table IV: successes out of 10, None where the paper ran none
    "Choco-Box": (7, 10, 10, 10, 10, 10),
    "Choco-Box-R": (10, 2, 10, 4, 10, 10),
    "Tissue-Box": (7, 10, 6, 9, 4, 9),
    "Wood-Blocks": (6, 0, 8, 0, 1, 3),
    "Tea-Box [40g]": (10, 5, 1, None, None, None),
    "Tea-Box [200g]": (8, 2, 10, None, None, None),
}
"""Columns in ``dnpr.TARGETS`` order: pitch-90, pitch-180, roll-90, roll-180, yaw-90,
yaw+90 (the paper's theta_Y -90/-180, theta_X -90/-180, theta_Z -90/+90)."""

ERRORS = {"mass": 0.05, "friction": 0.05, "restitution": 0.1, "placement": 0.01}
"""A user's measurement error, each drawn uniformly within +-: mass relative, the others
absolute (placement in metres along each tray axis)."""


def draw_true(key, rep):
    """One true box around each model of ``rep`` (``ERRORS``): the models repeated as
    many times as true boxes are wanted of each."""
    k = jax.random.split(key, 4)
    u = lambda kk, half, shape: jax.random.uniform(kk, shape, minval=-half, maxval=half)
    m = rep.mass.shape
    return rep.replace(
        mass=rep.mass * (1.0 + u(k[0], ERRORS["mass"], m)),
        friction=jnp.maximum(rep.friction + u(k[1], ERRORS["friction"], m), 0.01),
        restitution=jnp.clip(rep.restitution + u(k[2], ERRORS["restitution"], m), 0.0, 1.0),
        placement=u(k[3], ERRORS["placement"], m + (2,)))


def run(policy=None, n: int = 10, seed: int = 4242) -> dict:
    """{object: [successes out of n per direction]} for ``policy`` (default: shipped)."""
    bank = resolve(policy)
    names = list(OBJECTS)
    out = {o: [0] * targets.NUM_TARGETS for o in names}
    for i, name in enumerate(targets.TARGETS):
        r = bank.route(name, REAL_CONTACT)  # every model has the paper's friction
        model = jax.vmap(lambda s, m: make_params(s, m, REAL_CONTACT, REAL_CONTACT, r.q5, i))(
            jnp.asarray([OBJECTS[o][0] for o in names]), jnp.asarray([OBJECTS[o][1] for o in names]))
        plan_model = jax.tree.map(lambda a: jnp.repeat(a, n, axis=0), model)
        true = draw_true(jax.random.fold_in(jax.random.PRNGKey(seed), i), plan_model)
        ok = np.asarray(jax.device_get(
            compiled_plan_and_simulate(r.env, r.chain)(r.policy, plan_model, true).success))
        for j, o in enumerate(names):
            out[o][i] = int(ok[j * n:(j + 1) * n].sum())
        print(f"{name:>10} q5 {r.q5:.2f} {'' if r.how == 'directly' else r.how:8} "
              + "  ".join(f"{o} {out[o][i]}" for o in names), flush=True)
    return out


def markdown(out: dict, n: int) -> str:
    """The table beside the paper's: 'ours (paper)' per cell, out of n (paper: of 10)."""
    cols = list(targets.TARGETS)
    lines = ["| object | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for o, row in out.items():
        cells = [f"{v} ({'-' if p is None else p})" for v, p in zip(row, PAPER[o])]
        lines.append(f"| {o} | " + " | ".join(cells) + " |")
    ours = [100 * np.mean([out[o][i] for o in out]) / n for i in range(len(cols))]
    paper = [100 * np.mean([PAPER[o][i] for o in PAPER if PAPER[o][i] is not None]) / 10
             for i in range(len(cols))]
    lines.append("| average [%] | " + " | ".join(f"{a:.0f} ({b:.0f})" for a, b in zip(ours, paper))
                 + " |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default=None, help="policy export or bank (default: shipped)")
    ap.add_argument("--n", type=int, default=10, help="true boxes per configuration and direction")
    ap.add_argument("--seed", type=int, default=4242)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if args.n < 1:
        ap.error(f"--n must be at least 1, got {args.n}")
    t0 = time.perf_counter()
    out = run(args.policy, args.n, args.seed)
    print(markdown(out, args.n))
    print(f"{args.n} true boxes per cell, seed {args.seed}, {jax.devices()[0].device_kind}, "
          f"{time.perf_counter() - t0:.1f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"n": args.n, "seed": args.seed, "device": jax.devices()[0].device_kind,
                       "objects": {o: {"size": s, "mass": m} for o, (s, m) in OBJECTS.items()},
                       "errors": ERRORS, "success": out, "paper": PAPER}, f, indent=1)


if __name__ == "__main__":
    main()
