"""PPO agent: networks, observation/value normalization, GAE, losses, exported policy."""

from dnpr.agents.gae import gae
from dnpr.agents.losses import Batch, ppo_loss, ppo_loss_terms
from dnpr.agents.networks import Networks, Params, make_networks
from dnpr.agents.normalization import RunningStats
from dnpr.agents.policy import Policy, PolicyLoadError, load_policy, save_policy

__all__ = [
    "Batch",
    "Networks",
    "Params",
    "Policy",
    "PolicyLoadError",
    "RunningStats",
    "gae",
    "load_policy",
    "make_networks",
    "ppo_loss",
    "ppo_loss_terms",
    "save_policy",
]
