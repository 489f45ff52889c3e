"""Where one training update's time goes (the speed issue's profile): the whole update and
each of its named steps (``dnpr.agents.ppo``) timed alone, compiled alone, on one device.

  python benchmarks/train_profile.py --envs 8192 16384 [--config configs/authors.yaml] [key=value ...]

Rows, per batch size (ms per update; share of the whole update):
  update           rollout + GAE + epochs, as training runs it (one jitted update)
  rollout          horizon steps of policy + env (ppo.rollout)
  env steps        the same steps with zero actions and no policy: physics, observation,
                   reward, termination and the auto-reset (env.step)
  physics          the physics substeps alone (Scene.step on the env's eq. (1) targets)
    mjx.step       horizon x substeps bare mjx.step calls (the rest of `physics`: eq. (1)
                   upsampling, PD, the bounce threshold's damping, the gyroscopic term)
    collision      mjx.collision alone (the box/tray box-box pair and the box/floor plane)
    constraint     mjx.make_constraint alone (the contacts' and joint limits' rows)
    solver         mjx.solve alone (Newton, its iterations and line search)
    smooth + int.  mjx.step - the three above: kinematics, inertia, RNE, actuation and the
                   implicitfast integration
  env overhead     env steps - physics: observation, reward, the auto-reset's draw and its
                   ``where`` over mjx.Data
  resets           horizon batched resets (an upper bound on what auto-reset draws cost)
  policy forward   horizon actor passes over the batch (the rollout's network cost)
  GAE + batch      values, GAE and the flat batch (ppo.training_batch)
  learner          the epochs of minibatch Adam steps (ppo.epoch x num_epochs)
Each row is its own program, so XLA fuses differently than inside the update: the rows are
indicative, not additive. Times: the median of --repeats calls after one warm-up.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time

import jax
import jax.numpy as jnp
from mujoco import mjx

from dnpr import control
from dnpr.agents import normalization as norm
from dnpr.agents import ppo
from dnpr.config import load_config
from dnpr.envs import make, physics
from dnpr.training.builder import default_mesh


def _median_s(f, *args, repeats: int, row: str | None = None) -> float:
    jax.block_until_ready(f(*args))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        times.append(time.perf_counter() - t)
    m = statistics.median(times)
    if row:  # as soon as it is measured: a run cut off at its time limit keeps its rows
        print(f"  measured {row}: {1000 * m:.1f} ms", flush=True)
    return m


def physics_split(env, state, n: int, repeats: int) -> dict[str, float]:
    """{row: seconds} for n substeps of each part of mjx.step over the batch, on the data of
    ``state`` forwarded once (its contacts, constraint rows and warm start filled in).

    Each call's input is nudged by 1e-20 x the loop index (a no-op in float32 that XLA
    cannot see), else XLA hoists a call whose input the loop does not change out of it."""
    params = state.info["params"]

    def at_precision(f):
        def traced(*args):
            with physics.physics_precision(env.cfg):
                return f(*args)
        return jax.jit(traced)

    def per_env(f):
        return jax.vmap(lambda p, d: f(env.model_for(p), d))

    def repeated(f):
        def body(d, i):
            d = d.replace(geom_xpos=d.geom_xpos + 1e-20 * i,
                          qacc_warmstart=d.qacc_warmstart + 1e-20 * i)
            return per_env(f)(params, d), None
        return at_precision(lambda d: jax.lax.scan(body, d, jnp.arange(n, dtype=jnp.float32))[0])

    data = at_precision(per_env(mjx.forward))(params, state.data)
    t = {row: _median_s(repeated(f), data, repeats=repeats, row=row)
         for row, f in (("mjx.step", mjx.step), ("collision", mjx.collision),
                        ("constraint", mjx.make_constraint), ("solver", mjx.solve))}
    t["smooth + int."] = t["mjx.step"] - t["collision"] - t["constraint"] - t["solver"]
    return t


def profile(cfg, repeats: int) -> dict[str, float]:
    """{row: seconds per update} for one config (one batch size)."""
    env = make(cfg.env)
    lrn = ppo.learner(cfg, env, default_mesh())
    T, B = cfg.ppo.horizon, cfg.num_envs
    ts = jax.jit(functools.partial(ppo.init_state, lrn))(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(1)
    zeros = jnp.zeros((B, env.action_size))
    step = jax.vmap(env.step, in_axes=(0, 0, None))

    def env_steps(s):
        return jax.lax.scan(lambda c, _: (step(c, zeros, ts.signals), None), s, None, T)[0]

    def physics(s):
        c = env.cfg

        def one(st, d):
            qdd, _, _ = control.command(st.info["q"], st.info["qd"], st.info["qdd"],
                                        jnp.zeros(env.action_size), c.action_scale,
                                        c.max_jerk_step, c.ctrl_dt)
            return env.scene.step(env.model_for(st.info["params"]), d, st.info["q"],
                                  st.info["qd"], qdd)

        return jax.lax.scan(lambda d, _: (jax.vmap(one)(s, d), None), s.data, None, T)[0]

    def resets(k):
        return jax.lax.scan(lambda c, kk: (c, jax.vmap(env.reset)(jax.random.split(kk, B)).obs),
                            0, jax.random.split(k, T))[1]

    def forward(obs):
        o = norm.normalize(ts.actor_stats, obs, clip=norm.OBS_CLIP)
        return jax.lax.scan(lambda c, _: (c + lrn.networks.apply_actor(ts.params.actor, o)[0],
                                          None), jnp.zeros((B, env.action_size)), None, T)[0]

    rollout = jax.jit(functools.partial(ppo.rollout, lrn))
    carry, traj = rollout(ts, key)
    batch_fn = jax.jit(functools.partial(ppo.training_batch, lrn))
    batch, _ = batch_fn(ts, carry, traj)

    def learner(batch, k):
        opt = ppo.OptCarry(ts.params, ts.opt_state, ts.lr)
        return jax.lax.scan(functools.partial(ppo.epoch, lrn, batch), opt,
                            jax.random.split(k, cfg.ppo.num_epochs))[0].params

    rows = {
        "update": (jax.jit(functools.partial(ppo.update, lrn)), ts),
        "rollout": (rollout, ts, key),
        "env steps": (jax.jit(env_steps), ts.env_state),
        "physics": (jax.jit(physics), ts.env_state),
        "resets": (jax.jit(resets), key),
        "policy forward": (jax.jit(forward), ts.env_state.obs["actor"]),
        "GAE + batch": (batch_fn, ts, carry, traj),
        "learner": (jax.jit(learner), batch, key),
    }
    t = {row: _median_s(*f_args, repeats=repeats, row=row) for row, f_args in rows.items()}
    t["env overhead"] = t["env steps"] - t["physics"]
    t.update(physics_split(env, ts.env_state, T * env.cfg.substeps, repeats))
    return t


ROWS = ("update", "rollout", "env steps", "physics", "mjx.step", "collision", "constraint",
        "solver", "smooth + int.", "env overhead", "resets", "policy forward", "GAE + batch",
        "learner")
INDENTED = ("mjx.step", "collision", "constraint", "solver", "smooth + int.")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[64])
    ap.add_argument("--config", default="configs/authors.yaml")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("overrides", nargs="*", help="dotted key=value config overrides")
    args = ap.parse_args()
    print(f"device: {jax.devices()[0].device_kind}; config {args.config} {' '.join(args.overrides)}")
    for n in args.envs:  # each row and table as soon as measured: a cut-off run keeps them
        cfg = load_config(args.config, [f"num_envs={n}", *args.overrides])
        print(f"\n{n} envs:", flush=True)
        t = profile(cfg, args.repeats)
        steps = n * cfg.ppo.horizon
        print(f"\n{n} envs x {cfg.ppo.horizon} steps, {cfg.ppo.num_epochs} epochs x "
              f"{cfg.ppo.num_minibatches} minibatches: {steps / t['update']:,.0f} env steps/s "
              "in training")
        print(f"{'row':<16} {'ms / update':>12} {'share':>7}")
        for row in ROWS:
            name = f"  {row}" if row in INDENTED else row
            print(f"{name:<16} {1000 * t[row]:>12.1f} {100 * t[row] / t['update']:>6.0f}%",
                  flush=True)


if __name__ == "__main__":
    main()
