"""The PPO training driver's host loop: jitted chunks, metrics CSV, orbax checkpoints,
resume, policy export.

    dnpr train --config configs/x.yaml [--resume DIR] [--run-dir DIR] [key=value ...]
    dnpr train --resume DIR [key=value ...]     (the checkpoint's own config, overridden)

``make_train`` (``dnpr.training.builder``) builds the pure jitted functions;
``run`` is the host loop around them. A run directory holds::

    config.yaml      the full config (config.to_dict)
    metrics.csv      one row per PPO update
    checkpoints/     orbax CheckpointManager: {state: full TrainState, config: dict}
    policy/          slim export for deployment (dnpr.agents.policy.load_policy)

Several hosts: one process per host, each driving its local devices, joined by
``jax.distributed`` (``--coordinator HOST:PORT --num-processes N --process-id I``, or
``--distributed`` to let JAX read Slurm / Open MPI / Kubernetes settings). The mesh then
spans every process's devices and the env batch is sharded over all of them; every process
runs the same loop and writes its shards of the checkpoints (so ``checkpoints/`` must be on a
filesystem all hosts share), while config.yaml, metrics.csv, the progress bar and the policy
export come from process 0 only.
"""

from __future__ import annotations

import csv
import os
import time
from typing import Any

import jax
import numpy as np
import yaml

from dnpr.agents.policy import save_policy
from dnpr.training.builder import make_train
from dnpr.config import ConfigError, TrainConfig, to_dict
from dnpr.training.checkpoints import checkpoint_manager, save_checkpoint, restore_checkpoint


class _CsvLog:
    """Appends one row per update. Resuming, it continues an existing file: the wall time
    goes on from its last row, and columns new to this run are added to its header."""

    def __init__(self, path: str, append: bool):
        self.path, self.fields, self.wall_offset = path, None, 0.0
        if append and os.path.isfile(path) and os.path.getsize(path) > 0:
            with open(path, newline="") as f:
                rows = list(csv.DictReader(f))
                self.fields = list(rows[0].keys()) if rows else None
            if rows and rows[-1].get("wall_time"):
                self.wall_offset = float(rows[-1]["wall_time"])
        else:
            open(path, "w").close()

    def write(self, rows: list[dict]) -> None:
        if self.fields is None:
            self.fields = ["update", "env_steps", "wall_time"] + sorted(
                k for k in rows[0] if k not in ("update", "env_steps", "wall_time")
            )
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(self.fields)
        new = sorted(set(rows[0]) - set(self.fields))
        if new:  # rewrite the file under the wider header (old rows get empty cells)
            with open(self.path, newline="") as f:
                old = list(csv.DictReader(f))
            self.fields = self.fields + new
            with open(self.path, "w", newline="") as f:
                w = csv.DictWriter(f, self.fields, restval="")
                w.writeheader()
                w.writerows(old)
        with open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, self.fields, restval="", extrasaction="ignore")
            w.writerows(rows)


def _postfix(row: dict, steps_per_s: float) -> dict:
    post = {"steps/s": f"{steps_per_s:.3g}"}
    if "episode_success" in row:  # episodes that time out in the success state
        post["success"] = f"{row['episode_success']:.3f}"
    post["ep_len"] = f"{row['episode_length']:.1f}"
    post["R"] = f"{row['reward']:.3g}"
    return post


def _rows(metrics: dict, update: int, n: int, steps_per_update: int, wall_time: float,
          warm_from: int):
    """A chunk's metrics ([n] each) -> one metrics.csv row per update it ran. ``warmup``
    is 1 for the updates before ``warm_from``: the first episode after the envs were
    (re)started together, where only early terminations have ended yet, so the episode
    statistics are censored and every env stands at the same step (``plots`` leaves these
    rows out of the env's curves)."""
    rows = []
    for i in range(n):
        u = update + i + 1
        row = {k: float(np.asarray(v)[i]) for k, v in metrics.items()}
        row.update(update=u, env_steps=u * steps_per_update, wall_time=wall_time,
                   warmup=float(u < warm_from))
        rows.append(row)
    return rows


def run(
    cfg: TrainConfig,
    env,
    run_dir: str,
    resume: str | None = None,
    progress: bool = True,
    mesh=None,
) -> dict[str, Any]:
    """Train ``cfg.num_updates`` updates (continuing a checkpoint from ``resume``).

    Returns ``{"metrics": last update's row, "update", "env_steps", "wall_time",
    "train_state", "run_dir"}``.

    Under ``jax.distributed`` every process calls this with the same arguments (``run_dir``
    on a shared filesystem); only process 0 writes config.yaml, metrics.csv, the policy
    export and shows progress, all processes take part in the checkpoints."""
    from tqdm.auto import tqdm

    fns = make_train(cfg, env, mesh)
    is_main = jax.process_index() == 0  # process 0 of a jax.distributed run
    ts = restore_checkpoint(resume, cfg, fns) if resume else fns.init(jax.random.PRNGKey(cfg.seed))
    os.makedirs(run_dir, exist_ok=True)
    if is_main:  # after the restore: a refused resume in place leaves the old config.yaml
        with open(os.path.join(run_dir, "config.yaml"), "w") as f:
            yaml.safe_dump(to_dict(cfg), f, sort_keys=False)
    update = int(ts.update)
    if update > cfg.num_updates:
        raise ConfigError(f"num_updates: {cfg.num_updates} is below the checkpoint's {update}")
    log = None
    if is_main:
        log = _CsvLog(os.path.join(run_dir, "metrics.csv"), append=resume is not None)
    mngr = checkpoint_manager(os.path.join(run_dir, "checkpoints"), cfg)
    steps_per_update = cfg.num_envs * cfg.ppo.horizon
    # the envs restart together (a checkpoint keeps no env state): one episode of warm-up
    warm_from = update + 1 + -(-cfg.env.episode_length // cfg.ppo.horizon)
    bar = tqdm(total=cfg.num_updates, initial=update, disable=not (progress and is_main),
               unit="upd", dynamic_ncols=True)
    t0, last_row, saved, interrupted = time.time(), {}, None, False
    try:
        try:
            while update < cfg.num_updates:
                n = min(cfg.updates_per_chunk, cfg.num_updates - update)
                tic = time.time()
                new_ts, metrics = fns.chunk(n)(ts)
                metrics = jax.device_get(metrics)  # waits for the chunk (replicated)
                ts, toc = new_ts, time.time()  # only a finished chunk replaces the state
                rows = _rows(metrics, update, n, steps_per_update,
                             toc - t0 + (log.wall_offset if log else 0.0), warm_from)
                if log is not None:
                    log.write(rows)
                last_row = rows[-1]
                prev, update = update, update + n
                if update // cfg.checkpoint_every > prev // cfg.checkpoint_every:
                    save_checkpoint(mngr, ts, cfg)
                    saved = update
                bar.update(n)
                bar.set_postfix(_postfix(last_row, n * steps_per_update / max(toc - tic, 1e-9)))
        except KeyboardInterrupt:  # a run stopped by hand keeps its progress
            interrupted = True
        # (all_steps is the manager's cached list, the same on every process). Interrupted
        # processes of a distributed run may stand at different points, so a save there,
        # a collective, could hang: they keep the last periodic checkpoint instead.
        if (saved != update and update not in mngr.all_steps()
                and not (interrupted and jax.process_count() > 1)):
            save_checkpoint(mngr, ts, cfg)
        mngr.wait_until_finished()
    finally:
        bar.close()
        mngr.close()
    if is_main:
        save_policy(os.path.join(run_dir, "policy"), fns.policy(ts), cfg)
    if interrupted:
        raise KeyboardInterrupt
    return {
        "metrics": last_row,
        "update": update,
        "env_steps": update * steps_per_update,
        "wall_time": time.time() - t0,
        "train_state": ts,
        "run_dir": run_dir,
    }
