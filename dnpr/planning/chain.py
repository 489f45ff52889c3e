"""A 180-degree turn as two 90-degree ones (paper, Results, after Table IV): plan the half
turn, bring the arm back home slowly, then plan the half turn again for the same box
relabelled as it then lies (its extents permuted by the first turn), all in one trajectory
that is simulated and exported as one. ``Legs`` generalizes it: a target made of other
targets' plans, each by its own policy (roll as yaw, pitch, yaw), joined the same way.

The return is the smoothest one in eq. (1)'s own terms: constant accelerations over
``RETURN_STEPS`` 50 ms steps that end exactly at the home pose at rest, minimizing the sum
of squared changes of acceleration, from the first plan's last acceleration to zero (the
second plan starts with none). Pure JAX: jit, vmap and jvp go through it as through
``planner.plan_params``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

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


@dataclasses.dataclass(frozen=True)
class Legs:
    """How a composed target is planned: the targets of its legs (names of
    ``targets.TARGETS``, in the order executed) and the env each leg's policy plans in. Each
    leg's rotation applies to the box as the previous one left it (tray frame), so their
    product is the target's rotation (``check``)."""

    names: tuple[str, ...]
    envs: tuple = ()

    @property
    def indices(self) -> tuple[int, ...]:
        return tuple(targets.TARGETS[n] for n in self.names)

    def check(self, target: str) -> None:
        """ValueError unless the legs compose to ``target``'s rotation and each leg is a
        90-degree one (a composed or chained leg is not a plan of one policy)."""
        bad = [n for n in self.names if n not in targets.TARGETS or n in targets.HALF_TURNS]
        if bad or len(self.names) < 2:
            raise ValueError(f"{target}: legs must be two or more of the 90-degree targets "
                             f"{[n for n in targets.TARGETS if n not in targets.HALF_TURNS]}, "
                             f"got {list(self.names)}")
        R = np.eye(3)
        for i in self.indices:
            R = targets.TARGET_ROTATION[i] @ R
        if not np.allclose(R, targets.TARGET_ROTATION[targets.TARGETS[target]], atol=1e-5):
            raise ValueError(f"{target}: the legs {' + '.join(self.names)} do not compose to "
                             f"its rotation")


def start_on_tray(env, params: ObjectParams, turned, qdd, q, qd):
    """Where a plan so far (qdd [T, 6], q, qd [T+1, 6], executed in MJX on the model
    ``params`` from its start) leaves the box for the next leg: (placement [2] on the
    tray's x, y [m], yaw [] about its normal [rad] from aligned, in [-pi/2, pi/2)), as
    ``ObjectParams`` holds a start, the box relabelled by ``turned`` [3, 3] (the product of
    the legs' rotations so far). Not clipped to the start ranges the policy trained on
    (those are training's: the planning env draws aligned boxes), which were measured
    from where half turns leave the box (BUILD_NOTES "Training runs")."""
    _, (box_pos, box_rot, tray_pos, tray_rot, _) = env.scene.execute(
        env.model_for(params), params, q, qd, qdd)
    frame = env.scene.target_frame(tray_rot[-1])
    on_tray = frame.T @ box_rot[-1]
    aligned = turned @ env.scene.start_axes(None)  # the relabelled box, aligned
    delta = on_tray @ aligned.T  # about the normal, for a box lying flat
    # a box is itself turned half a turn about its normal: the yaw of least magnitude
    yaw = jnp.mod(jnp.arctan2(delta[1, 0], delta[0, 0]) + 0.5 * jnp.pi, jnp.pi) - 0.5 * jnp.pi
    return (tray_rot[-1].T @ (box_pos[-1] - tray_pos[-1]))[:2], yaw


def _joined(legs, params: ObjectParams, steps, return_steps: int, key):
    """Plan each leg (policy, env, target index) for the box as the legs before it left it
    (``targets.turned_size``), with a return home between legs (``return_home``; every
    leg's home at ``params.q5``) -> (qdd, q, qd) of the whole, as ``plan_params``. A leg
    whose env observes the start (``EnvConfig.observe_start``) plans from where the
    trajectory so far leaves the box on the model (``start_on_tray``); any other from the
    start ``params`` gives (the paper's policies know no other)."""
    keys = [None] * len(legs) if key is None else list(jax.random.split(key, len(legs)))
    parts, size, turned = [], params.size, jnp.eye(3)
    for (policy, env, target), k in zip(legs, keys):
        leg = params.replace(target=target, size=size)
        if parts:
            qdd, q, qd = parts[-1]
            parts.append(return_home(q, qd, qdd, env.scene.home_q(params.q5), return_steps,
                                     env.cfg.ctrl_dt))
            if env.cfg.observe_start:
                so_far = [jnp.concatenate([p[i] for p in parts]) for i in range(3)]
                knots = (so_far[0], *(jnp.concatenate([x, x[-1:]]) for x in so_far[1:]))
                placement, yaw = start_on_tray(env, params, turned, *knots)
                leg = leg.replace(placement=placement, yaw=yaw)
        parts.append(plan_params(policy, env, leg, steps, k))
        size = targets.turned_size(size, target)
        turned = jnp.asarray(targets.TARGET_ROTATION)[target] @ turned
    return tuple(jnp.concatenate([p[i] for p in parts]) for i in range(3))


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
    half = jnp.asarray(targets.HALF_INDEX)[params.target]
    return _joined([(policy, env, half)] * 2, params, steps, return_steps, key)


def plan_legs(policies, legs: Legs, params: ObjectParams, steps: int | None = None,
              return_steps: int = RETURN_STEPS, key=None):
    """Plan a composed target: ``legs`` (a ``Legs``), each by its policy in ``policies``
    (one per leg) in its env, joined by returns home, in the form of ``plan_params``. The
    q5 of ``params`` is every leg's (each at its own route's q5, the wrist turning the tray
    to the next home between legs, did worse: BUILD_NOTES "Banks")."""
    return _joined([(p, env, jnp.int32(i)) for p, env, i in
                    zip(policies, legs.envs, legs.indices)], params, steps, return_steps, key)


def planner(how):
    """The planner of a route that plans directly (``how`` False), as two half turns (True)
    or as ``Legs``: a function (policy, env, params, steps=None, key=None) -> (qdd, q, qd),
    where a composed route's policy is the tuple of its legs' policies."""
    if isinstance(how, Legs):
        return lambda policy, env, p, steps=None, key=None: plan_legs(policy, how, p, steps,
                                                                      key=key)
    return plan_chained if how else plan_params


def segment_steps(steps: int, how=True, return_steps: int = RETURN_STEPS):
    """The lengths, in 50 ms steps, of a chained plan's three parts (turn, return, turn),
    or of a composed one's legs and returns; None for a plan of one piece."""
    n = len(how.names) if isinstance(how, Legs) else 2 if how else 1
    return None if n == 1 else tuple([steps, return_steps] * (n - 1) + [steps])
