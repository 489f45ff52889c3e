"""Config fragments: identified parameters as YAML that training and simulation load.

A fragment is a partial TrainConfig mapping, e.g. ``env: {kp: [...], kd: [...]}``. Three
ways to use one:

- ``load_config("gains.yaml")``: it is a valid config on its own (defaults elsewhere);
- ``load_config("configs/gpu.yaml", fragment_overrides("gains.yaml"))``: ``load_config``
  does not merge two files, but it takes ``key=value`` overrides, which is what this gives
  (on the command line: ``python -m dnpr train --config configs/gpu.yaml env.kp=[...]``);
- ``apply_fragment(cfg, "gains.yaml")``: an EnvConfig or TrainConfig with the fragment's
  fields replaced (``dataclasses.replace``), validated by ``dnpr.config``.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Mapping

import numpy as np

from dnpr.config import ConfigError, EnvConfig, TrainConfig, from_dict, read_yaml


def write_fragment(path: str, kp, kd, comment: str = "") -> str:
    """Write ``env: {kp: [6], kd: [6]}`` (with a comment line) to ``path``."""
    fmt = lambda v: "[" + ", ".join(f"{float(x):.6g}" for x in np.ravel(v)) + "]"
    text = (f"# dnpr.sysid.identify_gains{': ' + comment if comment else ''}\n"
            f"env:\n  kp: {fmt(kp)}\n  kd: {fmt(kd)}\n")
    with open(path, "w") as f:
        f.write(text)
    return path


def read_fragment(fragment) -> dict:
    """A fragment path or mapping -> the validated mapping ``{"env": {...}}``."""
    if isinstance(fragment, (str, os.PathLike)):
        data = read_yaml(fragment)
        where = os.fspath(fragment)
    else:
        data, where = dict(fragment), "fragment"
    if (not isinstance(data, Mapping) or set(data) - {"env"}
            or not isinstance(data.get("env"), Mapping)):
        raise ConfigError(f"{where}: a sysid fragment holds one mapping 'env', got {data!r}")
    from_dict(data)  # names and types checked by the config loader (ConfigError)
    return {"env": dict(data["env"])}


def apply_fragment(cfg: EnvConfig | TrainConfig, fragment) -> EnvConfig | TrainConfig:
    """cfg with the fragment's env fields replaced; returns the same type as cfg."""
    data = read_fragment(fragment)
    parsed = from_dict(data).env
    fields = {k: getattr(parsed, k) for k in data["env"]}
    if isinstance(cfg, TrainConfig):
        return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, **fields))
    if isinstance(cfg, EnvConfig):
        return dataclasses.replace(cfg, **fields)
    raise TypeError(f"apply_fragment takes an EnvConfig or TrainConfig, got {type(cfg).__name__}")


def fragment_overrides(fragment) -> list[str]:
    """``["env.kp=[...]", "env.kd=[...]"]`` for ``load_config(path, overrides)``."""
    data = read_fragment(fragment)
    return [f"env.{k}={json.dumps(v)}" for k, v in data["env"].items()]
