"""PPO on the point mass with AR(1) exploration noise: return of the mean action per rho.

  python scripts/ar1_point_mass.py --rhos 0 0.5 0.9 --log-std 0 --seeds 0 1 [--updates 40]

The run of tests/test_ppo_learning.py (``point_mass_config``: 64 envs x 32 steps per
update); prints the learned return over 256 evaluation episodes (random policy ~ -64,
learned i.i.d. ~ -11).
"""

import argparse
import os
import sys

import jax

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
from test_ppo_learning import evaluate, point_mass_config  # noqa: E402

from dnpr.agents.ppo import make_train  # noqa: E402
from dnpr.envs.toy import PointMass  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rhos", type=float, nargs="+", default=[0.0, 0.9])
    ap.add_argument("--log-std", type=float, default=0.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--updates", type=int, default=40)
    args = ap.parse_args()
    env = PointMass()
    for rho in args.rhos:
        for seed in args.seeds:
            cfg = point_mass_config(seed, rho, args.log_std, args.updates)
            fns = make_train(cfg, env)
            state, metrics = fns.train_chunk(fns.init(jax.random.PRNGKey(seed)))
            policy = fns.policy(state)
            ret = evaluate(env, lambda k, o: policy.mean_action(o), jax.random.PRNGKey(123))
            print(f"rho {rho} log_std {args.log_std} seed {seed}: return {ret:.1f} "
                  f"(entropy {float(metrics['entropy'][-1]):.2f})", flush=True)


if __name__ == "__main__":
    main()
