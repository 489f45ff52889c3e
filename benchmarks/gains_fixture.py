"""Where the gains test fixture's time goes (tests/test_sysid.py::gains_case: its hidden
gains, keys, 32 envs): the 32-env synthesis (compile + run), one 32-env population, the
2-tangent Jacobian (compile, then runs); with --fit, the whole identification and its
errors at this log length (is a shorter log still within the test's 5%?).

  python benchmarks/gains_fixture.py [--duration 1.0] [--fit]
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=1.0, help="log length [s] (test: 1.0)")
    ap.add_argument("--fit", action="store_true", help="also run identify_gains as the test does")
    args = ap.parse_args()
    from dnpr import sysid
    from dnpr.config import EnvConfig
    from dnpr.sysid import gains

    rng = np.random.default_rng(1)
    kp, kd = rng.uniform(3000, 12000, 6), rng.uniform(100, 400, 6)
    cfg = EnvConfig()
    t = time.perf_counter()
    log = sysid.synthesize_log(sysid.excitation(args.duration), kp, kd, jax.random.PRNGKey(1),
                               pad_to=32)
    print(f"synthesis, 32 envs (compile + run): {time.perf_counter() - t:.1f} s", flush=True)
    p = gains.make_problem(log, cfg)
    theta = np.tile(np.log(np.r_[kp, kd]), (32, 1))
    for i in range(2):
        t = time.perf_counter()
        gains.population_rms(cfg, p, theta)
        print(f"one 32-env population: {time.perf_counter() - t:.2f} s", flush=True)
    jac = gains._residuals_and_jacobian(cfg)
    for what in ("compile + run", "run", "run"):
        t = time.perf_counter()
        jax.block_until_ready(jac(jnp.asarray(theta[0], jnp.float32), p))
        print(f"2-tangent Jacobian ({what}): {time.perf_counter() - t:.2f} s", flush=True)
    if args.fit:
        fit = sysid.identify_gains(log, population=32, iterations=5, key=jax.random.PRNGKey(2))
        print(fit.summary())
        print(f"kp error % {np.round(100 * (fit.kp / kp - 1), 2)}; "
              f"kd error % {np.round(100 * (fit.kd / kd - 1), 2)}")


if __name__ == "__main__":
    main()
