"""The trajectory types of the robot floor: ``Trajectory`` (anything that resamples to
(t, q, qd, qdd), with the UR5e limit check and the servoJ export: the sysid excitation)
and ``KnotTrajectory``, 20 Hz knots of eq. (1) with their duration and resampling, what a
plan and a sysid motion both are.
"""

from __future__ import annotations

import numpy as np

from dnpr import control
from dnpr.robot import export


class Trajectory:
    """Mixin for anything with ``resample(hz) -> (t, q, qd, qdd)``."""

    def resample(self, hz: float):
        raise NotImplementedError

    def violations_with(self, size, mass: float, hz: float = 500, cfg=None) -> list[str]:
        """What breaks a UR5e limit at ``hz`` with a box (size, mass) on the tray."""
        return export.check_limits(*self.resample(hz), size, mass, cfg)

    def servoj_with(self, path: str, size, mass: float, hz: float = 500,
                    override_limits: bool = False, what: str = "trajectory") -> str:
        """Write the servoJ CSV with a box (size, mass) on the tray; refuse (LimitError) a
        trajectory over a UR5e limit unless ``override_limits``."""
        return export.export_servoj(path, *self.resample(hz), size, mass, hz, override_limits,
                                    what)


class KnotTrajectory(Trajectory):
    """Mixin for a dataclass with ``qdd`` [T, 6] (each held for ``dt`` seconds) and ``q``,
    ``qd`` [T+1, 6] at the knots (eq. (1)): ``dnpr.Plan``, ``dnpr.sysid.Motion``."""

    @property
    def duration(self) -> float:
        return self.qdd.shape[0] * self.dt

    def resample(self, hz: float):
        """(t, q, qd, qdd) at ``hz`` (120 sim, 480 paper robot, 500 servoJ), from eq. (1)."""
        t, q, qd, qdd = control.resample_trajectory(self.q[0], self.qd[0], self.qdd, self.dt, hz)
        return tuple(np.asarray(x) for x in (t, q, qd, qdd))
