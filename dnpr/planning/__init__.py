"""Offline planning: plan (scan of the actor), simulate (open-loop MJX), export."""

from dnpr.planning.api import Outcome, Plan, UnsolvedTargetWarning, load_policy, plan, simulate
from dnpr.planning.policies import Bank, load_bank
from dnpr.robot.export import LimitError
from dnpr.robot.objects import ExtrapolationWarning, ObjectModel

__all__ = ["ObjectModel", "Plan", "Outcome", "plan", "simulate", "load_policy", "load_bank", "Bank",
           "LimitError",
           "ExtrapolationWarning", "UnsolvedTargetWarning"]
