"""Fig. 4: success of plans made from a wrong object model, around a ground-truth object.

For each kind of modelling error the policy plans for the *modelled* object and the plan
runs open loop on the *true* one:

- mass / friction / restitution: the model's value is the truth times (1 + error);
- placement: the box really sits this far [m] off the tray centre (along the tray's x);
- com: the true centre of mass is this far [m] from the centroid (along the box's x).

All plans and simulations of a sweep run as one batch (vmap): on a GPU thousands at once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.planning.objects import ObjectModel, check_inputs
from dnpr.planning.simulate import compiled_plan_and_simulate

DEFAULT_ERRORS = {
    "mass": np.linspace(-0.6, 0.6, 7),
    "friction": np.linspace(-0.6, 0.6, 7),
    "restitution": np.linspace(-0.6, 0.6, 7),
    "placement": np.linspace(-0.06, 0.06, 7),
    "com": np.linspace(-0.03, 0.03, 7),
}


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


def sweep(objects, target_names, policy=None, errors: dict | None = None, q5: float = 0.0):
    """Success rate per error value per kind, over ``objects`` x ``target_names``.

    Returns {kind: {"errors": [E], "success": [E] (mean over objects and targets)}}.
    """
    from dnpr.planning.api import resolve_policy

    objects = list(objects)
    if not objects or not all(isinstance(o, ObjectModel) for o in objects):
        raise TypeError("sweep() takes a non-empty list of ObjectModel (the ground truths)")
    policy, env = resolve_policy(policy)
    check_inputs(objects, q5, env.cfg.randomization)
    errors = errors or DEFAULT_ERRORS
    models, trues, index = [], [], []
    for kind, errs in errors.items():
        for obj in objects:
            for name in target_names:
                truth = obj.to_params(targets.target_index(name), q5)
                m, t = _cases(truth, kind, errs)
                models.append(m)
                trues.append(t)
                index.append(kind)
    cat = lambda xs: jax.tree.map(lambda *a: jnp.concatenate(a), *xs)
    model, true = cat(models), cat(trues)

    outcome = compiled_plan_and_simulate(env)(policy, model, true)
    success = np.asarray(jax.device_get(outcome.success), float)
    out, start = {}, 0
    for kind, errs in errors.items():
        n = len(errs) * len(objects) * len(target_names)
        out[kind] = {"errors": np.asarray(errs),
                     "success": success[start:start + n].reshape(-1, len(errs)).mean(0)}
        start += n
    return out
