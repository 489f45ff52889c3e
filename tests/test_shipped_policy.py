"""The shipped bank, end to end on a CPU: its evaluation is of its routes, each target goes
to its own policy, and 8 Table I objects of the directions the evaluation counts as solved
(at least 60% deployment-mode success at the q5 the bank picks) are planned from their
models alone (mean actions, the planner's own q, qd) and executed open loop in MJX, in the
env of the route's policy.

The objects come from ``sample_params`` with PRNGKey(2026), a seed training never uses.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np

import dnpr
from dnpr import evalfile, targets
from dnpr.envs import sample_params
from dnpr.planning import policies
from dnpr.planning.api import SHIPPED_POLICY
from dnpr.planning.simulate import compiled_plan_and_simulate

N = 8
BOX = dnpr.ObjectModel((0.1, 0.08, 0.06), 0.2, 0.5, 0.2)


def test_shipped_evaluation_is_of_the_shipped_routes():
    result = evalfile.shipped_eval(SHIPPED_POLICY)
    bank = policies.resolve(None)
    assert bank.evaluation is not None and bank.evaluation["path"] == result["path"]
    assert result["policy"]["fingerprint"] == bank.fingerprint, result["path"]
    assert _solved_at_chosen_q5(bank), f"{result['path']}: no direction reaches 60% at its q5"
    # every 180-degree target the bank chains is planned by its half turn's policy, and
    # one it composes by its legs' routes' policies
    for name, half in targets.HALF_TURNS.items():
        r = bank.route(name)
        if r.chain is True:
            assert r.policy is bank.route(half).policy
        elif r.chain:
            assert [id(p) for p in r.policy] == [id(bank.route(n).policy) for n in r.chain.names]
    # q5 of each route: within its policy's trained range
    for r in bank.routes.values():
        lo, hi = r.cfg.env.randomization.q5
        assert lo <= r.q5 <= hi, (r.target, r.q5, (lo, hi))


def test_shipped_half_turn_plans_are_within_ur5e_limits():
    """The shipped 180-degree plans (two half turns and the return home, from the planner
    alone) and their half turns stay within the UR5e's joint ranges, speeds and torques."""
    for name in ("pitch-90", "pitch-180", "roll-90", "roll-180"):
        p = dnpr.plan(BOX, name)
        assert p.limit_violations() == [], (name, p.limit_violations()[:3])


def _solved_at_chosen_q5(bank) -> dict:
    """{target: success} of the bank's evaluation at each route's chosen q5
    (``Bank.success_at``), for the targets at or over the bar."""
    rates = {n: bank.success_at(n, r.q5) for n, r in bank.routes.items()}
    return {n: v for n, v in rates.items() if v is not None and v >= evalfile.BAR_MIN}


def test_shipped_bank_reorients_most_boxes_in_deployment_mode():
    bank = policies.resolve(None)
    result = bank.evaluation
    solved = [n for n in _solved_at_chosen_q5(bank) if not bank.route(n).chain]
    assert solved, f"{result['path']}: no unchained direction reaches 60% at its q5"
    r = bank.route(solved[0])
    mine = [n for n in solved if bank.route(n).policy is r.policy]  # one route: one compile
    ids = [targets.TARGETS[mine[i % len(mine)]] for i in range(N)]
    params = jax.vmap(lambda k: sample_params(k, r.env.cfg))(
        jax.random.split(jax.random.PRNGKey(2026), N))
    params = params.replace(target=jnp.asarray(ids, jnp.int32),
                            q5=jnp.full((N,), r.q5, jnp.float32))
    out = jax.device_get(compiled_plan_and_simulate(r.env, r.chain)(r.policy, params, params))
    ori, dist = np.asarray(out.ori_error), np.asarray(out.distance)
    assert np.all(np.isfinite(ori) & np.isfinite(dist)), "a simulation diverged"
    succ = np.asarray(out.success)
    names = [targets.TARGET_LIST[i].name for i in ids]
    report = ", ".join(f"{n}: {'ok' if s else 'fail'} ({np.degrees(o):.0f} deg, {d:.3f} m)"
                       for n, s, o, d in zip(names, succ, ori, dist))
    print(report)
    # what the evaluation's success rates (at the chosen q5's bin) predict for these 8, less
    # two (the binomial spread of 8 runs at 85% is one)
    rates = _solved_at_chosen_q5(bank)
    expected = sum(rates[n] for n in names)
    need = math.ceil(expected - 2)
    assert succ.sum() >= need, f"{succ.sum()} of {N} succeeded, {need} needed ({report})"
