"""Policy banks (which policy plans which target), the q5 choice, and 180 degrees as two
90-degree plans with a return home between them (dnpr.planning.policies, .chain)."""

import json
import os
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dnpr
from dnpr import control, targets
from dnpr.agents import normalization as norm
from dnpr.agents.networks import make_networks
from dnpr.agents.policy import make_policy, save_policy
from dnpr.config import PPOConfig, TrainConfig
from dnpr.envs.reorient import ReorientEnv
from dnpr.planning import chain, policies
from dnpr.planning.planner import plan_params

BOX = dnpr.ObjectModel((0.12, 0.08, 0.06), 0.2, 0.6, 0.2)
STEPS = 6  # each half turn's length in these tests (the planner's scan, not MJX)


def _policy(seed):
    cfg = TrainConfig(ppo=PPOConfig(actor_hidden=(16,), critic_hidden=(16,)))
    obs = ReorientEnv.observation_size
    nets = make_networks(cfg.ppo, obs, 6)
    params = nets.init(jax.random.PRNGKey(seed))
    return make_policy(cfg.ppo, 6, params.actor, norm.init(obs["actor"])), cfg


@pytest.fixture(scope="module")
def bank_dir(tmp_path_factory):
    """A bank of three small (untrained) policies: pitch, roll, and the two yaws; the
    180-degree targets chained."""
    root = tmp_path_factory.mktemp("bank")
    for i, name in enumerate(("pitch", "roll", "yaw")):
        save_policy(str(root / name), *_policy(i))
    routes = {"pitch-90": {"policy": "pitch"}, "pitch-180": {"policy": "pitch", "chain": True},
              "roll-90": {"policy": "roll"}, "roll-180": {"policy": "roll", "chain": True},
              "yaw-90": {"policy": "yaw"}, "yaw+90": {"policy": "yaw"}}
    (root / "bank.json").write_text(json.dumps({"format": "dnpr-bank-1", "targets": routes}))
    return str(root)


def test_return_home_ends_at_rest_and_joins_smoothly():
    """The return's accelerations bring the arm exactly home at rest under eq. (1), start
    near the last acceleration and end near zero (least squared jerk)."""
    q = jnp.array([0.3, -0.9, 1.4, -0.6, 1.2, 0.2])
    qd = jnp.array([0.5, -0.2, 0.1, 0.0, 0.3, -1.0])
    a_last = jnp.array([3.0, -2.0, 1.0, 0.0, 0.0, 5.0])
    home = jnp.array([0.0, -math.pi / 4, math.pi / 2, -math.pi / 4, 1.2, 0.0])
    a = chain.return_accelerations(q, qd, a_last, home, 30, 0.05)
    qs, qds = chain.integrate_steps(q, qd, a, 0.05)
    np.testing.assert_allclose(qs[-1], home, atol=2e-6)
    np.testing.assert_allclose(qds[-1], 0.0, atol=2e-6)
    # each step's change of acceleration is small next to the 5 rad/s^2 it starts from
    jumps = np.abs(np.diff(np.concatenate([a_last[None], a, jnp.zeros((1, 6))]), axis=0))
    assert jumps.max() < 1.5
    # the same knots as the one integrator's resampling of the whole return
    _, q_f, qd_f, _ = control.resample_trajectory(q, qd, a, 0.05, 20)
    np.testing.assert_allclose(q_f[-1], home, atol=2e-6)


def test_turned_size_permutes_extents_as_the_turn_does():
    size = np.array([0.12, 0.08, 0.06])
    np.testing.assert_allclose(targets.turned_size(size, targets.TARGETS["pitch-90"], np),
                               [0.06, 0.08, 0.12])
    np.testing.assert_allclose(targets.turned_size(size, targets.TARGETS["roll-90"], np),
                               [0.12, 0.06, 0.08])
    # the corners of the turned box span exactly the turned size along the frame's axes
    corners = np.array(np.meshgrid(*[[-s / 2, s / 2] for s in size])).reshape(3, -1)
    for name in ("pitch-90", "roll-90", "yaw-90"):
        R = targets.TARGET_ROTATION[targets.TARGETS[name]]
        span = np.ptp(R @ corners, axis=1)
        np.testing.assert_allclose(span, targets.turned_size(size, targets.TARGETS[name], np),
                                   atol=1e-6)
    assert targets.HALF_INDEX.tolist() == [0, 0, 2, 2, 4, 5]


def test_bank_routes_each_target_to_its_policy(bank_dir):
    bank = policies.resolve(bank_dir)
    r = {n: bank.route(n) for n in targets.TARGETS}
    assert r["pitch-180"].policy is r["pitch-90"].policy and r["pitch-180"].chain
    assert r["roll-180"].policy is r["roll-90"].policy and r["roll-180"].chain
    assert r["yaw-90"].policy is r["yaw+90"].policy and not r["yaw-90"].chain
    assert len({id(x.policy) for x in r.values()}) == 3
    assert bank.single is None
    with pytest.raises(ValueError, match="name the target"):
        policies.resolve_policy(bank_dir)
    # a bank directory loads as the bank (what ships, with no argument)
    assert dnpr.load_policy(bank_dir).fingerprint == bank.fingerprint
    assert isinstance(dnpr.load_policy(), dnpr.Bank) and dnpr.load_bank is policies.load_bank


def test_bank_file_refuses_what_it_cannot_plan(tmp_path, bank_dir):
    good = json.loads(open(f"{bank_dir}/bank.json").read())
    cases = [({**good, "format": "x"}, "format tag"),
             ({**good, "targets": {k: v for k, v in good["targets"].items() if k != "roll-90"}},
              "six targets"),
             ({**good, "targets": {**good["targets"], "yaw-90": {"policy": "yaw", "chain": True}}},
              "no half turn"),
             ({**good, "targets": {**good["targets"], "roll-90": {"policy": "nowhere"}}},
              "policy export directory")]
    for i, (data, what) in enumerate(cases):
        d = tmp_path / str(i)
        d.mkdir()
        for sub in ("pitch", "roll", "yaw"):
            (d / sub).symlink_to(f"{bank_dir}/{sub}")
        (d / "bank.json").write_text(json.dumps(data))
        with pytest.raises(policies.BankError, match=what):
            policies.load_bank(str(d))


def test_q5_chosen_from_the_evaluation_bins_else_by_axis(bank_dir):
    """No evaluation: pitch at the top of the q5 range, roll and yaw at the bottom. With
    one: the centre of the target's best bin that holds enough runs."""
    choice = policies.q5_choice(bank_dir)
    assert choice["pitch-90"] == choice["pitch-180"] == pytest.approx(math.pi / 2)
    assert choice["roll-90"] == choice["yaw+90"] == 0.0
    edges = list(np.linspace(0, math.pi / 2, 5))
    per = {n: {"n": 40, "success": 0.5, "success_by_q5": [0.1, 0.9, 0.95, 0.2],
               "n_by_q5": [10, 10, 5, 15]} for n in targets.TARGETS}
    ev = {"mean": {"q5_bin_edges": edges, "per_target": per}}
    # bin 2 has the best rate but too few runs: bin 1 speaks
    assert policies.best_q5(ev, "roll-90", (0, math.pi / 2)) == pytest.approx(
        0.5 * (edges[1] + edges[2]))
    # a specialist trained on the top half of q5 only: its best bin there
    assert policies.best_q5(ev, "roll-90", (0.8, math.pi / 2)) == pytest.approx(
        0.5 * (edges[3] + edges[4]))
    per["yaw-90"]["success_by_q5"] = [0.0] * 4  # nothing succeeded anywhere: by axis
    assert policies.best_q5(ev, "yaw-90", (0, math.pi / 2)) == 0.0


def test_plan_dispatches_and_chains_a_half_turn_twice(bank_dir):
    """dnpr.plan with a bank: pitch-180 is the pitch policy's half turn, a return home at
    rest, then the half turn again for the box relabelled as it lies; the plan carries its
    env and three segments, continuous in q and qd, and round-trips through its file."""
    bank = policies.resolve(bank_dir)
    p = dnpr.plan(BOX, "pitch-180", policy=bank_dir, steps=STEPS)
    assert p.segments == (STEPS, chain.RETURN_STEPS, STEPS) and p.q5 == pytest.approx(math.pi / 2)
    assert p.env == bank.route("pitch-90").cfg.env and p.qdd.shape == (sum(p.segments), 6)
    # the first part is the direct pitch-90 plan; the last, a pitch-90 plan of the turned box
    half = dnpr.plan(BOX, "pitch-90", policy=bank_dir, steps=STEPS)
    np.testing.assert_allclose(p.qdd[:STEPS], half.qdd, atol=1e-6)
    route = bank.route("pitch-90")
    turned = dnpr.ObjectModel(tuple(targets.turned_size(np.array(BOX.size), 0, np)), BOX.mass,
                              BOX.friction, BOX.restitution)
    second = jax.jit(lambda pol, prm: plan_params(pol, route.env, prm, STEPS))(
        route.policy, turned.to_params(targets.TARGETS["pitch-90"], p.q5))
    np.testing.assert_allclose(p.qdd[-STEPS:], second[0], atol=1e-5)
    # q and qd continuous at the joins: eq. (1) from the start reproduces every knot
    _, q_f, qd_f, _ = control.resample_trajectory(p.q[0], p.qd[0], p.qdd, p.dt, 20)
    np.testing.assert_allclose(q_f, p.q, atol=1e-4)
    np.testing.assert_allclose(qd_f, p.qd, atol=1e-4)
    join = STEPS + chain.RETURN_STEPS
    home = np.asarray(route.env.scene.home_q(p.q5))
    np.testing.assert_allclose(p.q[join], home, atol=1e-5)
    np.testing.assert_allclose(p.qd[join], 0.0, atol=1e-5)
    # the yaw plan is a plain one of the yaw policy
    y = dnpr.plan(BOX, "yaw-90", policy=bank_dir, steps=STEPS)
    assert y.segments is None and y.qdd.shape == (STEPS, 6)


ROLL_LEGS = ["yaw+90", "pitch-90", "pitch-90", "yaw-90"]


def test_a_target_composed_of_other_targets_plans(bank_dir, tmp_path):
    """roll-180 as yaw+90, pitch-90, pitch-90, yaw-90 (dnpr ship --route roll-180=legs:...):
    each leg its own route's plan for the box as the legs before it left it, joined by
    returns home at rest; the plan carries seven segments; the bank's fingerprint tells it
    from the chained one; a bank file whose legs do not compose, or lean on a chained or
    composed target, is refused."""
    from dnpr.shipping import ship_bank

    dest = tmp_path / "composed"
    ship_bank({**_routes(bank_dir), "roll-180": "legs:" + ",".join(ROLL_LEGS)}, str(dest))
    assert json.loads((dest / "bank.json").read_text())["targets"]["roll-180"] == {
        "legs": ROLL_LEGS}
    bank = policies.load_bank(str(dest))
    r = bank.route("roll-180")
    assert isinstance(r.chain, chain.Legs) and r.chain.names == tuple(ROLL_LEGS)
    assert [id(p) for p in r.policy] == [id(bank.route(n).policy) for n in ROLL_LEGS]
    assert bank.fingerprint != policies.load_bank(bank_dir).fingerprint
    p = dnpr.plan(BOX, "roll-180", policy=bank, steps=STEPS)
    R = chain.RETURN_STEPS
    assert p.segments == (STEPS, R) * 3 + (STEPS,) and p.target == "roll-180"
    assert "as 4 turns joined by returns home" in p.summary()
    size = np.array(BOX.size)
    for k, leg in enumerate(ROLL_LEGS):  # each leg: its route's plan of the box as it lies
        route = bank.route(leg)
        box = dnpr.ObjectModel(tuple(size), BOX.mass, BOX.friction, BOX.restitution)
        want = dnpr.plan(box, leg, policy=bank, q5=p.q5, steps=STEPS)
        start = k * (STEPS + R)
        np.testing.assert_allclose(p.qdd[start:start + STEPS], want.qdd, atol=1e-5)
        np.testing.assert_allclose(p.q[start], np.asarray(route.env.scene.home_q(p.q5)),
                                   atol=1e-5)
        np.testing.assert_allclose(p.qd[start], 0.0, atol=1e-5)
        size = targets.turned_size(size, targets.TARGETS[leg], np)
    _, q_f, qd_f, _ = control.resample_trajectory(p.q[0], p.qd[0], p.qdd, p.dt, 20)
    np.testing.assert_allclose(q_f, p.q, atol=2e-4)
    good = json.loads((dest / "bank.json").read_text())["targets"]
    roll_composed = {"roll-90": {"legs": ["yaw+90", "pitch-90", "yaw-90"]}}
    for i, (edit, what) in enumerate([
            ({"roll-180": {"legs": ["yaw+90", "pitch-90", "yaw-90"]}}, "do not compose"),
            ({"roll-180": {"legs": ["yaw+90", "pitch-180", "yaw-90"]}}, "90-degree"),
            ({**roll_composed, "roll-180": {"legs": ["roll-90", "roll-90"]}},
             "roll-90 is not planned directly")]):
        d = tmp_path / f"bad{i}"
        d.mkdir()
        for sub in ("pitch-90", "roll-90", "yaw-90"):
            (d / sub).symlink_to(dest / sub)
        data = {**good, **edit}
        (d / "bank.json").write_text(json.dumps({"format": "dnpr-bank-1", "targets": data}))
        with pytest.raises(policies.BankError, match=what):
            policies.load_bank(str(d))
    with pytest.raises(ValueError, match="do not compose"):
        ship_bank({**_routes(bank_dir), "pitch-180": "legs:pitch-90,yaw-90"}, str(tmp_path / "x"))


def test_a_slippery_box_takes_the_targets_low_friction_route(bank_dir, tmp_path):
    """roll-180 composed, and chained for boxes modelled under mu 0.3 (dnpr ship --route
    roll-180:mu<0.3=chain): plan, a mixed list and the route lookup take the route by the
    model's friction, each at its own q5; the fingerprint tells the bank from the one
    without; bad thresholds and sources are refused, in the file and in ship."""
    from dnpr.shipping import ship_bank

    dest = tmp_path / "switched"
    legs = "legs:" + ",".join(ROLL_LEGS)
    ship_bank({**_routes(bank_dir), "roll-180": legs, "roll-180:mu<0.3": "chain"}, str(dest))
    entry = json.loads((dest / "bank.json").read_text())["targets"]["roll-180"]
    assert entry == {"legs": ROLL_LEGS, "low_friction": {"below": 0.3, "policy": "roll-90",
                                                         "chain": True}}
    bank = policies.load_bank(str(dest))
    assert isinstance(bank.route("roll-180").chain, chain.Legs)
    assert isinstance(bank.route("roll-180", 0.31).chain, chain.Legs)
    low = bank.route("roll-180", 0.29)
    assert low.chain is True and low.policy is bank.route("roll-90").policy
    assert low.q5 == bank.route("roll-90").q5  # the bottom of roll's range, no evaluation
    assert bank.single is None and low in bank.every_route
    slippery = dnpr.ObjectModel(BOX.size, BOX.mass, 0.25, BOX.restitution)
    plans = dnpr.plan([slippery, BOX], "roll-180", policy=bank, steps=STEPS)
    R = chain.RETURN_STEPS
    assert plans[0].segments == (STEPS, R, STEPS) and plans[0].q5 == low.q5
    assert plans[1].segments == (STEPS, R) * 3 + (STEPS,)
    chained = dnpr.plan(slippery, "roll-180", policy=bank_dir, steps=STEPS)  # roll-180 chained
    np.testing.assert_allclose(plans[0].qdd, chained.qdd, atol=1e-6)
    ship_bank({**_routes(bank_dir), "roll-180": legs}, str(tmp_path / "c"))
    assert bank.fingerprint != policies.load_bank(str(tmp_path / "c")).fingerprint
    for key, source, what in [("roll-180:mu<0", "chain", r"in \(0, 1\]"),
                              ("roll-180:mu<x", "chain", r"in \(0, 1\]"),
                              ("roll-360:mu<0.3", "chain", "not a target"),
                              ("roll-90:mu<0.3", "chain", "only pitch-180, roll-180")]:
        with pytest.raises(ValueError, match=what):
            ship_bank({**_routes(bank_dir), key: source}, str(tmp_path / "bad"))
    good = json.loads((dest / "bank.json").read_text())["targets"]
    for i, (low_entry, what) in enumerate([({"below": 1.5, "policy": "roll-90"}, "in \\(0, 1\\]"),
                                           ({"below": 0.3, "policy": "nope"}, "policy")]):
        d = tmp_path / f"badfile{i}"
        d.mkdir()
        for sub in ("pitch-90", "roll-90", "yaw-90"):
            (d / sub).symlink_to(dest / sub)
        data = {**good, "roll-180": {"legs": ROLL_LEGS, "low_friction": low_entry}}
        (d / "bank.json").write_text(json.dumps({"format": "dnpr-bank-1", "targets": data}))
        with pytest.raises(policies.BankError, match=what):
            policies.load_bank(str(d))


def test_chained_and_composed_low_friction_routes_plan_their_legs_by_the_legs_own(
        bank_dir, tmp_path):
    """A slippery pitch-90 specialist (pitch-90:mu<0.3=RUN): pitch-180's low route 'chain'
    chains it and roll-180's low legs plan their pitch legs by it, so a slippery box's plans
    equal those of a bank where it is the main pitch-90; a leg switching at another threshold
    is refused, in ship and in the file."""
    from dnpr.shipping import ship_bank

    low_run = str(tmp_path / "pl")
    save_policy(low_run, *_policy(7))
    legs = "legs:" + ",".join(ROLL_LEGS)
    lows = {"pitch-90:mu<0.3": low_run, "pitch-180:mu<0.3": "chain", "roll-180:mu<0.3": legs}
    dest = tmp_path / "low"
    ship_bank({**_routes(bank_dir), "roll-180": legs, **lows}, str(dest))
    entry = {n: e.get("low_friction") for n, e in
             json.loads((dest / "bank.json").read_text())["targets"].items()}
    sub = "pitch-90-low-friction"
    assert entry["pitch-90"] == {"below": 0.3, "policy": sub}
    assert entry["pitch-180"] == {"below": 0.3, "policy": sub, "chain": True}
    assert entry["roll-180"] == {"below": 0.3, "legs": ROLL_LEGS}
    assert entry["roll-90"] is None
    bank = policies.load_bank(str(dest))
    lo, main = bank.route("pitch-90", 0.2).policy, bank.route("pitch-90").policy
    assert lo is not main and bank.route("pitch-180", 0.2).policy is lo
    yaw = bank.route("yaw-90").policy
    assert [id(p) for p in bank.route("roll-180", 0.2).policy] == [id(yaw), id(lo), id(lo), id(yaw)]
    assert [id(p) for p in bank.route("roll-180", 0.5).policy] == [id(yaw), id(main), id(main),
                                                                   id(yaw)]
    other = tmp_path / "other"  # the slippery specialist as everyone's pitch-90
    ship_bank({**_routes(bank_dir), "pitch-90": low_run, "roll-180": legs}, str(other))
    slippery = dnpr.ObjectModel(BOX.size, BOX.mass, 0.2, BOX.restitution)
    for target in ("pitch-180", "roll-180"):
        got = dnpr.plan([slippery, BOX], target, policy=str(dest), steps=STEPS)
        want = dnpr.plan(slippery, target, policy=str(other), steps=STEPS)
        np.testing.assert_allclose(got[0].qdd, want.qdd, atol=1e-6)
        assert not np.allclose(got[1].qdd, want.qdd, atol=1e-6)  # BOX takes the main route
    for bad in ({"pitch-90:mu<0.4": low_run, "pitch-180:mu<0.3": "chain"},
                {"pitch-90:mu<0.3": low_run, "roll-180:mu<0.4": legs}):
        with pytest.raises(ValueError, match="one threshold"):
            ship_bank({**_routes(bank_dir), "roll-180": legs, **bad}, str(tmp_path / "bad"))
    data = json.loads((dest / "bank.json").read_text())
    data["targets"]["roll-180"]["low_friction"]["below"] = 0.4
    d = tmp_path / "badfile"
    d.mkdir()
    for s in ("pitch-90", "roll-90", "yaw-90", sub):
        (d / s).symlink_to(dest / s)
    (d / "bank.json").write_text(json.dumps(data))
    with pytest.raises(policies.BankError, match="one threshold"):
        policies.load_bank(str(d))


def test_a_low_friction_route_takes_its_q5_from_the_boxes_it_planned(bank_dir, tmp_path,
                                                                      monkeypatch):
    """The evaluation of a bank with a low-friction route keeps that route's boxes apart
    (``LOW_PER_TARGET``), and the route's q5 is their best bin: here slippery boxes succeed
    only at high q5, the rest only at low q5 (a stand-in for the physics: what is tested
    is the bookkeeping)."""
    import collections
    import importlib

    import jax.numpy as jnp

    from dnpr.evalfile import write_eval
    from dnpr.planning import evaluate as ev
    from dnpr.shipping import ship_bank

    dest = tmp_path / "lowq5"
    ship_bank({**_routes(bank_dir), "yaw-90:mu<0.3": f"{bank_dir}/yaw"}, str(dest))

    def fake(policy, env, model, true, keys=None, chained=False):
        out = collections.namedtuple("Out", "success terminated ori_error distance")
        zero = jnp.zeros_like(model.mass)
        ok = jnp.where(model.friction < 0.3, model.q5 > 1.2, model.q5 < 0.35)
        return out(ok, zero > 0, zero, zero)

    sim = importlib.import_module("dnpr.planning.simulate")
    monkeypatch.setattr(sim, "plan_and_simulate", fake)
    sim.compiled_plan_and_simulate.cache_clear()
    try:
        res = ev.evaluate(str(dest), n=512, seed=0, batch=256, only=["yaw-90"])
    finally:  # no later test is served the fake's traces
        sim.compiled_plan_and_simulate.cache_clear()
    low = res[policies.LOW_PER_TARGET]
    assert set(low) == {"yaw-90"} and 60 < low["yaw-90"]["n"] < 170  # ~22% under 0.3
    assert low["yaw-90"]["success_by_q5"][-1] == 1.0 and low["yaw-90"]["success_by_q5"][0] == 0
    bank = policies.load_bank(str(dest))
    write_eval(str(dest / "eval_cpu_n512_seed0.json"),
               {"policy": {"fingerprint": bank.fingerprint, "device": "cpu"}, "mean": res})
    bank = policies.load_bank(str(dest))
    edges = res["q5_bin_edges"]
    assert bank.route("yaw-90").q5 == pytest.approx(0.5 * (edges[0] + edges[1]))
    assert bank.route("yaw-90", 0.2).q5 == pytest.approx(0.5 * (edges[3] + edges[4]))
    few = {**res, policies.LOW_PER_TARGET: {"yaw-90": {**low["yaw-90"], "n_by_q5": [9] * 4}}}
    assert policies.best_q5({"mean": few}, "yaw-90", (0, math.pi / 2), low=True) == \
        bank.route("yaw-90").q5  # too few slippery runs in every bin: all the boxes speak


def test_chained_plan_file_and_servoj_round_trip(bank_dir, tmp_path):
    p = dnpr.plan(BOX, "roll-180", policy=bank_dir, steps=STEPS)
    back = dnpr.Plan.load(p.save(str(tmp_path / "chain.npz")))
    assert back.segments == p.segments and back.env == p.env and back.target == "roll-180"
    np.testing.assert_array_equal(back.qdd, p.qdd)
    csv = p.to_servoj_csv(str(tmp_path / "chain.csv"), 500, override_limits=True)
    rows = np.loadtxt(csv, delimiter=",", skiprows=2)
    assert rows.shape == (sum(p.segments) * 25 + 1, 13)
    np.testing.assert_allclose(rows[:, 1:7], p.resample(500)[1], atol=1e-6)
    np.testing.assert_allclose(rows[::25, 1:7], p.q, atol=1e-4)


def test_plans_of_other_envs_or_lengths_are_simulated_in_groups(bank_dir):
    # the first six-direction call a user writes: plans of three envs and two lengths
    a = dnpr.plan(BOX, "pitch-180", policy=bank_dir, steps=STEPS)
    b = dnpr.plan(BOX, "pitch-90", policy=bank_dir, steps=STEPS)
    c = dnpr.plan(BOX, "pitch-90", policy=bank_dir, steps=STEPS, q5=1.0)
    outs = dnpr.simulate([a, b, c])
    assert isinstance(outs, list) and len(outs) == 3
    alone = dnpr.simulate([b, c])  # one env, one length: one batched Outcome, as before
    for o, want in ((outs[0], dnpr.simulate(a)), (outs[1], alone), (outs[2], alone)):
        assert o.box_pos.shape[0] == want.box_pos.shape[-2]
    np.testing.assert_allclose(outs[0].box_pos, dnpr.simulate(a).box_pos, atol=1e-5)
    np.testing.assert_allclose(outs[2].box_pos, alone.box_pos[1], atol=1e-5)
    # the batched Outcome is a sequence of its runs, as the list is
    assert len(alone) == 2 and [o.box_pos.shape for o in alone] == [outs[1].box_pos.shape] * 2
    np.testing.assert_array_equal(alone[-1].box_pos, alone.box_pos[1])
    assert alone[1:].success.shape == (1,)
    with pytest.raises(IndexError, match="out of range for 2 runs"):
        alone[2]
    with pytest.raises(TypeError, match="one run has no len"):
        len(outs[0])


def test_ship_bank_writes_routes_and_ships_only_an_evaluation_of_them(bank_dir, tmp_path):
    """dnpr ship --route: each target's run (or export) in a subdirectory, bank.json saying
    which plans what, the evaluation beside it only if it is of exactly these routes."""
    from dnpr import evalfile
    from dnpr.shipping import ship_bank

    routes = {"pitch-90": f"{bank_dir}/pitch", "pitch-180": "chain",
              "roll-90": f"{bank_dir}/roll", "roll-180": "chain",
              "yaw-90": f"{bank_dir}/yaw", "yaw+90": f"{bank_dir}/yaw"}
    dest = tmp_path / "bank"
    assert ship_bank(routes, str(dest)) is None
    bank = policies.load_bank(str(dest))
    assert bank.route("roll-180").chain and bank.evaluation is None
    assert sorted(p.name for p in dest.iterdir()) == ["bank.json", "pitch-90", "roll-90", "yaw-90"]
    edges = list(np.linspace(0, math.pi / 2, 5))
    per = {n: {"n": 40, "success": 0.7, "success_by_q5": [0.6, 0.7, 0.8, 0.9],
               "n_by_q5": [10] * 4} for n in targets.TARGETS}
    result = {"policy": {"fingerprint": bank.fingerprint, "device": "cpu"},
              "mean": {"n": 240, "seed": 1, "success_mean_over_targets": 0.7,
                       "q5_bin_edges": edges, "per_target": per}}
    good = evalfile.write_eval(str(tmp_path / "e.json"), result)
    bad = evalfile.write_eval(str(tmp_path / "b.json"), {
        **result, "policy": {**result["policy"], "fingerprint": "bank-0"}})
    with pytest.raises(ValueError, match="not this bank's routes"):
        ship_bank(routes, str(dest), bad)
    with pytest.raises(ValueError, match="only pitch-180, roll-180 can be chained"):
        ship_bank({**routes, "yaw-90": "chain"}, str(tmp_path / "x"))
    ship_bank(routes, str(dest), good)
    shipped = policies.load_bank(str(dest))
    assert shipped.evaluation["path"].endswith("eval_cpu_n240_seed1.json")
    assert shipped.route("yaw-90").q5 == pytest.approx(0.5 * (edges[3] + edges[4]))


def _routes(bank_dir):
    return {"pitch-90": f"{bank_dir}/pitch", "pitch-180": "chain", "roll-90": f"{bank_dir}/roll",
            "roll-180": "chain", "yaw-90": f"{bank_dir}/yaw", "yaw+90": f"{bank_dir}/yaw"}


def _tree(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("dest", [".", "", "notes.txt", "mine", "mine/"])
def test_ship_never_replaces_what_is_not_a_policy_or_bank(dest, bank_dir, tmp_path, monkeypatch,
                                                           capsys):
    """`dnpr ship --route ... --dest DEST` where DEST is a user's directory (here the working
    directory holding their notes, or a folder of theirs), a file, or empty: exit 2, one line,
    nothing touched: no file gone, changed or added (no stray DEST.replaced)."""
    from dnpr import cli

    work = tmp_path / "work"
    (work / "mine").mkdir(parents=True)
    (work / "notes.txt").write_text("my notes")
    (work / "mine" / "data.csv").write_text("1,2,3")
    monkeypatch.chdir(work)
    before = _tree(tmp_path)
    argv = ["ship", *[f"--route={k}={v}" for k, v in _routes(bank_dir).items()], "--dest", dest]
    try:
        status = cli.main(argv)
    except SystemExit as e:
        status = e.code
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert status == 2 and len(err) == 1 and "--dest" in err[0], err
    assert _tree(tmp_path) == before
    assert (work / "notes.txt").read_text() == "my notes"
    assert (work / "mine" / "data.csv").read_text() == "1,2,3"


def test_ship_replaces_a_bank_a_policy_or_an_empty_directory_whole(bank_dir, tmp_path,
                                                                    monkeypatch):
    """What ship may replace (a bank, a policy export, an empty or new directory) it
    replaces whole, leaving nothing beside it; a bank may be rewritten from its own members
    (they are copied before it is replaced); a failed ship leaves the old one as it was."""
    from dnpr.shipping import ship_bank

    routes = _routes(bank_dir)
    (tmp_path / "empty").mkdir()
    for dest in ("new", "empty"):
        ship_bank(routes, str(tmp_path / dest))
    bank = tmp_path / "new"
    (bank / "stale.txt").write_text("left by an older bank")
    own = {**routes, "pitch-90": str(bank / "pitch-90"), "roll-90": str(bank / "roll-90")}
    ship_bank(own, str(bank))
    assert not (bank / "stale.txt").exists()
    assert policies.load_bank(str(bank)).route("roll-180").chain
    save_policy(str(tmp_path / "export"), *_policy(3))
    ship_bank(routes, str(tmp_path / "export"))  # a policy export: replaced by the bank
    assert (tmp_path / "export" / "bank.json").exists()
    kept = _tree(bank)

    def disk_full(*_, **__):
        raise OSError("No space left on device")

    monkeypatch.setattr("dnpr.shipping.yaml.safe_dump", disk_full)  # fails half-way through
    with pytest.raises(OSError, match="No space"):
        ship_bank(routes, str(bank))
    assert _tree(bank) == kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "export", "new"]


def test_a_bank_rewritten_in_place_is_read_again_without_clearing_caches(bank_dir, tmp_path):
    """The banks and exports read are cached on their files' content: shipping a new bank
    over one read before serves the new one, with no cache to clear."""
    from dnpr.shipping import ship_bank

    dest = str(tmp_path / "bank")
    ship_bank(_routes(bank_dir), dest)
    first = policies.load_bank(dest)
    assert policies.load_bank(dest) is first  # read once while unchanged
    swapped = {**_routes(bank_dir), "pitch-90": f"{bank_dir}/yaw"}
    ship_bank(swapped, dest)
    again = policies.load_bank(dest)
    assert again is not first and again.fingerprint != first.fingerprint
    yaw = policies.load_bank(f"{bank_dir}/yaw")
    from dnpr.agents.policy import fingerprint

    assert fingerprint(again.route("pitch-90").policy) == fingerprint(yaw.route("yaw-90").policy)


def test_ship_refuses_the_working_directory_and_a_dest_holding_a_training_run(
        bank_dir, tmp_path, monkeypatch):
    """A bank that is the working directory, or one holding a training run that a route
    names: replacing it would pull the directory from under the shell, or delete the run."""
    from dnpr.shipping import ship_bank

    bank = tmp_path / "bank"
    ship_bank(_routes(bank_dir), str(bank))
    monkeypatch.chdir(bank)
    with pytest.raises(ValueError, match="is the working directory"):
        ship_bank(_routes(bank_dir), ".")
    monkeypatch.chdir(tmp_path)
    run = bank / "run"
    (run / "checkpoints").mkdir(parents=True)
    save_policy(str(run / "policy"), *_policy(4))
    with pytest.raises(ValueError, match="holds the training run"):
        ship_bank({**_routes(bank_dir), "pitch-90": str(run)}, str(bank))
    assert (run / "checkpoints").is_dir()


def test_a_failed_swap_puts_the_old_bank_back(bank_dir, tmp_path, monkeypatch):
    """The swap itself failing (after the old bank moved aside): the old one is back in
    place and nothing is left beside it."""
    from dnpr import shipping

    bank = tmp_path / "bank"
    shipping.ship_bank(_routes(bank_dir), str(bank))
    kept = _tree(bank)
    real, calls = os.replace, []

    def second_fails(a, b):
        calls.append(a)
        if len(calls) == 2:
            raise OSError("device busy")
        return real(a, b)

    monkeypatch.setattr(shipping.os, "replace", second_fails)
    with pytest.raises(OSError, match="device busy"):
        shipping.ship_bank(_routes(bank_dir), str(bank))
    monkeypatch.undo()
    assert _tree(bank) == kept and sorted(p.name for p in tmp_path.iterdir()) == ["bank"]


def test_the_return_home_leaves_a_resting_box_where_it_lies_and_is_read_there():
    """Out from home to a tilted, turned pose and back by two ``RETURN_STEPS`` returns,
    executed in MJX with a low-friction box (mu 0.3) started 2 cm / -1 cm off centre and
    turned 0.2 rad: it stays put on the tray (under 1 cm and 2 degrees asserted), so the
    second half turn starts from where the first left it, and ``start_on_tray`` reads it
    there. Relabelled by a yaw target's quarter turn the box lies 0.2 - pi/2 from aligned;
    by the opposite quarter turn 0.2 + pi/2, which is the same box (half a turn about its
    normal is itself), read as 0.2 - pi/2 again."""
    from dnpr.config import EnvConfig
    from dnpr.envs import physics

    env_cfg = EnvConfig(observe_start=True)
    env = policies.planning_env(env_cfg)
    q5 = 1.2
    home = env.scene.home_q(q5)
    # panned, yawed by q5, tilted by the lifting joints (6 degrees) and by q6 (the flange,
    # the tray's own x: 6 degrees), about as far as the half-turn plans end from home
    away = home + jnp.array([0.3, -0.1, 0.1, 0.1, -0.2, 0.1])
    n, dt = chain.RETURN_STEPS, env_cfg.ctrl_dt
    out = chain.return_accelerations(home, jnp.zeros(6), jnp.zeros(6), away, n, dt)
    back = chain.return_accelerations(away, jnp.zeros(6), jnp.zeros(6), home, n, dt)
    qdd = jnp.concatenate([out, back])
    q, qd = chain.integrate_steps(home, jnp.zeros(6), qdd, dt)
    q, qd = jnp.concatenate([home[None], q]), jnp.concatenate([jnp.zeros((1, 6)), qd])
    plan = dnpr.Plan(np.asarray(qdd), np.asarray(q), np.asarray(qd),
                     dnpr.ObjectModel((0.1, 0.08, 0.06), 0.3, 0.3, 0.5), "pitch-90", q5, dt,
                     env_cfg)
    assert plan.limit_violations() == []
    p = physics.make_params((0.1, 0.08, 0.06), 0.3, 0.3, 0.5, q5=q5,
                            placement=(0.02, -0.01)).replace(yaw=jnp.asarray(0.2))
    read = jax.jit(lambda turned: chain.start_on_tray(env, p, turned, qdd, q, qd))
    placement, yaw = read(jnp.eye(3))
    print(f"box moved {1000 * np.linalg.norm(placement - jnp.array([0.02, -0.01])):.2f} mm "
          f"and turned {np.degrees(yaw - 0.2):.2f} degrees on the tray")
    np.testing.assert_allclose(placement, [0.02, -0.01], atol=0.01)
    np.testing.assert_allclose(yaw, 0.2, atol=math.radians(2))
    quarter = jnp.asarray(targets.TARGET_ROTATION)[targets.TARGETS["yaw+90"]]
    for turned in (quarter, quarter.T):
        placement2, yaw2 = read(turned)
        np.testing.assert_allclose(placement2, placement, atol=1e-6)
        np.testing.assert_allclose(yaw2, yaw - math.pi / 2, atol=1e-5)


def test_a_policy_observing_the_start_plans_the_second_half_from_where_the_first_left_it(
        bank_dir, tmp_path):
    """A bank whose roll policy observes the start (``EnvConfig.observe_start``), its first
    layer the paper policy's widened: with zero weights on the start (as a continued run
    begins) roll-180 is the paper policy's plan; with (large) weights on it the first half,
    from the box aligned, is still the same and the second, from where the first half and
    the return leave the box in MJX (``chain.start_on_tray``), is not."""
    import dataclasses
    import shutil
    from dnpr.envs.reorient import ACTOR_OBS, START_OBS

    old, cfg = _policy(1)  # the bank's roll policy
    wide_cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, observe_start=True))

    def widened(rows):
        p = jax.tree.map(lambda x: x, old.actor_params)
        k = p["params"]["MLP_0"]["Dense_0"]["kernel"]
        p["params"]["MLP_0"]["Dense_0"]["kernel"] = jnp.concatenate([k, rows], 0)
        return make_policy(cfg.ppo, 6, p, norm.init(ACTOR_OBS + START_OBS))

    hidden = cfg.ppo.actor_hidden[0]
    rng = np.random.default_rng(0)
    plans = []
    for name, rows in (("zero", np.zeros((START_OBS, hidden))),
                       ("seeing", 100 * rng.normal(size=(START_OBS, hidden)))):
        root = tmp_path / name
        shutil.copytree(bank_dir, root)
        shutil.rmtree(root / "roll")
        save_policy(str(root / "roll"), widened(jnp.asarray(rows, jnp.float32)), wide_cfg)
        plans.append(dnpr.plan(BOX, "roll-180", policy=str(root), steps=STEPS))
    paper = dnpr.plan(BOX, "roll-180", policy=bank_dir, steps=STEPS)
    zero, seeing = plans
    assert zero.env.observe_start and not paper.env.observe_start
    np.testing.assert_allclose(zero.qdd, paper.qdd, atol=1e-5)
    np.testing.assert_allclose(seeing.qdd[:STEPS], paper.qdd[:STEPS], atol=1e-5)
    second = np.abs(seeing.qdd[-STEPS:] - paper.qdd[-STEPS:]).max()
    print(f"second half differs by up to {second:.2e} rad/s^2")
    assert second > 1e-2  # the untrained halves leave the box within a millimetre
