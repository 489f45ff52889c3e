"""What a replay accepts: a Plan, an Outcome, a (plan, outcome) pair or a plan file, checked.

``resolve`` turns any accepted source into (plan or None, outcome or None) and raises a
ValueError naming what is wrong (the package docstring lists the sources).
"""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np

from dnpr import targets
from dnpr.envs.physics import get_scene
from dnpr.planning.plans import Plan
from dnpr.planning.policies import env_of, shipped_env_config
from dnpr.planning.simulate import Outcome, turned_on_tray
from dnpr.robot.objects import ObjectModel


def scene_for(plan=None):
    """The scene of ``plan``'s env (``policies.env_of``: its base, home and target frame;
    no plan: the shipped policy's), as ``simulate``'s, with its arm (``EnvConfig.arm``: a
    prescribed tray's plan is drawn on the arm whose joints it plans)."""
    cfg = shipped_env_config() if plan is None else env_of(plan)
    return get_scene(dataclasses.replace(cfg, arm="pd"))


def scene_model(plan=None):
    return scene_for(plan).mj_model


def goal_rotations(target, tray_rot, plan=None) -> np.ndarray:
    """The goal orientation [..., 3, 3] for the tray rotations ``tray_rot`` [..., 3, 3], as
    the success test has it (``simulate.turned_on_tray``): the box's start on the tray
    turned by the target's rotation in the tray's frame, in every env (a 'world'-frame
    env's box starts aligned with the base, so its start on the tray depends on q5)."""
    scene = scene_for(plan)
    R_tray0 = scene.home_tray_pose(0.0 if plan is None else plan.q5)[1]
    R_box0 = scene.target_frame(R_tray0) @ scene.start_axes()
    R_tray = np.asarray(tray_rot, np.float32)
    R_goal = turned_on_tray(targets.target_index(target), R_box0, R_tray0, R_tray)
    return np.asarray(R_goal, float)


def _finite(name, x):
    x = np.asarray(x, float)
    if not np.all(np.isfinite(x)):
        bad = np.argwhere(~np.isfinite(x.reshape(x.shape[0], -1)))[0, 0] if x.ndim else 0
        raise ValueError(f"{name} contains NaN or inf (first at row {bad}): "
                         "a diverged simulation or a corrupt plan cannot be replayed")
    return x


def _check_plan(plan):
    """A Plan checks its shapes, step and target when built (``Plan.__post_init__``); a
    NaN, which a plan may hold (a diverged policy), cannot be replayed."""
    for k in ("q", "qd", "qdd"):
        _finite(f"plan.{k}", getattr(plan, k))


def _check_outcome(outcome):
    shapes = {k: np.shape(getattr(outcome, k)) for k in ("q", "box_pos", "box_rot", "tray_pos", "tray_rot")}
    n = shapes["q"][0] if len(shapes["q"]) == 2 else -1
    want = {"q": (n, 6), "box_pos": (n, 3), "box_rot": (n, 3, 3), "tray_pos": (n, 3), "tray_rot": (n, 3, 3)}
    if n < 2 or shapes != want:
        batched = len(shapes["q"]) == 3
        raise ValueError(
            "outcome arrays have shapes " + ", ".join(f"{k} {v}" for k, v in shapes.items())
            + "; expected one unbatched Outcome with q [T+1, 6], box_pos [T+1, 3], box_rot [T+1, 3, 3]"
            + (" (a batched Outcome: pick one with jax.tree.map(lambda x: x[i], outcome))" if batched else ""))
    for k in want:
        _finite(f"outcome.{k}", getattr(outcome, k))


def resolve_source(source, plan=None):
    """(plan or None, outcome or None) from any accepted source; raises on bad input."""
    outcome = None
    if isinstance(source, (str, os.PathLike)):
        source = Plan.load(os.fspath(source))  # FileNotFoundError / ValueError naming the file
    if isinstance(source, (tuple, list)):
        if len(source) != 2:
            raise ValueError(f"a pair (plan, outcome) has two items, got {len(source)}")
        plans = [x for x in source if isinstance(x, Plan)]
        outs = [x for x in source if isinstance(x, Outcome)]
        if len(plans) != 1 or len(outs) != 1:
            raise ValueError("a pair must hold one dnpr Plan and one Outcome, got "
                             f"({type(source[0]).__name__}, {type(source[1]).__name__})")
        if plan is not None and plan is not plans[0]:
            raise ValueError("got a (plan, outcome) pair and a different plan=")
        plan, outcome = plans[0], outs[0]
    elif isinstance(source, Plan):
        if plan is not None and plan is not source:
            raise ValueError("got a Plan to replay and a different plan=")
        plan = source
    elif isinstance(source, Outcome):
        outcome = source
    else:
        raise ValueError(
            f"cannot replay a {type(source).__name__}: pass a dnpr Plan, an Outcome (with "
            "plan= the Plan it came from), a (plan, outcome) pair, or a plan .npz path")
    if plan is not None and not isinstance(plan, Plan):
        raise ValueError(f"plan= must be a dnpr Plan, got {type(plan).__name__}")
    if plan is not None:
        _check_plan(plan)
    if outcome is not None:
        _check_outcome(outcome)
        if plan is not None and np.shape(outcome.q)[0] != np.shape(plan.q)[0]:
            raise ValueError(f"the outcome has {np.shape(outcome.q)[0]} knots but the plan "
                             f"{np.shape(plan.q)[0]}: not the plan this outcome came from")
    return plan, outcome


def warn_no_plan(plan, true_object=None):
    if plan is None:
        size = "the model's default size" if true_object is None else "true_object's size"
        warnings.warn(f"an Outcome without plan=: the box is drawn at {size} and the target "
                      "ghost is left out (pass plan= the Plan it came from)", stacklevel=3)


def check_until(until):
    if until is not None and not (np.isfinite(until) and until >= 0):
        raise ValueError(f"until must be a plan time >= 0 [s], got {until}")


def drawn_box_size(plan, true_object):
    """Full edges [3] of the box to draw, or None for the model's default."""
    if true_object is not None:
        if not isinstance(true_object, ObjectModel):
            raise ValueError(f"true_object= must be a dnpr ObjectModel, got {type(true_object).__name__}")
        return np.asarray(true_object.size, float)
    return None if plan is None else np.asarray(plan.object.size, float)
