"""PPO training driver: jitted chunks, metrics CSV, orbax checkpoints, resume, policy export.

    dnpr train --config configs/x.yaml [--resume DIR] [--run-dir DIR] [key=value ...]
    dnpr train --resume DIR [key=value ...]     (the checkpoint's own config, overridden)

``make_train`` (re-exported from ``dnpr.agents.ppo``) builds the pure jitted functions;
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

import contextlib
import csv
import os
import sys
import time
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp
import yaml

from dnpr.agents.policy import save_policy
from dnpr.agents.ppo import TrainFns, TrainState, make_train
from dnpr.config import ConfigError, TrainConfig, flatten, to_dict

__all__ = ["TrainState", "make_train", "run", "restore_checkpoint", "saved_config",
           "check_distributed_flags", "init_distributed", "CheckpointError"]

# loss, exploration, curriculum and logging settings that change no array of the saved state
# (the entropy bonus, correlated noise, a std floor: a run whose action std collapsed can be
# continued with them; target weights: a run that solved some directions can train the
# others more often; the object ranges: a run trained on narrow ones can widen them; the q5
# range: a specialist can narrow it to the wrist angles its direction is planned at)
RESUMABLE_FIELDS = ("num_updates", "updates_per_chunk", "checkpoint_every", "name", "reg_scale_min",
                    "ppo.entropy_coef", "ppo.noise_rho", "ppo.min_log_std",
                    "env.randomization.target_weights", "env.randomization.mass",
                    "env.randomization.mass_distribution", "env.randomization.friction",
                    "env.randomization.restitution", "env.randomization.q5")
"""Config fields a resumed run may change; any other difference is refused."""


# ---------------------------------------------------------------------------------------
# Checkpoints. Typed PRNG keys (if an env uses them) are stored as their raw uint32 data.

def _is_key(x) -> bool:
    return jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _is_empty(x) -> bool:
    return int(np.prod(x.shape)) == 0


def _to_saveable(tree):
    """Keys as raw uint32; zero-size arrays (orbax refuses them) as None."""
    return jax.tree.map(
        lambda x: None if _is_empty(x) else (jax.random.key_data(x) if _is_key(x) else x), tree
    )


def _abstract_saveable(abstract):
    def conv(a):
        if _is_empty(a):
            return None
        if not _is_key(a):
            return a
        raw = jax.eval_shape(jax.random.key_data, a)
        return jax.ShapeDtypeStruct(raw.shape, raw.dtype, sharding=a.sharding)

    return jax.tree.map(conv, abstract)


def _from_saveable(tree, abstract):
    """Inverse of ``_to_saveable`` given the abstract target (same structure, None holes)."""
    # None in the abstract state: a part left out of checkpoints (env states); None in the
    # restored tree: that part, or a zero-size array's hole
    is_none = lambda x: x is None
    flat_a, treedef = jax.tree.flatten(abstract, is_leaf=is_none)
    flat_t = jax.tree.leaves(tree, is_leaf=is_none)
    if len(flat_a) != len(flat_t):
        raise ValueError("checkpoint structure does not match the train state")

    def conv(x, a):
        if a is None:
            return None
        if _is_empty(a):  # (from a callback: also right for a mesh over several processes)
            return jax.make_array_from_callback(
                a.shape, a.sharding, lambda idx: np.zeros(a.shape, a.dtype)[idx]
            )
        if not _is_key(a):
            return x
        return jax.random.wrap_key_data(x, impl=getattr(a.dtype, "_impl", None))

    return jax.tree.unflatten(treedef, [conv(x, a) for x, a in zip(flat_t, flat_a)])


class CheckpointError(RuntimeError):
    """A checkpoint that is there but cannot be read (truncated, corrupt, half-written)."""


def _drop_closed_loop_errors(hook):
    """``hook`` (a sys.unraisablehook) without orbax's "Event loop is closed" leftovers."""
    def filtered(unraisable):
        e = unraisable.exc_value
        if not (isinstance(e, RuntimeError) and str(e) == "Event loop is closed"):
            hook(unraisable)
    filtered.drops_closed_loop_errors = True
    return filtered


def _quiet_closed_loop_errors() -> None:
    """After a failed read, orbax's background reads go on calling into a closed event
    loop, each printing a traceback that buries the error (~80 for one corrupt train
    state). Those, and only those, are dropped, by a filter in front of the process's
    unraisable hook, put there once (before the first read: some fire during it) and left."""
    if not getattr(sys.unraisablehook, "drops_closed_loop_errors", False):
        sys.unraisablehook = _drop_closed_loop_errors(sys.unraisablehook)


@contextlib.contextmanager
def _reading(where: str):
    """An orbax restore; its failure as a CheckpointError naming the checkpoint, with the
    first line of the reason (tensorstore's run to kilobytes of JSON spec)."""
    _quiet_closed_loop_errors()
    try:
        yield
    except Exception as e:  # noqa: BLE001 - orbax/tensorstore raise many kinds
        reason = (str(e).strip().splitlines() or [""])[0]
        if len(reason) > 300:
            reason = reason[:300] + " ..."
        raise CheckpointError(f"{where}: corrupt or unreadable checkpoint ({type(e).__name__}: "
                              f"{reason}); resume from an earlier one or start afresh") from e


def _manager(directory: str, cfg: TrainConfig | None = None) -> ocp.CheckpointManager:
    keep = cfg.keep_checkpoints if cfg is not None else None
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=cfg is not None)
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


def check_resume_config(saved: dict, cfg: TrainConfig, source: str) -> None:
    """Raise ConfigError naming the first field (other than RESUMABLE_FIELDS) that differs."""
    old, new = flatten(saved), flatten(to_dict(cfg))
    # a field added after the checkpoint was written: it trained with that field's default
    defaults = flatten(to_dict(TrainConfig()))
    for name in sorted(set(old) | set(new)):
        if name in RESUMABLE_FIELDS:
            continue
        a, b = old.get(name, defaults.get(name, "<absent>")), new.get(name, "<absent>")
        if a != b:
            raise ConfigError(
                f"{name}: cannot resume from {source}: checkpoint has {a!r}, config has {b!r} "
                f"(only {', '.join(RESUMABLE_FIELDS)} may change)"
            )


def _open_latest(run_dir: str) -> tuple[ocp.CheckpointManager, int, str]:
    """(manager, latest step, directory) of ``run_dir/checkpoints``; the caller closes it."""
    directory = os.path.join(run_dir, "checkpoints")
    if not os.path.isdir(directory):
        raise FileNotFoundError(f"no checkpoints to resume: {directory} does not exist")
    mngr = _manager(directory)
    step = mngr.latest_step()
    if step is None:
        mngr.close()
        raise FileNotFoundError(f"no checkpoints to resume in {directory}")
    return mngr, step, directory


def latest_checkpoint(run_dir: str) -> tuple[int, str]:
    """(update, directory) of the latest checkpoint under ``run_dir/checkpoints``."""
    mngr, step, directory = _open_latest(run_dir)
    mngr.close()
    return step, os.path.join(directory, str(step))


def _restore_config(mngr: ocp.CheckpointManager, step: int) -> dict:
    with _reading(f"{mngr.directory}/{step} (its config)"):
        config = mngr.restore(step, args=ocp.args.Composite(config=ocp.args.JsonRestore()))["config"]
    if not isinstance(config, dict):
        raise CheckpointError(f"{mngr.directory}/{step}: its config is {type(config).__name__}, "
                              "not a mapping: corrupt checkpoint")
    return config


def saved_config(run_dir: str) -> dict:
    """The config (a plain dict) stored with the latest checkpoint under ``run_dir``: what
    ``train --resume DIR`` continues when no ``--config`` is given."""
    mngr, step, _ = _open_latest(run_dir)
    try:
        return _restore_config(mngr, step)
    finally:
        mngr.close()


def restore_checkpoint(run_dir: str, cfg: TrainConfig, fns: TrainFns) -> TrainState:
    """Latest TrainState under ``run_dir/checkpoints``, placed on ``fns``' mesh.

    The restore target is the abstract state of *this* process's devices/shardings, so a
    checkpoint written on a GPU host restores on a CPU (and vice versa)."""
    mngr, step, directory = _open_latest(run_dir)
    try:
        check_resume_config(_restore_config(mngr, step), cfg, f"{directory}/{step}")
        abstract = _checkpointed(fns.abstract_state, cfg)
        target = _abstract_saveable(abstract)
        with _reading(f"{directory}/{step} (its train state)"):
            restored = mngr.restore(
                step, args=ocp.args.Composite(state=ocp.args.StandardRestore(target))
            )
    finally:
        mngr.close()
    ts = _from_saveable(restored["state"], abstract)
    if not cfg.checkpoint_env_state:  # episodes restart from fresh envs (not bit-exact)
        fresh = fns.init(jax.random.PRNGKey(cfg.seed + int(ts.update)))
        ts = ts.replace(env_state=fresh.env_state, episode_length=fresh.episode_length,
                        episode_return=fresh.episode_return)
    return ts


def _checkpointed(ts, cfg: TrainConfig):
    """The part of a TrainState written to checkpoints (env states only if configured)."""
    if cfg.checkpoint_env_state:
        return ts
    return ts.replace(env_state=None, episode_length=None, episode_return=None)


def _save(mngr: ocp.CheckpointManager, ts: TrainState, cfg: TrainConfig) -> None:
    step = int(ts.update)
    args = ocp.args.Composite(
        state=ocp.args.StandardSave(_to_saveable(_checkpointed(ts, cfg))),
        config=ocp.args.JsonSave(to_dict(cfg)),
    )
    mngr.save(step, args=args, force=True)


# ---------------------------------------------------------------------------------------
# Several processes (jax.distributed).

def check_distributed_flags(coordinator: str | None, num_processes: int | None,
                            process_id: int | None, auto: bool = False) -> bool:
    """Validate the multi-process flags; True if this run is distributed.

    Without ``auto`` (``--distributed``) it is all three of --coordinator, --num-processes,
    --process-id or none; with it, any of them given override what JAX detects. Raises
    ValueError naming the flag at fault."""
    given = {"--coordinator": coordinator, "--num-processes": num_processes,
             "--process-id": process_id}
    if not auto and any(v is not None for v in given.values()):
        missing = [k for k, v in given.items() if v is None]
        if missing:
            raise ValueError(
                f"{', '.join(missing)}: required with "
                f"{', '.join(k for k in given if k not in missing)} (give --coordinator "
                "HOST:PORT, --num-processes N and --process-id I together, or --distributed "
                "to let JAX detect them)"
            )
    if coordinator is not None:
        host, sep, port = coordinator.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"--coordinator: expected HOST:PORT (port 1-65535), got "
                             f"{coordinator!r}")
    if num_processes is not None and num_processes < 1:
        raise ValueError(f"--num-processes: must be at least 1, got {num_processes}")
    if process_id is not None:
        if process_id < 0:
            raise ValueError(f"--process-id: must be at least 0, got {process_id}")
        if num_processes is not None and process_id >= num_processes:
            raise ValueError(f"--process-id: must be below --num-processes {num_processes} "
                             f"(0..{num_processes - 1}), got {process_id}")
    return auto or coordinator is not None


def init_distributed(coordinator: str | None = None, num_processes: int | None = None,
                     process_id: int | None = None, auto: bool = False) -> bool:
    """``jax.distributed.initialize`` from the CLI flags (see ``check_distributed_flags``).

    Returns False (and does nothing) for a single-process run. Must run before anything
    uses JAX (this process's backend must not exist yet). CPU processes exchange data
    through gloo (``jax_cpu_collectives_implementation``, unless set otherwise already); GPU
    ones through NCCL. With explicit flags the cluster auto-detection is off, so under
    Slurm/Open MPI each process still sees all its host's devices (JAX_LOCAL_DEVICE_IDS, if
    set, restricts them)."""
    if not check_distributed_flags(coordinator, num_processes, process_id, auto):
        return False
    from jax._src import xla_bridge

    if xla_bridge.backends_are_initialized():
        raise RuntimeError(
            "jax.distributed.initialize must run before any JAX computation, but this "
            "process already started a JAX backend (something used JAX before dnpr train "
            "parsed its flags)"
        )
    if jax.config.jax_cpu_collectives_implementation is None:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    kwargs = {} if auto else {"cluster_detection_method": "deactivate"}
    try:
        jax.distributed.initialize(coordinator_address=coordinator,
                                   num_processes=num_processes, process_id=process_id,
                                   **kwargs)
    except ValueError as e:  # only --distributed leaves JAX something to find
        raise ValueError(
            f"--distributed: JAX could not detect the cluster ({e}); give --coordinator, "
            "--num-processes and --process-id"
        ) from e
    return True


# ---------------------------------------------------------------------------------------
# Driver.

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
    mngr = _manager(os.path.join(run_dir, "checkpoints"), cfg)
    steps_per_update = cfg.num_envs * cfg.ppo.horizon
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
                rows = []
                for i in range(n):
                    u = update + i + 1
                    row = {k: float(np.asarray(v)[i]) for k, v in metrics.items()}
                    row.update(update=u, env_steps=u * steps_per_update,
                               wall_time=toc - t0 + (log.wall_offset if log else 0.0))
                    rows.append(row)
                if log is not None:
                    log.write(rows)
                last_row = rows[-1]
                prev, update = update, update + n
                if update // cfg.checkpoint_every > prev // cfg.checkpoint_every:
                    _save(mngr, ts, cfg)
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
            _save(mngr, ts, cfg)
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
