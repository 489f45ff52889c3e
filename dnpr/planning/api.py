"""The public planning API: ``dnpr.plan``, ``dnpr.simulate``, ``dnpr.load_policy``, ``Plan``.

Data flow: ObjectModel + target -> actor observation -> plan (scan, eq. (1)) -> 20 Hz
accelerations and q, qd -> resampled 120/480/500 Hz -> simulate in MJX -> Outcome.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import control, targets
from dnpr.config import EnvConfig, from_dict, to_dict
from dnpr.evalfile import SHIPPED_POLICY
from dnpr.files import read_npz
from dnpr.planning import chain, export
from dnpr.planning.objects import (ObjectModel, as_float, check_inputs, offsets_array,
                                   refuse_or_warn, stack_params)
from dnpr.planning.planner import compiled_planner
from dnpr.planning.policies import (UnsolvedTargetWarning, load_policy, planning_env, resolve,
                                    resolve_policy, shipped_env_config)
from dnpr.planning.simulate import Outcome, simulate_params


def horizon(env, steps, allow_extrapolation: bool = False) -> int:
    """The ``steps`` argument of the planning API -> the number of 20 Hz steps to plan (None:
    the training episode's length); anything but a positive whole number is refused, and so
    is a plan longer than the training episode (the actor's time input, step / episode
    length, would pass 1, which it never saw) unless ``allow_extrapolation`` (then warned)."""
    T = env.cfg.episode_length
    if steps is None:
        return T
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps must be a positive whole number of 50 ms steps, got {steps!r}")
    refuse_or_warn("", [f"steps={steps} beyond the trained episode of {T} steps "
                         f"({T * env.cfg.ctrl_dt:g} s): the actor's time input would pass 1"]
                    if steps > T else [], allow_extrapolation)
    return int(steps)


@dataclasses.dataclass
class Plan:
    """A 20 Hz plan: qdd [T, 6] held over each 50 ms step, and q, qd [T+1, 6] at the knots.

    ``env``: the EnvConfig of the policy that made it (its home pose, frames and physics),
    which ``simulate`` executes it in; None: the shipped policy's. ``segments``: for a
    180-degree plan made as two half turns, the steps of (first turn, return home, second
    turn); None for a plan of one piece.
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

    @property
    def duration(self) -> float:
        return self.qdd.shape[0] * self.dt

    def resample(self, hz: float):
        """(t, q, qd, qdd) at ``hz`` (120 sim, 480 paper robot, 500 servoJ), from eq. (1)."""
        t, q, qd, qdd = control.resample_trajectory(self.q[0], self.qd[0], self.qdd, self.dt, hz)
        return tuple(np.asarray(x) for x in (t, q, qd, qdd))

    def limit_violations(self, hz: float = 500) -> list[str]:
        t, q, qd, qdd = self.resample(hz)
        return export.check_limits(t, q, qd, qdd, self.object.size, self.object.mass)

    def to_servoj_csv(self, path: str, hz: float = 500, override_limits: bool = False) -> str:
        """Write the servoJ trajectory; refuse (LimitError) a plan over a UR5e limit."""
        return export.export_servoj(path, *self.resample(hz), self.object.size,
                                    self.object.mass, hz, override_limits, "plan")

    def save(self, path: str) -> str:
        """Write the plan as .npz (the suffix added if missing, as numpy does); returns the
        path written."""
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
        parts = ("" if self.segments is None else " as two half turns ("
                 + " + ".join(map(str, self.segments)) + " steps: turn, return home, turn)")
        return (f"plan for {self.target}: {self.qdd.shape[0]} steps x {self.dt * 1000:.0f} ms = "
                f"{self.duration:.2f} s{parts}; object size {self.object.size} m, mass "
                f"{self.object.mass} kg, mu {self.object.friction}, e {self.object.restitution}; "
                f"q5 {self.q5:.2f} rad; peak |qd| per joint "
                f"[{', '.join(f'{v:.2f}' for v in peak_qd)}] rad/s")


def npz_path(path) -> str:
    """The file ``np.savez`` writes for ``path``: ``.npz`` appended unless it ends so."""
    path = os.fspath(path)
    return path if path.endswith(".npz") else path + ".npz"


def plan(object, target, policy=None, q5: float | None = None,
         allow_extrapolation: bool = False, steps: int | None = None):
    """Plan offline for one object (returns a Plan) or a list of objects (a list of Plans).

    ``target``: a name of ``dnpr.TARGETS`` (or index), or one per object. ``policy``: a
    policy from ``load_policy``, a policy export or bank directory; None means the shipped
    one (a bank: each target is planned by its own policy, a 180-degree one possibly as two
    half turns with a return home between them, ``dnpr.planning.chain``). The plan carries
    the env it was made for (``Plan.env``), which ``simulate`` executes it in.

    ``q5``, the initial wrist-2 angle (one or one per object): None picks, per target, the
    centre of the q5 bin where the policy's shipped deployment-mode evaluation succeeded
    most often (``dnpr.planning.policies.q5_choice`` lists them); without an evaluation,
    the top of the trained range for pitch and the bottom for roll and yaw. A q5 given is
    used as given. Objects outside the trained ranges raise ValueError unless
    ``allow_extrapolation=True`` (then a warning); so does a q5 outside its range, and
    ``steps`` (each turn's length in 20 Hz steps; default the training episode's) beyond
    the training episode. A target that the evaluation has below 60% success warns
    (``UnsolvedTargetWarning``, naming the rate and the evaluation file; the rate at the
    plan's q5 where the evaluation has enough runs there, and a q5 range that succeeds).
    """
    single = isinstance(object, ObjectModel)
    objects = [object] if single else list(object)
    if not objects or not all(isinstance(o, ObjectModel) for o in objects):
        raise TypeError("plan() takes an ObjectModel or a non-empty list of them")
    many = isinstance(target, (list, tuple, np.ndarray))
    tgts = list(target) if many else [target] * len(objects)  # a bad one: target_index names it
    if len(tgts) != len(objects):
        raise ValueError(f"got {len(objects)} objects but {len(tgts)} targets")
    ids = [targets.target_index(t) for t in tgts]
    bank = resolve(policy)
    routes = [bank.route(i) for i in ids]
    params = stack_params(objects, ids, [r.q5 for r in routes] if q5 is None else q5)
    groups: dict = {}
    for i, r in enumerate(routes):
        groups.setdefault(id(r.policy), []).append(i)
    for idx in groups.values():  # every check before any compile
        r = routes[idx[0]]
        check_inputs([objects[i] for i in idx], params.q5[idx], r.env.cfg.randomization,
                     allow_extrapolation)
    bank.warn_unsolved(ids, params.q5)
    plans = [None] * len(objects)
    for idx in groups.values():
        r = routes[idx[0]]
        T = horizon(r.env, steps, allow_extrapolation)
        for chained in (False, True):
            sel = [i for i in idx if routes[i].chain == chained]
            if not sel:
                continue
            sub = jax.tree.map(lambda a: a[np.asarray(sel)], params)
            fn = compiled_chain_planner(r.env, T) if chained else compiled_planner(r.env, T, True)
            qdd, q, qd = jax.device_get(fn(r.policy, sub))
            seg = chain.segment_steps(T) if chained else None
            for j, i in enumerate(sel):
                plans[i] = Plan(np.asarray(qdd[j]), np.asarray(q[j]), np.asarray(qd[j]),
                                objects[i], targets.TARGET_LIST[ids[i]].name, float(params.q5[i]),
                                r.env.cfg.ctrl_dt, r.cfg.env if r.cfg is not None else None, seg)
    return plans[0] if single else plans


@functools.lru_cache(maxsize=8)
def compiled_chain_planner(env, steps: int):
    """One jitted, batched ``chain.plan_chained`` per (env, horizon of each turn)."""
    return jax.jit(jax.vmap(lambda policy, p: chain.plan_chained(policy, env, p, steps),
                            in_axes=(None, 0)))


@functools.lru_cache(maxsize=8)
def _compiled_simulate(env):
    return jax.jit(jax.vmap(lambda p, a, b, c: simulate_params(env, p, a, b, c)))


def simulate(plans, true_object: ObjectModel | None = None, placement_offset=(0.0, 0.0),
             com_offset=(0.0, 0.0, 0.0), env_cfg=None):
    """Execute plan(s) open loop in MJX on the true object (default: the planned one).

    Returns an Outcome (batched with a leading axis when given a list of plans, which must
    then have one length and one env). ``env_cfg``: the env to execute in; None: each plan's
    own (``Plan.env``), else the shipped policy's (``shipped_env_config``). A plan that does
    not start at that env's home is refused.
    """
    single = isinstance(plans, Plan)
    plans = [plans] if single else list(plans)
    if not plans or not all(isinstance(p, Plan) for p in plans):
        raise TypeError("simulate() takes a Plan or a non-empty list of Plan")
    cfgs = [env_cfg or p.env or shipped_env_config() for p in plans]
    if any(c != cfgs[0] for c in cfgs[1:]):
        raise ValueError("these plans were made for different envs (Plan.env): simulate each "
                         "policy's plans in a call of their own")
    if len({p.qdd.shape[0] for p in plans}) > 1:
        raise ValueError("these plans have different lengths (a 180-degree plan made as two "
                         "half turns is longer): simulate them in calls of their own")
    env = planning_env(cfgs[0])
    for i, p in enumerate(plans):
        if abs(p.dt - env.cfg.ctrl_dt) > 1e-6 * env.cfg.ctrl_dt:
            raise ValueError(f"plan {i} ({p.target}) holds {p.dt * 1000:g} ms steps, the simulator "
                             f"executes {env.cfg.ctrl_dt * 1000:g} ms ones")
        home = np.asarray(env.scene.home_q(p.q5))
        if not np.allclose(np.asarray(p.q[0], float), home, atol=1e-4):
            raise ValueError(f"plan {i} ({p.target}) starts at q {np.round(p.q[0], 4).tolist()}, "
                             f"not at this env's home {np.round(home, 4).tolist()}: simulate it "
                             "in the env of the policy that made it (env_cfg=)")
    if true_object is not None and not isinstance(true_object, ObjectModel):
        raise TypeError(f"true_object must be an ObjectModel or None, got {true_object!r}")
    for i, p in enumerate(plans):
        if p.nonfinite_field():
            raise ValueError(f"plan {i} ({p.target}) holds a NaN or infinite joint value: "
                             "nothing to execute")
    objs = [true_object or p.object for p in plans]
    params = stack_params(objs, [targets.TARGETS[p.target] for p in plans],
                          [p.q5 for p in plans])
    place, com = offsets_array(objs, placement_offset, com_offset)
    params = params.replace(placement=place, com_offset=com)
    stack = lambda k: jnp.asarray(np.stack([getattr(p, k) for p in plans]), jnp.float32)
    out = jax.device_get(_compiled_simulate(env)(params, stack("qdd"), stack("q"), stack("qd")))
    return jax.tree.map(lambda x: x[0], out) if single else out


__all__ = ["Plan", "Outcome", "plan", "simulate", "load_policy", "shipped_env_config",
           "SHIPPED_POLICY", "UnsolvedTargetWarning", "resolve_policy"]
