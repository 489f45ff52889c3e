"""Observed box trajectories (e.g. from a camera): container, file format, validation,
and the quaternion helpers the object identification shares with it.

OBS.npz (``save_observation``), format tag ``dnpr-box-obs-1``:

  t [N]           s since the start of the tray motion, strictly increasing, within it
  box_pos [N, 3]  box centre, world frame [m] (the robot base frame of the scene)
  box_quat [N, 4] optional box orientation, world frame, (w, x, y, z)
  qdd [T, 6], q [T+1, 6], qd [T+1, 6], dt, q5   optional: the tray motion (``Motion``)
  size [3], mass, friction, restitution          optional: the object guess (size right)

(without the optional fields, the CLI takes ``--motion`` and ``--size/--mass``).

The box must start at rest on the tray, aligned with the tray's frame (as the simulator
starts it: box x along the tray); its first observed position gives its placement on the
tray.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dnpr.files import read_npz
from dnpr.robot.objects import ObjectModel
from dnpr.sysid.motions import Motion

FORMAT = "dnpr-box-obs-1"
MIN_SAMPLES = 5


class ObservationError(ValueError):
    """An observation is unusable; the message names the field and the problem."""


def quat_to_mat(q, xp=np):
    """Unit quaternions (w, x, y, z) [..., 4] -> rotation matrices [..., 3, 3]."""
    q = q / xp.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return xp.stack([
        xp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        xp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        xp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def interpolation(t_grid, t):
    """Indices i0 [N] and weights w [N]: x(t) = (1 - w) x[i0] + w x[i0 + 1] on t_grid."""
    i0 = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(t_grid) - 2)
    w = (t - t_grid[i0]) / (t_grid[i0 + 1] - t_grid[i0])
    return i0.astype(np.int32), np.clip(w, 0.0, 1.0).astype(np.float32)


def interpolate(x, i0, w, xp=np):
    """Linear interpolation of x [G, D] at (i0, w); columns 3:7, if D == 7, are quaternions
    (normalized after interpolation: nlerp, which the sim and observation sides share)."""
    y = (1 - w)[:, None] * x[i0] + w[:, None] * x[i0 + 1]
    if y.shape[-1] == 7:
        quat = y[:, 3:] / xp.linalg.norm(y[:, 3:], axis=-1, keepdims=True)
        y = xp.concatenate([y[:, :3], quat], -1)
    return y


@dataclasses.dataclass(frozen=True)
class BoxObservation:
    """t [N] s from the motion start; pos [N, 3] m; quat [N, 4] (w, x, y, z) or None."""

    t: np.ndarray
    pos: np.ndarray
    quat: np.ndarray | None = None

    def validate(self, duration: float | None = None, source: str = "observation"):
        t = np.asarray(self.t, np.float64)
        if t.ndim != 1 or len(t) < MIN_SAMPLES:
            raise ObservationError(f"{source}: t must hold >= {MIN_SAMPLES} samples, got "
                                   f"shape {t.shape}: too short to identify anything")
        fields = [("t", t, (len(t),)), ("box_pos", self.pos, (len(t), 3))]
        if self.quat is not None:
            fields.append(("box_quat", self.quat, (len(t), 4)))
        for name, v, shape in fields:
            if np.shape(v) != shape:
                raise ObservationError(f"{source}: {name} must have shape {shape}, "
                                       f"got {np.shape(v)}")
            bad = ~np.isfinite(np.asarray(v, np.float64))
            if bad.any():
                row = int(np.flatnonzero(bad.reshape(len(t), -1).any(-1))[0])
                raise ObservationError(f"{source}: {name} has NaN or inf at sample {row}")
        if np.any(np.diff(t) <= 0):
            i = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            raise ObservationError(f"{source}: t is not strictly increasing at sample {i} "
                                   f"({t[i]:.4f} s after {t[i - 1]:.4f} s)")
        if t[0] < -1e-6 or (duration is not None and t[-1] > duration + 1e-6):
            span = "[0, " + (f"{duration:.3f}" if duration is not None else "...") + "]"
            raise ObservationError(f"{source}: t spans [{t[0]:.3f}, {t[-1]:.3f}] s, outside the "
                                   f"motion's {span} s (t = 0 is the motion start)")
        if self.quat is not None and np.any(np.abs(np.linalg.norm(self.quat, axis=-1) - 1) > 0.05):
            raise ObservationError(f"{source}: box_quat rows must be unit quaternions (w, x, y, z)")
        return self


def save_observation(path: str, obs: BoxObservation, motion: Motion | None = None,
                     guess: ObjectModel | None = None, **extra) -> str:
    """Write OBS.npz (format in the module docstring); ``extra`` arrays are stored too."""
    fields = dict(format=FORMAT, t=obs.t, box_pos=obs.pos)
    if motion is not None:
        fields.update(qdd=motion.qdd, q=motion.q, qd=motion.qd, dt=motion.dt, q5=motion.q5)
    if guess is not None:
        fields.update(size=np.array(guess.size), mass=guess.mass, friction=guess.friction,
                      restitution=guess.restitution)
    if obs.quat is not None:
        fields["box_quat"] = obs.quat
    np.savez(path, **fields, **extra)
    return path


def save_motion(path: str, motion: Motion) -> str:
    """The tray motion alone (``format`` dnpr-motion-1), for ``--motion``."""
    np.savez(path, format="dnpr-motion-1", qdd=motion.qdd, q=motion.q, qd=motion.qd,
             dt=motion.dt, q5=motion.q5)
    return path


def _motion_from(f, path) -> Motion | None:
    keys = ["qdd", "q", "qd", "dt"]
    if not any(k in f for k in keys):
        return None
    missing = [k for k in keys if k not in f]
    if missing:
        raise ObservationError(f"{path}: motion field(s) {', '.join(missing)} missing")
    for k in ("qdd", "q", "qd"):
        if not np.all(np.isfinite(f[k])):
            raise ObservationError(f"{path}: motion field {k} has NaN or inf")
    T = f["qdd"].shape[0] if f["qdd"].ndim == 2 else -1
    if f["qdd"].shape != (T, 6) or f["q"].shape != (T + 1, 6) or f["qd"].shape != (T + 1, 6):
        raise ObservationError(f"{path}: motion needs qdd [T, 6], q and qd [T+1, 6], got "
                               f"{f['qdd'].shape}, {f['q'].shape}, {f['qd'].shape}")
    q5 = float(f["q5"]) if "q5" in f else float(f["q"][0, 4])
    return Motion(f["qdd"], f["q"], f["qd"], float(f["dt"]), q5)


def _read_npz(path):
    return read_npz(path, "an observation or motion file", ObservationError)


def load_motion(path: str) -> Motion:
    """A motion file (``save_motion``), an observation with its motion, or a dnpr plan."""
    m = _motion_from(_read_npz(path), path)
    if m is None:
        raise ObservationError(f"{path} holds no motion (qdd, q, qd, dt)")
    return m


def load_observation(path: str):
    """OBS.npz -> (BoxObservation, Motion or None, ObjectModel guess or None, extras)."""
    f = _read_npz(path)
    if str(f.get("format", "")) != FORMAT:
        raise ObservationError(f"{path}: no '{FORMAT}' format tag (write it with "
                               "dnpr.sysid.save_observation)")
    need = ["t", "box_pos"]
    missing = [k for k in need if k not in f]
    if missing:
        raise ObservationError(f"{path} is missing field(s) {', '.join(missing)}")
    motion = _motion_from(f, path)
    guess = None
    if "size" in f and "mass" in f:
        guess = ObjectModel(tuple(f["size"]), float(f["mass"]), float(f.get("friction", 0.5)),
                            float(f.get("restitution", 0.0)))
    obs = BoxObservation(f["t"], f["box_pos"], f.get("box_quat"))
    obs.validate(motion.duration if motion is not None else None, path)
    need += ["qdd", "q", "qd", "dt", "size", "mass"]
    known = set(need) | {"format", "box_quat", "q5", "friction", "restitution"}
    return obs, motion, guess, {k: v for k, v in f.items() if k not in known}
