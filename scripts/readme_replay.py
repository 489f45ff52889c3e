"""docs/replay.png: the README's plan (pitch-90 of its box, the shipped bank) and its
simulated outcome at their end, drawn by the one-file HTML export in headless Chromium
(software WebGL, every network request refused; virtual time past the 5 s animation).

  python scripts/readme_replay.py [--png docs/replay.png]
"""

import argparse
import os
import tempfile

import dnpr
from dnpr import viewer


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", default="docs/replay.png")
    ap.add_argument("--chromium", default="chromium")
    args = ap.parse_args()
    box = dnpr.ObjectModel(size=(0.1, 0.08, 0.06), mass=0.2, friction=0.5, restitution=0.2)
    plan = dnpr.plan(box, "pitch-90")
    outcome = dnpr.simulate(plan)
    print(outcome.summary())
    with tempfile.TemporaryDirectory() as tmp:
        page = viewer.save_html((plan, outcome), os.path.join(tmp, "replay.html"))
        r = viewer.screenshot(page, args.png, args.chromium,
                              budget_ms=int(1000 * plan.duration) + 3000)
    if not os.path.exists(args.png):
        raise SystemExit(f"chromium wrote no screenshot: {r.stderr[-2000:]}")
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
