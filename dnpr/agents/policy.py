"""The deployable policy: actor parameters + actor-observation normalizer, and its export.

``Policy`` is a pytree (arrays are leaves; the architecture is static), so ``mean_action``
and ``sample_action`` can be jitted and vmapped. The export is a directory::

    PATH/policy.json   format tag, config dict, obs/action sizes, array manifest
    PATH/arrays.npz    actor parameters ("params/..."), normalizer ("obs_stats/...")

Plain numpy + JSON: it restores on any machine (a CPU-only laptop included) with no device or
sharding assumptions, and every failure names the file at fault.
"""

from __future__ import annotations

import hashlib
import json
import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct, traverse_util

from dnpr.agents import normalization
from dnpr.agents.networks import Actor, gaussian_log_prob
from dnpr.config import ConfigError, TrainConfig, from_dict, to_dict
from dnpr.files import atomic_write, read_npz

FORMAT = "dnpr-policy"
VERSION = 1
_JSON, _NPZ = "policy.json", "arrays.npz"


class PolicyLoadError(RuntimeError):
    """A policy export is missing, corrupt, or does not match the expected network."""


@struct.dataclass
class Policy:
    """actor_params: Flax variables of ``Actor``; obs_stats: ``RunningStats`` [O_actor]."""

    actor_params: Any
    obs_stats: normalization.RunningStats
    action_size: int = struct.field(pytree_node=False)
    hidden: tuple[int, ...] = struct.field(pytree_node=False)
    activation: str = struct.field(pytree_node=False)
    min_log_std: float | None = struct.field(pytree_node=False, default=None)

    @property
    def module(self) -> Actor:
        return Actor(self.hidden, self.activation, self.action_size,
                     min_log_std=self.min_log_std)

    def distribution(self, obs_actor: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Raw actor obs [..., O] -> (mean, log_std) [..., A] of the Gaussian."""
        obs = normalization.normalize(self.obs_stats, obs_actor, clip=normalization.OBS_CLIP)
        return self.module.apply(self.actor_params, obs)

    def mean_action(self, obs_actor: jax.Array) -> jax.Array:
        """Deterministic action [..., A] in [-1, 1] for raw actor obs [..., O] ([O] or [B, O])."""
        mean, _ = self.distribution(obs_actor)
        return jnp.clip(mean, -1.0, 1.0)

    def sample_action(self, key: jax.Array, obs_actor: jax.Array) -> jax.Array:
        """Stochastic action [..., A], clipped to [-1, 1] as the env would."""
        mean, log_std = self.distribution(obs_actor)
        return jnp.clip(mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape), -1.0, 1.0)

    def log_prob(self, obs_actor: jax.Array, action: jax.Array) -> jax.Array:
        """log pi(action | obs) [...] of an unclipped action."""
        mean, log_std = self.distribution(obs_actor)
        return gaussian_log_prob(action, mean, log_std)


def make_policy(ppo_cfg, action_size: int, actor_params, obs_stats) -> Policy:
    return Policy(
        actor_params=actor_params,
        obs_stats=obs_stats,
        action_size=int(action_size),
        hidden=tuple(int(h) for h in ppo_cfg.actor_hidden),
        activation=str(ppo_cfg.activation),
        min_log_std=ppo_cfg.min_log_std,
    )


def _flat_arrays(policy: Policy) -> dict[str, np.ndarray]:
    flat = traverse_util.flatten_dict(jax.device_get(policy.actor_params), sep="/")
    out = {f"params/{k}": np.asarray(v) for k, v in flat.items()}
    for name in ("mean", "var", "count"):
        out[f"obs_stats/{name}"] = np.asarray(jax.device_get(getattr(policy.obs_stats, name)))
    return out


def fingerprint(policy: Policy) -> str:
    """A short hash of the policy's arrays (names, shapes, dtypes and values): what ties an
    evaluation's JSON to the arrays it evaluated. The same for a policy and its reloaded
    export, whichever machine wrote it."""
    h = hashlib.sha256()
    for name, a in sorted(_flat_arrays(policy).items()):
        a = np.ascontiguousarray(a)
        h.update(f"{name}:{a.shape}:{a.dtype};".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def save_policy(path: str, policy: Policy, cfg: TrainConfig) -> str:
    """Write the export to directory ``path`` (created; files replaced atomically)."""
    os.makedirs(path, exist_ok=True)
    arrays = _flat_arrays(policy)
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "action_size": policy.action_size,
        "obs_size": int(policy.obs_stats.mean.shape[-1]),
        "config": to_dict(cfg),
        "arrays": {k: [list(v.shape), str(v.dtype)] for k, v in arrays.items()},
    }
    # Written whole then renamed, so a crash never leaves a half-written export.
    def write_npz(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)

    def write_json(tmp):
        with open(tmp, "w") as f:
            json.dump(meta, f, indent=1)

    atomic_write(os.path.join(path, _NPZ), write_npz)
    atomic_write(os.path.join(path, _JSON), write_json)
    return path


def _not_an_export(path: str) -> str:
    """What ``path`` is instead of a policy export directory, with the path meant."""
    if os.path.isfile(path):
        return (f"{path} is a file: give the policy or bank directory that holds it "
                f"({os.path.dirname(path) or '.'})")
    if os.path.isfile(os.path.join(path, "policy", _JSON)):
        return (f"{path} is a training run directory: its policy export is "
                f"{os.path.join(path, 'policy')} (`dnpr ship --route` takes the run itself)")
    return f"policy export not found: {os.path.join(path, _JSON)} is missing"


def _read_meta(path: str) -> dict:
    file = os.path.join(path, _JSON)
    if not os.path.isfile(file):
        raise FileNotFoundError(_not_an_export(path))
    try:
        with open(file) as f:
            meta = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise PolicyLoadError(f"{file}: corrupt policy metadata ({e})") from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise PolicyLoadError(f"{file}: not a {FORMAT} export")
    if meta.get("version") != VERSION:
        raise PolicyLoadError(f"{file}: version {meta.get('version')} != supported {VERSION}")
    return meta


def _read_arrays(path: str) -> dict[str, np.ndarray]:
    file = os.path.join(path, _NPZ)
    if not os.path.isfile(file):
        raise FileNotFoundError(f"policy export not found: {file} is missing")
    return read_npz(file, "the policy's arrays (corrupt?)", PolicyLoadError)


def _check_expected(path: str, saved: TrainConfig, meta: dict, expected: TrainConfig | None,
                    obs_size: int | None, action_size: int | None) -> None:
    """Raise naming the first network field where the export differs from expectations."""
    checks = []
    if expected is not None:
        for name in ("actor_hidden", "activation"):
            checks.append((f"ppo.{name}", getattr(saved.ppo, name), getattr(expected.ppo, name)))
    if obs_size is not None:
        checks.append(("observation_size['actor']", meta["obs_size"], int(obs_size)))
    if action_size is not None:
        checks.append(("action_size", meta["action_size"], int(action_size)))
    for field, got, want in checks:
        if got != want:
            raise PolicyLoadError(
                f"{path}: network mismatch in {field}: saved {got!r}, expected {want!r}"
            )


def load_policy(
    path: str,
    cfg: TrainConfig | None = None,
    obs_size: int | None = None,
    action_size: int | None = None,
) -> tuple[Policy, TrainConfig]:
    """Read an export; returns ``(policy, saved_config)`` with arrays on the default device.

    Optional ``cfg``/``obs_size``/``action_size`` state what the caller expects; any network
    difference raises ``PolicyLoadError`` naming the field. Missing files raise
    ``FileNotFoundError`` and corrupt ones ``PolicyLoadError``, both naming the path.
    """
    path = os.fspath(path)
    meta = _read_meta(path)
    json_file = os.path.join(path, _JSON)
    try:
        saved = from_dict(meta["config"])
        n_act, n_obs = int(meta["action_size"]), int(meta["obs_size"])
    except (ConfigError, KeyError, TypeError, ValueError) as e:
        raise PolicyLoadError(f"{json_file}: bad config in policy metadata ({e})") from e
    _check_expected(path, saved, meta, cfg, obs_size, action_size)

    arrays = _read_arrays(path)
    npz_file = os.path.join(path, _NPZ)
    # The architecture the saved config describes: every array must match it exactly.
    actor = Actor(tuple(saved.ppo.actor_hidden), saved.ppo.activation, n_act)
    shapes = jax.eval_shape(actor.init, jax.random.PRNGKey(0), jnp.zeros((1, n_obs)))
    want = {f"params/{k}": v for k, v in traverse_util.flatten_dict(shapes, sep="/").items()}
    for name in ("mean", "var"):
        want[f"obs_stats/{name}"] = jax.ShapeDtypeStruct((n_obs,), jnp.float32)
    want["obs_stats/count"] = jax.ShapeDtypeStruct((), jnp.float32)
    for key, spec in want.items():
        if key not in arrays:
            raise PolicyLoadError(f"{npz_file}: array '{key}' missing (network config mismatch?)")
        if tuple(arrays[key].shape) != tuple(spec.shape):
            raise PolicyLoadError(
                f"{npz_file}: array '{key}' has shape {arrays[key].shape}, the saved config "
                f"(ppo.actor_hidden={saved.ppo.actor_hidden}) needs {tuple(spec.shape)}"
            )
        if not np.all(np.isfinite(arrays[key])):
            raise PolicyLoadError(f"{npz_file}: array '{key}' holds NaN or inf (corrupt export)")
    extra = sorted(set(arrays) - set(want))
    if extra:
        raise PolicyLoadError(f"{npz_file}: unexpected arrays {extra} (network config mismatch?)")

    params = traverse_util.unflatten_dict({
        tuple(k.split("/")[1:]): jnp.asarray(v)
        for k, v in arrays.items() if k.startswith("params/")
    })
    stats = normalization.RunningStats(
        mean=jnp.asarray(arrays["obs_stats/mean"], jnp.float32),
        var=jnp.asarray(arrays["obs_stats/var"], jnp.float32),
        count=jnp.asarray(arrays["obs_stats/count"], jnp.float32),
    )
    return make_policy(saved.ppo, n_act, params, stats), saved
