"""Planner latency: cold start (import + load + first plan, in a fresh process), single-plan
latency after compile, and batched throughput, and one sensitivity call.

  python benchmarks/plan_latency.py [--batch 1024 16384]
"""

import argparse
import subprocess
import sys
import time
import warnings

COLD = (
    "import time, warnings; t=time.perf_counter(); import dnpr; "
    "warnings.simplefilter('ignore', dnpr.UnsolvedTargetWarning); "
    "p=dnpr.plan(dnpr.ObjectModel((0.1,0.08,0.06),0.2,0.5,0.2),'pitch-180'); "
    "print(time.perf_counter()-t)"
)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, nargs="+", default=[64, 1024])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--no-cold", action="store_true", help="skip the fresh-process cold start")
    args = ap.parse_args()
    # each figure is printed as soon as it is measured: a run cut off by a time limit keeps
    # the ones before (the batch table first, the slow sensitivity compile and cold start last)
    import jax

    import dnpr
    from dnpr.robot.objects import stack_params
    from dnpr.planning.policies import resolve
    from dnpr.planning.planner import compiled_planner

    say = lambda *a: print(*a, flush=True)
    say(f"device: {jax.devices()[0].device_kind}")
    box = dnpr.ObjectModel((0.1, 0.08, 0.06), 0.2, 0.5, 0.2)
    # timing, not outcome: the interim policy's pitch-180 warning (filtered, still raised)
    warnings.simplefilter("ignore", dnpr.UnsolvedTargetWarning)
    dnpr.plan(box, "pitch-180")
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        dnpr.plan(box, "pitch-180")
    single = (time.perf_counter() - t0) / args.repeats
    say(f"single plan after compile (dnpr.plan pitch-180, two half turns): {single * 1e3:.2f} ms")
    route = resolve(None).route("pitch-90")  # one plan of one piece per object
    policy, env = route.policy, route.env
    fn = compiled_planner(env, env.cfg.episode_length, True)
    say(f"{'batch':>8} {'plans/s':>12}")
    for n in args.batch:
        params = stack_params([box] * n, [0] * n, route.q5)
        jax.block_until_ready(fn(policy, params))
        t0 = time.perf_counter()
        for _ in range(5):
            jax.block_until_ready(fn(policy, params))
        say(f"{n:>8} {n * 5 / (time.perf_counter() - t0):>12,.0f}")
    dnpr.sensitivity(box, "pitch-180")  # compile
    t0 = time.perf_counter()
    for _ in range(3):
        dnpr.sensitivity(box, "pitch-180")
    sens = (time.perf_counter() - t0) / 3
    say(f"one dnpr.sensitivity call after compile (smoothed, 16 pairs, both ways): "
        f"{sens:.2f} s")
    if not args.no_cold:
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", COLD], capture_output=True, text=True,
                             check=True)
        cold_inner = float(out.stdout.strip().splitlines()[-1])
        say(f"cold start (fresh process: import + load + first plan): "
            f"{time.perf_counter() - t0:.2f} s (inside Python: {cold_inner:.2f} s)")


if __name__ == "__main__":
    main()
