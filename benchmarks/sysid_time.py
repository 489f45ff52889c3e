"""Identification time: gains (CEM + Gauss-Newton) and friction (population + smoothed
Gauss-Newton) on synthetic data, per population size; the first row of each includes the
MJX compiles (printed separately: a second run of the same shape reuses them).

  python benchmarks/sysid_time.py [--population 32 128] [--duration 1.0] [--iterations 5]
                                  [--object-population 16]
"""

import argparse
import time

import jax
import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--population", type=int, nargs="+", default=[32])
    ap.add_argument("--duration", type=float, default=1.0, help="log length [s]")
    ap.add_argument("--iterations", type=int, default=5, help="CEM iterations")
    ap.add_argument("--object-population", type=int, nargs="+", default=[16])
    ap.add_argument("--skip-object", action="store_true")
    args = ap.parse_args()

    from dnpr import sysid
    from dnpr.robot.objects import ObjectModel

    dev = jax.devices()[0]
    print(f"device: {dev.platform} {dev.device_kind}; log {args.duration} s at 120 Hz")
    print("| problem | envs | run | CEM / population s | refine s | total s | max error % |")
    print("|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    kp, kd = rng.uniform(3000, 12000, 6), rng.uniform(100, 400, 6)
    ex = sysid.excitation(args.duration)
    for p in args.population:
        log = sysid.synthesize_log(ex, kp, kd, jax.random.PRNGKey(1), pad_to=p)
        for run in ("first (compiles)", "second"):
            t0 = time.perf_counter()
            fit = sysid.identify_gains(log, population=p, iterations=args.iterations)
            total = time.perf_counter() - t0
            err = 100 * max(np.abs(fit.kp / kp - 1).max(), np.abs(fit.kd / kd - 1).max())
            print(f"| gains | {p} | {run} | {fit.seconds['cem']:.1f} | {fit.seconds['refine']:.1f} "
                  f"| {total:.1f} | {err:.2f} |", flush=True)
    if args.skip_object:
        return
    motion = sysid.slide_motion()
    box = (0.1, 0.1, 0.05)
    for p in args.object_population:
        obs = sysid.synthesize_observation(motion, ObjectModel(box, 0.2, 0.45, 0.0), pad_to=p)
        for run in ("first (compiles)", "second"):
            t0 = time.perf_counter()
            fit = sysid.identify_object(obs, motion, ObjectModel(box, 0.2, 0.5, 0.0), population=p,
                                        profile_mass=False)
            total = time.perf_counter() - t0
            print(f"| friction | {p} | {run} | {fit.seconds['population']:.1f} | "
                  f"{fit.seconds['refine']:.1f} | {total:.1f} | "
                  f"{100 * abs(fit.friction / 0.45 - 1):.2f} |", flush=True)


if __name__ == "__main__":
    main()
