"""Environments: the UR5e + tray reorientation MDP over MJX, and a toy task for the learner."""

from __future__ import annotations

from dnpr.config import EnvConfig, TrainConfig
from dnpr.envs.base import State
from dnpr.envs.physics import ObjectParams, make_params, sample_params
from dnpr.envs.reorient import ReorientEnv


def make(config: EnvConfig | TrainConfig | None = None) -> ReorientEnv:
    """The reorientation env for ``config`` (an EnvConfig, a TrainConfig, or defaults)."""
    if isinstance(config, TrainConfig):
        config = config.env
    if config is not None and not isinstance(config, EnvConfig):
        raise TypeError(f"make() takes an EnvConfig or TrainConfig, got {type(config).__name__}")
    return ReorientEnv(config)


__all__ = ["make", "ReorientEnv", "State", "ObjectParams", "make_params", "sample_params"]
