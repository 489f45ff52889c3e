"""Sensitivity of a plan's outcome to the object model (paper IV-B), by forward-mode AD
through the planner and simulator scans, by central differences, and smoothed.

Two derivatives of the smooth outcome score (``Outcome.score``: final orientation cosine
similarity minus d_p / d_p threshold) with respect to theta = (mass, friction):

- ``replanning``: the model the *policy* sees changes (the plan is recomputed), the true
  object stays — how much a modelling error in the planner's input matters;
- ``physics``: the *true* object changes, the plan is held fixed — how sensitive the
  executed trajectory is to the real object.

Reverse mode fails through MJX's solver while-loop, so AD is forward mode (``jax.jacfwd``,
two tangents). Contact makes the score non-smooth: raw AD and small-step differences can
disagree wildly (shared/DESIGN.md), so the default estimate is the Gaussian-smoothed
gradient E[(f(theta + s u) - f(theta - s u)) u] / (2 s), u ~ N(0, diag(scale^2)),
estimated with antithetic samples — the gradient of the score averaged over small model
perturbations. ``method="ad"`` returns the raw forward-mode derivative.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import console, targets
from dnpr.envs.physics import ObjectParams, batched
from dnpr.robot.objects import ObjectModel, check_inputs
from dnpr.planning.chain import planner as _planner
from dnpr.planning.simulate import simulate_params
from dnpr.planning.api import horizon
from dnpr.planning.policies import resolve

PARAM_NAMES = ("mass", "friction")


def _with_theta(p: ObjectParams, theta) -> ObjectParams:
    return p.replace(mass=theta[0], friction=theta[1])




def replanning_score(policy, env, planned: ObjectParams, true: ObjectParams, theta, steps=None,
                     chained: bool = False):
    """Score of executing, on ``true``, the plan made for ``planned`` with (mass, friction) = theta."""
    qdd, q, qd = _planner(chained)(policy, env, _with_theta(planned, theta), steps)
    return simulate_params(env, true, qdd, q, qd).score


def physics_score(env, true: ObjectParams, qdd, q, qd, theta):
    """Score of executing the fixed plan (qdd, q, qd) on ``true`` with (mass, friction) = theta."""
    return simulate_params(env, _with_theta(true, theta), qdd, q, qd).score


@functools.lru_cache(maxsize=8)
def _compiled(env, steps, chained=False):
    rep = lambda pol, a, b, th: replanning_score(pol, env, a, b, th, steps, chained)
    phy = lambda b, qdd, q, qd, th: physics_score(env, b, qdd, q, qd, th)
    return {
        "plan": jax.jit(lambda pol, p: _planner(chained)(pol, env, p, steps)),
        "physics": jax.jit(phy),
        "replanning_ad": jax.jit(jax.jacfwd(rep, argnums=3)),
        "physics_ad": jax.jit(jax.jacfwd(phy, argnums=4)),
    }


@functools.lru_cache(maxsize=8)
def _smoothed_scores(env, steps, chained=False):
    """(policy, params, theta, u_rep [K, 2], u_phy [K, 2]) -> scores [1 + 4K]: the model's
    own outcome, then replanning at theta + u_rep, theta - u_rep (true object unchanged),
    then the model's plan on true objects at theta + u_phy, theta - u_phy.

    One vmapped planner for all 1 + 2K plans and one vmapped simulator for all 1 + 4K
    executions: the simulator's 600-step scan runs once, not three times (the model's
    score, the replanning batch, the physics batch), which is what a GPU call waits on."""

    def f(policy, params, theta, u_rep, u_phy):
        th_plan = jnp.concatenate([theta[None], theta + u_rep, theta - u_rep])
        plans = jax.vmap(lambda th: _planner(chained)(policy, env, _with_theta(params, th),
                                                      steps))(th_plan)
        k2 = 2 * u_phy.shape[0]  # the physics half executes the model's plan, plans[0]
        qdd, q, qd = (jnp.concatenate([x, jnp.repeat(x[:1], k2, 0)]) for x in plans)
        th_true = jnp.concatenate([jnp.broadcast_to(theta, th_plan.shape),
                                   theta + u_phy, theta - u_phy])
        return batched(lambda th, a, b, c: physics_score(env, params, a, b, c, th))(
            th_true, qdd, q, qd)

    return jax.jit(f)


def perturbations(key, samples, scale):
    """The smoothing draws u [K, 2] ~ N(0, diag(scale^2)), scale [2]."""
    return jax.random.normal(key, (samples, scale.shape[0])) * scale


def antithetic_terms(plus, minus, u, scale):
    """One estimate per pair [K, 2] from f(theta + u_k) and f(theta - u_k), each [K]."""
    return (plus - minus)[:, None] * u / (2 * scale**2)


def antithetic_gradient(plus, minus, u, scale):
    """The smoothing estimate: the mean of the pairs' estimates [2]."""
    return jnp.mean(antithetic_terms(plus, minus, u, scale), axis=0)


def antithetic_stderr(plus, minus, u, scale):
    """The standard error of ``antithetic_gradient`` [2]: the pairs' sample std over
    sqrt(K) (NaN for one pair). On a contact-rich plan the spread includes the simulation's
    chaos: float rounding alone moved the model's own score by 0.006 between two batch
    layouts on a GPU (BUILD_NOTES "Sensitivity")."""
    t = antithetic_terms(plus, minus, u, scale)
    k = t.shape[0]
    if k < 2:
        return jnp.full(t.shape[1:], jnp.nan)
    return jnp.std(t, axis=0, ddof=1) / np.sqrt(k)


def smoothed_gradient(f_batch, theta, scale, samples, key):
    """Antithetic Gaussian-smoothing gradient of f at theta: f_batch maps [K, 2] -> [K]."""
    u = perturbations(key, samples, jnp.broadcast_to(jnp.asarray(scale), theta.shape))
    vals = f_batch(jnp.concatenate([theta + u, theta - u]))
    return antithetic_gradient(vals[:samples], vals[samples:], u, scale)


def central_difference(f_batch, theta, eps):
    """Central differences per component with step eps[i] (one batched call)."""
    eye = jnp.diag(jnp.asarray(eps, jnp.float32))
    vals = f_batch(jnp.concatenate([theta + eye, theta - eye]))
    n = theta.shape[0]
    return (vals[:n] - vals[n:]) / (2 * jnp.asarray(eps))


def sensitivity(object, target, policy=None, q5: float | None = None, method: str = "smoothed",
                scale=(0.02, 0.05), samples: int = 16, seed: int = 0, steps: int | None = None,
                allow_extrapolation: bool = False, progress: bool = False):
    """d(outcome score)/d(mass, friction), through replanning and through physics.

    Returns ``{"score": s, "replanning": {"mass": .., "friction": ..}, "physics": {...},
    "stderr": {"replanning": {...}, "physics": {...}}, "method": method}``. method:
    "smoothed" (default; Gaussian smoothing with per-parameter std ``scale`` and
    ``samples`` antithetic pairs; ``stderr`` is each estimate's standard error over the
    pairs, NaN for one pair: a component within about two of them of zero is not resolved,
    so raise ``samples``) or "ad" (raw forward-mode AD; ``stderr`` None). An
    object outside the trained ranges is refused unless ``allow_extrapolation``, as in
    ``dnpr.plan``. ``progress``: say on stderr what runs while it compiles and runs (a
    bar over the four calls of "ad"; "smoothed" is one call, by design: the simulation's
    scan runs once for all its executions).
    """
    if not isinstance(object, ObjectModel):
        raise TypeError(f"sensitivity() takes one ObjectModel, got {type(object).__name__}")
    if method not in ("smoothed", "ad"):
        raise ValueError(f"method must be 'smoothed' or 'ad', got {method!r}")
    sc = np.asarray(scale, np.float64)
    if sc.shape not in ((), (2,)) or not np.all(np.isfinite(sc)) or np.any(sc <= 0):
        raise ValueError(f"scale must be one or two (mass, friction) positive stds, got {scale!r}")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be a positive whole number of pairs, got {samples!r}")
    # a 180-degree route may chain two half turns; a slippery box may have a route of its own
    route = resolve(policy).route(target, object.friction)
    policy, env, chained = route.policy, route.env, route.chain
    q5 = route.q5 if q5 is None else q5
    check_inputs([object], q5, env.cfg.randomization, allow_extrapolation)
    params = object.to_params(targets.target_index(target), q5)
    T = horizon(env, steps, allow_extrapolation)
    theta = jnp.array([object.mass, object.friction], jnp.float32)
    as_dict = lambda g: dict(zip(PARAM_NAMES, np.asarray(g, float).tolist()))
    if method == "ad":
        fns = _compiled(env, T, chained)
        with console.bar(4, "sensitivity, forward-mode AD (each call compiles once)", "call",
                         progress) as bar:
            qdd, q, qd = fns["plan"](policy, params)
            bar.update(1)
            score = float(fns["physics"](params, qdd, q, qd, theta))
            bar.update(1)
            g_rep = jax.block_until_ready(fns["replanning_ad"](policy, params, params, theta))
            bar.update(1)
            g_phy = jax.block_until_ready(fns["physics_ad"](params, qdd, q, qd, theta))
            bar.update(1)
        stderr = None
    else:  # the keys and draws of smoothed_gradient, all executions in one call
        k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
        sc = jnp.broadcast_to(jnp.asarray(sc, jnp.float32), (2,))
        u_rep, u_phy = (perturbations(k, samples, sc) for k in (k1, k2))
        t0 = console.stage(f"sensitivity, smoothed: {1 + 2 * samples} plans, {1 + 4 * samples} "
                           "simulations in one call (compiling it, first call only)", progress)
        v = jax.block_until_ready(_smoothed_scores(env, T, chained)(policy, params, theta, u_rep,
                                                                     u_phy))
        console.done("sensitivity", t0, progress)
        score = float(v[0])
        rep_plus, rep_minus, phy_plus, phy_minus = v[1:].reshape(4, samples)
        g_rep = antithetic_gradient(rep_plus, rep_minus, u_rep, sc)
        g_phy = antithetic_gradient(phy_plus, phy_minus, u_phy, sc)
        stderr = {"replanning": as_dict(antithetic_stderr(rep_plus, rep_minus, u_rep, sc)),
                  "physics": as_dict(antithetic_stderr(phy_plus, phy_minus, u_phy, sc))}
    return {"score": score, "replanning": as_dict(g_rep), "physics": as_dict(g_phy),
            "stderr": stderr, "method": method}
