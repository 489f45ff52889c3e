"""A 180-degree turn as two 90-degree ones (paper, Results, after Table IV): plan the half
turn, bring the arm back home slowly, then plan the half turn again for the same box
relabelled as it then lies (its extents permuted by the first turn), all in one trajectory
that is simulated and exported as one.

The return is the smoothest one in eq. (1)'s own terms: constant accelerations over
``RETURN_STEPS`` 50 ms steps that end exactly at the home pose at rest, minimizing the sum
of squared changes of acceleration, from the first plan's last acceleration to zero (the
second plan starts with none). Pure JAX: jit, vmap and jvp go through it as through
``planner.plan_params``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dnpr import control, targets
from dnpr.envs.physics import ObjectParams
from dnpr.planning.planner import plan_params

RETURN_STEPS = 30
"""50 ms steps of the return home between the two half turns (1.5 s): slow enough that a
box resting on the tray stays put (tests/test_chain.py measures it), short next to the
two 4.8 s plans."""


def return_accelerations(q, qd, qdd_prev, home, steps: int, dt: float):
    """Accelerations [steps, 6], each held for ``dt``, that bring (q, qd) [6] to (home, 0)
    under eq. (1), with the least sum of squared acceleration changes (from ``qdd_prev``
    at the start to 0 at the end). Exact up to rounding: one linear (KKT) solve."""
    n = steps
    k = jnp.arange(n, dtype=jnp.float32)
    # q_n = q + n dt qd + sum_k dt^2 (n - k - 1/2) a_k;  qd_n = qd + dt sum_k a_k
    M = jnp.stack([dt * dt * (n - k - 0.5), jnp.full((n,), dt)])  # [2, n]
    r = jnp.stack([home - q - n * dt * qd, -qd])  # [2, 6]
    # differences a_0 - a_prev, a_1 - a_0, ..., 0 - a_{n-1}: D a - c
    D = jnp.eye(n + 1, n) - jnp.eye(n + 1, n, k=-1)
    c = jnp.zeros((n + 1, 6)).at[0].set(qdd_prev)
    kkt = jnp.block([[2.0 * D.T @ D, M.T], [M, jnp.zeros((2, 2))]])
    rhs = jnp.concatenate([2.0 * D.T @ c, r])
    return jnp.linalg.solve(kkt, rhs)[:n]


def integrate_steps(q, qd, qdd, dt):
    """Eq. (1) over accelerations [T, 6] from (q, qd): the knots after each step, [T, 6] x 2."""
    def body(carry, a):
        nxt = control.integrate(*carry, a, dt)
        return nxt, nxt

    return jax.lax.scan(body, (q, qd), qdd)[1]


def return_home(q, qd, qdd, home, steps: int, dt: float):
    """The return from a plan (its knots q, qd [T+1, 6] and accelerations qdd [T, 6]) to
    ``home`` at rest, in the pieces a joined trajectory appends after that plan:
    (qdd [steps, 6], q [steps - 1, 6], qd [steps - 1, 6]); the return's last knot, home at
    rest up to rounding, is left for the next plan's first (exactly home, at rest)."""
    qdd_r = return_accelerations(q[-1], qd[-1], qdd[-1], home, steps, dt)
    q_r, qd_r = integrate_steps(q[-1], qd[-1], qdd_r, dt)
    return qdd_r, q_r[:-1], qd_r[:-1]


def plan_chained(policy, env, params: ObjectParams, steps: int | None = None,
                 return_steps: int = RETURN_STEPS, key=None):
    """Plan ``params.target`` (a 180-degree one) as half turn, return home, half turn:
    (qdd [T, 6], q [T+1, 6], qd [T+1, 6]) with T = 2 * steps + return_steps, in the form of
    ``planner.plan_params`` (a 90-degree target gets a plain plan). Both halves plan from
    the model alone, the second for the box centred and aligned with the tray again, with
    ``targets.turned_size`` as its size. ``key``: sample both halves' actions (as
    ``plan_params``) instead of taking their mean."""
    if not env.scene.tray_frames:
        raise ValueError("a chained plan needs tray-relative targets (env.targets_frame: "
                         "tray): the second turn starts from the box as it lies on the tray")
    dt = env.cfg.ctrl_dt
    k1, k2 = (None, None) if key is None else jax.random.split(key)
    half = params.replace(target=jnp.asarray(targets.HALF_INDEX)[params.target])
    qdd1, q1, qd1 = plan_params(policy, env, half, steps, k1)
    qdd_r, q_r, qd_r = return_home(q1, qd1, qdd1, env.scene.home_q(params.q5),
                                   return_steps, dt)
    turned = half.replace(size=targets.turned_size(params.size, half.target))
    qdd2, q2, qd2 = plan_params(policy, env, turned, steps, k2)
    return (jnp.concatenate([qdd1, qdd_r, qdd2]), jnp.concatenate([q1, q_r, q2]),
            jnp.concatenate([qd1, qd_r, qd2]))


def segment_steps(steps: int, return_steps: int = RETURN_STEPS) -> tuple[int, int, int]:
    """The lengths, in 50 ms steps, of a chained plan's three parts."""
    return (steps, return_steps, steps)
