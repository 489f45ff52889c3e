"""Training throughput vs the raw env: env-steps/s of full PPO updates (rollout + GAE +
epochs) and of the env alone (random actions, same scan length), per batch size.

  python benchmarks/train_throughput.py --envs 4096 16384 32768 [--updates 3] [key=value ...]

Prints a table: raw env steps/s, training steps/s and the learner's overhead in percent.
"""

import argparse
import time

import jax

from dnpr.training.builder import make_train
from dnpr.config import load_config
from dnpr.envs import make


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, nargs="+", default=[64])
    ap.add_argument("--updates", type=int, default=3)
    ap.add_argument("--config", default="configs/gpu.yaml")
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    print(f"device: {jax.devices()[0].device_kind} x{jax.device_count()}, config {args.config}")
    print(f"{'envs':>8} {'raw env steps/s':>16} {'train steps/s':>14} {'learner overhead':>17}",
          flush=True)
    for n in args.envs:  # a row as soon as it is measured: a cut-off run keeps its rows
        cfg = load_config(args.config, [f"num_envs={n}", f"updates_per_chunk={args.updates}",
                                        f"num_updates={args.updates}", *args.overrides])
        env = make(cfg.env)
        T = cfg.ppo.horizon

        @jax.jit
        def raw(state, key):
            def body(s, k):
                a = jax.random.uniform(k, (n, 6), minval=-1.0, maxval=1.0)
                return env.step_batch(s, a), None

            return jax.lax.scan(body, state, jax.random.split(key, T * args.updates))[0]

        s = jax.jit(env.reset_batch, static_argnums=1)(jax.random.PRNGKey(0), n)
        jax.block_until_ready(raw(s, jax.random.PRNGKey(1)))
        t0 = time.perf_counter()
        jax.block_until_ready(raw(s, jax.random.PRNGKey(2)))
        raw_sps = n * T * args.updates / (time.perf_counter() - t0)

        fns = make_train(cfg, env)
        ts = fns.init(jax.random.PRNGKey(0))
        chunk = fns.chunk(args.updates)
        ts, m = chunk(ts)
        jax.block_until_ready(m)
        t0 = time.perf_counter()
        ts, m = chunk(ts)
        jax.block_until_ready(m)
        train_sps = n * T * args.updates / (time.perf_counter() - t0)
        print(f"{n:>8} {raw_sps:>16,.0f} {train_sps:>14,.0f} "
              f"{100 * (raw_sps / train_sps - 1):>16.0f}%", flush=True)


if __name__ == "__main__":
    main()
