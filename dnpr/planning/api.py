"""The public planning API: ``dnpr.plan``, ``dnpr.simulate``, ``dnpr.load_policy``, ``Plan``.

Data flow: ObjectModel + target -> actor observation -> plan (scan, eq. (1)) -> 20 Hz
accelerations and q, qd -> resampled 120/480/500 Hz -> simulate in MJX -> Outcome.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import warnings
import zipfile

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import control, targets
from dnpr.config import uniform_targets
from dnpr.envs import make
from dnpr.evalfile import BAR_MIN, SHIPPED_POLICY, check_eval, shipped_eval
from dnpr.planning import export
from dnpr.planning.objects import (ObjectModel, as_float, check_inputs, offsets_array, q5_bin,
                                   refuse_or_warn, stack_params)
from dnpr.planning.planner import compiled_planner
from dnpr.planning.simulate import Outcome, simulate_params


class UnsolvedTargetWarning(UserWarning):
    """The policy's own deployment-mode evaluation says plans for this target mostly fail."""


_EVALUATED: dict[int, tuple] = {}
"""id(policy) -> (policy, eval JSON) for policies loaded from an export with an evaluation
of the same arrays beside it (``dnpr ship`` puts it there)."""

Q5_BIN_MIN_RUNS = 10
"""A q5 bin of the evaluation speaks for a plan's q5 when it holds at least this many runs
of the target (else the target's rate over all q5 does)."""


@functools.lru_cache(maxsize=4)
def _load(path: str):
    from dnpr.agents.policy import PolicyLoadError, fingerprint
    from dnpr.agents.policy import load_policy as _load_policy

    policy, cfg = _load_policy(path)
    try:
        result = shipped_eval(path, check=False)
        about = result.get("policy")
        if not (isinstance(about, dict) and about.get("fingerprint") == fingerprint(policy)):
            return policy, cfg  # an evaluation of other arrays (or too old to say) says nothing
        check_eval(result, result["path"])
    except FileNotFoundError:  # an export without an evaluation (a training run's)
        return policy, cfg
    except ValueError as e:  # its plans' unsolved-target warnings would be lost silently
        raise PolicyLoadError(f"{e} (the evaluation beside the policy in {path}: fix or "
                              "remove it)") from None
    _EVALUATED[id(policy)] = (policy, result)
    return policy, cfg


def _q5_bins(v: dict, edges: list) -> list[tuple | None]:
    """Per q5 bin of one target's evaluation: (lo, hi, success, runs), or None where the bin
    holds too few runs to speak for it (or the evaluation predates per-bin counts)."""
    counts = v.get("n_by_q5", [0] * (len(edges) - 1))
    return [(edges[b], edges[b + 1], r, c) if c >= Q5_BIN_MIN_RUNS and np.isfinite(r) else None
            for b, (r, c) in enumerate(zip(v["success_by_q5"], counts))]


def _warn_unsolved(policy, ids, q5s) -> None:
    """Warn for each (target index, q5) whose success in the policy's own evaluation is
    under issue 4's per-direction bar (a plan for it would likely fail when executed):
    never a silent wrong plan. The rate is the evaluation's at the plan's q5 (its bin)
    where that bin holds enough runs, else over all q5; the warning names a q5 range
    where the target does reach the bar, if the evaluation has one."""
    entry = _EVALUATED.get(id(policy))
    if entry is None or entry[0] is not policy:
        return
    result = entry[1]
    edges = result["mean"]["q5_bin_edges"]
    for i, b in dict.fromkeys(zip(ids, q5_bin(q5s, edges).tolist())):
        name = targets.TARGET_LIST[i].name
        v = result["mean"]["per_target"].get(name)
        if v is None:
            continue
        bins = _q5_bins(v, edges)
        rate, runs, where = (bins[b][2], bins[b][3], f" with q5 in [{bins[b][0]:.2f}, "
                             f"{bins[b][1]:.2f}] rad") if bins[b] else (v["success"], v["n"], "")
        if rate >= BAR_MIN:
            continue
        good = [x for x in bins if x and x[2] >= BAR_MIN]
        hint = (f"; it reaches {good[-1][2]:.0%} with q5 in [{good[-1][0]:.2f}, "
                f"{good[-1][1]:.2f}] rad (plan(..., q5=...))") if good else ""
        warnings.warn(
            f"{name}: this policy's plans succeeded in {rate:.0%} of {runs} deployment-mode "
            f"runs{where} ({os.path.basename(result['path'])}){hint}; check the plan with "
            "dnpr.simulate before executing it", UnsolvedTargetWarning, stacklevel=3)


def load_policy(path: str | None = None):
    """(policy, train config) from a policy export; no argument: the shipped checkpoint."""
    path = os.path.abspath(path or SHIPPED_POLICY)
    return _load(path)


@functools.lru_cache(maxsize=4)
def _env(env_cfg):
    """The env a policy plans and is simulated in: its training env with the Table I
    target draw (a curriculum's target weights only shaped training)."""
    return make(uniform_targets(env_cfg))


@functools.lru_cache(maxsize=1)
def shipped_env_config():
    """The env the shipped policy was trained in (its conventions: base, home, target
    frame), read from its export: the default of ``simulate`` and the viewer."""
    return load_policy(None)[1].env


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


def resolve_policy(policy):
    """The ``policy`` argument of the planning API -> (Policy, env it was trained in).

    None: the shipped checkpoint; a str: a policy export directory; a (Policy, TrainConfig)
    pair as ``load_policy`` returns; a bare Policy: with the default env.
    """
    from dnpr.agents.policy import Policy
    from dnpr.config import TrainConfig

    if policy is None or isinstance(policy, (str, os.PathLike)):
        policy, cfg = load_policy(None if policy is None else os.fspath(policy))
        return policy, _env(cfg.env)
    if (isinstance(policy, tuple) and len(policy) == 2 and isinstance(policy[0], Policy)
            and isinstance(policy[1], TrainConfig)):
        return policy[0], _env(policy[1].env)
    if isinstance(policy, Policy):
        return policy, _env(None)
    raise TypeError("policy must be None (the shipped checkpoint), a policy export directory, "
                    "a (Policy, TrainConfig) pair as load_policy returns, or a Policy; got "
                    f"{type(policy).__name__}")


@dataclasses.dataclass
class Plan:
    """A 20 Hz plan: qdd [T, 6] held over each 50 ms step, and q, qd [T+1, 6] at the knots."""

    qdd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    object: ObjectModel
    target: str
    q5: float = 0.0
    dt: float = 0.05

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
        np.savez(path, qdd=self.qdd, q=self.q, qd=self.qd, size=np.array(o.size),
                 mass=o.mass, friction=o.friction, restitution=o.restitution,
                 target=self.target, q5=self.q5, dt=self.dt, format="dnpr-plan-1")
        return path

    @classmethod
    def load(cls, path: str) -> "Plan":
        if not os.path.exists(path):
            raise FileNotFoundError(f"no plan file at {path}")
        if os.path.isdir(path):
            raise ValueError(f"{path} is a directory, not a dnpr plan")
        if not zipfile.is_zipfile(path):  # (numpy would offer to unpickle it)
            raise ValueError(f"{path} is not a dnpr plan: not an .npz archive (a plan is "
                             "written by `dnpr plan --out` or Plan.save)")
        try:
            with np.load(path, allow_pickle=False) as z:
                f = {k: z[k] for k in z.files}
        except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
            raise ValueError(f"{path} is not a readable dnpr plan: {e}") from None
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
            plan = cls(f["qdd"], f["q"], f["qd"], obj, str(one["target"]), one["q5"].item(),
                       one["dt"].item())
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
        return (f"plan for {self.target}: {self.qdd.shape[0]} steps x {self.dt * 1000:.0f} ms = "
                f"{self.duration:.2f} s; object size {self.object.size} m, mass {self.object.mass} kg, "
                f"mu {self.object.friction}, e {self.object.restitution}; peak |qd| per joint "
                f"[{', '.join(f'{v:.2f}' for v in peak_qd)}] rad/s")


def npz_path(path) -> str:
    """The file ``np.savez`` writes for ``path``: ``.npz`` appended unless it ends so."""
    path = os.fspath(path)
    return path if path.endswith(".npz") else path + ".npz"


def plan(object, target, policy=None, q5: float = 0.0, allow_extrapolation: bool = False,
         steps: int | None = None):
    """Plan offline for one object (returns a Plan) or a list of objects (a list of Plans).

    ``target``: a name of ``dnpr.TARGETS`` (or index), or one per object. ``policy``: a
    policy from ``load_policy`` or a path; None means the shipped checkpoint. Objects outside
    the trained ranges raise ValueError unless ``allow_extrapolation=True`` (then a warning);
    so does ``q5``, the initial wrist-2 angle (one or one per object), outside its range,
    and ``steps`` (the plan's length in 20 Hz steps; default the training episode's) beyond
    the training episode. A target that the policy's shipped evaluation has below 60% success warns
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
    policy, env = resolve_policy(policy)
    params = stack_params(objects, ids, q5)
    check_inputs(objects, params.q5, env.cfg.randomization, allow_extrapolation)
    _warn_unsolved(policy, ids, params.q5)
    T = horizon(env, steps, allow_extrapolation)
    qdd, q, qd = jax.device_get(compiled_planner(env, T, True)(policy, params))
    plans = [Plan(np.asarray(qdd[i]), np.asarray(q[i]), np.asarray(qd[i]), objects[i],
                  targets.TARGET_LIST[ids[i]].name, float(params.q5[i]), env.cfg.ctrl_dt)
             for i in range(len(objects))]
    return plans[0] if single else plans


@functools.lru_cache(maxsize=8)
def _compiled_simulate(env):
    return jax.jit(jax.vmap(lambda p, a, b, c: simulate_params(env, p, a, b, c)))


def simulate(plans, true_object: ObjectModel | None = None, placement_offset=(0.0, 0.0),
             com_offset=(0.0, 0.0, 0.0), env_cfg=None):
    """Execute plan(s) open loop in MJX on the true object (default: the planned one).

    Returns an Outcome (batched with a leading axis when given a list of plans).
    ``env_cfg``: the env to execute in; None: the shipped policy's (``shipped_env_config``).
    A plan that does not start at that env's home is refused.
    """
    single = isinstance(plans, Plan)
    plans = [plans] if single else list(plans)
    env = _env(shipped_env_config() if env_cfg is None else env_cfg)
    if not plans or not all(isinstance(p, Plan) for p in plans):
        raise TypeError("simulate() takes a Plan or a non-empty list of Plan")
    for i, p in enumerate(plans):
        home = np.asarray(env.scene.home_q(p.q5))
        if not np.allclose(np.asarray(p.q[0], float), home, atol=1e-4):
            raise ValueError(f"plan {i} ({p.target}) starts at q {np.round(p.q[0], 4).tolist()}, "
                             f"not at this env's home {np.round(home, 4).tolist()}: simulate it "
                             "with env_cfg= the env of the policy that made it")
    if true_object is not None and not isinstance(true_object, ObjectModel):
        raise TypeError(f"true_object must be an ObjectModel or None, got {true_object!r}")
    for i, p in enumerate(plans):
        if p.nonfinite_field():
            raise ValueError(f"plan {i} ({p.target}) holds a NaN or infinite joint value: "
                             "nothing to execute")
        if abs(p.dt - env.cfg.ctrl_dt) > 1e-6 * env.cfg.ctrl_dt:
            raise ValueError(f"plan {i} ({p.target}) holds {p.dt * 1000:g} ms steps, the simulator "
                             f"executes {env.cfg.ctrl_dt * 1000:g} ms ones")
    objs = [true_object or p.object for p in plans]
    params = stack_params(objs, [targets.TARGETS[p.target] for p in plans],
                          [p.q5 for p in plans])
    place, com = offsets_array(objs, placement_offset, com_offset)
    params = params.replace(placement=place, com_offset=com)
    stack = lambda k: jnp.asarray(np.stack([getattr(p, k) for p in plans]), jnp.float32)
    out = jax.device_get(_compiled_simulate(env)(params, stack("qdd"), stack("q"), stack("qd")))
    return jax.tree.map(lambda x: x[0], out) if single else out


__all__ = ["Plan", "Outcome", "plan", "simulate", "load_policy", "shipped_env_config",
           "SHIPPED_POLICY",
           "UnsolvedTargetWarning"]
