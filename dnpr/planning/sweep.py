"""Fig. 4: success of plans made from a wrong object model, around a ground-truth object.

For each kind of modelling error the policy plans for the *modelled* object and the plan
runs open loop on the *true* one:

- mass / friction / restitution: the model's value is the truth times (1 + error);
- placement: the box really sits this far [m] off the tray centre (along the tray's x);
- com: the true centre of mass is this far [m] from the centroid (along the box's x).

The plans and simulations of one kind of error run as one batch (vmap; on a GPU thousands
at once), padded to the largest kind's batch so that all kinds share one compile; a progress
bar can count the kinds.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import console, targets
from dnpr.robot.objects import TRAY_HALF, ObjectModel, as_list, check_inputs
from dnpr.planning.simulate import route_batches, simulate_batches
from dnpr.planning.policies import resolve

DEFAULT_ERRORS = {
    "mass": np.linspace(-0.6, 0.6, 7),
    "friction": np.linspace(-0.6, 0.6, 7),
    "restitution": np.linspace(-0.6, 0.6, 7),
    "placement": np.linspace(-0.06, 0.06, 7),
    "com": np.linspace(-0.03, 0.03, 7),
}


def default_errors(objects, points: int = 7) -> dict:
    """``DEFAULT_ERRORS`` at ``points`` values per kind, evenly spaced, with the nominal (no
    error) always among them (one point: the nominal alone; an even number: the nominal
    added), the COM range narrowed to half the narrowest box's w where that is under its
    3 cm (a centre of mass stays in its box)."""
    half = min(o.size[0] for o in objects) / 2
    out = {}
    for kind, v in DEFAULT_ERRORS.items():
        lo, hi = float(v[0]), float(v[-1])
        if kind == "com":
            lo, hi = max(lo, -half), min(hi, half)
        values = np.linspace(lo, hi, points) if points > 1 else np.zeros(1)
        out[kind] = np.union1d(values, [0.0])
    return out


def _check_errors(errors: dict, objects) -> dict:
    """Each kind's error values as a float array, or a ValueError naming the kind and value:
    an unknown kind, an empty or non-1-D list, a NaN, a relative error that leaves no mass
    (<= -1) or a negative friction or restitution (< -1), a placement off the tray, a centre
    of mass outside the narrowest box (its x half-width)."""
    if not errors:
        raise ValueError(f"sweep errors must name at least one kind: {', '.join(DEFAULT_ERRORS)}")
    out = {}
    for kind, errs in errors.items():
        if kind not in DEFAULT_ERRORS:
            raise ValueError(f"unknown sweep kind {kind!r}; valid: {', '.join(DEFAULT_ERRORS)}")
        try:
            e = np.asarray(errs, np.float64)
        except (TypeError, ValueError):
            e = np.zeros((0,))
        if e.ndim != 1 or e.size == 0 or not np.all(np.isfinite(e)):
            raise ValueError(f"sweep errors[{kind!r}] must be a non-empty list of finite values, "
                             f"got {errs!r}")
        if kind == "mass":
            bad, why = e <= -1.0, "a relative error of -1 or below leaves no mass"
        elif kind in ("friction", "restitution"):
            bad, why = e < -1.0, f"a relative error below -1 makes the {kind} negative"
        elif kind == "placement":
            bad = np.abs(e) > TRAY_HALF + 1e-9
            why = f"the box centre must stay on the tray (|offset| <= {TRAY_HALF} m)"
        else:
            half = min(o.size[0] for o in objects) / 2
            bad = np.abs(e) > half + 1e-9
            why = (f"the centre of mass must stay inside the box (|offset| <= {half:.3f} m, "
                   "half the narrowest box's w)")
        if np.any(bad):
            raise ValueError(f"sweep errors[{kind!r}] has {e[bad][0]}: {why}")
        out[kind] = e
    return out


def _cases(truth, kind, errors):
    """(modelled params, true params) batches [E] for one kind of error."""
    n = len(errors)
    tile = lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x))
    true = jax.tree.map(tile, truth)
    model = true
    e = jnp.asarray(errors, jnp.float32)
    if kind in ("mass", "friction", "restitution"):
        val = getattr(truth, kind) * (1.0 + e)
        if kind == "restitution":
            val = jnp.clip(val, 0.0, 1.0)
        model = true.replace(**{kind: val})
    elif kind == "placement":
        true = true.replace(placement=jnp.stack([e, jnp.zeros(n)], -1))
    elif kind == "com":
        true = true.replace(com_offset=jnp.stack([e, jnp.zeros(n), jnp.zeros(n)], -1))
    else:
        raise ValueError(f"unknown sweep kind {kind!r}; valid: {', '.join(DEFAULT_ERRORS)}")
    return model, true


def sweep(objects, target_names, policy=None, errors: dict | None = None, q5=None,
          allow_extrapolation: bool = False, progress: bool = False):
    """Success rate per error value per kind, over ``objects`` x ``target_names``.

    Each target is planned by its own route of ``policy`` (a bank: its policy, a 180-degree
    one possibly as two half turns; the route ``dnpr.plan`` takes for each modelled box, by
    its friction), at ``q5`` or, None, the q5 ``dnpr.plan`` picks for it.
    Ground truths outside the trained ranges are refused unless ``allow_extrapolation``
    (then warned about), as in ``dnpr.plan``; the modelled values a sweep derives from them
    may leave those ranges, which is what it measures.

    ``progress``: a progress bar over the kinds on stderr (the first one compiles).

    Returns {kind: {"errors": [E], "success": [E] (mean over objects and targets)}}.
    """
    objects = as_list(objects, ObjectModel, "sweep() (the ground truths)")[1]
    target_names = [target_names] if isinstance(target_names, (str, int)) else list(target_names)
    if not target_names:
        raise ValueError(f"sweep() needs at least one target; valid: {', '.join(targets.TARGETS)}")
    bank = resolve(policy)
    truths = [(obj, name) for name in target_names for obj in objects]
    for r in dict.fromkeys(bank.route(name, obj.friction) for obj, name in truths):
        mine = [obj for obj, name in truths if bank.route(name, obj.friction) is r]
        check_inputs(mine, r.q5 if q5 is None else q5, r.env.cfg.randomization,
                     allow_extrapolation)
    errors = _check_errors(default_errors(objects) if errors is None else errors, objects)
    cat = lambda xs: jax.tree.map(lambda *a: jnp.concatenate(a), *xs)
    chunk = max(len(errs) for errs in errors.values()) * len(objects)  # one shape per route
    total = {kind: np.zeros(len(errs)) for kind, errs in errors.items()}
    with console.bar(len(errors), "sweep (each route's first batch compiles)", "kind",
                     progress) as bar:
        for kind, errs in errors.items():
            cases = [_cases(obj.to_params(targets.target_index(name), 0.0), kind, errs)
                     for obj, name in truths]
            model, true = cat([m for m, _ in cases]), cat([t for _, t in cases])
            # each case planned by the route dnpr.plan takes for its model (its friction)
            routes = bank.routes_for(model.target, model.friction)
            q = jnp.asarray([r.q5 if q5 is None else q5 for r in routes], jnp.float32)
            out = simulate_batches(route_batches(routes, chunk), model.replace(q5=q),
                                   true.replace(q5=q), chunk)
            np.add.at(total[kind], np.tile(np.arange(len(errs)), len(truths)),
                      out["success"].astype(float))
            bar.set_postfix(kind=kind)
            bar.update(1)
    count = len(objects) * len(target_names)
    return {kind: {"errors": np.asarray(errs), "success": total[kind] / count}
            for kind, errs in errors.items()}
