"""Matplotlib figures (PNG): learning curves (the paper's Fig. 3) and sensitivity sweeps
(Fig. 4). Plan and outcome plots are in ``dnpr.viewer``, which re-exports these."""

from __future__ import annotations

import csv
import os

import numpy as np

CURVES = (  # (columns, legend labels, title) per panel
    (("episode_success", "env/is_success"), ("episodes ending in success", "steps in success"),
     "success rate"),
    (("episode_length",), None, "episode length [steps]"),
    (("env/ori_similarity",), None, "rotation cosine similarity"),
    (("env/distance",), None, "relative position error d_p [m]"),
)


PER_TARGET = "success/"
SMOOTH = 12  # a multiple of the 3 updates a 96-step episode spans at horizon 32: a batch
# whose envs stand at one step together (after a start or a resume) averages out


def running_mean(v: np.ndarray, n: int, weights: np.ndarray | None = None) -> np.ndarray:
    """Trailing mean over the last n updates' finite values (an update where no episode of
    a target ended logs NaN), weighted by ``weights`` (e.g. the episodes that ended in each
    update, so that a window's episode success is its episodes' success)."""
    w = np.ones_like(v) if weights is None else np.nan_to_num(weights)
    ok = np.isfinite(v) & (w > 0)
    c = np.cumsum(np.where(ok, v * w, 0.0))
    k = np.cumsum(np.where(ok, w, 0.0))
    lag = lambda a: np.concatenate([np.zeros(n), a[:-n]]) if len(a) > n else np.zeros_like(a)
    cnt = k - lag(k)
    return np.where(cnt > 0, (c - lag(c)) / np.maximum(cnt, 1), np.nan)


ENV_COLUMNS = ("env/", "episode_", "success/", "length/", "share/")  # what the envs measure
EPISODE_COLUMNS = ("episode_", "success/", "length/")  # a mean over the episodes that ended


def settled(m: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The env's columns with the warm-up updates (``warmup``: the first episode after the
    envs were started or resumed together, when only early terminations have ended) set to
    NaN, so that a resumed run's curves carry no dip at the resume."""
    if "warmup" not in m:
        return m
    cold = m["warmup"] > 0
    return {k: np.where(cold, np.nan, v) if k.startswith(ENV_COLUMNS) else v
            for k, v in m.items()}


def smoothed(m: dict[str, np.ndarray], key: str, n: int) -> np.ndarray:
    """Column ``key``'s trailing ``n``-update mean: episode statistics weighted by the
    episodes that ended in each update (a target's by its own: ``share/``), since an
    update's ratio is over its own episodes and after a resume nearly all of them end in
    one update of three; the rest unweighted."""
    w = m.get("episodes") if key.startswith(EPISODE_COLUMNS) else None
    per_target = key.startswith(("success/", "length/"))
    share = m.get("share/" + key.split("/", 1)[1]) if per_target else None
    if w is not None and share is not None:  # a target's own episodes
        w = w * np.nan_to_num(share)
    return running_mean(m[key], n, w)


def read_metrics(path: str) -> dict[str, np.ndarray]:
    """metrics.csv of a training run -> column name -> float array. A ValueError names
    what is wrong: no rows, not a training run's columns (``update``, ``env_steps``), a
    value that is not a number."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a text CSV (a training run's metrics.csv)") from None
    if not rows:
        raise ValueError(f"{path} has no rows: the run finished no update")
    missing = [k for k in ("update", "env_steps") if k not in rows[0]]
    if missing:
        raise ValueError(f"{path} is not a training run's metrics.csv (no {', '.join(missing)} "
                         "column)")
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows])
        except (TypeError, ValueError):
            raise ValueError(f"{path}: column {k} holds a value that is not a number") from None
    return out


def plot_curves(run_dir_or_csv: str, out: str | None = None) -> str:
    """Fig. 3-style curves against env steps from a run directory (or its CSV) -> PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = run_dir_or_csv
    if os.path.isdir(path):
        path = os.path.join(path, "metrics.csv")
    m = settled(read_metrics(path))
    x = m["env_steps"] / 1e6
    panels = list(CURVES)
    per_target = sorted(k for k in m if k.startswith(PER_TARGET))
    if per_target:  # newer runs log episode success per target
        m.update({k: smoothed(m, k, SMOOTH) for k in per_target})
        panels.append((tuple(per_target), tuple(k[len(PER_TARGET):] for k in per_target),
                       f"episode success per target ({SMOOTH}-update mean)"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.2))
    for ax, (keys, labels, title) in zip(axes, panels):
        for i, key in enumerate(keys):
            if key in m:
                ax.plot(x, m[key], lw=1.2, label=labels[i] if labels else None)
        if labels:
            ax.legend(fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("env steps [M]")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out = out or os.path.join(os.path.dirname(path), "curves.png")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


FIG3 = (  # the paper's Fig. 3 panels: (column, title)
    # the paper's success rate is "averaged across all asynchronous environments" and its
    # 80% "indicat[es] that successful reorientation is typically achieved within 20% of
    # the trajectory length": the share of env steps in the success state
    ("env/is_success", "success rate (steps in success)"),
    ("env/ori_similarity", "rotation cosine similarity"),
    ("env/distance", "relative object position error d_p [m]"),
    ("episode_length", "episode length [steps]"),
)


def compare_runs(runs: dict, out: str, smooth: int = SMOOTH) -> list[dict]:
    """Fig. 3 of several runs: the paper's four panels against env steps, one line per run
    (``runs``: {label: run directory or metrics.csv}), each a ``smooth``-update trailing
    mean -> the rows of its table: per run, env steps and each panel's value at its end."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(FIG3), figsize=(4 * len(FIG3), 3.2))
    rows = []
    for label, run in runs.items():
        m = settled(read_metrics(os.path.join(run, "metrics.csv") if os.path.isdir(run) else run))
        x = m["env_steps"] / 1e6
        row = {"run": label, "env_steps_M": float(x[-1])}
        for ax, (key, _) in zip(axes, FIG3):
            v = smoothed(m, key, smooth) if key in m else np.full_like(x, np.nan)
            ax.plot(x, v, lw=1.2, label=label)
            row[key] = float(v[-1])
        if "episode_success" in m:  # the table also gives the episodes ending in success
            row["episode_success"] = float(smoothed(m, "episode_success", smooth)[-1])
        rows.append(row)
    for ax, (_, title) in zip(axes, FIG3):
        ax.set_title(f"{title} ({smooth}-update mean)", fontsize=9)
        ax.set_xlabel("env steps [M]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return rows


def plot_sweep(result, path, title=""):
    """One panel per kind: success rate against the modelling error -> PNG."""
    return plot_sweeps({None: result}, path, title)


def plot_sweeps(results: dict, path, title=""):
    """Fig. 4: one panel per kind, one line per labelled sweep (``{label: sweep result}``;
    a label of None draws no legend), the ground truth (no error) starred -> PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = {"mass": "relative error", "friction": "relative error",
             "restitution": "relative error", "placement": "offset [m]", "com": "offset [m]"}
    kinds = list(next(iter(results.values())))
    fig, axes = plt.subplots(1, len(kinds), figsize=(3.2 * len(kinds), 3.0), squeeze=False)
    for ax, kind in zip(axes[0], kinds):
        for i, (label, result) in enumerate(results.items()):
            r = result[kind]
            ax.plot(r["errors"], r["success"], "o-", ms=3, label=label)
            ax.plot([0.0], [np.interp(0.0, r["errors"], r["success"])], "*", ms=12,
                    color="gold", label="ground truth" if i == 0 else None, zorder=3)
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(kind)
        ax.set_xlabel(units.get(kind, "error"))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate")
    if len(results) > 1 or None not in results:
        axes[0][-1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
