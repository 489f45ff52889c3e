"""The six target reorientations (paper Fig. 1 and Table IV): the one table of them.

Each target is a rotation of the box from its initial (world-aligned) pose, given as the
paper's roll-pitch-yaw Euler angles (what the actor observes, e.g. [-pi/2, 0, 0] for the
-90 degree roll), and the axis ``U`` used by the rotation reward r_Rot: for a negative
rotation about X/Y/Z, U is +X/+Y/+Z, so r_Rot rewards turning the box the requested way;
for the positive yaw U is -Z.

The angles and axes are in the paper's frame, which is taken here to differ from this
scene's world frame by ``PAPER_TO_WORLD``, a quarter turn about the vertical: the arm
reaches from its base along world -Y and along the paper's -X (the UR controller's base
convention, shoulder pan 0 as in the authors' home pose in shared/DESIGN.md). This is an
assumption, chosen because with it joints 2-4 turn the tray about the paper's Y (pitch) at
every q5, and the randomized q5 is what gives wrist 3 a share of the turn about its X, as
the paper randomizes q5 "to facilitate learning of X-axis rotation (-90 degree roll)".
The paper never states the arm's direction. The alternatives: the identity (before session
14; q5 then gives the X turn only longer lever arms) and the opposite quarter turn (the ROS
base_link convention, where the same home reaches along +X; pitch-90 would then tip the
box's top toward the robot). The world-frame tables below (``TARGET_ROTATION``,
``TARGET_AXIS``) are what the reward, the success test and the viewer use (BUILD_NOTES
"Session 14").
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
TARGETS: dict[str, int] = {t.name: i for i, t in enumerate(TARGET_LIST)}
"""Target name -> index into the tables below."""
NUM_TARGETS = len(TARGET_LIST)

TARGET_EULER = np.array([t.euler for t in TARGET_LIST], np.float32)  # [6, 3], paper frame

PAPER_TO_WORLD = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], np.float32)
"""Columns: the paper's X, Y, Z axes in world coordinates (X_paper = +Y, Y_paper = -X)."""
ARM_REACH_PAPER = np.array([-1.0, 0.0, 0.0], np.float32)
"""The direction the arm reaches from its base at home, in the paper's frame (tested
against the scene's kinematics in tests/test_scene.py)."""

TARGET_AXIS = np.array([t.axis for t in TARGET_LIST], np.float32) @ PAPER_TO_WORLD.T  # [6, 3], world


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
TARGET_ROTATION = (PAPER_TO_WORLD @ euler_to_matrix(TARGET_EULER, np)
                   @ PAPER_TO_WORLD.T).astype(np.float32)  # [6, 3, 3], world frame


def target_index(target) -> int:
    """Name or index -> index; unknown names raise ValueError listing the valid ones."""
    if isinstance(target, (int, np.integer)) and not isinstance(target, bool):
        if 0 <= int(target) < NUM_TARGETS:
            return int(target)
        raise ValueError(f"target index {target} out of range 0..{NUM_TARGETS - 1}")
    if isinstance(target, str) and target in TARGETS:
        return TARGETS[target]
    raise ValueError(f"unknown target {target!r}; valid targets: {', '.join(TARGETS)}")


def slow_tilt_turns(size, friction, target) -> np.ndarray:
    """Whether a slow tilt of the tray turns boxes [n, 3] (world-aligned sizes) of
    ``friction`` [n] to ``target`` (name or index): [n] bool, numpy.

    On a tray tilted slowly by theta a resting box slides once tan(theta) > mu and tips
    over its downhill edge once tan(theta) > b / c (b: half its extent along the tilt, c:
    half its height), so it tips first only if b / c < mu; a 180-degree turn is two such
    tips, the second with b / c inverted, so it needs mu > max(b / c, c / b) >= 1. The
    yaw targets turn about the vertical, by friction, and count as turnable. Everything
    else needs a dynamic motion: a swing, a flick, or a throw and a catch
    (``scripts/tipping_rule.py``; BUILD_NOTES "Session 26")."""
    i = target_index(target)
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
    i = target_index(target)
    if abs(TARGET_AXIS[i][2]) > 0.5:
        return 0
    return round(float(np.abs(TARGET_EULER[i]).max()) / (math.pi / 2))
