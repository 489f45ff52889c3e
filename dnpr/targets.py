"""The six target reorientations (paper Fig. 1 and Table IV): the one table of them.

Each target is a rotation of the box from its initial pose, given as the paper's
roll-pitch-yaw Euler angles (what the actor observes, e.g. [-pi/2, 0, 0] for the -90 degree
roll), and the axis ``U`` used by the rotation reward r_Rot: for a negative rotation about
X/Y/Z, U is +X/+Y/+Z, so r_Rot rewards turning the box the requested way; for the positive
yaw U is -Z.

Angles and axes are in the target frame (``EnvConfig.targets_frame``): by default the
tray's own, x along the tray (the flange axis), z its normal. At home with q5 = pi/2 it is
the world frame, where the arm and the tray reach along world +X (``dnpr.envs.ur5e``): -90
pitch (about +Y) tips the box's top toward the robot, -90 roll (about +X, the tray's long
axis) toward world +Y. q5 = 0 yaws the tray to point along +Y ("a perpendicular
configuration, with the tray pointing along the Y-axis", paper III-A-1), where the lifting
joints turn it about its own X. The box starts aligned with the tray and the goal, U and
the success test turn with it, as in the authors' code
(shared/reference/authors-implementation.md).

``MIRRORS``: the +90 pitch and roll, which the paper found infeasible. They are no training
targets (the policy observes only the six); the open-loop search (scripts/feasibility.py)
uses them to settle which sense of each turn the arm can throw.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np


class Target(NamedTuple):
    name: str
    euler: tuple[float, float, float]  # roll, pitch, yaw [rad]
    axis: tuple[float, float, float]  # U of r_Rot


_PI = math.pi
TARGET_LIST: tuple[Target, ...] = (
    Target("pitch-90", (0.0, -_PI / 2, 0.0), (0.0, 1.0, 0.0)),
    Target("pitch-180", (0.0, -_PI, 0.0), (0.0, 1.0, 0.0)),
    Target("roll-90", (-_PI / 2, 0.0, 0.0), (1.0, 0.0, 0.0)),
    Target("roll-180", (-_PI, 0.0, 0.0), (1.0, 0.0, 0.0)),
    Target("yaw-90", (0.0, 0.0, -_PI / 2), (0.0, 0.0, 1.0)),
    Target("yaw+90", (0.0, 0.0, _PI / 2), (0.0, 0.0, -1.0)),
)
MIRRORS: tuple[Target, ...] = (
    Target("pitch+90", (0.0, _PI / 2, 0.0), (0.0, -1.0, 0.0)),
    Target("roll+90", (_PI / 2, 0.0, 0.0), (-1.0, 0.0, 0.0)),
)
TARGETS: dict[str, int] = {t.name: i for i, t in enumerate(TARGET_LIST)}
"""Target name -> index into the tables below (the six the policy learns)."""
NUM_TARGETS = len(TARGET_LIST)
ALL_TARGETS: dict[str, int] = {t.name: i for i, t in enumerate(TARGET_LIST + MIRRORS)}
"""The six and their mirrors: indices 0..5 as ``TARGETS``, then the mirrors."""

TARGET_EULER = np.array([t.euler for t in TARGET_LIST + MIRRORS], np.float32)  # [8, 3]
TARGET_AXIS = np.array([t.axis for t in TARGET_LIST + MIRRORS], np.float32)  # [8, 3]


def euler_to_matrix(rpy, xp=jnp):
    """Roll-pitch-yaw [..., 3] -> rotation matrix [..., 3, 3], R = Rz(yaw) Ry(pitch) Rx(roll).

    ``xp``: the array module (``numpy`` for host-side constants)."""
    r, p, y = rpy[..., 0], rpy[..., 1], rpy[..., 2]
    cr, sr, cp, sp, cy, sy = xp.cos(r), xp.sin(r), xp.cos(p), xp.sin(p), xp.cos(y), xp.sin(y)
    row0 = xp.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1)
    row1 = xp.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1)
    row2 = xp.stack([-sp, cp * sr, cp * cr], -1)
    return xp.stack([row0, row1, row2], -2)


# In numpy (float32, the same bits as the jnp version on CPU): importing dnpr must not start
# a JAX backend, or ``jax.distributed.initialize`` (dnpr train --coordinator) would refuse.
TARGET_ROTATION = euler_to_matrix(TARGET_EULER, np).astype(np.float32)  # [8, 3, 3]


HALF_TURNS: dict[str, str] = {"pitch-180": "pitch-90", "roll-180": "roll-90"}
"""Each 180-degree target -> the 90-degree one that, made twice, reaches it (paper, Results:
"a more robust policy should achieve 180 rotations through two consecutive 90 rotations")."""
HALF_INDEX = np.array([TARGETS[HALF_TURNS.get(t.name, t.name)] for t in TARGET_LIST], np.int32)
"""Target index -> the index of its half turn (itself for the 90-degree targets)."""


def turned_size(size, target, xp=jnp):
    """The box's extents along the target frame's axes [..., 3] once it lies turned by
    ``target`` (an index): |R_target| @ size, e.g. (w, l, h) -> (h, l, w) for pitch-90 and
    (w, h, l) for roll-90. A box relabelled so that this is its size starts the next turn
    aligned with the tray, as every trained episode does. ``xp``: numpy or jax.numpy."""
    R = xp.abs(xp.asarray(TARGET_ROTATION)[target])
    return xp.einsum("...ij,...j->...i", R, xp.asarray(size))


def target_index(target, mirrors: bool = False) -> int:
    """Name or index -> index; unknown names raise ValueError listing the valid ones.
    ``mirrors``: also accept the +90 pitch and roll (the open-loop search's)."""
    names = ALL_TARGETS if mirrors else TARGETS
    if isinstance(target, (int, np.integer)) and not isinstance(target, bool):
        if 0 <= int(target) < len(names):
            return int(target)
        raise ValueError(f"target index {target} out of range 0..{len(names) - 1}")
    if isinstance(target, str) and target in names:
        return names[target]
    raise ValueError(f"unknown target {target!r}; valid targets: {', '.join(names)}")


def slow_tilt_turns(size, friction, target) -> np.ndarray:
    """Whether a slow tilt of the tray turns boxes [n, 3] (sizes along the target frame) of
    ``friction`` [n] to ``target`` (name or index): [n] bool, numpy.

    On a tray tilted slowly by theta a resting box slides once tan(theta) > mu and tips
    over its downhill edge once tan(theta) > b / c (b: half its extent along the tilt, c:
    half its height), so it tips first only if b / c < mu; a 180-degree turn is two such
    tips, the second with b / c inverted, so it needs mu > max(b / c, c / b) >= 1. The
    yaw targets turn about the vertical, by friction, and count as turnable. Everything
    else needs a dynamic motion: a swing, a flick, or a throw and a catch
    (``scripts/tipping_rule.py`` at commit 11f9db3; BUILD_NOTES "Feasibility")."""
    i = target_index(target, mirrors=True)
    size = np.atleast_2d(np.asarray(size, np.float64))
    mu = np.asarray(friction, np.float64)
    turns = horizontal_quarter_turns(i)
    if turns == 0:
        return np.ones(size.shape[0], bool)
    d = np.abs(np.cross(TARGET_AXIS[i].astype(np.float64), [0.0, 0.0, 1.0]))  # tilt direction
    ratio = (size @ d) / size[:, 2]
    if turns == 2:  # a half turn: two tips
        ratio = np.maximum(ratio, 1.0 / ratio)
    return ratio < mu


def horizontal_quarter_turns(target) -> int:
    """How many quarter turns ``target`` (name or index) makes about a horizontal axis:
    1 or 2, or 0 for the yaw targets (about the vertical)."""
    i = target_index(target, mirrors=True)
    if abs(TARGET_AXIS[i][2]) > 0.5:
        return 0
    return round(float(np.abs(TARGET_EULER[i]).max()) / (math.pi / 2))
