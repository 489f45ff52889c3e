"""The public planning API: ``dnpr.plan``, ``dnpr.simulate``, ``dnpr.load_policy``
(``Plan`` and its file format: ``plans``; which policy plans what: ``policies``).

Data flow: ObjectModel + target -> actor observation -> plan (scan, eq. (1)) -> 20 Hz
accelerations and q, qd -> resampled 120/480/500 Hz -> simulate in MJX -> Outcome.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.config import EnvConfig
from dnpr.envs.physics import batched
from dnpr.evalfile import SHIPPED_POLICY
from dnpr.planning import chain
from dnpr.planning.planner import compiled_planner
from dnpr.planning.plans import Plan
from dnpr.robot.objects import (ObjectModel, as_list, check_inputs, offsets_array,
                                refuse_or_warn, stack_params)
from dnpr.planning.policies import (UnsolvedTargetWarning, load_policy, planning_env, resolve,
                                    resolve_policy, shipped_env_config, env_of, home_of)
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


def plan(object, target, policy=None, q5: float | None = None,
         allow_extrapolation: bool = False, steps: int | None = None):
    """Plan offline for one object (returns a Plan) or a list of objects (a list of Plans).

    ``target``: a name of ``dnpr.TARGETS`` (or index), or one per object. ``policy``: a
    policy from ``load_policy``, a policy export or bank directory; None means the shipped
    one (a bank: each target is planned by its own policy, a 180-degree one possibly as two
    half turns with a return home between them, ``dnpr.planning.chain``, or by another
    route for a box modelled under its low-friction threshold). The plan carries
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
    single, objects = as_list(object, ObjectModel, "plan()")
    many = isinstance(target, (list, tuple, np.ndarray))
    tgts = list(target) if many else [target] * len(objects)  # a bad one: target_index names it
    if len(tgts) != len(objects):
        raise ValueError(f"got {len(objects)} objects but {len(tgts)} targets")
    ids = [targets.target_index(t) for t in tgts]
    bank = resolve(policy)
    routes = [bank.route(i, o.friction) for i, o in zip(ids, objects)]  # by the model's friction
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
        for how in dict.fromkeys(routes[i].chain for i in idx):
            sel = [i for i in idx if routes[i].chain == how]
            sub = jax.tree.map(lambda a: a[np.asarray(sel)], params)
            fn = compiled_chain_planner(r.env, T, how) if how else compiled_planner(r.env, T, True)
            qdd, q, qd = jax.device_get(fn(r.policy, sub))
            seg = chain.segment_steps(T, how)
            for j, i in enumerate(sel):
                plans[i] = Plan(np.asarray(qdd[j]), np.asarray(q[j]), np.asarray(qd[j]),
                                objects[i], targets.TARGET_LIST[ids[i]].name, float(params.q5[i]),
                                r.env.cfg.ctrl_dt, r.cfg.env if r.cfg is not None else None, seg)
    return plans[0] if single else plans


@functools.lru_cache(maxsize=8)
def compiled_chain_planner(env, steps: int, how=True):
    """One jitted, batched ``chain.plan_chained`` (or composed ``chain.Legs``) per (env,
    horizon of each turn, how)."""
    one = chain.planner(how)
    return jax.jit(jax.vmap(lambda policy, p: one(policy, env, p, steps), in_axes=(None, 0)))


@functools.lru_cache(maxsize=8)
def _compiled_simulate(env):
    return jax.jit(batched(lambda p, a, b, c: simulate_params(env, p, a, b, c)))


def simulate(plans, true_object: ObjectModel | None = None, placement_offset=(0.0, 0.0),
             com_offset=(0.0, 0.0, 0.0), env_cfg=None):
    """Execute plan(s) open loop in MJX on the true object (default: the planned one).

    Returns an Outcome for one plan; for a list, an Outcome batched with a leading axis when
    the plans share one env and one length, else a list of Outcomes in the plans' order
    (a bank's six directions: each group of one env and length runs in one batch).
    ``env_cfg``: the env to execute in; None: each plan's own (``policies.env_of``: its
    ``Plan.env``, or for a plan file without one the env whose home it starts at). A plan
    that does not start at that env's home, or whose step is not its control step, is
    refused.
    """
    single, plans = as_list(plans, Plan, "simulate()")
    if true_object is not None and not isinstance(true_object, ObjectModel):
        raise TypeError(f"true_object must be an ObjectModel or None, got {true_object!r}")
    if env_cfg is not None and not isinstance(env_cfg, EnvConfig):
        raise TypeError(f"env_cfg must be an EnvConfig (a plan's .env, a policy config's "
                        f".env) or None, got {env_cfg!r:.80}")
    cfgs = [env_cfg or env_of(p) for p in plans]
    groups: dict = {}  # (env config, length) -> the plans' indices, in order
    for i, (c, p) in enumerate(zip(cfgs, plans)):
        groups.setdefault((c, p.qdd.shape[0]), []).append(i)
    outs = [(idx, _simulate_group([plans[i] for i in idx], idx, cfg, true_object,
                                  placement_offset, com_offset))
            for (cfg, _), idx in groups.items()]
    if len(outs) == 1:
        out = outs[0][1]
        return jax.tree.map(lambda x: x[0], out) if single else out
    each = {i: jax.tree.map(lambda x, j=j: x[j], out)
            for idx, out in outs for j, i in enumerate(idx)}
    return [each[i] for i in range(len(plans))]


def execution_problem(plan: Plan, env_cfg=None) -> str | None:
    """Why ``plan`` cannot be executed in ``env_cfg`` (None: its own, ``env_of``), or None:
    a step other than the env's control step, a start off the env's home, a NaN."""
    cfg = env_cfg or env_of(plan)
    ctrl_dt = planning_env(cfg).cfg.ctrl_dt
    if abs(plan.dt - ctrl_dt) > 1e-6 * ctrl_dt:
        return (f"holds {plan.dt * 1000:g} ms steps, the simulator executes "
                f"{ctrl_dt * 1000:g} ms ones")
    home = home_of(plan, cfg)
    if home is not None:
        # a plan without its env: env_of tried the earlier policy's home too
        nor = " (nor of the earlier policy's)" if env_cfg is None and plan.env is None else ""
        return (f"starts at q {np.round(plan.q[0], 4).tolist()}, not at the home of its env "
                f"{np.round(home, 4).tolist()}{nor}: plan it again (dnpr plan ... --out), or "
                "simulate it in its policy's env (env_cfg=)")
    if plan.nonfinite_field():
        return "holds a NaN or infinite joint value: nothing to execute"
    return None


def _simulate_group(plans, idx, cfg, true_object, placement_offset, com_offset):
    """simulate() of plans of one env config and one length -> a batched Outcome
    (``idx``: the plans' positions in the caller's list, for the messages)."""
    env = planning_env(cfg)
    for i, p in zip(idx, plans):
        problem = execution_problem(p, cfg)
        if problem is not None:
            raise ValueError(f"plan {i} ({p.target}) {problem}")
    objs = [true_object or p.object for p in plans]
    params = stack_params(objs, [targets.TARGETS[p.target] for p in plans],
                          [p.q5 for p in plans])
    place, com = offsets_array(objs, placement_offset, com_offset)
    params = params.replace(placement=place, com_offset=com)
    stack = lambda k: jnp.asarray(np.stack([getattr(p, k) for p in plans]), jnp.float32)
    return jax.device_get(_compiled_simulate(env)(params, stack("qdd"), stack("q"), stack("qd")))


__all__ = ["Plan", "Outcome", "plan", "simulate", "execution_problem", "load_policy", "shipped_env_config",
           "SHIPPED_POLICY", "UnsolvedTargetWarning", "resolve_policy"]
