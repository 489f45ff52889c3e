"""Open-loop execution of a plan in MJX on the true object (deployment mode).

The plan's 20 Hz accelerations and the q, qd they imply become PD targets at the physics
rate exactly as in training (``Scene.step``); nothing is fed back to the plan.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from dnpr.envs import rewards
from dnpr.envs.physics import ObjectParams, batched, physics_precision
from dnpr.envs.reorient import ReorientEnv
from dnpr.planning.chain import planner
from dnpr.targets import TARGET_LIST, TARGET_ROTATION

REST_SPEED = 0.25  # m/s: box speed relative to the tray below which it counts as resting


@struct.dataclass
class Outcome:
    """Result of executing one plan (leading batch axes allowed).

    success: [] bool, the success test at the last step with the box resting on the tray:
      its turn relative to the tray meets the target (``turned_on_tray``).
      ori_error: [] final angle to that goal [rad].
    distance: [] final d_p [m].  score: [] smooth outcome in (-inf, 1]: orientation cosine
      similarity minus d_p / d_p_threshold (used for sensitivity gradients).
    box_pos [T+1, 3], box_rot [T+1, 3, 3], tray_pos [T+1, 3], tray_rot [T+1, 3, 3],
    q [T+1, 6] (simulated joints) at 20 Hz; terminated: [] bool, the box fell away.
    target: [] int, the index of the target in ``dnpr.TARGETS``; dt: the knots' step [s].

    ``repr`` (what ``print`` and a notebook show) is one line: target, success, final error,
    d_p, dropped, duration, peak joint speed; the arrays are its attributes. A batched
    Outcome (``simulate`` of plans sharing one env) is a sequence of its runs, as the list
    ``simulate`` returns for plans of several envs is: ``len``, ``outcome[i]`` and
    ``for o in outcome`` (the first batch axis).
    """

    success: jax.Array
    ori_error: jax.Array
    distance: jax.Array
    score: jax.Array
    box_pos: jax.Array
    box_rot: jax.Array
    tray_pos: jax.Array
    tray_rot: jax.Array
    q: jax.Array
    terminated: jax.Array
    target: jax.Array
    dt: float = struct.field(pytree_node=False)

    def __repr__(self) -> str:
        if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(self)):
            return f"Outcome(traced, success {self.success})"
        return f"Outcome({self.summary()}; arrays {ARRAYS})"

    def __len__(self) -> int:
        shape = np.shape(self.success)
        if not shape:
            raise TypeError("an Outcome of one run has no len(); a batched one (simulate() "
                            "of several plans) has one per run")
        return shape[0]

    def __getitem__(self, i):
        """The run(s) at ``i`` of the first batch axis (an int, a slice, an index array)."""
        if isinstance(i, (int, np.integer)) and not -len(self) <= i < len(self):
            raise IndexError(f"Outcome index {i} is out of range for {len(self)} runs")
        return jax.tree.map(lambda x: x[i], self)

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def summary(self) -> str:
        """One line: what the execution came to (a batched Outcome: counts and medians)."""
        success, dropped = np.asarray(self.success), np.asarray(self.terminated)
        err = np.degrees(np.asarray(self.ori_error, float))
        dist = np.asarray(self.distance, float)
        q = np.asarray(self.q, float)
        steps = q.shape[-2] - 1
        duration = f"{steps * self.dt:.2f} s"
        if success.ndim:
            return (f"{success.size} runs {list(success.shape)}: {int(success.sum())} succeeded, "
                    f"{int(dropped.sum())} dropped, median final orientation error "
                    f"{np.nanmedian(err):.1f} deg, median d_p {np.nanmedian(dist):.3f} m, "
                    f"{duration} each; one run: outcome[i]")
        speed = np.abs(np.diff(q, axis=0)).max() / self.dt if steps else 0.0
        return (f"{TARGET_LIST[int(self.target)].name}: "
                f"{'success' if success else 'failure'}, final orientation error "
                f"{float(err):.1f} deg, d_p {float(dist):.3f} m, "
                f"{'dropped' if dropped else 'not dropped'}, {duration}, peak joint speed "
                f"{speed:.2f} rad/s (mean over a {self.dt * 1000:g} ms step)")


ARRAYS = ".box_pos .box_rot .tray_pos .tray_rot .q (at the knots), .success .ori_error .distance"


def turned_on_tray(target, R_box0, R_tray0, R_tray):
    """The goal [3, 3] of DESIGN's success test while the tray is at ``R_tray``: the box's
    start orientation relative to the tray (``R_tray0^T R_box0``) turned by the target's
    rotation in the tray's frame. In a 'tray'-frame env this is the env's own goal
    (``Scene.goal_rotation``, its start yaw included) up to rounding; a 'world'-frame
    env's test (the legacy conventions) would pass a box the tray merely carried round."""
    R_target = jnp.asarray(TARGET_ROTATION)[target]
    return R_tray @ R_target @ (R_tray0.T @ R_box0)


def simulate_params(env: ReorientEnv, true: ObjectParams, qdd, q, qd) -> Outcome:
    """Execute (qdd [T,6], q [T+1,6], qd [T+1,6]) on the object ``true``; pure, jittable.

    Success is DESIGN's test in every env: the box's turn relative to the tray
    (``turned_on_tray``), whatever frame the env trained its targets in. Traced at the
    physics' precision (``physics.physics_precision``), success test included.
    """
    with physics_precision(env.cfg):
        return _simulate_params(env, true, qdd, q, qd)


def _simulate_params(env: ReorientEnv, true: ObjectParams, qdd, q, qd) -> Outcome:
    scene, rc = env.scene, env.cfg.reward
    d_end, traj = scene.execute(env.model_for(true), true, q, qd, qdd)
    box_pos, box_rot, tray_pos, tray_rot, q_sim = traj
    goal = turned_on_tray(true.target, box_rot[0], tray_rot[0], tray_rot[-1])
    s = rewards.success_measures(rc, goal, true.size, box_rot[-1], box_pos[-1], tray_pos[-1],
                                 tray_rot[-1])
    r_ori, dist = s["r_ori"], s["d_p"]
    v_rel = scene.box_velocity(d_end)[:3] - scene.tray_velocity(d_end)[:3]
    success = s["alpha"] & (jnp.linalg.norm(v_rel) < REST_SPEED)
    terminated = jnp.any(jnp.abs(box_pos[:, 2] - tray_pos[:, 2]) > env.cfg.drop_height)
    cos = jnp.clip((r_ori - 1.0) / 2.0, -1.0, 1.0)
    return Outcome(
        success=success,
        ori_error=jnp.arccos(cos),
        distance=dist,
        score=r_ori / 3.0 - dist / rc.dist_threshold,
        box_pos=box_pos,
        box_rot=box_rot,
        tray_pos=tray_pos,
        tray_rot=tray_rot,
        q=q_sim,
        terminated=terminated,
        target=true.target,
        dt=env.cfg.ctrl_dt,
    )


def plan_and_simulate(policy, env: ReorientEnv, model: ObjectParams, true: ObjectParams,
                      keys=None, chained: bool = False) -> Outcome:
    """Batched deployment mode: plan for ``model`` [B], execute each plan on ``true`` [B].

    ``keys`` [B]: sample the policy's actions instead of taking its mean. ``chained``: plan
    each (180-degree) target as two half turns, or as the ``chain.Legs`` it names (then
    ``policy`` is the legs' policies; ``dnpr.planning.chain``).
    """
    one = planner(chained)
    if keys is None:
        qdd, q, qd = jax.vmap(lambda p: one(policy, env, p))(model)
    else:
        qdd, q, qd = jax.vmap(lambda p, k: one(policy, env, p, key=k))(model, keys)
    return batched(lambda p, a, b, c: simulate_params(env, p, a, b, c))(true, qdd, q, qd)


@functools.lru_cache(maxsize=16)
def compiled_plan_and_simulate(env: ReorientEnv, chained: bool = False, sampled: bool = False):
    """One jitted ``plan_and_simulate`` per env, planner and action mode: (policy, model,
    true, keys=None) -> Outcome, mean actions unless ``sampled`` (then ``keys`` [B] draw
    them); jit caches per batch shape."""
    return jax.jit(lambda policy, model, true, keys=None: plan_and_simulate(
        policy, env, model, true, keys if sampled else None, chained))


RESULTS = ("success", "terminated", "ori_error", "distance")
"""The per-run results ``simulate_batches`` keeps (an evaluation's and a sweep's)."""


def route_batches(routes, batch: int) -> list:
    """[(route, indices [<= batch])]: the objects (positions in ``routes``, one route per
    object, as a bank's ``routes_for`` gives) of each route (one per policy and planner)
    in batches of at most ``batch``, in order."""
    groups: dict = {}
    for j, r in enumerate(routes):
        groups.setdefault((id(r.policy), r.chain), (r, []))[1].append(j)
    return [(r, np.asarray(idx[j:j + batch])) for r, idx in groups.values()
            for j in range(0, len(idx), batch)]


def simulate_batches(batches, model: ObjectParams, true: ObjectParams, batch: int,
                     keys=None, bar=None) -> dict:
    """Deployment mode over ``route_batches``: each batch's objects planned by their route
    for ``model`` [n] and executed on ``true`` [n], padded to ``batch`` (one compile per
    route); ``keys`` [n] sample the actions (None: the mean); ``bar`` (a progress bar) is
    advanced per batch. -> {``RESULTS`` field: numpy [n]}."""
    n = np.shape(model.target)[0]
    out = {k: np.zeros(n, bool if k in ("success", "terminated") else float) for k in RESULTS}
    for r, idx in batches:
        pad = np.concatenate([idx, np.repeat(idx[:1], batch - len(idx))])
        sub = lambda tree: jax.tree.map(lambda a: jnp.asarray(a)[pad], tree)
        run = compiled_plan_and_simulate(r.env, r.chain, keys is not None)
        res = jax.device_get(run(r.policy, sub(model), sub(true),
                                 None if keys is None else sub(keys)))
        for k in RESULTS:
            out[k][idx] = np.asarray(getattr(res, k))[:len(idx)]
        if bar is not None:
            bar.update(1)
    return out
