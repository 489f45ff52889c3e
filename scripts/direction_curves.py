"""Per-direction training curves of the bank's runs, and each direction's time to 80%
training success (BUILD_NOTES "Training runs").

    python scripts/direction_curves.py RUN_DIR[:TARGET,...] ... --png docs/direction_curves.png
    python scripts/direction_curves.py --tail RUN_DIR   # a run's metrics, 25 rows and its last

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


TAIL = ("update", "env_steps", "wall_time", "episode_success", "env/is_success", "env/rot",
        "episode_length", "env/ori_similarity", "env/distance", "env/dropped",
        "env/out_of_range", "reward", "approx_kl", "lr", "explained_variance",
        "terminated_rate", "signal/rho", "signal/mean_step")


def tail(run: str) -> None:
    """The run's main metrics (and per-target success), 25 rows over its updates and the
    last one: what a GPU training chunk brings back besides the run (scripts/device.sh)."""
    try:
        m = read_metrics(os.path.join(run, "metrics.csv"))
    except ValueError as e:  # stopped inside its first update (compile included)
        raise SystemExit(f"no update finished in this chunk: {e}") from None
    keys = list(TAIL) + [k for k in m if k.startswith(PER_TARGET)]
    n = len(m["update"])
    rows = list(range(0, n, max(1, n // 25))) + [n - 1]
    print(" ".join(f"{k.split('/')[-1]:>12}" for k in keys))
    for i in rows:
        print(" ".join(f"{m[k][i]:12.4g}" if k in m and np.isfinite(m[k][i]) else f"{'-':>12}"
                       for k in keys))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="RUN_DIR or RUN_DIR:target,target")
    ap.add_argument("--marks", type=int, nargs="*", default=[],
                    help="updates where the runs' settings changed (drawn dotted)")
    ap.add_argument("--png", default=None, help="the figure (needed unless --tail)")
    ap.add_argument("--tail", action="store_true", help="print each run's metrics table only")
    args = ap.parse_args()
    if args.tail:
        for run in args.runs:
            tail(run)
        return
    if args.png is None:
        ap.error("--png is needed (or --tail)")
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
