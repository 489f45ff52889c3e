"""PPO training driver, by concern: ``builder`` (``make_train``: the PPO steps of
``dnpr.agents.ppo`` assembled into a run's jitted functions), ``loop`` (``run``: jitted
chunks, metrics.csv, progress, policy export), ``checkpoints`` (orbax checkpoints, resume,
``RESUMABLE_FIELDS``) and ``distributed`` (several processes). The command line is
``dnpr.cli.train``."""

from dnpr.agents.ppo import TrainState
from dnpr.training.builder import TrainFns, default_mesh, make_train
from dnpr.training.checkpoints import (RESUMABLE_FIELDS, CheckpointError, check_resume_config,
                                       latest_checkpoint, restore_checkpoint, saved_config)
from dnpr.training.distributed import check_distributed_flags, init_distributed
from dnpr.training.loop import run

__all__ = ["TrainState", "make_train", "run", "restore_checkpoint", "saved_config",
           "latest_checkpoint", "check_resume_config", "check_distributed_flags",
           "init_distributed", "CheckpointError", "RESUMABLE_FIELDS"]
