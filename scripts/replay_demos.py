"""Execute the plans of a ``scripts/feasibility.py --objects N --save DIR`` run again, here.

Each ``<target>_demos.npz`` holds, per object, the best plan the search found (qdd, q, qd)
and the object's fields. This replays every plan (or only those the search marked solved)
open loop in MJX on its own object, exactly as ``simulate_params`` executes a deployed
plan, and prints how many succeed, how many within ``--close-deg`` of the target, and how
many of the search's successes hold up on this machine (the search ran on a GPU, where a
contact simulation's rounding depends on the batch shape). ``--mass-scale`` and
``--friction-shift`` execute the plans on objects that differ from the ones planned for
(mass times S, friction plus D; every combination), as a real box differs from its model.
``--emulate-tf32`` rounds the physics' float32 products as a GPU's default precision does.

  python scripts/replay_demos.py docs/feasibility/table1_512/*_demos.npz --solved-only
  python scripts/replay_demos.py DIR/pitch-90_demos.npz --solved-only --mass-scale 0.95 1.05
  python scripts/replay_demos.py DIR/pitch-180_demos.npz --solved-only --batch 1 16 45
"""

import argparse
import os

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.envs import tf32
from dnpr.config import MATMUL_PRECISIONS, load_config
from dnpr.envs import make_params
from dnpr.envs.reorient import ReorientEnv
from dnpr.planning.simulate import simulate_params

DEMO_SUFFIX = "_demos.npz"


def load_demos(path):
    """-> (target name, ObjectParams [N], qdd [N, T, 6], q, qd [N, T + 1, 6], solved [N])."""
    base = os.path.basename(path)
    if not base.endswith(DEMO_SUFFIX):
        raise SystemExit(f"{path}: not a feasibility.py demos file (<target>{DEMO_SUFFIX})")
    name = base[: -len(DEMO_SUFFIX)]
    fields = ("solved", "qdd", "q", "qd", "size", "mass", "friction", "restitution", "q5")
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in fields}
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise SystemExit(f"{path}: not a readable feasibility.py demos file ({e})") from None
    params = jax.vmap(lambda s, m, f, e, q5: make_params(
        s, m, f, e, q5, targets.target_index(name)))(
        d["size"], d["mass"], d["friction"], d["restitution"], d["q5"])
    return name, params, d["qdd"], d["q"], d["qd"], d["solved"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("demos", nargs="+", help="<target>_demos.npz files")
    ap.add_argument("--solved-only", action="store_true",
                    help="replay only the plans the search marked solved")
    ap.add_argument("--close-deg", type=float, default=30.0)
    ap.add_argument("--batch", nargs="+", type=int, default=[16],
                    help="plans simulated at once; with several, each plan is replayed at each "
                         "and the outcomes that differ from the first batch size's are counted")
    ap.add_argument("--mass-scale", nargs="+", type=float, default=[1.0],
                    help="execute on the object's mass times each of these")
    ap.add_argument("--friction-shift", nargs="+", type=float, default=[0.0],
                    help="execute on the object's friction plus each of these (kept >= 0)")
    ap.add_argument("--matmul-precision", choices=MATMUL_PRECISIONS, default="highest",
                    help="env.matmul_precision: 'default' = a GPU's TensorFloat-32 products "
                         "(the GPU runs before full float32 was asked for)")
    ap.add_argument("--config", default=None,
                    help="a config whose env to execute in (default: the default env); the "
                         "committed docs/feasibility/table1_512 plans need "
                         "configs/legacy_conventions.yaml (they start at its home)")
    ap.add_argument("--emulate-tf32", action="store_true",
                    help="round the physics' float32 products to TensorFloat-32, as a GPU's "
                         "default precision does (env.matmul_precision='default' on a GPU)")
    args = ap.parse_args()
    if min(args.batch) < 1 or min(args.mass_scale) <= 0:
        raise SystemExit("--batch takes a positive count and --mass-scale positive factors")

    if args.emulate_tf32:
        tf32.emulate()
    products = "TF32-emulated" if args.emulate_tf32 else f"precision {args.matmul_precision}"
    env = ReorientEnv(load_config(args.config,
                                  [f"env.matmul_precision={args.matmul_precision}"]).env)
    sim = jax.jit(jax.vmap(lambda p, a, q, qd: simulate_params(env, p, a, q, qd)))

    def replay(params, qdd, q, qd, idx, batch):
        ok, err = [], []
        for lo in range(0, len(idx), batch):
            i = idx[lo: lo + batch]
            pad = np.concatenate([i, np.full(batch - len(i), i[0])])  # one compiled shape
            out = sim(jax.tree.map(lambda x: x[pad], params), jnp.asarray(qdd[pad]),
                      jnp.asarray(q[pad]), jnp.asarray(qd[pad]))
            ok.append(np.asarray(out.success)[: len(i)])
            err.append(np.degrees(np.asarray(out.ori_error))[: len(i)])
        return np.concatenate(ok), np.concatenate(err)

    for path in args.demos:
        name, params, qdd, q, qd, solved = load_demos(path)
        home = np.asarray(jax.vmap(env.scene.home_q)(params.q5))
        if not np.allclose(q[:, 0], home, atol=1e-4):
            raise SystemExit(f"{path}: its plans start at another home than this env's "
                             f"{np.round(np.asarray(env.cfg.home), 4).tolist()}; give the "
                             "config they were searched in (--config)")
        idx = np.flatnonzero(solved) if args.solved_only else np.arange(len(solved))
        if len(idx) == 0:
            print(f"{name:>9}: no plans to replay (the search solved none)")
            continue
        for scale in args.mass_scale:
            for shift in args.friction_shift:
                true = params.replace(mass=params.mass * scale,
                                      friction=jnp.maximum(params.friction + shift, 0.0))
                first = None
                for batch in args.batch:
                    ok, err = replay(true, qdd, q, qd, idx, batch)
                    close = ok & (err < args.close_deg)
                    kept = ok[solved[idx]].sum()
                    med = np.median(err[ok]) if ok.any() else np.nan
                    first = ok if first is None else first
                    differ = (f"; {int((ok != first).sum())} outcomes differ from batch "
                              f"{args.batch[0]}'s" if len(args.batch) > 1 else "")
                    print(f"{name:>9} mass x{scale:g} friction {shift:+g} batch {batch}: "
                          f"{len(idx)} plans replayed ({jax.default_backend()}, {products}): "
                          f"success {ok.sum()} ({ok.mean():.3f}), within {args.close_deg:g} "
                          f"degrees {close.sum()}; of the search's {int(solved[idx].sum())} successes "
                          f"{kept} succeed here, of its failures {ok.sum() - kept}; median end "
                          f"error of the successes {med:.1f} "
                          f"degrees{differ}", flush=True)


if __name__ == "__main__":
    main()
