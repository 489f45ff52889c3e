"""The shipped policy, end to end on a CPU: plan 8 Table I objects from their models alone
(mean actions, the planner's own q, qd) and execute each plan open loop in MJX.

The objects come from ``sample_params`` with PRNGKey(2026), a seed training never uses.
Their targets cycle through the directions the shipped evaluation JSON (``eval_*.json``
beside the policy, written by ``python -m dnpr eval`` for these very arrays) counts as
solved, at least 60% deployment-mode success: the interim policy's two yaw directions now,
all six once a policy meets issue 4's bar and ``python -m dnpr ship`` puts it there.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import evalfile, targets
from dnpr.agents.policy import fingerprint
from dnpr.envs import sample_params
from dnpr.planning.api import SHIPPED_POLICY, load_policy, resolve_policy
from dnpr.planning.simulate import compiled_plan_and_simulate

N = 8


def test_shipped_evaluation_is_of_the_shipped_arrays():
    result = evalfile.shipped_eval(SHIPPED_POLICY)
    policy, _ = load_policy()
    assert result["policy"]["fingerprint"] == fingerprint(policy), result["path"]
    assert evalfile.solved_targets(result), f"{result['path']}: no direction reaches 60%"


def test_shipped_policy_reorients_most_boxes_in_deployment_mode():
    policy, cfg = load_policy()
    _, env = resolve_policy((policy, cfg))
    result = evalfile.shipped_eval(SHIPPED_POLICY)
    solved = evalfile.solved_targets(result)
    params = jax.vmap(lambda k: sample_params(k, env.cfg))(
        jax.random.split(jax.random.PRNGKey(2026), N))
    ids = [targets.TARGETS[solved[i % len(solved)]] for i in range(N)]
    params = params.replace(target=jnp.asarray(ids, jnp.int32))
    out = jax.device_get(compiled_plan_and_simulate(env)(policy, params, params))
    ori, dist = np.asarray(out.ori_error), np.asarray(out.distance)
    assert np.all(np.isfinite(ori) & np.isfinite(dist)), "a simulation diverged"
    succ = np.asarray(out.success)
    names = [targets.TARGET_LIST[i].name for i in ids]
    report = ", ".join(f"{n}: {'ok' if s else 'fail'} ({np.degrees(o):.0f} deg, {d:.3f} m)"
                       for n, s, o, d in zip(names, succ, ori, dist))
    print(report)
    # what the evaluation's success rates predict for these 8, less two (the binomial
    # spread of 8 runs at 85% is one): 6 of 8 for the interim policy's yaw rates
    expected = sum(result["mean"]["per_target"][n]["success"] for n in names)
    need = math.ceil(expected - 2)
    assert succ.sum() >= need, f"{succ.sum()} of {N} succeeded, {need} needed ({report})"
