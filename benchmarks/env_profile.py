"""Where the env step's time goes: the full batched env step vs the physics alone
(``Scene.step`` with the same eq. (1) targets) vs one batched reset.

  python benchmarks/env_profile.py [--envs 64] [--steps 5]
"""

import argparse
import time

import jax
import jax.numpy as jnp

from dnpr import control
from dnpr.envs import make


def _time(f, *args):
    jax.block_until_ready(f(*args))
    t = time.perf_counter()
    for _ in range(3):
        jax.block_until_ready(f(*args))
    return (time.perf_counter() - t) / 3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    env, n, T = make(), args.envs, args.steps
    cfg = env.cfg
    s = jax.jit(env.reset_batch, static_argnums=1)(jax.random.PRNGKey(0), n)
    a = jnp.zeros((n, 6))
    full = jax.jit(lambda s: jax.lax.scan(lambda c, _: (env.step_batch(c, a), None), s, None, T)[0])

    def physics(s):
        def one(st, d):
            qdd, _, _ = control.command(st.info["q"], st.info["qd"], st.info["qdd"], jnp.zeros(6),
                                        cfg.action_scale, cfg.max_jerk_step, cfg.ctrl_dt)
            return env.scene.step(env.model_for(st.info["params"]), d, st.info["q"], st.info["qd"], qdd)

        return jax.lax.scan(lambda d, _: (jax.vmap(one)(s, d), None), s.data, None, T)[0]

    reset = jax.jit(lambda k: jax.vmap(env.reset)(jax.random.split(k, n)))
    tf, tp, tr = _time(full, s), _time(jax.jit(physics), s), _time(reset, jax.random.PRNGKey(3))
    print(f"device: {jax.devices()[0].device_kind}; {n} envs x {T} steps")
    print(f"full env step {tf:.3f} s | physics alone {tp:.3f} s ({100 * tp / tf:.0f}%) | "
          f"{T} batched resets {tr * T:.3f} s ({100 * tr * T / tf:.0f}%)")


if __name__ == "__main__":
    main()
