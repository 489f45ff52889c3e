"""Is each target direction reachable at all under our MJX physics? Open-loop search.

Independent of any policy: for one object, the cross-entropy method searches a smooth
open-loop acceleration plan (K Gaussian bumps per joint over the first ``--active``
steps, zero request after) that ends with the box resting on the tray in the target
orientation. A candidate is a joint-velocity profile (the bumps; zero at the start and
after the active steps, so the arm comes to rest); its accelerations track that profile on
the plan's own estimates and go through the env's own action step (``env.command``:
eq. (1), jerk and speed limits) and executed in MJX exactly as a plan is in deployment
(``simulate_params``). Prints, per target and CEM iteration, the best and elite scores
and the success of the best plan so far (the paper's success test at the last step, box
at rest); with ``--save DIR`` the best plan per target goes to DIR/<target>.npz as a dnpr
plan (``python -m dnpr replay DIR/<target>.npz --html replay.html`` shows it).

  python scripts/feasibility.py --targets yaw-90 pitch-180 --population 48 --iterations 10

``--objects N`` runs the search for N Table I objects (sizes, mass, friction, restitution
and q5 drawn as training draws them, with ``--seed``) at once, each with its own
population, one GPU program for all (issue 4's question whether a direction is reachable
under MJX physics for the objects the policy must handle, not for one hand-picked box):
it prints the share of objects for which some sample succeeded, by q5 bin and split by
the slow-tilt rule (``dnpr.targets.slow_tilt_turns``), and the share solved within
``--close-deg`` (30) degrees of the target (with world-frame targets, ``--set
env.targets_frame=world``, the success test's 60 also passes a tray held tilted by 30
degrees with the box unturned on it; tray-frame targets, the default, never do);
``--save DIR`` writes
DIR/<target>_demos.npz (every object's best successful plan, else its best: qdd, q, qd,
the bump weights, ``solved`` and the object fields), demonstrations a policy could be
cloned from; ``scripts/replay_demos.py`` executes them again. On a GPU (BUILD_NOTES
"Feasibility"; 2 minutes per target on an H200 at TF32 for the world-frame search of
docs/feasibility/table1_512):

  python3 scripts/feasibility.py --objects 512 --targets pitch-90 roll-90 --steps 36 \
      --active 20 --bumps 6 --population 64 --elites 8 --iterations 50 --init-std 0.7

Score of one rollout, ``--score reach`` (in [0, 3]): over the last ``--hold-steps``
steps, the mean of
  (r_Ori + 1) / 4 * (0.3 + 0.7 exp(-d_p / 0.1))   (orientation anywhere, more if caught)
  + 2 * alpha                                      (the paper's success indicator)
minus 1 if the plan leaves a UR5e joint range. A box held still scores 0.5 for the
90-degree targets and 0 for the 180-degree ones. ``reach`` prefers a box flipped off the
tray to a held one; ``--score catch`` (in [0, 5]; r_Ori = trace(R^T R_goal) is in
[-1, 3]) counts the landing as a factor, so a turn scores only if the box comes back onto
the tray:
  L * ((r_Ori,end + 1) / 2 + 0.5 max_t (r_Ori,t + 1) / 2) + 2 * alpha
with L = mean over the last steps of exp(-d_p / 0.05) and the max over the steps where the
box is within 0.5 m of its resting place on the tray (the turn in flight). A box held
still or dropped scores 0 for a 180-degree target; a throw caught unturned scores 0 too,
and each degree it turns in the air before the catch adds. ``--near`` sets the 0.5 m.
``--score toss`` (in [0, 2]) is that largest turn near the tray alone, caught or not. Both
count a turn of the tray itself too: d_p is measured from the resting place in the tray's
frame, so a box pressed onto a tray that the arm swings through a full roll scores as if
it had flipped (what the staged search below found with world-frame targets; BUILD_NOTES
"Feasibility").

A toss and its catch are hard to find at once; in stages (``--save``/``--init`` pass the
best bump weights on, ``--free late`` keeps the first half of the bumps, the toss, fixed):

  A="--targets pitch-180 --size 0.15 0.15 0.05 --mass 0.1 --friction 1.0 --restitution 0
     --steps 36 --active 20 --bumps 6 --iterations 15 --near 0.3"
  python scripts/feasibility.py $A --score toss --init-std 1.2 --seed 0 --save /tmp/s1
  python scripts/feasibility.py $A --score catch --init /tmp/s1 --free late --init-std 1.2 \
      --seed 1 --save /tmp/s2
  python scripts/feasibility.py $A --score catch --init /tmp/s2 --init-std 0.5 --seed 2 \
      --save /tmp/s3
"""

import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.config import MATMUL_PRECISIONS, load_config
from dnpr.envs import sample_params, ur5e
from dnpr.envs.physics import physics_precision
from dnpr.envs.reorient import ReorientEnv
from dnpr.planning.plans import Plan
from dnpr.planning.evaluate import Q5_BINS
from dnpr.robot.objects import ObjectModel, q5_bin
from dnpr.planning.planner import rollout
from dnpr.planning.simulate import simulate_params


def bumps(steps, active, k):
    """[steps + 1, k] Gaussian velocity basis over knots 0..steps: zero at knot 0 and from
    knot ``active`` on, centres spread in between."""
    t = np.arange(steps + 1)[:, None]
    c = np.linspace(2, active - 2, k)[None]
    w = max((active - 4) / k, 1.0)
    phi = np.exp(-0.5 * ((t - c) / w) ** 2)
    phi[0] = 0.0
    phi[active:] = 0.0
    return jnp.asarray(phi, jnp.float32)


def make_rollout(env, steps, active, k, hold_steps, mode="reach", near=0.5):
    """(score, plan) over (objects [N], bump weights [N, P, 6, k]), jitted: score -> the
    score, success, orientation error and distance of each [N, P]; plan(params, theta
    [6, k]) -> one object's (qdd, q, qd)."""
    phi = bumps(steps, active, k)
    lo = jnp.asarray(ur5e.JOINT_RANGE[:, 0], jnp.float32)
    hi = jnp.asarray(ur5e.JOINT_RANGE[:, 1], jnp.float32)

    def plan(params, theta):  # theta [6, k] rad/s -> (qdd [T, 6], q [T+1, 6], qd [T+1, 6])
        scale = env.cfg.action_scale * env.cfg.ctrl_dt
        # track the wanted velocity of the next knot: the action that reaches it in one step
        act = lambda q, qd, qdd_prev, v_next: (v_next - qd) / scale
        return rollout(env, params, act, (phi @ theta.T)[1:])

    def score(params, theta):
        qdd, q, qd = plan(params, theta)
        out = simulate_params(env, params, qdd, q, qd)
        m = jax.vmap(lambda R, p, pt, Rt: env.success_measures(params, R, p, pt, Rt))(
            out.box_rot, out.box_pos, out.tray_pos, out.tray_rot)
        r_all, d_all, a_all = m["r_ori"], m["d_p"], m["alpha"]
        r_ori, d_p, alpha = r_all[-hold_steps:], d_all[-hold_steps:], a_all[-hold_steps:]
        # the largest turn while the box is within `near` of its resting place on the tray
        flight = jnp.max(jnp.where(d_all < near, (r_all + 1.0) / 2.0, 0.0))
        success = 2.0 * jnp.mean(alpha.astype(jnp.float32))
        if mode == "reach":
            # the orientation counts wherever the box is (as r_Ori does in training), more
            # near the tray: a throw that turns the box the right way scores before it is caught
            s = jnp.mean((r_ori + 1.0) / 4.0 * (0.3 + 0.7 * jnp.exp(-d_p / 0.1))) + success
        elif mode == "catch":  # the landing multiplies both the final turn and the turn in flight
            land = jnp.mean(jnp.exp(-d_p / 0.05))
            s = land * (jnp.mean((r_ori + 1.0) / 2.0) + 0.5 * flight) + success
        else:  # toss: the turn near the tray alone, caught or not
            s = flight
        bad = jnp.any(q < lo) | jnp.any(q > hi)
        s = s - bad
        s = jnp.where(jnp.isfinite(s), s, -2.0)
        return s, out.success & ~bad, out.ori_error, out.distance

    def score_at_physics_precision(params, theta):  # the success measures too
        with physics_precision(env.cfg):
            return score(params, theta)

    per_object = jax.vmap(score_at_physics_precision, in_axes=(None, 0))  # one object's population
    return jax.jit(jax.vmap(per_object)), jax.jit(plan)


def draw_objects(env, name, n, seed):
    """n Table I objects with their q5 for target ``name``, drawn as training draws them
    (from a key of their own: the CEM's noise starts at PRNGKey(seed))."""
    keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), 1), n)
    p = jax.vmap(lambda kk: sample_params(kk, env.cfg))(keys)
    return p.replace(target=jnp.full((n,), targets.target_index(name, mirrors=True), jnp.int32))


def cem(score, params, n_obj, args, mean, free, key, log):
    """The cross-entropy method for n_obj objects at once, each with its own population;
    -> per object: the best (score, theta, success, ori error, d_p) and whether any sample
    succeeded, with the best-scoring successful theta (the best theta where none did)."""
    n, k, e = args.population, args.bumps, args.elites
    std = np.full((n_obj, 6, k), args.init_std, np.float32)
    best_s = np.full(n_obj, -np.inf)
    best_theta = np.zeros((n_obj, 6, k), np.float32)
    best_ok, best_err, best_dist = (np.zeros(n_obj, bool), np.full(n_obj, np.nan),
                                    np.full(n_obj, np.nan))
    found, found_s, found_theta = np.zeros(n_obj, bool), np.full(n_obj, -np.inf), best_theta.copy()
    close = np.zeros(n_obj, bool)  # a success within --close-deg of the target
    rows = np.arange(n_obj)
    t0 = time.time()
    for it in range(args.iterations):
        key, sub = jax.random.split(key)
        theta = mean[:, None] + std[:, None] * np.asarray(jax.random.normal(sub, (n_obj, n, 6, k))) * free
        theta[:, 0] = mean  # keep the current mean in the population
        s, ok, err, dist = (np.asarray(x) for x in score(params, jnp.asarray(theta)))
        order = np.argsort(-s, axis=1)
        el = np.take_along_axis(theta, order[:, :e, None, None], axis=1)
        mean = 0.3 * mean + 0.7 * el.mean(1)
        std = np.maximum(0.3 * std + 0.7 * el.std(1), 0.05)
        i = order[:, 0]
        better = s[rows, i] > best_s
        best_s = np.where(better, s[rows, i], best_s)
        best_theta[better] = theta[rows, i][better]
        best_ok = np.where(better, ok[rows, i], best_ok)
        best_err = np.where(better, err[rows, i], best_err)
        best_dist = np.where(better, dist[rows, i], best_dist)
        s_ok = np.where(ok, s, -np.inf)
        j = np.argmax(s_ok, axis=1)
        new = s_ok[rows, j] > found_s
        found_s = np.where(new, s_ok[rows, j], found_s)
        found_theta[new] = theta[rows, j][new]
        found |= ok.any(1)
        close |= (ok & (err < np.radians(args.close_deg))).any(1)
        log(it, s, ok, order, best_s, best_ok, best_err, best_dist, found, time.time() - t0)
    found_theta[~found] = best_theta[~found]
    return best_s, best_theta, best_ok, found, found_theta, close


def summarize(env, name, params, found, close, close_deg):
    """Solved share of the drawn objects, overall, by q5 bin and by the slow-tilt rule, and
    the share solved within ``close_deg`` of the target (the paper's test accepts 60: a
    tray held tilted by 30 degrees passes a 90-degree target, scripts/tipping_rule.py)."""
    q5 = np.asarray(params.q5)
    edges = np.linspace(*env.cfg.randomization.q5, Q5_BINS + 1)
    bins = q5_bin(q5, edges)
    tilt = targets.slow_tilt_turns(np.asarray(params.size), np.asarray(params.friction), name)
    share = lambda sel: f"{found[sel].mean():.3f} of {int(sel.sum())}" if sel.any() else "-"
    print(f"{name:>9}: open-loop success for {share(np.ones_like(found))} objects; by q5 bin "
          f"(edges {np.round(edges, 2).tolist()} rad): "
          + ", ".join(share(bins == b) for b in range(Q5_BINS))
          + f"; boxes a slow tilt turns {share(tilt)}, the others {share(~tilt)}; within "
          f"{close_deg:g} degrees of the target: {close.mean():.3f}", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--targets", nargs="*", default=list(targets.TARGETS),
                    help="target names; also the mirrors pitch+90 and roll+90 (dnpr.targets)")
    ap.add_argument("--config", default=None,
                    help="a config whose env to search in (default: the default env), e.g. "
                         "configs/legacy_conventions.yaml")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="env config overrides as for dnpr train, e.g. 'env.home=[1.5708, -1.9, "
                         "2.0, -0.1, 0, 0]' (a home pose) or env.targets_frame=world")
    ap.add_argument("--objects", type=int, default=0,
                    help="search for this many Table I objects (and q5) per target at once, "
                         "drawn with --seed, instead of the one object of --size ... --q5")
    ap.add_argument("--size", nargs=3, type=float, default=[0.1, 0.1, 0.1])
    ap.add_argument("--mass", type=float, default=0.275)
    ap.add_argument("--friction", type=float, default=0.55)
    ap.add_argument("--restitution", type=float, default=0.2)
    ap.add_argument("--q5", type=float, default=0.0, help="joint 5 at home [rad] (Table I)")
    ap.add_argument("--steps", type=int, default=40, help="plan length (20 Hz)")
    ap.add_argument("--active", type=int, default=24, help="steps with a nonzero request")
    ap.add_argument("--bumps", type=int, default=8)
    ap.add_argument("--hold-steps", type=int, default=8)
    ap.add_argument("--population", type=int, default=48)
    ap.add_argument("--elites", type=int, default=6)
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--init-std", type=float, default=1.0, help="rad/s")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--score", choices=("reach", "catch", "toss"), default="reach",
                    help="reach: orientation anywhere; catch: only if it lands on the tray; "
                         "toss: the largest turn near the tray, landing ignored")
    ap.add_argument("--near", type=float, default=0.5,
                    help="catch/toss: the turn in flight counts within this distance [m] of "
                         "the box's resting place on the tray")
    ap.add_argument("--init", default=None,
                    help="directory of an earlier --save: start the CEM at its <target>_theta.npy")
    ap.add_argument("--free", choices=("all", "late"), default="all",
                    help="late: search only the second half of the bumps, keep the first "
                         "half at the --init values (a catch for a given toss)")
    ap.add_argument("--close-deg", type=float, default=30.0,
                    help="--objects: also count the objects solved within this many degrees "
                         "of the target (the success test allows 60)")
    ap.add_argument("--matmul-precision", choices=MATMUL_PRECISIONS, default="highest",
                    help="env.matmul_precision: 'default' = a GPU's TensorFloat-32 products "
                         "(the GPU runs before full float32 was asked for)")
    ap.add_argument("--save", default=None,
                    help="directory for the best plan per target (one object); with "
                         "--objects, <target>_demos.npz there: every object's best plan")
    args = ap.parse_args()
    if args.objects < 0 or args.objects > 0 and args.init:
        raise SystemExit("--objects takes a positive count, and no --init (one object's)")

    cfg = load_config(args.config,
                      [f"env.matmul_precision={args.matmul_precision}"] + list(args.set))
    env = ReorientEnv(cfg.env)
    n, k = args.population, args.bumps
    n_obj = max(args.objects, 1)
    obj = ObjectModel(tuple(args.size), args.mass, args.friction, args.restitution)
    what = (f"{n_obj} Table I objects per target (seed {args.seed})" if args.objects else
            f"object size {args.size} m, mass {args.mass} kg, mu {args.friction}, "
            f"e {args.restitution}, q5 {args.q5}")
    print(f"{what}; {args.steps} steps, CEM {args.iterations} x {n}, score {args.score}")
    score, plan = make_rollout(env, args.steps, args.active, k, args.hold_steps, args.score,
                               args.near)
    for name in args.targets:
        if args.objects:
            params = draw_objects(env, name, n_obj, args.seed)
        else:
            params = jax.tree.map(lambda x: jnp.asarray(x)[None],
                                  obj.to_params(targets.target_index(name, mirrors=True), args.q5))
        mean = np.zeros((n_obj, 6, k), np.float32)
        if args.init:
            init = np.load(os.path.join(args.init, f"{name}_theta.npy")).astype(np.float32)
            if init.shape != (6, k):
                raise SystemExit(f"--init {args.init}: {name}_theta.npy is {init.shape}, "
                                 f"--bumps {k} needs (6, {k})")
            mean[0] = init
        free = np.ones((6, k), np.float32)
        if args.free == "late":
            free[:, : k // 2] = 0.0

        def log(it, s, ok, order, best_s, best_ok, best_err, best_dist, found, dt):
            if args.objects:
                print(f"{name:>9} it {it + 1:2d}: mean best {s.max(1).mean():6.3f}  successes "
                      f"{int(ok.sum())}/{ok.size}  objects solved so far {int(found.sum())}/"
                      f"{found.size}  {dt:5.0f} s", flush=True)
                return
            i = order[0, 0]
            print(f"{name:>9} it {it + 1:2d}: best {s[0, i]:6.3f} elite "
                  f"{s[0, order[0, :args.elites]].mean():6.3f}  successes {int(ok.sum()):2d}/{n}"
                  f"  best so far {best_s[0]:6.3f} (success {bool(best_ok[0])}, ori error "
                  f"{np.degrees(best_err[0]):5.1f} deg, d_p {best_dist[0]:.3f} m)  {dt:5.0f} s",
                  flush=True)

        best_s, best_theta, best_ok, found, found_theta, close = cem(
            score, params, n_obj, args, mean, free, jax.random.PRNGKey(args.seed), log)
        if args.objects:
            summarize(env, name, params, found, close, args.close_deg)
        if not args.save:
            continue
        os.makedirs(args.save, exist_ok=True)
        if args.objects:  # every object's best (successful where one was) plan
            qdd, q, qd = jax.device_get(jax.vmap(plan)(params, jnp.asarray(found_theta)))
            np.savez_compressed(
                os.path.join(args.save, f"{name}_demos.npz"), solved=found, theta=found_theta,
                qdd=qdd, q=q, qd=qd, **{f: np.asarray(getattr(params, f)) for f in
                                        ("size", "mass", "friction", "restitution", "q5")})
        else:  # a dnpr plan: `python -m dnpr replay DIR/TARGET.npz --html ...`
            p0 = jax.tree.map(lambda x: x[0], params)
            qdd, q, qd = (np.asarray(x) for x in plan(p0, jnp.asarray(best_theta[0])))
            Plan(qdd, q, qd, obj, name, args.q5).save(os.path.join(args.save, f"{name}.npz"))
            np.save(os.path.join(args.save, f"{name}_theta.npy"), best_theta[0])  # for --init


if __name__ == "__main__":
    main()
