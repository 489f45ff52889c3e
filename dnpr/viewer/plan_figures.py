"""Matplotlib figures of a plan (joints) and of an outcome (orientation error over time)."""

from __future__ import annotations

import os

import numpy as np

from dnpr import control
from dnpr.config import RewardConfig
from dnpr.envs.ur5e import JOINT_NAMES
from dnpr.files import atomic_write
from dnpr.planning.plans import Plan
from dnpr.viewer.sources import goal_rotations, resolve_source


def _figure(**kw):
    """A matplotlib Figure on the Agg canvas: no pyplot state, no GUI, notebook backend kept."""
    from matplotlib.figure import Figure

    return Figure(**kw)


def _save_fig(fig, path, dpi=110):
    fmt = os.path.splitext(path)[1].lstrip(".").lower() or "png"  # the suffix decides
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=fmt))


def plot_joints(plan, path: str, hz: float = 120) -> str:
    """q, qd, qdd of the 6 joints against time (resampled at ``hz`` from eq. (1)) -> PNG path.

    The UR5e joint speed limit (+-pi rad/s, ``dnpr.control.UR5E_MAX_JOINT_SPEED``) is drawn
    on the velocity panel.
    """
    plan, _ = resolve_source(plan)
    if plan is None:
        raise ValueError("plot_joints takes a Plan (an Outcome does not carry accelerations)")
    t, q, qd, qdd = plan.resample(hz)
    fig = _figure(figsize=(8, 7.5))
    axes = fig.subplots(3, 1, sharex=True)
    vmax = float(control.UR5E_MAX_JOINT_SPEED)
    for ax, y, label in zip(axes, (q, qd, qdd), ("q [rad]", "qd [rad/s]", "qdd [rad/s$^2$]")):
        for j in range(6):
            ax.plot(t, y[:, j], lw=1.1, label=JOINT_NAMES[j])
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for s in (1, -1):
        axes[1].axhline(s * vmax, color="k", ls="--", lw=1.0,
                        label="UR5e speed limit" if s > 0 else None)
    fig.suptitle(f"plan for {plan.target}: joints at {hz:g} Hz (eq. 1)", fontsize=10)
    handles, labels = axes[1].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, ncol=7, loc="upper center", bbox_to_anchor=(0.5, 0.96))
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _save_fig(fig, path)


def orientation_error(outcome, target, plan=None) -> np.ndarray:
    """Angle [rad] from the box rotation to the target's, at every 20 Hz knot (the goal in
    the target frame, turning with the tray by default)."""
    R_goal = goal_rotations(target, outcome.tray_rot, plan)
    R = np.asarray(outcome.box_rot, float)
    cos = (np.einsum("tij,tij->t", R, R_goal) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def plot_orientation_error(outcome, target, path: str, dt: float = 0.05) -> str:
    """Angle between the box and the target orientation over time -> PNG path.

    ``target``: a target name or index, or the Plan (its target and step are used). The
    success threshold (each of the box's z and y axes within 60 degrees) is drawn.
    """
    plan = target if isinstance(target, Plan) else None
    if plan is not None:
        target, dt = plan.target, plan.dt
    _, outcome = resolve_source(outcome)
    if outcome is None:
        raise ValueError("plot_orientation_error takes an Outcome (a Plan has no box motion)")
    err = np.degrees(orientation_error(outcome, target, plan))
    t = np.arange(len(err)) * dt
    thr = np.degrees(np.arccos(RewardConfig().axis_cos_threshold))
    fig = _figure(figsize=(7, 3.2))
    ax = fig.subplots()
    ax.plot(t, err, lw=1.4, color="tab:orange", label="box to target")
    ax.axhline(thr, color="k", ls="--", lw=1.0, label=f"success threshold ({thr:.0f} deg)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("orientation error [deg]")
    ax.set_ylim(0, 185)
    ax.set_title(f"angle to {target}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save_fig(fig, path)
