"""The reorientation env: shapes, purity, determinism, start state, rewards, bad input."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dnpr import targets
from dnpr.config import ConfigError, load_config
from dnpr.envs import make, make_params
from dnpr.envs.base import Signals
from dnpr.envs.rewards import kernel, orientation_reward, rotation_reward

N = 4  # envs per batch in every compiled call of this module


@pytest.fixture(scope="module")
def rollout(env, reset_batch, step_batch):
    """10 random-action steps from a fixed key, twice (determinism)."""

    def run():
        s = reset_batch(jax.random.PRNGKey(7), N)
        first = s
        key = jax.random.PRNGKey(1)
        states = []
        for _ in range(10):
            key, k = jax.random.split(key)
            s = step_batch(s, jax.random.uniform(k, (N, 6), minval=-1, maxval=1))
            states.append(s)
        return first, states

    return run(), run()


def test_shapes_dtypes_and_no_nan(rollout):
    (first, states), _ = rollout
    for s in [first] + states:
        chex.assert_shape(s.obs["actor"], (N, 29))
        chex.assert_shape(s.obs["critic"], (N, 59))
        chex.assert_shape([s.reward, s.done, s.info["terminated"], s.info["truncated"]], (N,))
        chex.assert_type([s.obs["actor"], s.obs["critic"], s.reward], jnp.float32)
        chex.assert_tree_all_finite((s.obs, s.reward, s.metrics))
        assert s["obs"] is s.obs  # dict-style access
    for name in ("ori", "rot", "pos", "success", "is_success", "distance", "ori_similarity"):
        chex.assert_shape(states[-1].metrics[name], (N,))


def test_deterministic_for_a_fixed_key(rollout):
    (_, a), (_, b) = rollout
    chex.assert_trees_all_close(a[-1].obs, b[-1].obs)
    chex.assert_trees_all_close(a[-1].data.qpos, b[-1].data.qpos)


def test_actor_sees_its_own_estimates_not_the_simulator(rollout):
    (_, states), _ = rollout
    s = states[-1]
    np.testing.assert_allclose(s.obs["actor"][:, 17:23], s.info["q"], atol=1e-6)
    np.testing.assert_allclose(s.obs["actor"][:, 23:29], s.info["qd"], atol=1e-6)
    # and the arm tracks them: under full-scale random accelerations the wrists hit their
    # 28 Nm limit, so the bound is loose; held still the error is < 1e-3 (test below)
    assert np.abs(s.data.qpos[:, :6] - s.info["q"]).max() < 0.2


def _start_params(restitution):
    return make_params(
        size=jnp.array([[0.05, 0.1, 0.15], [0.15, 0.15, 0.05], [0.1, 0.05, 0.1], [0.08, 0.12, 0.07]]),
        mass=jnp.array([0.05, 0.5, 0.2, 0.3]),
        friction=jnp.array([0.1, 1.0, 0.5, 0.3]),
        restitution=jnp.asarray(restitution, jnp.float32),
        q5=jnp.array([0.0, np.pi / 6, np.pi / 3, np.pi / 2]),
        target=jnp.arange(4),
        placement=jnp.zeros((4, 2)),
        com_offset=jnp.zeros((4, 3)),
    )


def _settle(env, step_batch, params):
    s = jax.jit(jax.vmap(env.reset_with))(params)
    for _ in range(4):  # 0.2 s holding still
        s = step_batch(s, jnp.zeros((N, 6)))
    return s


def test_start_state_box_centred_and_at_rest_for_every_q5(env, step_batch):
    params = _start_params([0.0, 0.0, 0.05, 0.0])
    s = _settle(env, step_batch, params)
    p_o, p_t = s.data.xpos[:, env.scene.box_body], s.data.site_xpos[:, env.scene.tray_site]
    np.testing.assert_allclose(p_o[:, :2], p_t[:, :2], atol=2e-3)
    np.testing.assert_allclose(p_o[:, 2] - p_t[:, 2], params.size[:, 2] / 2, atol=2e-3)
    assert np.abs(s.data.qvel[:, 6:]).max() < 0.05
    np.testing.assert_allclose(s.data.xmat[:, env.scene.box_body, 2, 2], 1.0, atol=1e-3)
    assert np.abs(s.data.qpos[:, :6] - s.info["q"]).max() < 1e-3


def test_bouncy_box_comes_to_rest(env, step_batch):
    """An underdamped (high-e) contact alone kept a resting box rocking at ~1 rad/s; the
    resting-contact damping (Scene.contact_regime) lets it settle."""
    s = _settle(env, step_batch, _start_params([0.5, 0.7, 0.9, 1.0]))
    assert np.abs(s.data.qvel[:, 6:]).max() < 0.05


def test_targets_table():
    assert list(targets.TARGETS) == ["pitch-90", "pitch-180", "roll-90", "roll-180", "yaw-90", "yaw+90"]
    R = targets.TARGET_ROTATION
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", R, R), np.tile(np.eye(3), (8, 1, 1)), atol=1e-6)
    top = lambda name: R[targets.ALL_TARGETS[name]] @ [0, 0, 1]
    # the tray frame (the world's at q5 = pi/2, arm and tray along +X): pitch-90 (-90 about
    # +Y) turns the top toward the robot (-X), roll-90 (-90 about +X) toward +Y
    np.testing.assert_allclose(top("pitch-90"), [-1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(top("pitch+90"), [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(top("roll-90"), [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(top("roll+90"), [0, -1, 0], atol=1e-6)
    np.testing.assert_allclose(top("pitch-180"), [0, 0, -1], atol=1e-6)
    np.testing.assert_allclose(R[targets.TARGETS["yaw-90"]] @ [1, 0, 0], [0, -1, 0], atol=1e-6)
    # the actor observes the paper's Euler angles, e.g. [-pi/2, 0, 0] for the -90 roll
    np.testing.assert_allclose(targets.TARGET_EULER[targets.TARGETS["roll-90"]], [-np.pi / 2, 0, 0])
    with pytest.raises(ValueError, match="valid targets: pitch-90"):
        targets.target_index("pitch+90")
    assert targets.target_index("pitch+90", mirrors=True) == 6


def _tilted(angle, axis):
    """A rotation [3, 3] by ``angle`` about the unit ``axis``."""
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return (np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K).astype(np.float32)


TILTS = [_tilted(0.0, [0, 0, 1]), _tilted(np.radians(40), [0, 1, 0]),
         _tilted(np.radians(-40), [1, 0.3, 0]), _tilted(np.radians(50), [0, 0, 1])
         @ _tilted(np.radians(35), [1, -1, 0])]


def _resting(env, R_ee, R_box, size=(0.1, 0.08, 0.06)):
    """(p_obj, p_ee) of a box of rotation R_box resting centred on a tray at R_ee."""
    from dnpr.envs.rewards import resting_offset

    p_ee = jnp.array([0.6, 0.2, 0.3])
    normal = jnp.asarray(R_ee)[:, 2]
    return p_ee + normal * resting_offset(jnp.asarray(R_box), jnp.asarray(size), normal), p_ee


def test_tray_frame_success_is_exactly_the_target_and_no_held_tilt(env):
    """Tray-relative targets: a box set by hand to target i's pose relative to a tilted tray
    passes target i and no other; a box held unturned on a tilted tray passes none. With
    world-frame targets a tray held 40 degrees tilted passes pitch-90 (the loophole)."""
    for R_ee in TILTS:
        for i in range(len(targets.ALL_TARGETS)):
            R_box = R_ee @ targets.TARGET_ROTATION[i]
            p_o, p_ee = _resting(env, R_ee, R_box)
            for j in range(len(targets.ALL_TARGETS)):
                p = make_params((0.1, 0.08, 0.06), 0.2, 0.5, 0.0, 0.0, j)
                ok = bool(env.success_measures(p, jnp.asarray(R_box), p_o, p_ee,
                                               jnp.asarray(R_ee))["alpha"])
                assert ok == (i == j), (i, j, R_ee)
        p_o, p_ee = _resting(env, R_ee, R_ee)  # unturned on the tilted tray
        for j in range(targets.NUM_TARGETS):
            p = make_params((0.1, 0.08, 0.06), 0.2, 0.5, 0.0, 0.0, j)
            assert not bool(env.success_measures(p, jnp.asarray(R_ee), p_o, p_ee,
                                                 jnp.asarray(R_ee))["alpha"])
    world = make(load_config(None, ["env.targets_frame=world", "env.base_yaw=0"]).env)
    R_ee = _tilted(np.radians(-40), [0, 1, 0])  # far edge lifted 40 degrees, box held on it
    p_o, p_ee = _resting(world, R_ee, R_ee)
    p = make_params((0.1, 0.08, 0.06), 0.2, 0.5, 0.0, 0.0, targets.TARGETS["pitch-90"])
    assert bool(world.success_measures(p, jnp.asarray(R_ee), p_o, p_ee, jnp.asarray(R_ee))["alpha"])


def test_rotation_reward_rewards_a_small_turn_toward_each_target(env):
    """r_Rot (paper, all axes; authors, the axes perpendicular to U) is positive for a first
    small turn toward every target, relative to a tilted tray, and negative the other way."""
    from dnpr.envs.rewards import perpendicular_columns

    for R_ee in TILTS:
        for i, t in enumerate(targets.TARGET_LIST + targets.MIRRORS):
            step = targets.euler_to_matrix(0.01 * targets.TARGET_EULER[i], np)
            U_local = jnp.asarray(targets.TARGET_AXIS[i])
            U = jnp.asarray(R_ee) @ U_local
            for cols in ((1.0, 1.0, 1.0), perpendicular_columns(U_local)):
                fwd = rotation_reward(jnp.asarray(R_ee @ step), jnp.asarray(R_ee), U, cols)
                back = rotation_reward(jnp.asarray(R_ee @ step.T), jnp.asarray(R_ee), U, cols)
                assert float(fwd) > 0.019 and float(back) < -0.019, t.name


def test_target_weights_shape_the_draw_and_uniform_is_randint():
    from dnpr.config import uniform_targets
    from dnpr.envs import sample_params
    from dnpr.planning.policies import planning_env as _env

    keys = jax.random.split(jax.random.PRNGKey(3), 6000)
    draw = lambda cfg: np.asarray(jax.vmap(lambda k: sample_params(k, cfg.env))(keys).target)
    base = load_config(None)
    # the paper's uniform draw is exactly randint on the params key's sixth split
    randint = lambda k: jax.random.randint(jax.random.split(k, 6)[5], (), 0, 6)
    want = np.asarray(jax.vmap(randint)(keys))
    np.testing.assert_array_equal(draw(base), want)
    w = (3.0, 1.0, 3.0, 1.0, 0.5, 0.0)
    cfg = load_config(None, [f"env.randomization.target_weights={list(w)}"])
    freq = np.bincount(draw(cfg), minlength=6) / len(keys)
    np.testing.assert_allclose(freq, np.array(w) / sum(w), atol=0.02)
    assert freq[5] == 0.0
    # plans, simulations and evaluations draw from Table I whatever the curriculum was
    assert uniform_targets(cfg.env) == base.env and _env(cfg.env).cfg == base.env
    assert uniform_targets(None) is None and _env(None).cfg == base.env  # a bare Policy's env
    for bad in ("[1, 1, 1]", "[1, 1, 1, 1, 1, -1]", "[0, 0, 0, 0, 0, 0]", "[1, 1, 1, 1, 1, .nan]"):
        with pytest.raises(ConfigError, match="target_weights"):
            load_config(None, [f"env.randomization.target_weights={bad}"])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)


def test_reward_terms_by_hand():
    I = np.eye(3, dtype=np.float32)
    assert float(orientation_reward(I, I)) == pytest.approx(3.0)
    # 90 degrees about z: trace = 1 + 2 cos 90 = 1
    assert float(orientation_reward(_rz(np.pi / 2), I)) == pytest.approx(1.0, abs=1e-6)
    # r_Rot: a small negative turn about U = +z earns ~ 2 * angle, a positive one loses it
    d = 0.01
    up = jnp.array([0.0, 0.0, 1.0])
    assert float(rotation_reward(_rz(-d), I, up)) == pytest.approx(2 * np.sin(d), rel=1e-4)
    assert float(rotation_reward(_rz(d), I, up)) == pytest.approx(-2 * np.sin(d), rel=1e-4)
    # yaw+90's axis is -z: the positive turn is rewarded
    U = jnp.asarray(targets.TARGET_AXIS[targets.TARGETS["yaw+90"]])
    assert float(rotation_reward(_rz(d), I, U)) > 0
    # kernel: K(0) = 1 / (2 + b), symmetric
    assert float(kernel(0.0, 10.0, 2.0)) == pytest.approx(0.25)
    assert float(kernel(0.1, 10.0, 2.0)) == pytest.approx(1 / (np.e + 2 + 1 / np.e), rel=1e-5)


def test_reward_weights_and_success_by_hand(env):
    rc = env.cfg.reward
    p = make_params((0.1, 0.1, 0.1), 0.2, 0.5, 0.0, 0.0, targets.TARGETS["yaw-90"])
    R_goal = jnp.asarray(targets.TARGET_ROTATION[p.target])  # the tray at R = I
    p_ee = jnp.array([0.4, -0.2, 0.4])
    p_o = p_ee + jnp.array([0.03, 0.04, 0.05])  # resting, 5 cm off centre in xy
    q = env.scene.home_q(0.0) + 0.1
    qd = jnp.full(6, 0.2)
    sc = env.cfg.action_scale
    qdd, qdd_prev = jnp.full(6, 0.5) * sc, jnp.full(6, 0.25) * sc
    terms = lambda R_o, sig: env.reward_terms(p, R_o, R_goal, p_o, p_ee, jnp.eye(3), q, qd, qdd,
                                              qdd_prev, q, 5, sig)
    t = terms(R_goal, None)
    assert float(t["ori"]) == pytest.approx(3.0)
    assert float(t["pos"]) == pytest.approx(-0.05, rel=1e-5)
    assert float(t["distance"]) == pytest.approx(0.05, rel=1e-5)
    assert float(t["is_success"]) == 1.0 and float(t["episode_step"]) == 5.0
    k = 1 / (np.exp(0.5) + 2 + np.exp(-0.5))
    assert float(t["success"]) == pytest.approx(0.25 * k, rel=1e-5)
    assert float(t["joint_pos"]) == pytest.approx(-0.1 * np.sqrt(6), rel=1e-5)
    assert float(t["action_rate"]) == pytest.approx(-0.25 * np.sqrt(6), rel=1e-5)
    total = float(env.total_reward(t, Signals(jnp.float32(0.5))))
    by_hand = (rc.live + 3 * rc.ori + 0 * rc.rot - 0.05 * rc.pos + rc.success * 0.25 * k
               + 0.5 * (rc.joint_pos * t["joint_pos"] + rc.joint_vel * t["joint_vel"]
                        + rc.action * t["action"] + rc.action_rate * t["action_rate"]))
    assert total == pytest.approx(float(by_hand), rel=1e-5)
    # 70 degrees off about z: no success (the y axis is out of its 60 degrees)
    assert float(terms(_rz(70 / 180 * np.pi) @ R_goal, None)["is_success"]) == 0.0
    assert float(terms(_rz(50 / 180 * np.pi) @ R_goal, None)["is_success"]) == 1.0


def test_authors_reward_and_curriculum_by_hand():
    """The authors' variant: every term of the note's formula, L1 norms, sech kernel, the
    batch signals [rho, mean step] and the curriculum s."""
    from dnpr.envs.rewards import curriculum

    env = make(load_config("configs/authors.yaml").env)
    assert env.cfg.episode_length == 96 and env.cfg.reward.variant == "authors"
    assert float(curriculum(0.0, 96)) == pytest.approx(0.1)
    assert float(curriculum(24.0, 96)) == pytest.approx(0.1 + 0.9 * 0.55)
    assert float(curriculum(48.0, 96)) == pytest.approx(1.0)
    p = make_params((0.1, 0.1, 0.1), 0.2, 0.5, 0.0, np.pi / 2, targets.TARGETS["yaw-90"])
    R_goal = jnp.asarray(targets.TARGET_ROTATION[p.target])
    p_ee = jnp.array([0.4, -0.2, 0.4])
    p_o = p_ee + jnp.array([0.03, 0.04, 0.05])
    q0 = env.scene.home_q(p.q5)
    q_meas = q0 + 0.01
    sc = env.cfg.action_scale
    qdd, qdd_prev = jnp.full(6, 0.5) * sc, jnp.full(6, 0.25) * sc
    rho, mean_step = 0.3, 24.0
    t = env.reward_terms(p, R_goal, R_goal, p_o, p_ee, jnp.eye(3), q0, q0 * 0, qdd, qdd_prev,
                         q_meas, 5, Signals(jnp.float32(rho), jnp.float32(mean_step)))
    s = 0.1 + 0.9 * 0.55
    joint = 1 - 0.06
    sech = 1 / np.cosh(0.05 / 0.05)
    pen = 6 * 20 + 6 * 10 + 10 * 6 * 0.5 + 10 * 6 * 0.25
    want = {"live": 2.0, "rho": 10 * rho, "joint_pos": 5 * s * joint,
            "joint_pos_success": 20 * s * joint, "pos": s * (1 - 0.05 / 0.2), "rot": 0.0,
            "ori": s * np.pi, "success": 100 * s * sech * np.pi, "penalty": -s * rho * pen}
    for name, v in want.items():
        assert float(t[name]) == pytest.approx(v, rel=1e-4, abs=1e-5), name
    assert float(env.total_reward(t, None)) == pytest.approx(sum(want.values()), rel=1e-4)
    assert float(t["reg_signal"]) == pytest.approx(sech, rel=1e-4)
    metrics = {"reg_signal": jnp.array([1.0, 0.0]), "episode_step": jnp.array([10.0, 30.0])}
    np.testing.assert_allclose(env.batch_signals(metrics), [0.5, 20.0])
    # outside training (no signals): full penalties, the curriculum done
    t1 = env.reward_terms(p, R_goal, R_goal, p_o, p_ee, jnp.eye(3), q0, q0 * 0, qdd, qdd_prev,
                          q_meas, 5, None)
    assert float(t1["penalty"]) == pytest.approx(-pen, rel=1e-4)
    assert float(t1["ori"]) == pytest.approx(np.pi, rel=1e-4)


def test_touchdown_penalty_is_the_approach_speed_of_a_catch():
    """reward.touchdown: a box dropped 10 cm onto the held tray is penalized once, in the
    step its contact begins, by its approach speed (the raw term; read at the step's
    start, so up to g x 50 ms under the impact's sqrt(2 g h)) times the weight, which the
    reward loses exactly; a box that rests is never penalized; at weight 0 nothing is
    computed."""
    import dataclasses

    from dnpr.config import EnvConfig, RewardConfig

    cfg = dataclasses.replace(EnvConfig(), reward=RewardConfig(touchdown=2.0))
    on, off = make(cfg), make(EnvConfig())
    p = make_params((0.1, 0.08, 0.06), 0.2, 0.5, 0.0, 0.3)

    def run(env, lift):
        s = env.reset_with(p)
        s = s.replace(data=s.data.replace(qpos=s.data.qpos.at[8].add(lift)))
        step = jax.jit(env.step)
        out = []
        for _ in range(8):
            s = step(s, jnp.zeros(6))
            out.append((float(s.metrics["touchdown"]), float(s.reward)))
        return np.array(out)

    dropped, dropped_off = run(on, 0.10), run(off, 0.10)
    v = np.sqrt(2 * 9.81 * 0.10)
    hits = np.flatnonzero(dropped[:, 0] < 0)
    assert len(hits) == 1, dropped[:, 0]
    # read at the start of the step the contact begins in: at most g x 50 ms under
    assert v - 9.81 * 0.05 - 0.01 < -dropped[hits[0], 0] < v, dropped[hits[0], 0]
    np.testing.assert_allclose(dropped[:, 1] - dropped_off[:, 1], 2.0 * dropped[:, 0],
                               atol=1e-4)
    assert np.all(dropped_off[:, 0] == 0.0)
    assert np.all(run(on, 0.0)[:, 0] == 0.0)  # resting on the tray
    with pytest.raises(ConfigError, match="env.reward.touchdown"):
        load_config(None, ["env.reward.touchdown=-1"])


def test_bad_input_is_named(env):
    s = env.reset_with(make_params((0.1, 0.1, 0.1), 0.2, 0.5, 0.0))
    with pytest.raises(ValueError, match="shape"):
        env.step(s, jnp.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        env.step(s, jnp.array([0.0, np.nan, 0, 0, 0, 0]))
    with pytest.raises(ConfigError, match="mass"):
        load_config(None, ["env.randomization.mass=[0.5, 0.05]"])
    with pytest.raises(ConfigError, match="unknown config key 'env.bogus'"):
        load_config(None, ["env.bogus=1"])
    with pytest.raises(ConfigError, match="env.matmul_precision: 'tf32' is not 'highest' or"):
        load_config(None, ["env.matmul_precision=tf32"])
    with pytest.raises(TypeError):
        make({"substeps": 6})
    for bad, match in (("env.targets_frame=base", "env.targets_frame"),
                       ("env.reward.variant=mine", "env.reward.variant"),
                       ("env.home=[0, -1, 1, 0.5, 0, 0]", "sum to"),
                       ("env.drop_below=-0.1", "env.drop_below"),
                       ("env.randomization.mass_distribution=normal", "mass_distribution")):
        with pytest.raises(ConfigError, match=match):
            load_config(None, [bad])


def test_per_target_signals_average_over_each_targets_own_envs():
    """reward.signals per_target: rho and the mean episode step are means over each
    target's envs ([2, 6], the batch's where a target has none); an env's reward reads its
    own target's column. 'batch' (the authors') averages over all."""
    import dataclasses

    cfg = load_config("configs/authors.yaml", ["env.reward.signals=per_target"]).env
    env = make(cfg)
    group = jnp.array([[0.0, 0.0, 4.0, 5.0], [0.0, 4.0, 4.0, 5.0]])  # targets per (t, env)
    metrics = {"reg_signal": jnp.array([[1.0, 0.5, 0.0, 0.2], [0.3, 0.0, 0.6, 0.4]]),
               "episode_step": jnp.array([[10.0, 20.0, 30.0, 40.0], [50.0, 60.0, 70.0, 80.0]]),
               "group": group}
    signals = env.batch_signals(metrics)
    sig = np.asarray(signals)
    assert sig.shape == (2, targets.NUM_TARGETS)
    np.testing.assert_allclose(sig[:, 0], [(1.0 + 0.5 + 0.3) / 3, (10 + 20 + 50) / 3], rtol=1e-6)
    np.testing.assert_allclose(sig[:, 4], [(0.0 + 0.0 + 0.6) / 3, (30 + 60 + 70) / 3], rtol=1e-6)
    np.testing.assert_allclose(sig[:, 5], [0.3, 60.0], rtol=1e-6)
    whole = [float(jnp.mean(metrics["reg_signal"])), float(jnp.mean(metrics["episode_step"]))]
    for t in (1, 2, 3):  # no env of these targets: the batch's means
        np.testing.assert_allclose(sig[:, t], whole, rtol=1e-6)
    # the reward of an env of target 4 reads column 4 (its penalty scale and curriculum)
    params = make_params((0.1, 0.08, 0.06), 0.2, 0.5, 0.2, 0.3, 4)
    I, z = jnp.eye(3), jnp.zeros(3)
    q = env.scene.home_q(0.3)
    qdd = jnp.full(6, 2.0)
    terms = lambda signals: env.reward_terms(params, I, I, z + 0.05, z, I, q, z.repeat(2), qdd,
                                             qdd * 0.5, q, 5, signals)
    batch_env = make(dataclasses.replace(cfg, reward=dataclasses.replace(cfg.reward,
                                                                         signals="batch")))
    column = lambda t: Signals(*(jnp.asarray(v[t]) for v in sig))
    batch_terms = lambda signals: batch_env.reward_terms(params, I, I, z + 0.05, z, I, q,
                                                         z.repeat(2), qdd, qdd * 0.5, q, 5,
                                                         signals)
    a, b = terms(signals), batch_terms(column(4))
    for k in ("penalty", "pos", "rho"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-6)
    assert float(a["penalty"]) != float(batch_terms(column(0))["penalty"])
    np.testing.assert_allclose(batch_env.batch_signals(metrics), whole, rtol=1e-6)
    with pytest.raises(ConfigError, match="env.reward.signals"):
        load_config("configs/authors.yaml", ["env.reward.signals=each"])


def test_target_weights_follow_per_direction_success():
    """randomization.follow_success: each new episode's direction is drawn with weight
    target_weights * (1 - follow * rho), rho the per-direction success row of the
    per-target signals; the planner's env drops it; it needs per-target signals."""
    from dnpr.config import uniform_targets
    from dnpr.envs import physics

    w = physics.following_weights((1.0, 1.0, 2.0, 1.0, 1.0, 0.0), 0.9,
                                  jnp.array([0.0, 0.5, 0.0, 0.0, 1.0, 1.0]))
    np.testing.assert_allclose(w, [1.0, 0.55, 2.0, 1.0, 0.1, 0.0], rtol=1e-6)
    cfg = load_config("configs/authors.yaml", ["env.reward.signals=per_target",
                                               "env.randomization.follow_success=1.0"]).env
    env = make(cfg)
    signals = Signals(jnp.array([1.0, 1.0, 1.0, 1.0, 0.25, 1.0]), jnp.full(6, 40.0))
    draw = jax.jit(jax.vmap(lambda k: env.reset_for(k, signals).info["params"].target))
    assert set(np.asarray(draw(jax.random.split(jax.random.PRNGKey(0), 64))).tolist()) == {4}
    fixed = jax.jit(jax.vmap(lambda k: env.reset_for(k, None).info["params"].target))
    assert len(set(np.asarray(fixed(jax.random.split(jax.random.PRNGKey(0), 64))).tolist())) > 3
    assert uniform_targets(cfg).randomization.follow_success == 0.0
    with pytest.raises(ConfigError, match="follow_success: 0.5 needs the per-direction"):
        load_config("configs/authors.yaml", ["env.randomization.follow_success=0.5"])


@pytest.mark.parametrize("variant", ["paper", "authors"])
def test_an_ablated_term_leaves_the_reward_and_only_it(variant):
    """Fig. 3's switches (env.reward.ablate): each of the five terms the paper ablates
    drops exactly its terms (rewards.ABLATED_TERMS) from the total, in either variant."""
    import dataclasses as dc

    from dnpr.config import ABLATABLE, RewardConfig
    from dnpr.envs import rewards

    rc = RewardConfig(variant=variant)
    paper = variant == "paper"
    names = rewards.PAPER_TERMS + rewards.PAPER_PENALTIES if paper else rewards.AUTHORS_TERMS
    terms = {n: jnp.float32(1.5 + i) for i, n in enumerate(names)}
    total = (lambda c: rewards.paper_total(c, terms, 0.7)) if paper else (
        lambda c: rewards.authors_total(c, terms, 0.7))
    weight = (lambda n: getattr(rc, n)) if paper else (lambda n: 1.0)
    full = float(total(rc))
    for a in ABLATABLE:
        off = rewards.ABLATED_TERMS[variant][a]
        assert off and all(n in names for n in off), (a, off)
        want = full - sum(weight(n) * float(terms[n]) for n in off)
        np.testing.assert_allclose(float(total(dc.replace(rc, ablate=(a,)))), want, rtol=1e-6,
                                   err_msg=a)
    np.testing.assert_allclose(float(total(dc.replace(rc, ablate=ABLATABLE))),
                               full - sum(weight(n) * float(terms[n]) for a in ABLATABLE
                                          for n in rewards.ABLATED_TERMS[variant][a]), rtol=1e-6)


def test_a_config_extends_another_and_names_only_what_it_changes(tmp_path):
    """configs/pitch90.yaml is configs/authors.yaml but for its name, q5 range and target:
    `extends` merges section by section; a missing or circular parent is refused by name."""
    from dnpr.config import flatten, to_dict

    a = flatten(to_dict(load_config("configs/authors.yaml")))
    b = flatten(to_dict(load_config("configs/pitch90.yaml")))
    assert {k for k in a if a[k] != b[k]} == {"name", "env.randomization.q5",
                                               "env.randomization.target_weights"}
    assert b["env.randomization.friction"] == [0.3, 1.0] and b["ppo.horizon"] == 32
    (tmp_path / "a.yaml").write_text("extends: b.yaml\nnum_envs: 16\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\n")
    (tmp_path / "c.yaml").write_text("extends: nowhere.yaml\n")
    with pytest.raises(ConfigError, match="extends it back"):
        load_config(str(tmp_path / "a.yaml"))
    with pytest.raises(ConfigError, match="extends nowhere.yaml: no such file"):
        load_config(str(tmp_path / "c.yaml"))
