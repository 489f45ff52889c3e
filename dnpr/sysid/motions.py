"""Robot motions for identification: sinusoidal joint excitation (gains) and a
forward-backward tray jerk that makes a box slide (friction).

Both are exported like a plan: a servoJ CSV at 500 Hz through ``dnpr.robot.export``
(limit check first: joint ranges, the UR5e's pi rad/s and joint torques from inverse
dynamics), so a user can run them on the robot and log the response.

Excitation, per joint j: q_j(t) = q0_j + w(t) sum_k s_jk A_jk sin(2 pi f_jk t), a sum of
sines at incommensurate frequencies (distinct per joint, so joints do not excite each
other's response in lockstep) under a window w that ramps 0 -> 1 -> 0 (quintic smoothstep): the
motion starts and ends at rest at q0 with zero acceleration, and its acceleration is
continuous. Frequencies reach ~3-4 Hz:
the PD response separates kp from kd where omega * kd is comparable to kp (6000 / 250 =
24 rad/s ~ 4 Hz at the default gains). Amplitudes are scaled per joint to the tightest of
the speed, acceleration and amplitude limits.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dnpr import control
from dnpr.config import EnvConfig
from dnpr.envs import ur5e
from dnpr.robot.trajectory import KnotTrajectory, Trajectory

DEFAULT_FREQUENCIES = (
    (0.45, 1.15, 2.35, 3.6),
    (0.55, 1.35, 2.6, 3.3),
    (0.65, 1.55, 2.85, 3.85),
    (0.75, 1.75, 3.1, 4.1),
    (0.85, 1.95, 3.35, 4.35),
    (0.95, 2.15, 3.55, 4.6),
)
"""Hz, per joint (rows) and component (columns)."""
MAX_SPEED = 0.5 * ur5e.MAX_JOINT_SPEED
"""Default excitation speed bound [rad/s], half the UR5e's."""
MAX_ACCELERATION = (8.0, 8.0, 8.0, 4.0, 4.0, 4.0)
"""Default acceleration bound per joint [rad/s^2]. The simulator clips the *explicit* PD
torque kp (q_ref - q) + kd (qd_ref - qd) of the step's start, whose damping part leads
the implicitly integrated one by a tick: about (I + kd dt) qdd, 2.2 Nm per rad/s^2 on a
wrist at kd 250 and 120 Hz (4.3 at kd 500), so the 28 Nm wrists saturate near 13 rad/s^2
at kd 250 and 6.5 at kd 500. A saturated joint tracks non-linearly, and the loss gets a
cliff where the fit's kd reaches it (measured: a wrist fit stuck 20% low). 4 rad/s^2
keeps the wrists linear up to kd ~ 500, 8 the 150 Nm joints far beyond."""
MAX_AMPLITUDE = 0.3
"""Default largest excursion from q0 per joint [rad]."""
LOAD_SIZE = (0.1, 0.1, 0.1)
"""Nominal box for the torque estimate of the excitation: massless (the tray is empty)."""


def _window(t, duration, ramp):
    """w, w', w'' of a quintic smoothstep up over [0, ramp] and down over the last ramp:
    w, w' and w'' are continuous (no acceleration step for the robot)."""
    t = np.asarray(t, np.float64)
    w, dw, ddw = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
    for mask, tau, sign in ((t < ramp, t, 1.0), (t > duration - ramp, duration - t, -1.0)):
        x = np.clip(tau[mask], 0.0, ramp) / ramp
        w[mask] = x**3 * (10 - 15 * x + 6 * x**2)
        dw[mask] = sign * 30 * x**2 * (1 - x) ** 2 / ramp
        ddw[mask] = 60 * x * (1 - x) * (1 - 2 * x) / ramp**2
    return w, dw, ddw


@dataclasses.dataclass(frozen=True)
class Excitation(Trajectory):
    """q0 [6]; amplitude, frequency [Hz], sign [6, K]; duration and ramp [s]."""

    q0: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    sign: np.ndarray
    duration: float
    ramp: float

    def sample(self, t):
        """q, qd, qdd [len(t), 6] at times t [s] (closed form, float64)."""
        t = np.asarray(t, np.float64)
        w, dw, ddw = _window(t, self.duration, self.ramp)
        om = 2 * math.pi * self.frequency  # [6, K]
        arg = t[:, None, None] * om[None]
        a = (self.amplitude * self.sign)[None]
        s = np.sum(a * np.sin(arg), -1)
        ds = np.sum(a * om * np.cos(arg), -1)
        dds = -np.sum(a * om**2 * np.sin(arg), -1)
        q = self.q0[None] + w[:, None] * s
        qd = dw[:, None] * s + w[:, None] * ds
        qdd = ddw[:, None] * s + 2 * dw[:, None] * ds + w[:, None] * dds
        return q, qd, qdd

    def resample(self, hz: float):
        """(t, q, qd, qdd) on a uniform grid at ``hz``, t = 0 .. duration."""
        n = int(round(self.duration * hz))
        t = np.arange(n + 1) / hz
        return (t, *self.sample(t))

    def limit_violations(self, hz: float = 500, cfg: EnvConfig | None = None) -> list[str]:
        return self.violations_with(LOAD_SIZE, 0.0, hz, cfg)

    def to_servoj_csv(self, path: str, hz: float = 500, override_limits: bool = False) -> str:
        """Write the servoJ trajectory; refuse (LimitError) one over a UR5e limit."""
        return self.servoj_with(path, LOAD_SIZE, 0.0, hz, override_limits, "excitation")


def excitation(duration: float = 10.0, q0=None, frequencies=DEFAULT_FREQUENCIES,
               max_speed: float = MAX_SPEED, max_acceleration: float = MAX_ACCELERATION,
               max_amplitude: float = MAX_AMPLITUDE, ramp: float | None = None) -> Excitation:
    """The predefined sinusoidal excitation, scaled per joint to the given limits.

    duration [s] (10 s on the robot; 1 s is enough for the simulator tests), q0 [6] the
    centre pose (default ``ur5e.Q_HOME``), frequencies [6, K] Hz, ramp [s] of the start
    and end window (default min(0.5, duration / 5)); max_speed [rad/s], max_acceleration
    [rad/s^2] and max_amplitude [rad] per joint or one for all. Components have equal
    velocity weight (amplitude ~ 1/f) and alternating signs.
    """
    freq = np.asarray(frequencies, np.float64)
    if freq.ndim != 2 or freq.shape[0] != 6 or np.any(freq <= 0):
        raise ValueError(f"frequencies must be [6, K] positive Hz, got shape {freq.shape}")
    if not duration > 0:
        raise ValueError(f"duration must be positive, got {duration}")
    ramp = min(0.5, duration / 5) if ramp is None else float(ramp)
    if not 0 < ramp <= duration / 2:
        raise ValueError(f"ramp {ramp} s must lie in (0, duration/2]")
    q0 = np.asarray(ur5e.Q_HOME if q0 is None else q0, np.float64)
    sign = np.where(np.arange(freq.shape[1]) % 2 == 0, 1.0, -1.0)[None].repeat(6, 0)
    unit = Excitation(q0, 1.0 / freq, freq, sign, float(duration), ramp)
    _, q, qd, qdd = unit.resample(1000.0)  # fine grid: the peaks of the unit-scale motion
    peak = lambda x: np.maximum(np.abs(x).max(0), 1e-12)
    lim = lambda v: np.broadcast_to(np.asarray(v, np.float64), (6,))
    scale = np.minimum.reduce([lim(max_speed) / peak(qd), lim(max_acceleration) / peak(qdd),
                               lim(max_amplitude) / peak(q - q0)])
    return dataclasses.replace(unit, amplitude=unit.amplitude * scale[:, None])


# --------------------------------------------------------------------------- sliding
@dataclasses.dataclass(frozen=True)
class Motion(KnotTrajectory):
    """A known 20 Hz tray motion: qdd [T, 6] held per step, q, qd [T+1, 6] at the knots
    (eq. (1), like a ``dnpr.Plan``); q5 its start's wrist-2 angle."""

    qdd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    dt: float
    q5: float = 0.0

    def to_servoj_csv(self, path: str, size, mass: float, hz: float = 500,
                      override_limits: bool = False) -> str:
        """servoJ CSV of the motion with the box (size, mass) on the tray; limit-checked."""
        return self.servoj_with(path, size, mass, hz, override_limits, "motion")


def motion_from_qdd(qdd, q5: float = 0.0, cfg: EnvConfig | None = None) -> Motion:
    """Integrate 20 Hz accelerations [T, 6] from rest at home (wrist-2 at q5) by eq. (1)."""
    cfg = cfg or EnvConfig()
    qdd = np.asarray(qdd, np.float32)
    q0 = np.asarray(ur5e.Q_HOME, np.float32).copy()
    q0[4] = q5
    _, q, qd, _ = control.resample_trajectory(q0, np.zeros(6, np.float32), qdd, cfg.ctrl_dt,
                                              1.0 / cfg.ctrl_dt)
    return Motion(qdd, np.asarray(q), np.asarray(qd), cfg.ctrl_dt, float(q5))


SLIDE_PATTERN = (0.25, 0.25, -0.25, -0.25, 0.0, -0.25, -0.25, 0.25, 0.25, 0.0,
                 1.0, -1.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0)
"""Acceleration per 50 ms step, in units of ``acceleration``: a gentle out-and-back (0.1 s
each way at a quarter: ~2.6 m/s^2 at the tray, which a box with mu < ~0.25 slips under,
slowly: it tells low frictions apart), then a sharp one (~10 m/s^2 for 50 ms: every mu
< ~1 slips), then 0.15 s to settle. Each pair of steps returns the velocity to zero; the
motion ends at rest where it began."""


def slide_motion(acceleration: float = 25.0, q5: float = 0.0, pattern=SLIDE_PATTERN,
                 cfg: EnvConfig | None = None) -> Motion:
    """The forward-backward tray jerk for friction identification.

    Shoulder lift and elbow turn by opposite accelerations (``acceleration`` [rad/s^2]
    steps): q2 + q3 stays fixed, so the forearm, wrist and tray translate without turning,
    along the elbow's circle (0.425 m, ~19 deg from horizontal at home): ~10 m/s^2 at the
    tray at full ``acceleration``, above mu g for mu up to ~1; excursions stay under
    3 cm, so even a nearly frictionless box stays on the tray. Measured in MJX: a
    shoulder-pan swing (which also yaws the tray) gave a loss over mu that jumps at the 1%
    scale for mu < 0.5; this translation gives a smooth bowl there, still jagged above
    mu ~ 0.7 (stick-slip and rocking of the box); 30 rad/s^2 launched a light box off the
    soft contact. The gentle first half is what tells low frictions apart (with the sharp
    half alone, mu 0.15 came out 9% low).
    """
    pattern = np.asarray(pattern, np.float32)
    qdd = np.zeros((pattern.size, 6), np.float32)
    qdd[:, 1] = acceleration * pattern
    qdd[:, 2] = -acceleration * pattern
    return motion_from_qdd(qdd, q5, cfg)
