"""Fig. 4 for every direction: success of the shipped plans against the object model's
errors, over many ground-truth boxes (BUILD_NOTES "Sweep").

    python scripts/fig4.py [--policy DIR] [--n 256] [--points 7] [--ranges authors]
                           [--seed 8642] [--json OUT.json] [--png docs/fig4.png]
    python scripts/fig4.py --plot docs/fig4.json --png docs/fig4.png   # redraw only

N ground-truth boxes are drawn from the named object ranges (``dnpr eval --ranges``; the
authors' by default, where the bank meets its bar), each at the q5 ``dnpr.plan`` picks per
target. Per direction and error value, ``dnpr.planning.sweep.sweep`` plans every box from
the wrong model and executes it on the true one: mass and friction (static = dynamic)
relative errors, placement off the tray centre along its x, the centre of mass off the
centroid along the box's x. One line per direction in each panel, the ground truth starred.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np

from dnpr import targets
from dnpr.envs import sample_params
from dnpr.plots import plot_sweeps
from dnpr.planning.evaluate import RANGES, with_object_ranges
from dnpr.planning.policies import resolve
from dnpr.planning.sweep import default_errors, sweep
from dnpr.robot.objects import ObjectModel

KINDS = ("mass", "friction", "placement", "com")
"""The paper's four panels (its restitution is fixed to the model's in its study)."""


def draw_objects(policy, ranges: str, n: int, seed: int) -> list[ObjectModel]:
    """N boxes drawn from ``ranges``' object ranges as training and ``dnpr eval`` draw
    them (``envs.sample_params``)."""
    cfg = with_object_ranges(next(iter(resolve(policy).routes.values())).cfg, ranges).env
    p = jax.device_get(jax.vmap(lambda k: sample_params(k, cfg))(
        jax.random.split(jax.random.PRNGKey(seed), n)))
    return [ObjectModel(tuple(float(x) for x in p.size[i]), float(p.mass[i]),
                        float(p.friction[i]), float(p.restitution[i])) for i in range(n)]


def run(policy, n: int, points: int, ranges: str, seed: int) -> dict:
    """{direction: {kind: {"errors": [...], "success": [...]}}} over N drawn boxes."""
    objects = draw_objects(policy, ranges, n, seed)
    errors = {k: v for k, v in default_errors(objects, points).items() if k in KINDS}
    out = {}
    for name in targets.TARGETS:
        t0 = time.perf_counter()
        res = sweep(objects, [name], policy, errors=errors, allow_extrapolation=True)
        out[name] = {k: {"errors": v["errors"].tolist(), "success": v["success"].tolist()}
                     for k, v in res.items()}
        nominal = np.interp(0.0, res["mass"]["errors"], res["mass"]["success"])
        print(f"{name:>10}: nominal {nominal:.3f}, " + ", ".join(
            f"{k} {min(v['success']):.2f}-{max(v['success']):.2f}" for k, v in out[name].items())
            + f" ({time.perf_counter() - t0:.0f} s)", flush=True)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default=None, help="policy export or bank (default: shipped)")
    ap.add_argument("--n", type=int, default=256, help="ground-truth boxes per point")
    ap.add_argument("--points", type=int, default=7, help="error values per kind")
    ap.add_argument("--ranges", default="authors", choices=RANGES)
    ap.add_argument("--seed", type=int, default=8642)
    ap.add_argument("--json", default=None, help="write the sweep here")
    ap.add_argument("--png", default="fig4.png")
    ap.add_argument("--plot", default=None, metavar="JSON", help="only redraw the figure of "
                    "a sweep this script wrote")
    args = ap.parse_args()
    if args.plot:
        with open(args.plot) as f:
            data = json.load(f)
    else:
        if args.n < 1 or args.points < 1:
            ap.error("--n and --points must be at least 1")
        t0 = time.perf_counter()
        data = {"n": args.n, "points": args.points, "ranges": args.ranges, "seed": args.seed,
                "device": jax.devices()[0].device_kind,
                "sweep": run(args.policy, args.n, args.points, args.ranges, args.seed)}
        data["seconds"] = round(time.perf_counter() - t0, 1)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(data, f, indent=1)
    title = (f"{data['n']} boxes of the {data['ranges']} ranges per point, plans from the "
             f"model, executed on the truth ({data['device']})")
    print(plot_sweeps(data["sweep"], args.png, title))


if __name__ == "__main__":
    main()
