"""The MJCF scene against the UR5e's public parameters."""

import mujoco
import numpy as np

from dnpr.config import EnvConfig
from dnpr.envs import ur5e
from dnpr.envs.physics import get_scene


def test_flange_matches_dh_forward_kinematics():
    scene = get_scene(EnvConfig())
    m = scene.mj_model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    sid = m.site("flange").id
    for _ in range(50):
        q = rng.uniform(ur5e.JOINT_RANGE[:, 0], ur5e.JOINT_RANGE[:, 1])
        d.qpos[:6] = q
        mujoco.mj_kinematics(m, d)
        T = ur5e.dh_fk(q)
        B = ur5e.base_rotation(EnvConfig().base_yaw)  # the DH base frame in the world
        assert np.linalg.norm(d.site_xpos[sid] - B @ T[:3, 3]) < 1e-3
        assert np.abs(d.site_xmat[sid].reshape(3, 3) - B @ T[:3, :3]).max() < 1e-6


def test_model_parameters_are_the_ur5e():
    m = get_scene(EnvConfig()).mj_model
    arm = [m.body(f"link{i + 1}").id for i in range(6)]
    np.testing.assert_allclose(m.body_mass[arm], ur5e.LINK_MASS)
    np.testing.assert_allclose(m.jnt_range[:6], ur5e.JOINT_RANGE)
    np.testing.assert_allclose(m.jnt_actfrcrange[:6, 1], ur5e.TORQUE_LIMIT)
    np.testing.assert_allclose(m.dof_armature[:6], ur5e.ARMATURE)
    # only the box-tray and box-floor pairs collide
    assert m.npair == 2 and np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    assert abs(m.opt.timestep - 1 / 120) < 1e-9


def test_home_tray_is_horizontal_for_every_q5():
    scene = get_scene(EnvConfig())
    m = scene.mj_model
    d = mujoco.MjData(m)
    for q5 in np.linspace(0, np.pi / 2, 7):
        d.qpos[:6] = scene.home_q(q5)
        mujoco.mj_kinematics(m, d)
        R = d.site_xmat[scene.tray_site].reshape(3, 3)
        assert R[2, 2] > 1 - 1e-9  # surface normal straight up
        pos, R_an = scene.home_tray_pose(q5)  # the analytic pose used at reset
        np.testing.assert_allclose(pos, d.site_xpos[scene.tray_site], atol=1e-6)
        np.testing.assert_allclose(R_an, R, atol=1e-6)
    # q5 = 0 points the tray along world +Y, q5 = pi/2 along +X (straight out)
    np.testing.assert_allclose(scene.home_tray_pose(0.0)[1][:, 0], [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(scene.home_tray_pose(np.pi / 2)[1][:, 0], [1, 0, 0], atol=1e-6)


def test_world_frame_is_the_papers_the_arm_reaches_along_plus_x():
    """At shoulder pan 0 the arm reaches along world +X (ROS base_link); joints 2-4 turn about
    world Y at every q5; wrist 3 (the tray's long axis) about Y at q5 = 0 and about X at
    q5 = pi/2, where the tray frame (the targets') is the world frame. The legacy
    conventions (configs/legacy_conventions.yaml) reach along -X: the paper's frame as
    they read it."""
    from dnpr.config import load_config

    for cfg, reach_want in ((EnvConfig(), [1, 0]),
                            (load_config("configs/legacy_conventions.yaml").env, [-1, 0])):
        scene = get_scene(cfg)
        m = scene.mj_model
        d = mujoco.MjData(m)
        for q5 in (0.0, np.pi / 2):
            d.qpos[:6] = scene.home_q(q5)
            mujoco.mj_kinematics(m, d)
            wrist = d.xpos[m.body("link4").id]  # wrist 1, where the arm's reach ends
            np.testing.assert_allclose(wrist[:2] / np.linalg.norm(wrist[:2]), reach_want,
                                       atol=0.35)
            if cfg.targets_frame != "tray":
                continue
            axis = lambda i: d.xmat[m.body(f"link{i}").id].reshape(3, 3)[:, 2]
            for i in (2, 3, 4):
                np.testing.assert_allclose(np.abs(axis(i)), [0, 1, 0], atol=1e-6)
            np.testing.assert_allclose(np.abs(axis(6)), [0, 1, 0] if q5 == 0 else [1, 0, 0],
                                       atol=1e-6)
            frame = np.asarray(scene.target_frame(scene.home_tray_pose(q5)[1]))
            want = np.eye(3) if q5 else np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
            np.testing.assert_allclose(frame, want, atol=1e-6)


def test_box_starts_aligned_with_the_tray_or_the_base():
    """'tray' targets: the box starts with the tray's rotation at every q5 (relative
    identity); 'world' targets: with the robot base's."""
    from dnpr.config import load_config
    from dnpr.envs.physics import make_params

    for cfg in (EnvConfig(), load_config("configs/legacy_conventions.yaml").env):
        scene = get_scene(cfg)
        for q5 in np.linspace(0, np.pi / 2, 5):
            _, R_tray = scene.home_tray_pose(q5)
            pos, quat = scene.initial_box_pose(make_params((0.1, 0.08, 0.06), 0.2, 0.5, 0.2, q5))
            R_box = np.zeros(9)
            mujoco.mju_quat2Mat(R_box, np.asarray(quat, float))
            want = (np.asarray(R_tray) if cfg.targets_frame == "tray"
                    else ur5e.base_rotation(cfg.base_yaw))
            np.testing.assert_allclose(R_box.reshape(3, 3), want, atol=1e-6)


def test_a_yawed_start_turns_the_box_and_its_goal_alike():
    """randomization.yaw: the box starts turned about the tray's normal, the goal is the
    target applied to that start, so the turned box meets it and the aligned goal misses
    by the yaw; the other draws are those of a config without the range; plans and
    evaluations (planning_env) start aligned."""
    import dataclasses

    import jax

    from dnpr import targets
    from dnpr.config import RandomizationConfig, uniform_targets
    from dnpr.envs.physics import make_params, sample_params, start_rotation
    from dnpr.envs.rewards import orientation_reward

    scene = get_scene(EnvConfig())
    p = make_params((0.1, 0.08, 0.06), 0.2, 0.5, 0.2, 0.7, targets.TARGETS["roll-90"])
    yawed = p.replace(yaw=np.float32(0.3))
    _, R_tray = scene.home_tray_pose(0.7)
    R_box = np.zeros(9)
    mujoco.mju_quat2Mat(R_box, np.asarray(scene.initial_box_pose(yawed)[1], float))
    np.testing.assert_allclose(np.asarray(R_tray).T @ R_box.reshape(3, 3),
                               start_rotation(0.3), atol=1e-6)
    R_goal = np.asarray(scene.goal_rotation(R_tray, p.target, yawed.yaw))
    turned = np.asarray(R_tray) @ targets.TARGET_ROTATION[p.target] @ np.asarray(start_rotation(0.3))
    np.testing.assert_allclose(R_goal, turned, atol=1e-6)
    aligned = np.asarray(scene.goal_rotation(R_tray, p.target))
    # trace(R1^T R2) = 1 + 2 cos(angle): the aligned goal is the yaw away
    assert abs(float(orientation_reward(turned, aligned)) - (1 + 2 * np.cos(0.3))) < 1e-5

    cfg = EnvConfig(randomization=RandomizationConfig(yaw=(-0.2, 0.2)))
    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    drawn = jax.vmap(lambda k: sample_params(k, cfg))(keys)
    plain = jax.vmap(lambda k: sample_params(k, EnvConfig()))(keys)
    assert plain.yaw is None and np.all(np.abs(drawn.yaw) <= 0.2) and np.std(drawn.yaw) > 0.05
    np.testing.assert_array_equal(drawn.size, plain.size)
    np.testing.assert_array_equal(drawn.target, plain.target)
    assert uniform_targets(dataclasses.replace(cfg)).randomization.yaw == (0.0, 0.0)


def test_a_drawn_placement_offsets_the_box_start_and_no_other_draw():
    """randomization.placement_x/_y: the box starts that far from the tray's centre along
    the tray's axes; the other draws are those of a config without the ranges, and plans
    and evaluations (planning_env) start centred."""
    import dataclasses

    import jax

    from dnpr.config import RandomizationConfig, uniform_targets
    from dnpr.envs.physics import sample_params

    cfg = EnvConfig(randomization=RandomizationConfig(placement_x=(-0.01, 0.01),
                                                      placement_y=(-0.06, 0.0)))
    keys = jax.random.split(jax.random.PRNGKey(5), 64)
    drawn = jax.vmap(lambda k: sample_params(k, cfg))(keys)
    plain = jax.vmap(lambda k: sample_params(k, EnvConfig()))(keys)
    place = np.asarray(drawn.placement)
    assert np.all(np.abs(place[:, 0]) <= 0.01) and np.all((place[:, 1] >= -0.06) & (place[:, 1] <= 0))
    assert np.std(place[:, 1]) > 0.01 and np.all(np.asarray(plain.placement) == 0)
    for f in ("size", "mass", "friction", "restitution", "q5", "target"):
        np.testing.assert_array_equal(getattr(drawn, f), getattr(plain, f))
    r = uniform_targets(dataclasses.replace(cfg)).randomization
    assert r.placement_x == r.placement_y == (0.0, 0.0)

    scene = get_scene(EnvConfig())
    one = jax.tree.map(lambda a: a[0], drawn)
    centred = one.replace(placement=np.zeros(2, np.float32))
    p_tray, R_tray = scene.home_tray_pose(one.q5)
    shift = np.asarray(scene.initial_box_pose(one)[0]) - np.asarray(scene.initial_box_pose(centred)[0])
    np.testing.assert_allclose(np.asarray(R_tray).T @ shift, [*place[0], 0.0], atol=1e-6)


def test_slow_tilt_rule_follows_the_tipping_edge():
    """targets.slow_tilt_turns: pitch (about the tray frame's Y) tips a box over its x
    half-extent, roll over its y one; a box tips before it slides iff that half-extent over
    half its height is below mu; no Table I box (mu <= 1) turns 180 degrees by a tilt; yaw
    turns by friction."""
    from dnpr import targets

    tall = [(0.06, 0.1, 0.14)]  # 0.06 / 0.14 = 0.43 along x, 0.71 along y
    assert targets.slow_tilt_turns(tall, [0.5], "pitch-90").tolist() == [True]
    assert targets.slow_tilt_turns(tall, [0.5], "roll-90").tolist() == [False]
    assert targets.slow_tilt_turns(tall, [0.8], "roll-90").tolist() == [True]
    assert targets.slow_tilt_turns(tall, [0.3], "pitch-90").tolist() == [False]
    assert targets.slow_tilt_turns([(0.1, 0.08, 0.06)], [0.5], "pitch-90").tolist() == [False]
    assert (targets.slow_tilt_turns(tall, [0.5], "pitch+90").tolist()
            == targets.slow_tilt_turns(tall, [0.5], "pitch-90").tolist())
    rng = np.random.default_rng(0)
    size, mu = rng.uniform(0.05, 0.15, (1000, 3)), rng.uniform(0.1, 1.0, 1000)
    for name in ("pitch-180", "roll-180"):
        assert not targets.slow_tilt_turns(size, mu, name).any()
    for name in ("yaw-90", "yaw+90"):
        assert targets.slow_tilt_turns(size, mu, name).all()
    share = targets.slow_tilt_turns(size, mu, "pitch-90").mean()
    assert 0.1 < share < 0.2  # 15.3% of 100,000 (scripts/tipping_rule.py at commit 11f9db3)


def test_no_arm_pose_brings_the_tray_within_a_metre_of_the_floor():
    """A dropped box must always end the episode: |z_tray - z_box_on_floor| > 1 m."""
    scene = get_scene(EnvConfig())
    m = scene.mj_model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    lowest = np.inf
    for _ in range(3000):
        d.qpos[:6] = rng.uniform(ur5e.JOINT_RANGE[:, 0], ur5e.JOINT_RANGE[:, 1])
        mujoco.mj_kinematics(m, d)
        # any point of the tray plate: its centre minus its half diagonal
        lowest = min(lowest, d.site_xpos[scene.tray_site][2] - np.hypot(ur5e.TRAY_LENGTH, ur5e.TRAY_WIDTH) / 2)
    box_on_floor = ur5e.FLOOR_Z + 0.15 / 2
    assert lowest - box_on_floor > 1.0, (lowest, box_on_floor)


def test_randomized_box_fields_match_what_mujoco_compiles():
    """apply_params writes inertia and inverse weights as MuJoCo's compiler would."""
    from dnpr.envs.physics import make_params

    scene = get_scene(EnvConfig())
    size, mass = np.array([0.139, 0.053, 0.088]), 0.18
    m = scene.apply_params(scene.model, make_params(size, mass, 0.5, 0.3))
    xml = (f'<mujoco><worldbody><body><freejoint/><geom type="box" size="{size[0] / 2} '
           f'{size[1] / 2} {size[2] / 2}" mass="{mass}"/></body></worldbody></mujoco>')
    ref = mujoco.MjModel.from_xml_string(xml)
    b = scene.box_body
    np.testing.assert_allclose(m.body_inertia[b], ref.body_inertia[1], rtol=1e-5)
    np.testing.assert_allclose(m.body_invweight0[b], ref.body_invweight0[1], rtol=1e-5)
    np.testing.assert_allclose(m.dof_invweight0[scene.box_dof], ref.dof_invweight0, rtol=1e-5)
    np.testing.assert_allclose(m.geom_rbound[scene.box_geom], ref.geom_rbound[0], rtol=1e-5)
    np.testing.assert_allclose(m.body_subtreemass[b], mass, rtol=1e-6)
    np.testing.assert_allclose(m.body_subtreemass[0], np.sum(m.body_mass), rtol=1e-6)
