"""Deployment-mode evaluation: plan offline from the object model alone, execute open loop.

    python -m dnpr eval --checkpoint checkpoints/bank --n 4096 --seed 24680 --ranges table1

Objects, targets and q5 are drawn from the policy's config ranges (``--ranges table1`` or
``authors`` for others) with a seed that training never uses (training seeds
PRNGKey(cfg.seed) for its own draws); success is the success test at the last step with the
box resting on the tray (planning/simulate.py).
"""

from __future__ import annotations

import dataclasses
import math

import chex
import jax
import numpy as np

from dnpr import console, targets
from dnpr.envs import sample_params
from dnpr.planning import policies
from dnpr.robot.objects import q5_bin
from dnpr.planning.chain import Legs
from dnpr.planning.simulate import RESULTS, route_batches, simulate_batches
from dnpr.config import RandomizationConfig, load_config, packaged_config


def evaluate(policy, train_cfg=None, n: int = 4096, seed: int = 12345, batch: int = 1024,
             sampled: bool = False, progress: bool = False, q5: str = "drawn",
             only=None):
    """Success per target (over n objects) for mean-action (or sampled) plans -> dict.

    ``policy``: a Policy with its ``train_cfg``, or (train_cfg None) anything the planning
    API takes as ``policy=`` (a bank: each target is planned by its own route, a chained
    one as two half turns). Objects, targets and q5 are drawn from the first route's env
    ranges; the draw depends only on ``seed``, ``batch`` and those ranges, so every policy
    evaluated with them plans the same objects. ``q5``: 'drawn' (Table I's U(0, pi/2)) or
    'chosen' (each target at the q5 ``dnpr.plan`` picks for it, ``Route.q5``).
    ``only``: target names; each drawn object gets one of them in turn instead of its
    drawn target (a specialist's evaluation: n runs of its own directions).
    ``progress``: a progress bar over the batches on stderr (the first ones compile)."""
    bank = policies.resolve(policy if train_cfg is None else (policy, train_cfg))
    if q5 not in ("drawn", "chosen"):
        raise ValueError(f"q5 must be 'drawn' or 'chosen', got {q5!r}")
    env0 = next(iter(bank.routes.values())).env

    @jax.jit
    def draw(key):
        k_obj, k_act = jax.random.split(key)
        params = jax.vmap(lambda k: sample_params(k, env0.cfg))(jax.random.split(k_obj, batch))
        return params, jax.random.split(k_act, batch)

    key = jax.random.PRNGKey(seed)
    drawn = []
    for _ in range(-(-n // batch)):
        key, k = jax.random.split(key)
        drawn.append(jax.device_get(draw(k)))
    cat = lambda *xs: np.concatenate(xs)[:n]
    params, keys = jax.tree.map(cat, *drawn)
    if only:
        ids = np.array([targets.target_index(t) for t in only], np.int32)
        params = params.replace(target=ids[np.arange(n) % len(ids)])
    routes = bank.routes_for(params.target, params.friction)  # each object's, as dnpr.plan's
    if q5 == "chosen":
        params = params.replace(q5=np.array([r.q5 for r in routes], np.float32))
    batches = route_batches(routes, batch)
    what = "sampled" if sampled else "mean-action"
    with console.bar(len(batches), f"{what} plans (each route's first batch compiles)", "batch",
                     progress) as bar:
        out = simulate_batches(batches, params, params, batch, keys if sampled else None, bar)
    cols = [out[k] for k in RESULTS]  # success, terminated, ori_error, distance
    q5_range = env0.cfg.randomization.q5
    res = summarize(np.asarray(params.target), *cols, np.asarray(params.q5), q5_range=q5_range,
                    restitution=np.asarray(params.restitution),
                    friction=np.asarray(params.friction))
    low = np.array([r is not bank.routes[r.target] for r in routes])
    if low.any():  # the boxes the low-friction routes planned: their own q5 choice reads it
        sub = summarize(*(np.asarray(x)[low] for x in (params.target, *cols, params.q5)),
                        q5_range=q5_range)["per_target"]
        res[policies.LOW_PER_TARGET] = {n_: sub[n_] for n_ in bank.low}
    return {"n": int(n), "seed": int(seed), "mode": "sampled" if sampled else "mean",
            "q5": q5, "chained": [n_ for n_, r in bank.routes.items() if r.chain is True],
            "composed": {n_: list(r.chain.names) for n_, r in bank.routes.items()
                         if isinstance(r.chain, Legs)},
            **({"low_friction": {n_: {"below": b, "how": r.how} for n_, (b, r) in
                                 bank.low.items()}} if bank.low else {}), **res}


OBJECT_RANGES = ("size", "mass", "mass_distribution", "friction", "restitution", "q5")
"""The fields of RandomizationConfig that ``--ranges`` replaces: the object's and the
initial wrist-2 angle's (Table I draws q5 too; a specialist may have trained on less)."""


REAL_CONTACT = 0.25
"""The friction and restitution the paper fixed for its real boxes (mu_s = mu_k = e = 0.25,
IV-C), below the authors' training floor of friction 0.3."""

RANGES = ("table1", "authors", "real")
"""Object ranges an evaluation can draw from: Table I's, the authors' code's
(configs/authors.yaml), or 'real': Table I's sizes, masses and q5 with the contact the
paper used on its real boxes (``REAL_CONTACT``)."""


def with_object_ranges(train_cfg, ranges: str):
    """``train_cfg`` with its object ranges replaced by those ``ranges`` names (``RANGES``)."""
    if ranges == "table1":
        src = RandomizationConfig()
    elif ranges == "authors":
        src = load_config(packaged_config("authors")).env.randomization
    elif ranges == "real":
        src = RandomizationConfig(friction=(REAL_CONTACT,) * 2, restitution=(REAL_CONTACT,) * 2)
    else:
        raise ValueError(f"ranges: '{ranges}' is not one of {', '.join(RANGES)}")
    r = dataclasses.replace(train_cfg.env.randomization,
                            **{f: getattr(src, f) for f in OBJECT_RANGES})
    return dataclasses.replace(train_cfg, env=dataclasses.replace(train_cfg.env, randomization=r))


Q5_BINS = 4
"""Per-target success is also split by the initial wrist-2 angle q5 into this many equal
bins of the trained range: joints 2-4 turn the tray about world Y at every q5, which is
the tray frame's Y (pitch) at q5 = pi/2 and its X (roll) at q5 = 0 (dnpr.targets)."""


RESTITUTION_BIN_EDGES = (0.0, 0.25, 0.5, 0.75, 1.0)
"""Per-target success is also split by the box's restitution (what loses the flips)..."""
FRICTION_BIN_EDGES = (0.1, 0.4, 0.7, 1.0)
"""... and by its friction (Table I's range in three; the authors' floor is 0.3)."""


def summarize(target, success, terminated, ori_error, distance, q5, q5_range=(0.0, math.pi / 2),
              restitution=None, friction=None):
    """Per-run outcomes (numpy [n] each) -> the evaluation dict (per target, per q5 bin and,
    given the boxes' ``restitution`` and ``friction`` [n], per bin of each).

    A run whose physics diverged (non-finite box state) counts as a failure and is counted.
    """
    chex.assert_equal_shape([target, success, terminated, ori_error, distance, q5])
    edges = np.linspace(q5_range[0], q5_range[1], Q5_BINS + 1)
    split = {"q5": (q5, edges)}  # name -> (per-run values, bin edges)
    for name, x, e in (("restitution", restitution, RESTITUTION_BIN_EDGES),
                       ("friction", friction, FRICTION_BIN_EDGES)):
        if x is not None:
            chex.assert_equal_shape([target, x])
            split[name] = (np.asarray(x), e)
    split = {name: (q5_bin(x, e), e) for name, (x, e) in split.items()}
    rate = lambda x, sel: float(x[sel].mean()) if sel.any() else float("nan")
    per = {}
    for i, t in enumerate(targets.TARGET_LIST):
        sel = target == i
        per[t.name] = {"n": int(sel.sum()), "success": rate(success, sel),
                       "drops": rate(terminated, sel)}
        for name, (bins, e) in split.items():
            nb = range(len(e) - 1)
            per[t.name][f"success_by_{name}"] = [rate(success, sel & (bins == b)) for b in nb]
            per[t.name][f"n_by_{name}"] = [int(np.sum(sel & (bins == b))) for b in nb]
    return {
        "per_target": per,
        **{f"{name}_bin_edges": [float(x) for x in e] for name, (_, e) in split.items()},
        "success_mean_over_targets": float(np.nanmean([v["success"] for v in per.values()])),
        "drop_rate": float(terminated.mean()),
        "diverged": int(np.sum(~np.isfinite(ori_error) | ~np.isfinite(distance))),
        "median_ori_error_deg": float(np.degrees(np.nanmedian(ori_error))),
        "median_distance_m": float(np.nanmedian(distance)),
    }
