"""Per-direction training curves of the bank's runs, and each direction's time to 80%
training success (BUILD_NOTES "Training runs").

    python scripts/direction_curves.py RUN_DIR[:TARGET,...] ... --png docs/direction_curves.png

Each RUN_DIR is a training run (its metrics.csv); the targets after a colon are the ones
it trains (default: every target its metrics log). Episode success per target is the
trainer's ``success/<target>`` column, averaged over the last 10 updates; a dotted line
marks each update given with --marks (where a resumed chunk changed the runs' settings).
The run seconds are the trainer's ``wall_time``: of runs that shared their GPU with others.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from dnpr.plots import PER_TARGET, SMOOTH, running_mean, read_metrics

BAR = 0.8


def first_reach(x, v, bar=BAR):
    """The first x where v reaches ``bar``, or None."""
    hit = np.flatnonzero(np.nan_to_num(v, nan=-1.0) >= bar)
    return None if hit.size == 0 else float(x[hit[0]])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="RUN_DIR or RUN_DIR:target,target")
    ap.add_argument("--marks", type=int, nargs="*", default=[],
                    help="updates where the runs' settings changed (drawn dotted)")
    ap.add_argument("--png", required=True)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    print(f"{'target':>10} {'run':>24} {'updates':>8} {'env steps [M]':>14} "
          f"{'to 80% [M steps]':>17} {'to 80% [run s]':>15} {'last':>6}")
    for spec in args.runs:
        run, _, which = spec.partition(":")
        m = read_metrics(os.path.join(run, "metrics.csv"))
        names = which.split(",") if which else [k[len(PER_TARGET):] for k in m
                                                 if k.startswith(PER_TARGET)]
        x = m["env_steps"] / 1e6
        for name in names:
            v = running_mean(m[PER_TARGET + name], SMOOTH)
            ax.plot(x, v, lw=1.3, label=f"{name} ({os.path.basename(os.path.normpath(run))})")
            steps = first_reach(x, v)
            secs = first_reach(m["wall_time"], v)
            print(f"{name:>10} {run[-24:]:>24} {int(m['update'][-1]):>8} {x[-1]:>14.1f} "
                  f"{'-' if steps is None else f'{steps:.1f}':>17} "
                  f"{'-' if secs is None else f'{secs:.0f}':>15} {v[-1]:>6.3f}")
        for u in args.marks:
            i = np.searchsorted(m["update"], u)
            if i < len(x):
                ax.axvline(x[i], ls=":", color="grey", lw=0.8)
    ax.axhline(BAR, color="k", lw=0.6, alpha=0.5)
    ax.set_xlabel("env steps [M]")
    ax.set_ylabel(f"episode success ({SMOOTH}-update mean)")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.png, dpi=110)
    print(args.png)


if __name__ == "__main__":
    main()
