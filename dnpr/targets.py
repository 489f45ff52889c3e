"""The six target reorientations (paper Fig. 1 and Table IV): the one table of them.

Each target is a world-frame rotation of the box from its initial (world-aligned) pose,
given as roll-pitch-yaw Euler angles, and the axis ``U`` used by the rotation reward
r_Rot: for a negative rotation about X/Y/Z, U is +X/+Y/+Z, so r_Rot rewards turning the
box the requested way; for the positive yaw U is -Z.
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

TARGET_EULER = np.array([t.euler for t in TARGET_LIST], np.float32)  # [6, 3]
TARGET_AXIS = np.array([t.axis for t in TARGET_LIST], np.float32)  # [6, 3]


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
TARGET_ROTATION = euler_to_matrix(TARGET_EULER, np)  # [6, 3, 3]


def target_index(target) -> int:
    """Name or index -> index; unknown names raise ValueError listing the valid ones."""
    if isinstance(target, (int, np.integer)) and not isinstance(target, bool):
        if 0 <= int(target) < NUM_TARGETS:
            return int(target)
        raise ValueError(f"target index {target} out of range 0..{NUM_TARGETS - 1}")
    if isinstance(target, str) and target in TARGETS:
        return TARGETS[target]
    raise ValueError(f"unknown target {target!r}; valid targets: {', '.join(TARGETS)}")
