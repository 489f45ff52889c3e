"""Raw env throughput: policy steps/s (50 ms) and physics steps/s for several batch sizes.

  python benchmarks/env_throughput.py [--envs 1024 4096 16384] [--steps 20] [key=value ...]

Random actions; a jitted lax.scan of `steps` env steps (auto-reset included), timed after
one warm-up call. Prints a table; overrides (e.g. env.solver_iterations=8, or
env.matmul_precision=default for a GPU's TensorFloat-32 products) go to the config.
"""

import argparse
import time

import jax

from dnpr.config import load_config
from dnpr.envs import make


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, nargs="+", default=[16, 64])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    cfg = load_config(None, args.overrides)
    env = make(cfg.env)
    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), "
          f"physics dt {cfg.env.physics_dt:.5f} s, substeps {cfg.env.substeps}, "
          f"solver iterations {cfg.env.solver_iterations}, ls {cfg.env.ls_iterations}, "
          f"physics matmul precision {cfg.env.matmul_precision}")
    rows = []
    for n in args.envs:

        @jax.jit
        def run(state, key):
            def body(s, k):
                a = jax.random.uniform(k, (n, 6), minval=-1.0, maxval=1.0)
                s = env.step_batch(s, a)
                return s, s.reward.mean()

            return jax.lax.scan(body, state, jax.random.split(key, args.steps))

        state = jax.jit(env.reset_batch, static_argnums=1)(jax.random.PRNGKey(0), n)
        t0 = time.perf_counter()
        state, r = run(state, jax.random.PRNGKey(1))
        jax.block_until_ready(r)
        compile_s = time.perf_counter() - t0
        best = float("inf")
        for i in range(args.repeats):
            t0 = time.perf_counter()
            state, r = run(state, jax.random.PRNGKey(2 + i))
            jax.block_until_ready(r)
            best = min(best, time.perf_counter() - t0)
        sps = n * args.steps / best
        rows.append((n, compile_s, sps, sps * cfg.env.substeps))
    print(f"{'envs':>8} {'compile s':>10} {'policy steps/s':>15} {'physics steps/s':>16}")
    for n, c, sps, pps in rows:
        print(f"{n:>8} {c:>10.1f} {sps:>15,.0f} {pps:>16,.0f}")


if __name__ == "__main__":
    main()
