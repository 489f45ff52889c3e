"""``Plan``, a 20 Hz plan of joint accelerations with the knots they integrate to, and its
file format (``Plan.save`` / ``Plan.load``: .npz, ``dnpr-plan-1``)."""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np

from dnpr import targets
from dnpr.config import EnvConfig, from_dict, to_dict
from dnpr.files import read_npz
from dnpr.robot.objects import ObjectModel, as_float
from dnpr.robot.trajectory import KnotTrajectory


@dataclasses.dataclass
class Plan(KnotTrajectory):
    """A 20 Hz plan: qdd [T, 6] held over each 50 ms step, and q, qd [T+1, 6] at the knots.

    ``env``: the EnvConfig of the policy that made it (its home pose, frames and physics),
    which ``simulate`` executes it in; None: the shipped policy's. ``segments``: for a
    180-degree plan made as two half turns, the steps of (first turn, return home, second
    turn); for one composed of other targets' plans, of each turn and each return between
    them; None for a plan of one piece.
    """

    qdd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    object: ObjectModel
    target: str
    q5: float = 0.0
    dt: float = 0.05
    env: EnvConfig | None = None
    segments: tuple[int, ...] | None = None

    def __post_init__(self):
        """Shapes, object, target, q5 and dt checked, naming the field (a hand-made or
        edited plan). NaN in the joint arrays is left to ``simulate`` and the servoJ
        export, which refuse it."""
        if not isinstance(self.object, ObjectModel):
            raise TypeError(f"Plan.object must be an ObjectModel, got {type(self.object).__name__}")
        for name in ("qdd", "q", "qd"):
            a = np.asarray(getattr(self, name))
            if a.dtype.kind not in "fiu":
                raise ValueError(f"Plan.{name} must hold numbers, got dtype {a.dtype}")
            setattr(self, name, a)
        n = self.qdd.shape[0] if self.qdd.ndim == 2 else 0
        if self.qdd.ndim != 2 or self.qdd.shape[1] != 6 or n < 1:
            raise ValueError(f"Plan.qdd must be [T, 6] (T >= 1 steps, six joints), got shape "
                             f"{self.qdd.shape}")
        for name in ("q", "qd"):
            if getattr(self, name).shape != (n + 1, 6):
                raise ValueError(f"Plan.{name} must be [T + 1, 6] = {(n + 1, 6)} for qdd of "
                                 f"{n} steps, got shape {getattr(self, name).shape}")
        self.target = targets.TARGET_LIST[targets.target_index(self.target)].name
        for name, positive in (("q5", False), ("dt", True)):
            v = as_float(f"Plan.{name}", getattr(self, name))
            if not math.isfinite(v) or (positive and v <= 0):
                raise ValueError(f"Plan.{name} must be finite{' and > 0' if positive else ''}, "
                                 f"got {v}")
            setattr(self, name, v)
        if self.env is not None and not isinstance(self.env, EnvConfig):
            raise TypeError(f"Plan.env must be an EnvConfig or None, got {type(self.env).__name__}")
        if self.segments is not None:
            seg = tuple(int(x) for x in np.ravel(self.segments))
            if any(x < 1 for x in seg) or sum(seg) != n:
                raise ValueError(f"Plan.segments {seg} must be positive step counts adding up "
                                 f"to the plan's {n} steps")
            self.segments = seg

    def limit_violations(self, hz: float = 500) -> list[str]:
        """What breaks a UR5e limit at ``hz`` with the planned box on the tray."""
        return self.violations_with(self.object.size, self.object.mass, hz)

    def to_servoj_csv(self, path: str, hz: float = 500, override_limits: bool = False) -> str:
        """Write the servoJ trajectory; refuse (LimitError) a plan over a UR5e limit."""
        return self.servoj_with(path, self.object.size, self.object.mass, hz, override_limits,
                                "plan")

    def save(self, path: str) -> str:
        """Write the plan as .npz (the suffix added if missing, as numpy does); returns the
        path written. A directory is refused (numpy would write DIR.npz beside it)."""
        if os.path.isdir(path):
            raise ValueError(f"Plan.save({path!r}): is a directory; name the file to write "
                             "(e.g. a path ending in .npz)")
        path = npz_path(path)
        o = self.object
        extra = {} if self.env is None else {"env": json.dumps(to_dict(self.env))}
        if self.segments is not None:
            extra["segments"] = np.asarray(self.segments, np.int64)
        np.savez(path, qdd=self.qdd, q=self.q, qd=self.qd, size=np.array(o.size),
                 mass=o.mass, friction=o.friction, restitution=o.restitution,
                 target=self.target, q5=self.q5, dt=self.dt, format="dnpr-plan-1", **extra)
        return path

    @classmethod
    def load(cls, path: str) -> "Plan":
        f = read_npz(path, "a dnpr plan")
        if str(f.get("format", "")) != "dnpr-plan-1":
            raise ValueError(f"{path} is not a dnpr plan (no dnpr-plan-1 format tag)")
        missing = [k for k in ("qdd", "q", "qd", "size", "mass", "friction", "restitution",
                               "target", "q5", "dt") if k not in f]
        if missing:
            raise ValueError(f"{path}: dnpr plan without {', '.join(missing)} (truncated?)")
        one = {k: f[k] for k in ("mass", "restitution", "target", "q5", "dt")}
        for k, a in one.items():
            if a.size != 1:
                raise ValueError(f"{path}: plan field {k} must hold one value, got shape {a.shape}")
        try:
            obj = ObjectModel(tuple(f["size"]), one["mass"].item(), f["friction"],
                              one["restitution"].item())
            env = None  # written by plans that know their env (older ones do not)
            if "env" in f:
                env = from_dict({"env": json.loads(str(f["env"]))}).env
            plan = cls(f["qdd"], f["q"], f["qd"], obj, str(one["target"]), one["q5"].item(),
                       one["dt"].item(), env, f["segments"] if "segments" in f else None)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{path}: {e}") from None
        bad = plan.nonfinite_field()  # numbers by now (Plan checks the dtype)
        if bad:
            raise ValueError(f"{path}: plan field {bad} contains NaN or inf")
        return plan

    def nonfinite_field(self) -> str | None:
        """The first of qdd, q, qd holding a NaN or inf (a diverged policy's plan), or None."""
        return next((k for k in ("qdd", "q", "qd")
                     if not np.all(np.isfinite(getattr(self, k)))), None)

    def __repr__(self) -> str:
        o = self.object
        return (f"Plan({self.target}, {self.duration:.2f} s = {self.qdd.shape[0]} x "
                f"{self.dt * 1000:g} ms, box {' x '.join(f'{x:g}' for x in o.size)} m "
                f"{o.mass:g} kg mu {o.friction:g} e {o.restitution:g}, q5 {self.q5:.2f} rad, "
                f"peak joint speed {np.abs(self.qd).max():.2f} rad/s; arrays .qdd "
                f"{list(self.qdd.shape)}, .q .qd {list(self.q.shape)})")

    def summary(self) -> str:
        peak_qd = np.abs(self.qd).max(0)
        turns = (len(self.segments) + 1) // 2 if self.segments else 1
        steps = "" if self.segments is None else " + ".join(map(str, self.segments))
        parts = ("" if turns == 1 else f" as two half turns ({steps} steps: turn, return "
                 "home, turn)" if turns == 2 else f" as {turns} turns joined by returns home "
                 f"({steps} steps)")
        return (f"plan for {self.target}: {self.qdd.shape[0]} steps x {self.dt * 1000:.0f} ms = "
                f"{self.duration:.2f} s{parts}; object size {self.object.size} m, mass "
                f"{self.object.mass} kg, mu {self.object.friction}, e {self.object.restitution}; "
                f"q5 {self.q5:.2f} rad; peak |qd| per joint "
                f"[{', '.join(f'{v:.2f}' for v in peak_qd)}] rad/s")


def npz_path(path) -> str:
    """The file ``np.savez`` writes for ``path``: ``.npz`` appended unless it ends so."""
    path = os.fspath(path)
    return path if path.endswith(".npz") else path + ".npz"
