"""The offline planner: the same integrator as the env, batching, export, bad input."""

import dataclasses
import warnings

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dnpr
from dnpr import control, targets
from dnpr.config import uniform_targets
from dnpr.evalfile import LEGACY_POLICY as SHIPPED_POLICY

BOX = dnpr.ObjectModel(size=(0.1, 0.08, 0.06), mass=0.2, friction=0.5, restitution=0.2)


@pytest.fixture(scope="module")
def shipped():
    return dnpr.load_policy(SHIPPED_POLICY)


def test_load_policy_defaults_to_the_shipped_checkpoint(shipped):
    policy, cfg = shipped
    assert cfg.env.episode_length == 100
    a = policy.mean_action(jnp.zeros(29))
    chex.assert_shape(a, (6,))


def test_plan_integrates_eq1_and_matches_the_env_actor(shipped):
    p = dnpr.plan(BOX, "pitch-90", policy=shipped, q5=0.0)
    assert p.qdd.shape == (100, 6) and p.q.shape == (101, 6) and p.target == "pitch-90"
    q, qd = p.q[0], p.qd[0]
    for t in range(100):
        q, qd = control.integrate(q, qd, p.qdd[t], 0.05)
        np.testing.assert_allclose(q, p.q[t + 1], atol=1e-4)
        np.testing.assert_allclose(qd, p.qd[t + 1], atol=1e-5)
    assert np.abs(p.qd).max() <= np.pi + 1e-5  # the speed limit lives in the integrator
    # the planner feeds the actor exactly what the env would: run the policy in the env
    # (a batch of 4 copies, the shape conftest's compiled step already has); the planner's
    # env is the policy's training env with Table I's target draw (planning_env), whatever
    # curriculum of target weights trained it
    env = dnpr.planning.policies.planning_env(shipped[1].env)
    assert env.cfg == uniform_targets(shipped[1].env)
    step_batch = jax.jit(env.step_batch)
    params = jax.tree.map(lambda x: jnp.stack([x] * 4), BOX.to_params(dnpr.TARGETS["pitch-90"]))
    s = jax.jit(jax.vmap(env.reset_with))(params)
    policy = shipped[0]
    for t in range(3):
        s = step_batch(s, policy.mean_action(s.obs["actor"]))
        np.testing.assert_allclose(s.info["qdd"][0], p.qdd[t], atol=1e-4)


def test_resample_rates_agree_at_the_knots(shipped):
    p = dnpr.plan(BOX, "roll-90", policy=shipped)
    for hz in (120, 480, 500):
        t, q, qd, qdd = p.resample(hz)
        n = round(hz * 0.05)
        np.testing.assert_allclose(q[::n], p.q, atol=1e-5)
        np.testing.assert_allclose(qd[::n], p.qd, atol=1e-5)
        assert t[-1] == pytest.approx(5.0)


def test_batched_planning_equals_single(shipped):
    objs = [BOX, dnpr.ObjectModel((0.05, 0.15, 0.1), 0.4, 0.9, 0.0)]
    plans = dnpr.plan(objs, ["pitch-90", "yaw+90"], policy=shipped)
    single = dnpr.plan(objs[1], "yaw+90", policy=shipped)
    # float32 matmuls of batch 1 and batch 2 differ in the last bits; a closed-loop rollout
    # amplifies that over the horizon (the interim policy saturates its jerk clip), so only
    # the first steps are compared
    np.testing.assert_allclose(plans[1].qdd[:6], single.qdd[:6], atol=1e-3)


def test_compiled_planners_are_keyed_on_the_env_config():
    """An env is its config: two envs made from equal configs are equal and share one
    compiled planner (the planning caches are keyed on content, not on object identity);
    another config gets its own."""
    import dataclasses

    from dnpr.config import EnvConfig
    from dnpr.envs import make
    from dnpr.planning.planner import compiled_planner

    a, b = make(EnvConfig()), make(EnvConfig())
    assert a is not b and a == b and hash(a) == hash(b)
    assert compiled_planner(a, 4, True) is compiled_planner(b, 4, True)
    other = make(dataclasses.replace(EnvConfig(), episode_length=50))
    assert other != a and compiled_planner(other, 4, True) is not compiled_planner(a, 4, True)


def test_save_load_and_servoj_export(shipped, tmp_path):
    p = dnpr.plan(BOX, "yaw-90", policy=shipped)
    path = p.save(str(tmp_path / "plan.npz"))
    p2 = dnpr.Plan.load(path)
    np.testing.assert_array_equal(p2.qdd, p.qdd)
    assert p2.object == p.object and p2.target == p.target
    problems = p.limit_violations()
    csv = tmp_path / "servoj.csv"
    if problems:
        with pytest.raises(dnpr.LimitError, match="joint"):
            p.to_servoj_csv(str(csv))
        assert not csv.exists()
    p.to_servoj_csv(str(csv), override_limits=True)
    lines = csv.read_text().splitlines()
    assert "servoJ" in lines[0] and "lookahead_time=0.1" in lines[0] and "gain=300" in lines[0]
    rows = np.loadtxt(str(csv), delimiter=",", skiprows=2)
    assert rows.shape == (2501, 13)
    np.testing.assert_allclose(np.diff(rows[:, 0]), 0.002, atol=1e-9)
    # a plan with a NaN is refused, whatever the override, and names where it is
    nan = dataclasses.replace(p, qdd=p.qdd.copy())
    nan.qdd[3, 1] = np.nan
    assert nan.limit_violations()[0].startswith("non-finite q: joint")
    for override in (False, True):
        with pytest.raises(dnpr.LimitError, match="cannot be executed.*non-finite q.*t=0.150 s"):
            nan.to_servoj_csv(str(tmp_path / "nan.csv"), override_limits=override)
    assert not (tmp_path / "nan.csv").exists()
    with pytest.raises(ValueError, match="plan 0 \\(yaw-90\\) holds a NaN"):
        dnpr.simulate(nan)


def test_limit_check_names_joint_time_and_value():
    from dnpr.robot import export

    t = np.arange(3) * 0.002
    q = np.tile(dnpr.envs.ur5e.Q_HOME, (3, 1))
    qd = np.zeros((3, 6))
    qd[1, 2] = 4.0
    problems = export.check_limits(t, q, qd, np.zeros((3, 6)), (0.1, 0.1, 0.1), 0.2)
    assert len(problems) == 1 and "elbow" in problems[0] and "t=0.002" in problems[0] and "4.000" in problems[0]
    # holding still: torques well within limits (gravity only)
    tau = export.torque_estimate(t, q, np.zeros((3, 6)), np.zeros((3, 6)), (0.1, 0.1, 0.1), 0.2)
    assert np.all(np.abs(tau) < dnpr.envs.ur5e.TORQUE_LIMIT) and np.abs(tau).max() > 1.0


@pytest.mark.parametrize("name", ["pitch-90", "roll-90"])
def test_committed_feasibility_plans_load_and_stay_within_ur5e_limits(name):
    """docs/feasibility's open-loop plans (README) stay loadable, named for their target,
    and executable on a UR5e (speed, range, torque); their success is BUILD_NOTES' replay."""
    import pathlib

    path = pathlib.Path(__file__).parent.parent / "docs" / "feasibility" / f"{name}.npz"
    p = dnpr.Plan.load(str(path))
    assert p.target == name and name in dnpr.TARGETS
    chex.assert_shape(p.qdd, (36, 6))
    assert p.limit_violations() == []


@pytest.mark.parametrize("name", ["pitch-90", "roll-90", "pitch-180", "roll-180"])
def test_committed_table1_search_plans_are_eq1_plans_for_table1_objects(name):
    """docs/feasibility/table1_512 (the GPU search of BUILD_NOTES "Feasibility"): 512 Table I
    objects with their best plan each; the plans follow eq. (1) from home at q5, and the
    first solved ones convert to dnpr plans within UR5e limits. Their success is
    ``scripts/replay_demos.py`` at commit 11f9db3 (minutes of MJX), not checked here."""
    import pathlib

    from dnpr import control
    from dnpr.config import EnvConfig

    path = pathlib.Path(__file__).parent.parent / "docs" / "feasibility" / "table1_512"
    d = np.load(path / f"{name}_demos.npz")
    chex.assert_shape([d["qdd"], d["q"], d["qd"]], [(512, 36, 6), (512, 37, 6), (512, 37, 6)])
    r = EnvConfig().randomization
    for field in ("size", "mass", "friction", "restitution", "q5"):
        lo, hi = getattr(r, field)
        assert np.all((d[field] >= lo) & (d[field] <= hi)), field
    q_next, qd_next = control.integrate(d["q"][:, :-1], d["qd"][:, :-1], d["qdd"], 0.05)
    np.testing.assert_allclose(q_next, d["q"][:, 1:], atol=1e-5)
    np.testing.assert_allclose(qd_next, d["qd"][:, 1:], atol=1e-5)
    # searched at the legacy home and world-frame targets (configs/legacy_conventions.yaml)
    from dnpr.config import load_config

    legacy = load_config(str(pathlib.Path(__file__).parent.parent / "configs"
                             / "legacy_conventions.yaml")).env
    home = np.tile(np.asarray(legacy.home), (512, 1))
    home[:, 4] = d["q5"]
    np.testing.assert_allclose(d["q"][:, 0], home, atol=1e-6)
    assert 0 < d["solved"].sum() < 512
    for i in np.flatnonzero(d["solved"])[:3]:
        obj = dnpr.ObjectModel(tuple(d["size"][i]), float(d["mass"][i]),
                               float(d["friction"][i]), float(d["restitution"][i]))
        plan = dnpr.Plan(d["qdd"][i], d["q"][i], d["qd"][i], obj, name, float(d["q5"][i]))
        assert plan.limit_violations() == []


def test_bad_input_is_named(shipped, tmp_path):
    with pytest.raises(ValueError, match="mass"):
        dnpr.ObjectModel((0.1, 0.1, 0.1), -0.2)
    with pytest.raises(ValueError, match="size.h"):
        dnpr.ObjectModel((0.1, 0.1, float("nan")), 0.2)
    with pytest.raises(ValueError, match="friction"):
        dnpr.ObjectModel((0.1, 0.1, 0.1), 0.2, friction=-0.1)
    with pytest.raises(ValueError, match="mu_s"):
        dnpr.ObjectModel((0.1, 0.1, 0.1), 0.2, friction=(0.5, 0.3))
    with pytest.raises(ValueError, match="restitution"):
        dnpr.ObjectModel((0.1, 0.1, 0.1), 0.2, restitution=1.5)
    with pytest.raises(ValueError, match="mass must be one real number, got 'heavy'"):
        dnpr.ObjectModel((0.1, 0.1, 0.1), "heavy")
    with pytest.raises(ValueError, match="size\\[1\\] must be one real number, got 'wide'"):
        dnpr.ObjectModel((0.1, "wide", 0.1), 0.2)
    with pytest.raises(ValueError, match="restitution must be one real number"):
        dnpr.ObjectModel((0.1, 0.1, 0.1), 0.2, restitution=None)
    with pytest.raises(ValueError, match="valid targets: pitch-90"):
        dnpr.plan(BOX, "pitch+90", policy=shipped)
    big = dnpr.ObjectModel((0.3, 0.1, 0.1), 0.2)
    with pytest.raises(ValueError, match="size.w=0.3 outside the trained"):
        dnpr.plan(big, "pitch-90", policy=shipped)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        dnpr.plan(big, "pitch-90", policy=shipped, allow_extrapolation=True)
    assert any(issubclass(x.category, dnpr.ExtrapolationWarning) for x in w)
    with pytest.raises(ValueError, match="2 objects but 1 targets"):
        dnpr.plan([BOX, BOX], ["pitch-90"], policy=shipped)
    with pytest.raises(ValueError, match="unknown target None; valid targets: pitch-90"):
        dnpr.plan(BOX, None, policy=shipped)
    for steps in (0, -3, 2.5):
        with pytest.raises(ValueError, match=f"steps must be a positive whole number.*{steps}"):
            dnpr.plan(BOX, "yaw-90", policy=shipped, steps=steps)
    # longer than the training episode: the actor's time input would pass 1
    with pytest.raises(ValueError, match=r"steps=101 beyond the trained episode of 100 steps \(5 s\)"):
        dnpr.plan(BOX, "yaw-90", policy=shipped, steps=101)
    with pytest.raises(ValueError, match="steps=400 beyond the trained episode"):
        dnpr.sensitivity(BOX, "yaw-90", policy=shipped, steps=400)
    from dnpr.planning.api import horizon, resolve_policy

    with pytest.warns(dnpr.ExtrapolationWarning, match="steps=101 beyond"):
        assert horizon(resolve_policy(shipped)[1], 101, allow_extrapolation=True) == 101
    with pytest.raises(ValueError, match="q5 must be a finite angle"):
        dnpr.plan(BOX, "yaw-90", policy=shipped, q5=float("nan"))
    with pytest.raises(ValueError, match="one per object \\(2\\), got shape \\(3,\\)"):
        dnpr.plan([BOX, BOX], "yaw-90", policy=shipped, q5=[0.0, 0.1, 0.2])
    with pytest.raises(ValueError, match="q5=3.0 outside the trained"):
        dnpr.plan(BOX, "yaw-90", policy=shipped, q5=3.0)
    with pytest.raises(ValueError, match="q5=-0.5 outside the trained"):
        dnpr.sensitivity(BOX, "yaw-90", policy=shipped, q5=-0.5)
    with pytest.raises(ValueError, match="q5 must be a finite angle"):
        dnpr.sensitivity(BOX, "yaw-90", policy=shipped, q5=float("inf"))
    with pytest.raises(ValueError, match="scale must be one or two"):
        dnpr.sensitivity(BOX, "yaw-90", policy=shipped, scale=(0.02, -0.05))
    with pytest.raises(ValueError, match="samples must be a positive whole number"):
        dnpr.sensitivity(BOX, "yaw-90", policy=shipped, samples=0)
    with pytest.raises(TypeError, match="takes one ObjectModel, got list"):
        dnpr.sensitivity([BOX], "yaw-90", policy=shipped)
    with pytest.raises(ValueError, match="size.w=0.3 outside the trained"):
        dnpr.sensitivity(big, "yaw-90", policy=shipped)
    for truths in ([big], big):  # one box is taken as plan and sensitivity take it
        with pytest.raises(ValueError, match="size.w=0.3 outside the trained"):
            dnpr.sweep(truths, ["yaw-90"], policy=shipped)
    p = dnpr.plan(BOX, "yaw-90", policy=shipped)
    with pytest.raises(ValueError, match="placement_offset must be finite"):
        dnpr.simulate(p, placement_offset=(float("nan"), 0.0))
    with pytest.raises(ValueError, match="placement_offset must be 2 lengths.*got shape \\(3,\\)"):
        dnpr.simulate(p, placement_offset=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="off the tray"):
        dnpr.simulate(p, placement_offset=(0.2, 0.0))
    with pytest.raises(ValueError, match="com_offset .* lies outside the box"):
        dnpr.simulate(p, com_offset=(0.0, 0.0, 0.04))
    # the argument named, in plain numbers; no boolean taken for a number
    with pytest.raises(ValueError, match=r"com_offset \(0.1, 0.0, 0.0\) lies outside"):
        dnpr.simulate(p, com_offset=(np.float64(0.1), 0.0, 0.0))
    for value in (True, "abc"):
        with pytest.raises(ValueError, match=f"q5 must be one real number, got {value!r}"):
            dnpr.plan(BOX, "yaw-90", policy=shipped, q5=value)
    for field, args in (("mass", ((0.1, 0.1, 0.1), True)), ("friction", ((0.1, 0.1, 0.1), 0.2, True)),
                        ("size\\[0\\]", ((True, 0.1, 0.1), 0.2))):
        with pytest.raises(ValueError, match=f"{field} must be one real number, got True"):
            dnpr.ObjectModel(*args)
    with pytest.raises(TypeError, match="env_cfg must be an EnvConfig .* got 'x'"):
        dnpr.simulate(p, env_cfg="x")
    for call in (lambda: dnpr.plan(None, "yaw-90"), lambda: dnpr.simulate(None),
                 lambda: dnpr.sweep(None, "yaw-90"), lambda: dnpr.simulate([])):
        with pytest.raises(TypeError, match=r"takes an? \w+ or a non-empty list of them"):
            call()
    with pytest.raises(ValueError, match="is a directory"):
        p.save(str(tmp_path))
    assert not (tmp_path.parent / f"{tmp_path.name}.npz").exists()
    with pytest.raises(TypeError, match="true_object must be an ObjectModel"):
        dnpr.simulate(p, true_object="box")
    # a valid offset moves the box's start by its length
    shift = dnpr.simulate(p, placement_offset=(0.02, 0.0)).box_pos[0] - dnpr.simulate(p).box_pos[0]
    np.testing.assert_allclose(np.linalg.norm(shift), 0.02, atol=1e-4)
    with pytest.raises(ValueError, match="errors\\['mass'\\] has -1.0: .*leaves no mass"):
        dnpr.sweep([BOX], ["yaw-90"], policy=shipped, errors={"mass": [-1.0, 0.0]})
    with pytest.raises(ValueError, match="errors\\['com'\\] has 0.06: .*inside the box"):
        dnpr.sweep([BOX], ["yaw-90"], policy=shipped, errors={"com": [0.0, 0.06]})
    with pytest.raises(ValueError, match="errors\\['friction'\\] must be a non-empty list"):
        dnpr.sweep([BOX], ["yaw-90"], policy=shipped, errors={"friction": [float("nan")]})
    with pytest.raises(ValueError, match="needs at least one target"):
        dnpr.sweep([BOX], [], policy=shipped)
    with pytest.raises(TypeError, match="policy must be None .*got int"):
        dnpr.plan(BOX, "yaw-90", policy=3)
    with pytest.raises(ValueError, match="at least one kind"):
        dnpr.sweep([BOX], ["yaw-90"], policy=shipped, errors={})
    with pytest.raises(FileNotFoundError):
        dnpr.Plan.load(str(tmp_path / "missing.npz"))
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a plan")
    with pytest.raises(ValueError, match="is not a dnpr plan"):
        dnpr.Plan.load(str(junk))
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a dnpr plan"):
        dnpr.Plan.load(str(tmp_path / "other.npz"))


def test_edited_plan_files_are_refused_naming_the_field(tmp_path):
    """A plan file (or a Plan made by hand) whose target, q5, step, shapes or object are
    wrong is refused when loaded or built, naming the field, not when executed; nothing
    here compiles."""
    import pathlib

    src = pathlib.Path(__file__).parent.parent / "docs" / "feasibility" / "pitch-90.npz"
    with np.load(src) as z:
        good = {k: z[k] for k in z.files}
    p = dnpr.Plan.load(str(src))
    edits = [({"target": np.array("flip-360")}, "unknown target 'flip-360'; valid targets"),
             ({"q5": np.array(np.nan)}, "Plan.q5 must be finite, got nan"),
             ({"dt": np.array(-1.0)}, "Plan.dt must be finite and > 0"),
             ({"qdd": good["qdd"][:, :5]}, r"Plan.qdd must be \[T, 6\].*\(36, 5\)"),
             ({"q": good["q"][:-1]}, r"Plan.q must be \[T \+ 1, 6\] = \(37, 6\)"),
             ({"mass": np.array([0.1, 0.2])}, "plan field mass must hold one value"),
             ({"mass": np.array("x")}, "mass must be one real number, got 'x'"),
             ({"qdd": np.full((36, 6), "a")}, "Plan.qdd must hold numbers")]
    for i, (edit, message) in enumerate(edits):
        np.savez(tmp_path / f"{i}.npz", **{**good, **edit})
        with pytest.raises(ValueError, match=message):
            dnpr.Plan.load(str(tmp_path / f"{i}.npz"))
    np.savez(tmp_path / "short.npz", **{k: v for k, v in good.items() if k != "q5"})
    with pytest.raises(ValueError, match="dnpr plan without q5"):
        dnpr.Plan.load(str(tmp_path / "short.npz"))
    with pytest.raises(TypeError, match="Plan.object must be an ObjectModel, got str"):
        dnpr.Plan(p.qdd, p.q, p.qd, "box", "yaw-90")
    assert dnpr.Plan(p.qdd, p.q, p.qd, p.object, 4).target == "yaw-90"  # an index: its name
    # a plan of other step lengths than the simulator's: refused, not executed at 50 ms
    with pytest.raises(ValueError, match="holds 100 ms steps, the simulator executes 50 ms"):
        dnpr.simulate(dataclasses.replace(p, dt=0.1))


def test_plan_warns_for_targets_its_evaluation_has_unsolved(shipped, tmp_path):
    """A plan for a direction the policy's own evaluation (beside its export, of the same
    arrays) has under 60% warns, naming the rate and the file; one over it does not."""
    import json
    import shutil

    from dnpr import evalfile
    from dnpr.agents.policy import fingerprint
    from dnpr.planning.policies import Q5_BIN_MIN_RUNS

    result = evalfile.shipped_eval(SHIPPED_POLICY)
    for name, v in result["mean"]["per_target"].items():  # the shipped policy, as shipped
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            dnpr.plan(BOX, name, policy=SHIPPED_POLICY, q5=0.0)  # the first q5 bin's rate
        binned = v.get("n_by_q5", [0])[0] >= Q5_BIN_MIN_RUNS
        rate = v["success_by_q5"][0] if binned else v["success"]
        hit = [x for x in w if issubclass(x.category, dnpr.UnsolvedTargetWarning)]
        assert len(hit) == (rate < 0.6), (name, rate, [str(x.message) for x in w])
    for f in ("policy.json", "arrays.npz"):
        shutil.copy(f"{SHIPPED_POLICY}/{f}", tmp_path)
    per = result["mean"]["per_target"]
    made_up = {**result, "mean": {**result["mean"], "per_target": {
        # a small evaluation: no q5 bin has the runs to speak for it, so the overall rate
        **per, "pitch-90": {**per["pitch-90"], "success": 0.25, "n": 8,
                            "success_by_q5": [0.25] * 4, "n_by_q5": [2] * 4},
        "yaw-90": {**per["yaw-90"], "success": 0.9},
        # roll-90 solved only with the tray turned (top q5 bin, enough runs to speak for it)
        "roll-90": {**per["roll-90"], "success": 0.3, "n": 80,
                    "success_by_q5": [0.0, 0.0, 0.3, 0.9], "n_by_q5": [20, 20, 20, 20]}}}}
    (tmp_path / "eval_gpu_n48_seed1.json").write_text(json.dumps(made_up))
    with pytest.warns(dnpr.UnsolvedTargetWarning, match=r"pitch-90: .* 25% of 8 .*eval_gpu_n48"):
        dnpr.plan(BOX, "pitch-90", policy=str(tmp_path))
    with pytest.warns(dnpr.UnsolvedTargetWarning,
                      match=r"roll-90: .* 0% of 20 .*q5 in \[0.00, 0.39\] rad.* reaches 90% with q5 in \[1.18, 1.57\]"):
        dnpr.plan(BOX, "roll-90", policy=str(tmp_path), q5=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", dnpr.UnsolvedTargetWarning)
        dnpr.plan(BOX, "yaw-90", policy=str(tmp_path))
        dnpr.plan(BOX, "roll-90", policy=str(tmp_path), q5=1.4)  # in the bin that succeeds
        # no q5 given: the centre of the bin that succeeds most, which warns of nothing
        assert dnpr.plan(BOX, "roll-90", policy=str(tmp_path)).q5 == pytest.approx(
            (1.1781 + 1.5708) / 2, abs=1e-3)
        assert made_up["policy"]["fingerprint"] == fingerprint(shipped[0])
        stale = tmp_path / "stale"  # an evaluation of other arrays says nothing
        stale.mkdir()
        for f in ("policy.json", "arrays.npz"):
            shutil.copy(tmp_path / f, stale)
        other = {**made_up, "policy": {**made_up["policy"], "fingerprint": "0" * 16}}
        (stale / "eval_gpu_n48_seed1.json").write_text(json.dumps(other))
        dnpr.plan(BOX, "pitch-90", policy=str(stale))


def test_corrupt_checkpoint_is_named(tmp_path):
    import json
    import shutil

    from dnpr import evalfile
    from dnpr.agents.policy import PolicyLoadError, load_policy

    bad = tmp_path / "bad"
    shutil.copytree(SHIPPED_POLICY, bad, ignore=shutil.ignore_patterns("train_state"))
    (bad / "arrays.npz").write_bytes(b"garbage")
    with pytest.raises(PolicyLoadError, match="arrays.npz"):
        load_policy(str(bad))
    # right names and shapes, a NaN weight: refused, naming the array
    with np.load(f"{SHIPPED_POLICY}/arrays.npz") as z:
        arrays = {k: z[k].copy() for k in z.files}
    name = sorted(k for k in arrays if k.startswith("params/"))[0]
    arrays[name].flat[0] = np.nan
    np.savez(bad / "arrays.npz", **arrays)
    with pytest.raises(PolicyLoadError, match=f"array '{name}' holds NaN or inf"):
        load_policy(str(bad))
    # sound arrays beside a corrupt evaluation: refused by plan (its unsolved-target
    # warnings would be lost), before anything compiles
    shutil.copy(f"{SHIPPED_POLICY}/arrays.npz", bad)
    (evaluation,) = bad.glob("eval_*.json")
    good = json.loads(evaluation.read_text())
    evaluation.write_text('{"policy": {"fingerprint": ')
    with pytest.raises(PolicyLoadError, match=r"eval_.*\.json: not JSON .*fix or remove it"):
        dnpr.plan(BOX, "yaw-90", policy=str(bad))
    for broken, why in (([], "a JSON list"), ({**good, "mean": {}}, "'mean' has no 'n'"),
                        ({**good, "policy": {"device": "cpu"}}, "no 'policy' with its"),
                        ({**good, "mean": {**good["mean"], "per_target": {"yaw-90": {}}}},
                         "'per_target' must name the six targets")):
        with pytest.raises(ValueError, match=why):
            evalfile.check_eval(broken, "e.json")
    evalfile.check_eval(good, "e.json")
    # a rate of no runs (a bin no object fell in) is written as null: strict JSON, which a
    # browser's JSON.parse reads too, and read back as NaN
    per = good["mean"]["per_target"]
    empty = {**good, "mean": {**good["mean"], "per_target": {
        **per, "roll-90": {**per["roll-90"], "success_by_q5": [float("nan")] * 4}}}}
    empty["mean"]["median_distance_m"] = float("inf")  # most runs diverged
    evalfile.write_eval(str(tmp_path / "e.json"), empty)
    strict = (tmp_path / "e.json").read_text()
    assert "NaN" not in strict and "Infinity" not in strict and "null" in strict
    back = evalfile.read_eval(str(tmp_path / "e.json"))["mean"]
    assert np.all(np.isnan(back["per_target"]["roll-90"]["success_by_q5"]))
    assert np.isnan(back["median_distance_m"])
    # an evaluation too old to name the arrays it evaluated says nothing (no warnings),
    # as one of other arrays: the policy still loads
    evaluation.write_text(json.dumps({k: v for k, v in good.items() if k != "policy"}))
    dnpr.load_policy(str(bad))


def test_sweep_cases_model_the_errors():
    from dnpr.planning.sweep import _cases, default_errors

    truth = BOX.to_params(0)
    model, true = _cases(truth, "mass", [-0.5, 0.0, 0.5])
    np.testing.assert_allclose(model.mass, [0.1, 0.2, 0.3], rtol=1e-6)
    np.testing.assert_allclose(true.mass, [0.2, 0.2, 0.2])
    model, true = _cases(truth, "placement", [-0.02, 0.03])
    np.testing.assert_allclose(true.placement[:, 0], [-0.02, 0.03])
    np.testing.assert_allclose(model.placement, 0.0)  # the planner assumes a centred box
    model, true = _cases(truth, "com", [0.01])
    np.testing.assert_allclose(true.com_offset, [[0.01, 0.0, 0.0]])
    with pytest.raises(ValueError, match="unknown sweep kind"):
        _cases(truth, "colour", [0.1])
    # the default COM range stays inside the narrowest box
    narrow = dnpr.ObjectModel((0.05, 0.1, 0.1), 0.2)
    np.testing.assert_allclose(default_errors([BOX])["com"][[0, -1]], [-0.03, 0.03])
    np.testing.assert_allclose(default_errors([BOX, narrow], 5)["com"], np.linspace(-0.025, 0.025, 5))
    # the nominal is always swept: one point is the nominal alone, an even count gains it
    assert all(list(v) == [0.0] for v in default_errors([BOX], 1).values())
    assert all(0.0 in v and len(v) == 5 for v in default_errors([BOX], 4).values())


def test_evaluation_summary_splits_targets_and_q5_bins():
    from dnpr import targets
    from dnpr.planning.evaluate import Q5_BINS, summarize

    # 4 runs per (target, q5 bin); success only in the upper half of q5 for roll-90, in
    # every bin for yaw-90; one diverged (NaN) run of pitch-90 counts as a failure
    names = [t.name for t in targets.TARGET_LIST]
    edges = np.linspace(0, np.pi / 2, Q5_BINS + 1)
    tgt, q5 = np.meshgrid(np.arange(len(names)), (edges[:-1] + edges[1:]) / 2, indexing="ij")
    tgt, q5 = np.repeat(tgt.ravel(), 4), np.repeat(q5.ravel(), 4)
    success = (tgt == names.index("yaw-90")) | ((tgt == names.index("roll-90")) & (q5 > np.pi / 4))
    ori = np.where(success, 0.1, 2.0)
    ori[np.flatnonzero(tgt == names.index("pitch-90"))[0]] = np.nan
    res = summarize(tgt, success, ~success, ori, np.zeros_like(ori), q5)
    chex.assert_trees_all_close(res["q5_bin_edges"], edges.tolist())
    assert res["per_target"]["roll-90"]["success_by_q5"] == [0.0] * (Q5_BINS // 2) + [1.0] * (Q5_BINS // 2)
    assert res["per_target"]["yaw-90"]["success_by_q5"] == [1.0] * Q5_BINS
    assert res["per_target"]["yaw-90"]["n_by_q5"] == [4] * Q5_BINS
    assert res["per_target"]["roll-90"]["success"] == 0.5
    assert res["per_target"]["pitch-90"]["n"] == 4 * Q5_BINS
    assert res["success_mean_over_targets"] == pytest.approx(1.5 / len(names))
    assert res["diverged"] == 1 and res["drop_rate"] == pytest.approx(1 - 1.5 / len(names))
    # the upper edge of the range falls in the last bin, not past it
    edge = summarize(tgt[:1], success[:1], success[:1], np.zeros(1), np.zeros(1), np.array([np.pi / 2]))
    assert edge["per_target"][names[tgt[0]]]["success_by_q5"][-1] == float(success[0])


def test_evaluation_splits_by_restitution_and_friction_and_draws_the_real_boxes():
    from dnpr.config import TrainConfig
    from dnpr.planning.evaluate import (FRICTION_BIN_EDGES, RESTITUTION_BIN_EDGES, summarize,
                                        with_object_ranges)

    # yaw-90 runs on boxes of e 0, 0.3, 0.6, 1.0 and mu 0.1, 0.5, 0.8, 1.0: the bouncy ones fail
    e = np.array([0.0, 0.3, 0.6, 1.0])
    mu = np.array([0.1, 0.5, 0.8, 1.0])
    ok = e < 0.5
    tgt = np.full(4, targets.TARGETS["yaw-90"])
    res = summarize(tgt, ok, ~ok, np.zeros(4), np.zeros(4), np.zeros(4), restitution=e,
                    friction=mu)
    v = res["per_target"]["yaw-90"]
    assert res["restitution_bin_edges"] == list(RESTITUTION_BIN_EDGES)
    assert v["success_by_restitution"] == [1.0, 1.0, 0.0, 0.0]  # e = 1 in the last bin
    assert v["n_by_restitution"] == [1, 1, 1, 1]
    assert res["friction_bin_edges"] == list(FRICTION_BIN_EDGES)
    assert v["success_by_friction"] == [1.0, 1.0, 0.0] and v["n_by_friction"] == [1, 1, 2]
    assert "success_by_restitution" not in summarize(
        tgt, ok, ~ok, np.zeros(4), np.zeros(4), np.zeros(4))["per_target"]["yaw-90"]
    real = with_object_ranges(TrainConfig(), "real").env.randomization
    assert real.friction == real.restitution == (0.25, 0.25)
    assert real.size == (0.05, 0.15) and real.mass == (0.05, 0.5)
    with pytest.raises(ValueError, match="table1, authors, real"):
        with_object_ranges(TrainConfig(), "mine")


@pytest.mark.parametrize("argv, message", [
    (["eval", "--n", "0"], "--n must be at least 1, got 0"),
    (["eval", "--n", "4", "--batch", "-1"], "--batch must be at least 1, got -1"),
    (["eval", "--n", "4", "--checkpoint", "/no/such/export"], "policy export not found"),
    (["eval", "--n", "4", "--json", "/no/such/dir/eval.json"],
     "no directory /no/such/dir to write eval.json into"),
    (["eval", "--n", "4", "--matmul-precision", "tf32"], "invalid choice: 'tf32'"),
    (["sweep", "--points", "0"], "--points: must be > 0, got 0"),
    (["sweep", "--mass", "-2"], "--mass: must be > 0, got -2"),
    (["plan", "--size", "0.1", "0.08", "0.06", "--mass", "0.2", "--friction", "0.5",
      "--target", "yaw90"], "--target: invalid choice: 'yaw90'"),
    (["plan", "--size", "0.1", "0.08", "0.06", "--mass", "0.2", "--friction", "0.5", "0.5",
      "0.4", "--target", "yaw-90"], "unrecognized arguments: 0.5 0.4"),  # one mu
    (["plot-curves", "/no/such/run"], "no metrics.csv at /no/such/run/metrics.csv"),
])
def test_cli_refuses_bad_arguments_before_running(argv, message, capsys):
    """Each command names a bad argument in one line and exits non-zero, before any
    planning, simulation or (for eval) a long evaluation whose output could not be written."""
    from dnpr import cli

    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code != 0
    said = str(e.value.code) + capsys.readouterr().err
    assert message in said, said


def test_a_box_the_tray_only_carries_round_is_no_yaw(shipped):
    """DESIGN's success test is the box's turn relative to the tray, in every env: the
    tray turned a quarter about its normal (q5, slowly) with the box riding passes a
    'world'-frame env's own test for yaw+90 (the legacy conventions the earlier policy
    trained in) and fails the outcome's."""
    from dnpr.envs.physics import make_params
    from dnpr.planning.chain import integrate_steps, return_accelerations
    from dnpr.planning.simulate import simulate_params

    env = dnpr.planning.policies.planning_env(shipped[1].env)
    assert not env.scene.tray_frames
    p = make_params((0.1, 0.08, 0.06), 0.2, 0.8, 0.0, 0.0, targets.TARGETS["yaw+90"])
    q0 = jnp.asarray(env.scene.home_q(0.0))
    q1 = q0.at[4].add(env.scene.q5_zsign * np.pi / 2)  # the tray's world yaw + 90 degrees
    dt = env.cfg.ctrl_dt
    qdd = jnp.concatenate([return_accelerations(q0, jnp.zeros(6), jnp.zeros(6), q1, 50, dt),
                           jnp.zeros((20, 6))])
    q, qd = integrate_steps(q0, jnp.zeros(6), qdd, dt)
    q, qd = jnp.concatenate([q0[None], q]), jnp.concatenate([jnp.zeros((1, 6)), qd])
    out = jax.jit(lambda *a: simulate_params(env, p, *a))(qdd, q, qd)
    own = env.success_measures(p, out.box_rot[-1], out.box_pos[-1], out.tray_pos[-1],
                               out.tray_rot[-1])
    on_tray = np.asarray(out.tray_rot[-1]).T @ np.asarray(out.box_rot[-1])
    start = np.asarray(out.tray_rot[0]).T @ np.asarray(out.box_rot[0])
    assert np.abs(on_tray - start).max() < 0.05  # the box rode: no turn on the tray
    assert bool(own["alpha"]) and not bool(out.success)
    assert np.degrees(float(out.ori_error)) > 80
    # the viewer's goal (its ghost, its orientation-error plot) is the outcome's
    from dnpr import viewer

    box = dnpr.ObjectModel((0.1, 0.08, 0.06), 0.2, 0.8, 0.0)
    plan = dnpr.Plan(np.asarray(qdd), np.asarray(q), np.asarray(qd), box, "yaw+90", q5=0.0,
                     env=shipped[1].env)
    err = viewer.orientation_error(out, "yaw+90", plan)
    np.testing.assert_allclose(err[-1], out.ori_error, atol=1e-3)


def test_bar_verdict_judges_each_ranges_bar_and_only_where_one_applies():
    """The shipping report and ``dnpr eval`` state the bar of the evaluation's own object
    ranges (evalfile.BARS), at the chosen q5 over the six directions, and no bar elsewhere."""
    import copy

    from dnpr import evalfile
    from dnpr.targets import TARGETS

    def result(ranges, rates, q5="chosen", targets_="all"):
        per = {n: {"success": r} for n, r in zip(TARGETS, rates)}
        return {"policy": {"object_ranges": ranges, "targets": targets_},
                "mean": {"q5": q5, "per_target": per,
                         "success_mean_over_targets": float(np.mean(rates))}}

    good = [0.95, 0.95, 0.95, 0.80, 0.95, 0.95]
    assert evalfile.bar_verdict(result("authors", good)).endswith(": met")
    one_low = copy.deepcopy(good)
    one_low[3] = 0.70  # average still 0.925, one direction under 0.75
    assert evalfile.bar_verdict(result("authors", one_low)).endswith("NOT met")
    # Table I's bar has no per-direction floor; real's needs 0.85 on average
    assert evalfile.bar_verdict(result("table1", [0.9] * 5 + [0.3])).endswith(": met")
    assert evalfile.bar_verdict(result("real", one_low)).endswith(": met")
    assert evalfile.bar_verdict(result("real", [0.95] * 5 + [0.55])).endswith("NOT met")
    assert evalfile.bar_verdict(result("real", [0.8] * 6)).endswith("NOT met")
    assert "no shipping bar" in evalfile.bar_verdict(result("authors", good, q5="drawn"))
    assert "no shipping bar" in evalfile.bar_verdict(result("authors", good,
                                                            targets_=["roll-90"]))
    assert "no shipping bar for the policy ranges" in evalfile.bar_verdict(
        result("policy", good))
