"""Reward terms and the success test of the reorientation MDP, as pure functions.

Two variants (``RewardConfig.variant``), each a dict of named raw terms that the env logs
as metrics:

- ``paper``: Table III, weighted by ``RewardConfig``; the regularization penalties are
  scaled by the batch's mean success kernel (paper III-A-4).
- ``authors``: the reward of the authors' code (shared/reference/authors-implementation.md)
  with its fixed constants and its curriculum s on the batch's mean episode step.

Both read the box's orientation relative to the target frame K (``Scene.target_frame``):
the goal is K R_target (``Scene.goal_rotation``), r_Rot's axis is K U, and success compares
the box's z and y axes with the goal's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

PAPER_TERMS = ("live", "ori", "rot", "pos", "success", "touchdown")
PAPER_PENALTIES = ("joint_pos", "joint_vel", "action", "action_rate")
AUTHORS_TERMS = ("live", "rho", "joint_pos", "joint_pos_success", "pos", "rot", "ori",
                 "success", "penalty", "touchdown")
DIAGNOSTICS = ("is_success", "ori_similarity", "distance", "reg_signal", "episode_step")

# the authors' constants (their code, not the paper's Table III)
AUTHORS_KERNEL_WIDTH = 0.05  # K(x) = sech(x / 0.05)
AUTHORS_POS_SCALE = 0.2  # (1 - d_xy / 0.2)
AUTHORS_CURRICULUM_FLOOR = 0.1  # s = 0.1 + 0.9 min(1, 1.1 mean_step / (episode_length / 2))
AUTHORS_CURRICULUM_GAIN = 1.1


def kernel(x, a, b):
    """Logistic kernel K(x) = 1 / (exp(a x) + b + exp(-a x)) (paper, after Allshire et al.)."""
    ax = jnp.clip(a * x, -50.0, 50.0)
    return 1.0 / (jnp.exp(ax) + b + jnp.exp(-ax))


def sech_kernel(x, width=AUTHORS_KERNEL_WIDTH):
    """The authors' kernel sech(x / width), 1 at 0."""
    return 1.0 / jnp.cosh(jnp.clip(x / width, -50.0, 50.0))


def orientation_reward(R_obj, R_goal):
    """r_Ori = sum of per-axis cosine similarities = trace(R_obj^T R_goal), in [-1, 3]."""
    return jnp.sum(R_obj * R_goal, axis=(-2, -1))


def rotation_reward(R_obj, R_prev, axis, columns=(1.0, 1.0, 1.0)):
    """r_Rot = sum_i w_i (R_t[:, i] x R_{t-1}[:, i]) . U: ~ 2 x (angle turned about -U) with
    all three columns; ``columns`` weights the box axes (the authors sum only those
    perpendicular to U)."""
    w = jnp.asarray(columns, R_obj.dtype)
    per_axis = jnp.sum(jnp.cross(R_obj, R_prev, axis=-2) * axis[..., :, None], axis=-2)
    return jnp.sum(per_axis * w, -1)


def perpendicular_columns(U_box):
    """1 for the box axes perpendicular to ``U_box`` [3] (U on the box's start axes), else 0."""
    return (jnp.abs(U_box) < 0.5).astype(jnp.float32)


def geodesic_angle(R_a, R_b):
    """The angle [rad] of the rotation between two orientations [.., 3, 3]."""
    cos = jnp.clip((orientation_reward(R_a, R_b) - 1.0) / 2.0, -1.0, 1.0)
    return jnp.arccos(cos)


def resting_offset(R_obj, size, normal):
    """Half-extent of the box along ``normal``: its centre's height when lying on the tray."""
    return 0.5 * jnp.sum(jnp.abs(normal @ R_obj) * size, -1)


def success_measures(rc, R_goal, size, R_obj, p_obj, p_ee, R_ee):
    """The success test against the goal orientation ``R_goal`` [3, 3]
    (``Scene.goal_rotation``: the target in the target frame): a dict of scalars.

    ``r_ori`` = trace(R_obj^T R_goal); ``cos_z``, ``cos_y``: cosines between the box's z and
    y axes and the goal's; ``d_p``: the distance of the box centre
    from where it would rest, centred, on the tray in its current orientation (tray top +
    half-extent along the tray normal); ``alpha``: cos_z and cos_y above
    ``rc.axis_cos_threshold`` and d_p below ``rc.dist_threshold``.
    """
    cos_z = jnp.dot(R_obj[:, 2], R_goal[:, 2])
    cos_y = jnp.dot(R_obj[:, 1], R_goal[:, 1])
    normal = R_ee[:, 2]
    d_p = jnp.linalg.norm(p_obj - (p_ee + normal * resting_offset(R_obj, size, normal)))
    th = rc.axis_cos_threshold
    alpha = (cos_z > th) & (cos_y > th) & (d_p < rc.dist_threshold)
    return {"r_ori": orientation_reward(R_obj, R_goal), "cos_z": cos_z, "cos_y": cos_y,
            "d_p": d_p, "alpha": alpha}


class RewardInputs(NamedTuple):
    """What one env's step gives its reward, by name (each variant reads what it needs).

    s: ``success_measures``. U: r_Rot's axis in the world (the target frame's U); U_box: U
    on the box's start axes. R_target: the target applied to the box's start, fixed in
    the world (the authors' theta_err). R_o, R_prev: the box's rotation now and one step
    before; p_o, p_ee: box and tray centres. q, qd: the planned joints and velocities;
    q_meas: the simulated joints; q0: home. qdd, qdd_prev: joint accelerations now and
    before; a, a_prev: the same as normalized actions. rho: this env's penalty scale from
    the batch signals (the authors' mean success signal; 1 outside training);
    curriculum: the authors' factor s (1 when done or outside training). touchdown: the
    box's approach speed toward the tray where a contact began within the step [m/s],
    else 0 (computed only with ``RewardConfig.touchdown`` > 0).
    """

    s: dict
    U: jax.Array
    U_box: jax.Array
    R_target: jax.Array
    R_o: jax.Array
    R_prev: jax.Array
    p_o: jax.Array
    p_ee: jax.Array
    q: jax.Array
    qd: jax.Array
    q_meas: jax.Array
    q0: jax.Array
    qdd: jax.Array
    qdd_prev: jax.Array
    a: jax.Array
    a_prev: jax.Array
    rho: jax.Array
    curriculum: jax.Array
    touchdown: jax.Array


def paper_terms(rc, x: RewardInputs) -> dict:
    """Raw Table III terms (``RewardConfig`` weighs them in ``paper_total``)."""
    s = x.s
    alpha = s["alpha"].astype(jnp.float32)
    dist_xy = jnp.linalg.norm((x.p_o - x.p_ee)[:2])
    succ = alpha * kernel(3.0 - s["r_ori"], rc.kernel_a, rc.kernel_b) * kernel(
        dist_xy, rc.kernel_a, rc.kernel_b)
    return {
        "live": jnp.ones(()),
        "ori": s["r_ori"],
        "rot": rotation_reward(x.R_o, x.R_prev, x.U),
        "pos": -dist_xy,
        "success": succ,
        "touchdown": -x.touchdown,
        "joint_pos": -jnp.linalg.norm(x.q - x.q0),
        "joint_vel": -jnp.linalg.norm(x.qd),
        "action": -jnp.linalg.norm(x.a),
        "action_rate": -jnp.linalg.norm(x.a - x.a_prev),
        "reg_signal": succ * (2.0 + rc.kernel_b) ** 2,  # success kernel scaled to [0, 1]
    }


ABLATED_TERMS = {  # a Fig. 3 ablation (config.ABLATABLE) -> the terms it removes, per variant
    "paper": {"live": ("live",), "ori": ("ori",), "rot": ("rot",), "success": ("success",),
              "pos": ("pos",)},
    # the authors' code: r_L is its constant 2; R_Ori its (pi - theta_err) term; r_Rot its
    # rotation term on the axes perpendicular to U; r_Succ its success term and the
    # success-gated joint term (20 s alpha (1 - |q - q0|_1)), both zero unless alpha; r_p its
    # (1 - d_xy / 0.2) term. The batch bonus 10 rho, the joint term and the penalty stay.
    "authors": {"live": ("live",), "ori": ("ori",), "rot": ("rot",),
                "success": ("success", "joint_pos_success"), "pos": ("pos",)},
}


def kept_terms(rc, names) -> tuple[str, ...]:
    """``names`` less those ``rc.ablate`` switches off (``ABLATED_TERMS``)."""
    off = {t for a in rc.ablate for t in ABLATED_TERMS[rc.variant][a]}
    return tuple(n for n in names if n not in off)


def paper_total(rc, terms, penalty_scale):
    """Table III's weighted sum, the penalties times ``penalty_scale`` (III-A-4)."""
    total = 0.0
    for name in kept_terms(rc, PAPER_TERMS):
        total = total + getattr(rc, name) * terms[name]
    for name in PAPER_PENALTIES:
        total = total + penalty_scale * getattr(rc, name) * terms[name]
    return total


def curriculum(mean_step, episode_length):
    """The authors' s = 0.1 + 0.9 min(1, 1.1 mean_step / (episode_length / 2)): rewards
    other than the live one are scaled down while episodes are short (boxes dropped)."""
    ramp = jnp.minimum(1.0, AUTHORS_CURRICULUM_GAIN * mean_step / (0.5 * episode_length))
    return AUTHORS_CURRICULUM_FLOOR + (1.0 - AUTHORS_CURRICULUM_FLOOR) * ramp


def authors_terms(rc, x: RewardInputs) -> dict:
    """The authors' reward terms, each already weighted (their constants, not ``rc``'s,
    but for the touchdown penalty, which is not theirs);
    ``x.rho`` the batch's mean success signal, ``x.curriculum`` the factor s. Sum = the
    reward.

    theta_err is measured, as in their code, to the target's rotation fixed in the world
    (``R_target``), not turned with the tray as the success test's goal is: the two agree
    at q5 = pi/2 only (at q5 = 0 they are a quarter turn apart)."""
    s, rho, curr, a, a_prev = x.s, x.rho, x.curriculum, x.a, x.a_prev
    alpha = s["alpha"].astype(jnp.float32)
    d_xy = jnp.linalg.norm((x.p_o - x.p_ee)[:2])
    theta_err = geodesic_angle(x.R_o, x.R_target)
    k_pos = sech_kernel(d_xy)
    joint = 1.0 - jnp.sum(jnp.abs(x.q_meas - x.q0))
    r_rot = rotation_reward(x.R_o, x.R_prev, x.U, perpendicular_columns(x.U_box))
    penalty = (jnp.sum(jnp.abs(x.qdd)) + jnp.sum(jnp.abs(x.qdd - x.qdd_prev))
               + 10.0 * jnp.sum(jnp.abs(a)) + 10.0 * jnp.sum(jnp.abs(a - a_prev)))
    return {
        "live": 2.0 * jnp.ones(()),
        "rho": 10.0 * rho * jnp.ones(()),
        "joint_pos": 5.0 * curr * joint,
        "joint_pos_success": 20.0 * curr * alpha * joint,
        "pos": curr * (1.0 - d_xy / AUTHORS_POS_SCALE),
        "rot": 5.0 * curr * r_rot,
        "ori": curr * (math.pi - theta_err),
        "success": 100.0 * curr * alpha * k_pos * (math.pi - theta_err),
        "penalty": -curr * rho * penalty,
        "touchdown": -rc.touchdown * x.touchdown,  # not theirs: RewardConfig.touchdown
        # the per-env success signal whose batch mean is the next update's rho
        "reg_signal": alpha * k_pos * jnp.maximum(s["cos_z"], 0.0) * jnp.maximum(s["cos_y"], 0.0),
    }


def authors_total(rc, terms, penalty_scale):
    """The sum of the authors' terms (``penalty_scale`` is already inside their penalty)."""
    del penalty_scale
    return sum(terms[name] for name in kept_terms(rc, AUTHORS_TERMS))


VARIANTS = {"paper": (paper_terms, paper_total), "authors": (authors_terms, authors_total)}
"""``RewardConfig.variant`` -> (terms(rc, RewardInputs) -> dict, total(rc, terms,
penalty_scale)): one signature each, which the env selects once."""
