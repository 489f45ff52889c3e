"""The shipped policy, end to end on a CPU: plan 8 Table I objects from their models alone
(mean actions, the planner's own q, qd) and execute each plan open loop in MJX.

The objects come from ``sample_params`` with PRNGKey(2026), a seed training never uses.
The shipped policy is interim: it solves the two yaw directions (deployment-mode CPU
evaluation, checkpoints/reorient/eval_cpu_n60_seed12345.json: 100% and 92%) and none of
the pitch/roll ones yet, so the objects get yaw targets here; the test covers all six
directions once a policy meets issue 4's bar.
"""

import jax
import jax.numpy as jnp
import numpy as np

from dnpr import targets
from dnpr.envs import sample_params
from dnpr.planning.api import load_policy, resolve_policy
from dnpr.planning.simulate import compiled_plan_and_simulate

N = 8
SOLVED = ("yaw-90", "yaw+90")


def test_shipped_policy_reorients_most_boxes_in_deployment_mode():
    policy, cfg = load_policy()
    _, env = resolve_policy((policy, cfg))
    params = jax.vmap(lambda k: sample_params(k, env.cfg))(
        jax.random.split(jax.random.PRNGKey(2026), N))
    solved = jnp.asarray([targets.TARGETS[n] for n in SOLVED], jnp.int32)
    params = params.replace(target=jnp.tile(solved, N // len(SOLVED)))
    out = jax.device_get(compiled_plan_and_simulate(env)(policy, params, params))
    ori, dist = np.asarray(out.ori_error), np.asarray(out.distance)
    assert np.all(np.isfinite(ori) & np.isfinite(dist)), "a simulation diverged"
    succ = np.asarray(out.success)
    names = [targets.TARGET_LIST[int(i)].name for i in np.asarray(params.target)]
    report = ", ".join(f"{n}: {'ok' if s else 'fail'} ({np.degrees(o):.0f} deg, {d:.3f} m)"
                       for n, s, o, d in zip(names, succ, ori, dist))
    print(report)
    assert succ.sum() >= 6, f"{succ.sum()} of {N} succeeded ({report})"
