"""Checkpoints and resume: orbax CheckpointManager under RUN_DIR/checkpoints ({state: the
full TrainState, config: dict}), restored on any machine, and the fields a resumed run may
change."""

from __future__ import annotations

import contextlib
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from dnpr.agents.ppo import TrainState
from dnpr.envs.base import Signals
from dnpr.envs.reorient import ACTOR_OBS, START_OBS
from dnpr.training.builder import TrainFns
from dnpr.config import ConfigError, TrainConfig, flatten, resumable_fields, to_dict


RESUMABLE_FIELDS = resumable_fields()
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
        impl = jax.random.key_impl(jnp.zeros((), a.dtype))  # the target's PRNG (public API)
        return jax.random.wrap_key_data(x, impl=impl)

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


def checkpoint_manager(directory: str, cfg: TrainConfig | None = None) -> ocp.CheckpointManager:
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
    mngr = checkpoint_manager(directory)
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
    checkpoint written on a GPU host restores on a CPU (and vice versa). A run that turns
    ``env.observe_start`` on continues a checkpoint without it through ``_widened``."""
    mngr, step, directory = _open_latest(run_dir)
    where = f"{directory}/{step}"
    try:
        saved = _restore_config(mngr, step)
        check_resume_config(saved, cfg, where)
        widen = _observes_start(saved, cfg, where)
        abstract = _checkpointed(fns.abstract_state, cfg)
        stored = _narrowed(abstract) if widen else abstract
        target = _abstract_saveable(stored)
        with _reading(f"{where} (its train state)"):
            restored = mngr.restore(
                step, args=ocp.args.Composite(state=ocp.args.StandardRestore(target))
            )
    finally:
        mngr.close()
    restored = _from_saveable(restored["state"], stored)
    ts = _from_stored(_widened(restored, abstract) if widen else restored)
    if widen or not cfg.checkpoint_env_state:  # episodes restart from fresh envs
        fresh = fns.init(jax.random.PRNGKey(cfg.seed + int(ts.update)))
        ts = ts.replace(env_state=fresh.env_state, episode_length=fresh.episode_length,
                        episode_return=fresh.episode_return)
    return ts


# A run continued with ``env.observe_start`` turned on: the checkpoint's arrays that see
# the actor's observation are START_OBS entries narrower, at index ACTOR_OBS (the actor's
# observation ends there, the critic's begins with it). They widen with zero weights, zero
# Adam moments and unit-variance, zero-mean observation statistics, so the policy acts as
# it did until training moves the new weights; episodes restart from fresh envs.

def _observes_start(saved: dict, cfg: TrainConfig, where: str) -> bool:
    """Whether restoring ``saved``'s checkpoint into ``cfg`` widens it (observe_start
    turned on); turning it off, which would drop what the policy learned from, is refused."""
    before = bool(saved.get("env", {}).get("observe_start", False))
    if before and not cfg.env.observe_start:
        raise ConfigError(f"env.observe_start: cannot resume from {where} without it: its "
                          "policy observes the box's start (train a run without it afresh)")
    return cfg.env.observe_start and not before


def _keys(path) -> list[str]:
    """A pytree key path as plain names (dict keys, attribute names, indices)."""
    return [str(getattr(k, "key", getattr(k, "name", getattr(k, "idx", k)))) for k in path]


def _start_axis(path, leaf) -> int | None:
    """The axis of a checkpointed leaf that spans the actor's (or critic's) observation,
    or None: the first layers' kernels (and their Adam moments), the observation
    statistics, and an env state's observations (its last axis)."""
    keys = _keys(path)
    if keys[0] in ("actor_stats", "critic_stats") and keys[-1] in ("mean", "var"):
        return 0
    if keys[0] in ("params", "opt_state") and "Dense_0" in keys and keys[-1] == "kernel":
        return 0
    if keys[0] == "env_state" and any("obs" in k for k in keys) and keys[-1] in (
            "actor", "critic"):
        return leaf.ndim - 1
    return None


def _narrowed(abstract: dict) -> dict:
    """The abstract checkpointed state as a run without ``observe_start`` wrote it."""
    def narrow(path, a):
        axis = None if a is None else _start_axis(path, a)
        if axis is None:
            return a
        shape = list(a.shape)
        shape[axis] -= START_OBS
        return jax.ShapeDtypeStruct(tuple(shape), a.dtype, sharding=a.sharding)

    return jax.tree_util.tree_map_with_path(narrow, abstract, is_leaf=lambda x: x is None)


def _widened(stored: dict, abstract: dict) -> dict:
    """``stored`` (restored into ``_narrowed(abstract)``) with the start's entries added."""
    def widen(path, x, a):
        axis = None if x is None else _start_axis(path, x)
        if axis is None:
            return x
        fill = 1.0 if _keys(path)[-1] == "var" else 0.0
        pad = list(x.shape)
        pad[axis] = START_OBS
        wide = jnp.concatenate([jax.lax.slice_in_dim(x, 0, ACTOR_OBS, axis=axis),
                                jnp.full(pad, fill, x.dtype),
                                jax.lax.slice_in_dim(x, ACTOR_OBS, x.shape[axis], axis=axis)],
                               axis=axis)
        return jax.device_put(wide, a.sharding)

    return jax.tree_util.tree_map_with_path(widen, stored, abstract,
                                            is_leaf=lambda x: x is None)


def _checkpointed(ts, cfg: TrainConfig) -> dict:
    """What a checkpoint holds of a TrainState (concrete or abstract): its fields by name,
    env states only if configured, the batch signals packed under ``reg_scale``
    (``Signals.pack``: every checkpoint's layout, written before the signals were typed)."""
    if not cfg.checkpoint_env_state:
        ts = ts.replace(env_state=None, episode_length=None, episode_return=None)
    stored = {name: getattr(ts, name) for name in ts.__dataclass_fields__ if name != "signals"}
    sig = ts.signals
    if isinstance(sig.scale, jax.ShapeDtypeStruct):  # an abstract state: the packed shape
        packed = jax.eval_shape(Signals.pack, sig)
        packed = jax.ShapeDtypeStruct(packed.shape, packed.dtype, sharding=sig.scale.sharding)
    else:
        packed = sig.pack()
    return {**stored, "reg_scale": packed}


def _from_stored(stored: dict) -> TrainState:
    """Inverse of ``_checkpointed`` (parts left out stay None)."""
    stored = dict(stored)
    return TrainState(signals=Signals.unpack(stored.pop("reg_scale")), **stored)


def save_checkpoint(mngr: ocp.CheckpointManager, ts: TrainState, cfg: TrainConfig) -> None:
    step = int(ts.update)
    args = ocp.args.Composite(
        state=ocp.args.StandardSave(_to_saveable(_checkpointed(ts, cfg))),
        config=ocp.args.JsonSave(to_dict(cfg)),
    )
    mngr.save(step, args=args, force=True)
