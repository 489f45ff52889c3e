"""The physics reference a speed cut must keep: two fixed plans, the box's trajectory each
executes, and how far that trajectory moves under a float32-sized nudge of the plan and
under small physics changes (BUILD_NOTES "Throughput": the tolerance of
``tests/test_physics.py::test_fixed_plans_keep_their_reference_trajectories`` is read off
this table).

    python scripts/physics_reference.py            # the table, against the stored reference
    python scripts/physics_reference.py --write    # plan, simulate and store it anew

The plans are the shipped bank's for two boxes (pitch-90 and roll-90), stored as plan files
in ``tests/data/physics_reference/`` with the env they execute in, so retraining the bank
leaves the reference as it is. Only a deliberate physics change rewrites it (``--write``),
with its bank re-evaluated. Each was chosen because a 1e-6 relative nudge of its
accelerations moves its box by microns: a plan whose catch is chaotic (one the nudge moves
by centimetres) cannot tell a physics change from rounding.
"""

from __future__ import annotations

import argparse
import dataclasses
import os

import jax
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DIR = os.path.join(HERE, "..", "tests", "data", "physics_reference")
CASES = (  # (file, target, ObjectModel arguments)
    ("pitch-90", "pitch-90", dict(size=(0.1, 0.08, 0.06), mass=0.2, friction=0.5,
                                  restitution=0.2)),
    ("roll-90", "roll-90", dict(size=(0.12, 0.07, 0.05), mass=0.35, friction=0.7,
                                restitution=0.4)),
)
TRAJ = ("box_pos", "box_rot", "tray_pos")
NUDGES = (1e-6, 1e-4)  # relative nudges of qdd: rounding's scale and 100x it
CHANGES = (("solver_iterations", 5), ("solver_iterations", 8), ("ls_iterations", 4),
           ("contact_timeconst", 0.018), ("arm", "prescribed"))


def load_plans():
    """The stored plans, each with the env it executes in."""
    import dnpr

    return [dnpr.Plan.load(os.path.join(DIR, f"{name}.npz")) for name, _, _ in CASES]


def load_reference() -> dict:
    """The stored trajectories: {key: [2, T+1, ...]} and success [2]."""
    with np.load(os.path.join(DIR, "reference.npz")) as f:
        return {k: f[k] for k in f.files}


def execute(plans, env_cfg=None) -> dict:
    """The plans' trajectories, one batch in the first plan's env (the two routes' envs
    differ only in their training ranges, which execution does not read)."""
    import dnpr

    out = dnpr.simulate(plans, env_cfg=env_cfg or plans[0].env)
    out = jax.device_get(out)
    return {k: np.asarray(getattr(out, k)) for k in TRAJ + ("success",)}


def deviation(a: dict, b: dict):
    """Per plan: the largest box displacement [m] and box rotation [deg] between two
    trajectories over every knot (the rotation as ||Ra - Rb||_F / sqrt 2, which is
    2 sin(angle / 2) ~ the angle, and exact near 0, where arccos of a trace is not)."""
    dpos = np.abs(a["box_pos"] - b["box_pos"]).max(-1).max(-1)
    drot = np.linalg.norm(a["box_rot"] - b["box_rot"], axis=(-2, -1)).max(-1) / np.sqrt(2)
    return dpos, np.degrees(drot)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true",
                    help="plan with the shipped bank, simulate and store the reference")
    args = ap.parse_args()
    import dnpr

    if args.write:
        os.makedirs(DIR, exist_ok=True)
        for name, target, obj in CASES:
            dnpr.plan(dnpr.ObjectModel(**obj), target).save(os.path.join(DIR, f"{name}.npz"))
        ref = execute(load_plans())
        np.savez(os.path.join(DIR, "reference.npz"), **ref)
        print(f"wrote {DIR}: success {ref['success'].tolist()}")
    plans, ref = load_plans(), load_reference()
    rows = [("stored reference", execute(plans))]
    rows += [(f"qdd x (1 + {e:g})",
              execute([dataclasses.replace(p, qdd=p.qdd * (1 + e)) for p in plans]))
             for e in NUDGES]
    rows += [(f"{k} = {v}", execute(plans, dataclasses.replace(plans[0].env, **{k: v})))
             for k, v in CHANGES]
    names = [name for name, _, _ in CASES]
    print(f"{'against the reference':>26} " + " ".join(f"{n + ' [mm, deg]':>22}" for n in names)
          + "  success")
    for label, traj in rows:
        dpos, drot = deviation(traj, ref)
        cells = " ".join(f"{1000 * p:>12.4f} {r:>9.4f}" for p, r in zip(dpos, drot))
        print(f"{label:>26} {cells}  {traj['success'].tolist()}")


if __name__ == "__main__":
    main()
