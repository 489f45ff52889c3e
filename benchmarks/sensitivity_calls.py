"""dnpr.sensitivity's smoothed estimate: one fused call (the API's) against the same
executions as three calls one after another (the model's score, the replanning batch, the
physics batch: the API before they were fused), in one process, so the ratio is comparable.

  python benchmarks/sensitivity_calls.py [--samples 16] [--repeats 3]
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import dnpr
from dnpr import targets
from dnpr.planning import sensitivity as S
from dnpr.planning.api import resolve_policy
from dnpr.planning.planner import compiled_planner


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=16, help="antithetic pairs")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    K = args.samples
    box = dnpr.ObjectModel((0.1, 0.08, 0.06), 0.2, 0.5, 0.2)
    policy, env = resolve_policy(None, "yaw-90")
    params = box.to_params(targets.target_index("yaw-90"), 0.0)
    T = env.cfg.episode_length
    theta = jnp.array([box.mass, box.friction], jnp.float32)
    sc = jnp.array([0.02, 0.05], jnp.float32)
    rep = lambda pol, a, b, th: S.replanning_score(pol, env, a, b, th, T)
    phy = lambda b, qdd, q, qd, th: S.physics_score(env, b, qdd, q, qd, th)
    rep_b = jax.jit(jax.vmap(rep, in_axes=(None, None, None, 0)))
    phy_b = jax.jit(jax.vmap(phy, in_axes=(None, None, None, None, 0)))
    phy_1 = jax.jit(phy)

    def three_calls():
        k1, k2 = jax.random.split(jax.random.PRNGKey(0))
        qdd, q, qd = compiled_planner(env, T, False)(policy, params)
        score = float(phy_1(params, qdd, q, qd, theta))
        g1 = S.smoothed_gradient(lambda th: rep_b(policy, params, params, th), theta, sc, K, k1)
        g2 = S.smoothed_gradient(lambda th: phy_b(params, qdd, q, qd, th), theta, sc, K, k2)
        return score, np.concatenate([np.asarray(g1), np.asarray(g2)])

    ways = [(w, n) for w in ("replanning", "physics") for n in ("mass", "friction")]
    last = {}

    def fused():
        r = last["r"] = dnpr.sensitivity(box, "yaw-90", samples=K)
        return r["score"], np.array([r[w][n] for w, n in ways])

    print(f"device: {jax.devices()[0].device_kind}; {K} pairs, {T}-step yaw-90 plan", flush=True)
    print(f"{'path':>12} {'first call [s]':>15} {'after [s]':>10} {'score':>8}  "
          "d/d(mass, mu): replanning, physics", flush=True)
    for name, f in (("three calls", three_calls), ("fused (API)", fused)):
        t0 = time.perf_counter()
        f()
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(args.repeats):
            score, g = f()
        after = (time.perf_counter() - t0) / args.repeats
        print(f"{name:>12} {first:15.1f} {after:10.3f} {score:8.4f}  {np.round(g, 3)}", flush=True)
    err = np.array([last["r"]["stderr"][w][n] for w, n in ways])
    print(f"{'(stderr)':>12} {'':>15} {'':>10} {'':>8}  {np.round(err, 3)}  "
          "(the API's standard errors over the pairs)", flush=True)


if __name__ == "__main__":
    main()
