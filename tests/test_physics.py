"""Physics behaves as its parameters say: drop, bounce, tilt and slide, in MJX.

All scenarios run as ONE vmapped, jitted probe (one compile) of 1.5 s at 120 Hz.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dnpr import control
from dnpr.config import EnvConfig
from dnpr.envs import ur5e
from dnpr.envs.physics import get_scene, make_params
from dnpr.envs.probe import run_probe

T = 180  # physics steps (1.5 s)
SIZE = (0.1, 0.1, 0.06)
TILT = 0.35  # rad, tan = 0.365
G = 9.81
TUMBLE_SIZE, TUMBLE_MASS = (0.055, 0.086, 0.078), 0.16
TUMBLE_SPINS = (20, 100)  # rad/s; a 180-degree flip in 0.3 s is ~10
TUMBLE_COM = (0.02, 0.0, 0.0)  # m, box frame
# no tunnelling: Table I's thinnest boxes at e = 1, dropped flat or on an edge
TUNNEL_CASES = (("flat", (0.05, 0.05, 0.05), 0.3), ("flat", (0.05, 0.05, 0.05), 0.5),
                ("flat", (0.06, 0.06, 0.06), 0.3), ("flat", (0.15, 0.15, 0.05), 0.5),
                ("edge", (0.05, 0.05, 0.05), 0.5), ("edge", (0.15, 0.05, 0.05), 0.5))
REBOUND_E, REBOUND_H = (0.25, 0.5, 0.75, 1.0), (0.1, 0.3)
REBOUND_SIZE = (0.1, 0.08, 0.06)
APPROACH_SPEEDS = (0.4, 0.8)  # m/s: either side of the 0.5 m/s bounce threshold
DT = EnvConfig().physics_dt


def _quat_of(R):
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, float).reshape(9))
    return q


def _tray_frame(scene, q):
    import mujoco

    d = mujoco.MjData(scene.mj_model)
    d.qpos[:6] = q
    mujoco.mj_kinematics(scene.mj_model, d)
    return d.site_xpos[scene.tray_site].copy(), d.site_xmat[scene.tray_site].reshape(3, 3).copy()


def _scenarios(scene):
    """(name, params, qpos0, q_ref [T,6], qd_ref [T,6], qvel0 [12]) for every case."""
    out = []
    rest = np.zeros(12)
    q_home = np.array(ur5e.Q_HOME)
    hold = np.tile(q_home, (T, 1)), np.zeros((T, 6))

    def box_on(q, height, mass, mu, e, size=SIZE, edge=False):
        p, R = _tray_frame(scene, q)
        half = size[2] / 2
        if edge:  # turned 45 degrees about the tray's x: it lands on an edge
            c = np.cos(np.pi / 4)
            R = R @ np.array([[1, 0, 0], [0, c, -c], [0, c, c]])
            half = (size[1] + size[2]) / 2 * c
        pos = p + _tray_frame(scene, q)[1][:, 2] * (half + height)
        qpos = np.concatenate([q, pos, _quat_of(R)])
        return make_params(size, mass, mu, e), qpos

    # drop 5 cm onto the static tray
    for mass in (0.05, 0.5):
        prm, qpos = box_on(q_home, 0.05, mass, 0.5, 0.0)
        out.append((f"drop_m{mass}", prm, qpos, *hold, rest))
    # bounce: drop 20 cm with rising restitution
    for e in (0.0, 0.5, 0.9):
        prm, qpos = box_on(q_home, 0.20, 0.2, 0.5, e)
        out.append((f"bounce_e{e}", prm, qpos, *hold, rest))
    for kind, size, h in TUNNEL_CASES:
        prm, qpos = box_on(q_home, h, 0.2, 0.5, 1.0, size=size, edge=kind == "edge")
        out.append((f"tunnel_{kind}_{size}_{h}", prm, qpos, *hold, rest))
    for e in REBOUND_E:
        for h in REBOUND_H:
            prm, qpos = box_on(q_home, h, 0.2, 0.5, e, size=REBOUND_SIZE)
            out.append((f"rebound_e{e}_h{h}", prm, qpos, *hold, rest))
    normal = _tray_frame(scene, q_home)[1][:, 2]
    for v in APPROACH_SPEEDS:  # 1 mm above the tray, moving onto it at v
        prm, qpos = box_on(q_home, 0.001, 0.2, 0.5, 1.0, size=REBOUND_SIZE)
        qvel = np.zeros(12)
        qvel[6:9] = -v * normal
        out.append((f"approach_v{v}", prm, qpos, *hold, qvel))
    # tray tilted by TILT about its pointing axis (wrist 3), box at rest on it
    q_tilt = q_home.copy()
    q_tilt[5] = TILT
    for mu in (np.tan(TILT) - 0.1, np.tan(TILT) + 0.1):
        prm, qpos = box_on(q_tilt, 0.0, 0.2, mu, 0.0)
        out.append((f"tilt_mu{mu:.2f}", prm, qpos, np.tile(q_tilt, (T, 1)), np.zeros((T, 6)),
                    rest))
    # tray accelerated horizontally by the shoulder pan: a = r * qdd for 0.15 s, then held
    p0, _ = _tray_frame(scene, q_home)
    radius = np.linalg.norm(p0[:2])
    mu = 0.3
    dt = scene.cfg.physics_dt
    for factor in (0.5, 2.0):
        for mass in (0.05, 0.5):
            qdd = factor * mu * G / radius
            t = np.arange(1, T + 1) * dt
            ta = np.minimum(t, 0.15)
            q_ref = np.tile(q_home, (T, 1))
            qd_ref = np.zeros((T, 6))
            q_ref[:, 0] += 0.5 * qdd * ta**2 + qdd * 0.15 * (t - ta)
            qd_ref[:, 0] = qdd * ta
            prm, qpos = box_on(q_home, 0.0, mass, mu, 0.0)
            out.append((f"accel_x{factor}_m{mass}", prm, qpos, q_ref, qd_ref, rest))
    # free flight for the whole 1.5 s (tossed up 0.5 m above the tray, back there at the
    # end), spinning near the intermediate axis of an uneven box
    for w0 in TUMBLE_SPINS:
        prm, qpos = box_on(q_home, 0.5, TUMBLE_MASS, 0.5, 0.2, size=TUMBLE_SIZE)
        qvel = np.zeros(12)
        qvel[8] = G * T * scene.cfg.physics_dt / 2
        qvel[9:12] = w0 * np.array([0.1, 1.0, 0.1]) / np.linalg.norm([0.1, 1.0, 0.1])
        out.append((f"tumble_w{w0}", prm, qpos, *hold, qvel))
        if w0 == TUMBLE_SPINS[0]:  # the same flight with the centre of mass off the centroid
            out.append(("tumble_com", prm.replace(com_offset=jnp.asarray(TUMBLE_COM)), qpos,
                        *hold, qvel))
    return out


@pytest.fixture(scope="module")
def results():
    scene = get_scene(EnvConfig())
    cases = _scenarios(scene)
    stack = lambda xs: jax.tree.map(lambda *a: jnp.stack([jnp.asarray(x, jnp.float32) for x in a]), *xs)
    params = stack([c[1] for c in cases])
    args = [jnp.asarray(np.stack([c[i] for c in cases]), jnp.float32) for i in (2, 3, 4, 5)]
    probe = jax.jit(jax.vmap(lambda p, a, b, c, v: run_probe(scene, p, a, b, c, v)))
    p_o, R_o, p_t, R_t, dist, vel = jax.device_get(probe(params, *args))
    return {c[0]: dict(p_o=p_o[i], R_o=R_o[i], p_t=p_t[i], R_t=R_t[i], dist=dist[i, :, :4],
                       deepest=-dist[i].min(-1),
                       vel=vel[i]) for i, c in enumerate(cases)}


def _height_above_tray(r):
    return np.einsum("ti,ti->t", r["p_o"] - r["p_t"], r["R_t"][:, :, 2]) - SIZE[2] / 2


@pytest.mark.parametrize("mass", [0.05, 0.5])
def test_drop_settles_with_small_penetration(results, mass):
    r = results[f"drop_m{mass}"]
    settled = -_height_above_tray(r)[-30:]  # last 0.25 s
    print(f"drop, mass {mass}: penetration {settled.min():.5f}..{settled.max():.5f} m")
    assert np.all(settled < 2e-3), settled.max()
    assert np.all(settled > -1e-3)  # resting, not hovering
    assert np.linalg.norm(r["p_o"][-1, :2] - r["p_t"][-1, :2]) < 5e-3  # stayed put
    # the contacts physics.contacts reads (MJX's private field) are this box on this tray:
    # their deepest penetration is the one the poses give
    np.testing.assert_allclose(r["deepest"][-30:], settled, atol=2e-4)


def test_bounce_height_rises_with_restitution(results):
    peaks = []
    for e in (0.0, 0.5, 0.9):
        h = _height_above_tray(results[f"bounce_e{e}"])
        first = np.argmax(h < 0.01)  # first impact
        peaks.append(h[first:].max())
    print("bounce peaks [m] at e 0, 0.5, 0.9:", np.round(peaks, 4))
    assert peaks[0] < 0.01, peaks  # e = 0: no bounce
    assert peaks[0] < peaks[1] < peaks[2], peaks
    assert peaks[2] > 0.05, peaks


def _normal(r, size=SIZE):
    """Height of the box centre above the tray top [T] and its normal velocity [T]."""
    n = r["R_t"][:, :, 2]
    return (np.einsum("ti,ti->t", r["p_o"] - r["p_t"], n),
            np.einsum("ti,ti->t", r["vel"][:, :3], n))


@pytest.mark.parametrize("case", TUNNEL_CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}m")
def test_bouncy_drop_stays_above_the_tray(results, case):
    # a box-box contact pushes the box out along the axis of least penetration, so a box
    # sunk deeper than half its height plus half the slab leaves through the slab's bottom:
    # with the 3 cm plate as the slab every one of these fell through to the floor
    kind, size, h = case
    z, _ = _normal(results[f"tunnel_{kind}_{size}_{h}"])
    print(f"{kind} drop of {size} from {h} m at e = 1: lowest centre {z.min():.4f} m")
    assert z.min() > -ur5e.TRAY_COLLISION_DEPTH / 2, z.min()  # never past mid-slab
    assert z[-1] > min(size) / 2 - 0.005, z[-1]  # back on top of the tray, not under it


def _rebound(r, half):
    """Normal speed in and out of the first contact [m/s] (out: nan if it never leaves),
    its deepest penetration [m] and its duration [physics steps]."""
    z, vn = _normal(r)
    touching = z < half
    first = int(np.argmax(touching))
    leave = first + int(np.argmax(~touching[first:])) if (~touching[first:]).any() else None
    end = len(z) if leave is None else leave
    return (-vn[max(first - 1, 0)], (np.nan if leave is None else vn[leave]),
            half - z[first:end].min(), end - first)


@pytest.mark.parametrize("e", REBOUND_E)
def test_flat_drop_rebounds_at_its_restitution(results, e):
    for h in REBOUND_H:
        v_in, v_out, depth, steps = _rebound(results[f"rebound_e{e}_h{h}"], REBOUND_SIZE[2] / 2)
        print(f"e {e}, drop {h} m: in {v_in:.3f} m/s, out {v_out:.3f}, ratio {v_out / v_in:.3f}; "
              f"deepest {1000 * depth:.1f} mm, contact {1000 * steps * DT:.0f} ms")
        assert abs(v_out / v_in - e) < 0.1, (h, v_out / v_in)


def test_approach_under_the_bounce_threshold_does_not_bounce(results):
    # PhysX (the authors' IsaacLab) applies no restitution below bounce_threshold_velocity
    # 0.5 m/s: EnvConfig.plastic_speed; an approach at 0.8 m/s at e = 1 rebounds as e says
    slow, fast = (_rebound(results[f"approach_v{v}"], REBOUND_SIZE[2] / 2)[:2]
                  for v in APPROACH_SPEEDS)
    print(f"approach {APPROACH_SPEEDS} m/s at e = 1: out {slow[1]:.3f}, {fast[1]:.3f} m/s")
    assert EnvConfig().plastic_speed == 0.5
    z, _ = _normal(results[f"approach_v{APPROACH_SPEEDS[0]}"])
    assert np.isnan(slow[1]) and z.max() < REBOUND_SIZE[2] / 2 + 0.002  # stays put
    assert abs(fast[1] / fast[0] - 1.0) < 0.1, fast


def _slip(r):
    """Box displacement relative to the tray, in the tray frame, at the end [m]."""
    rel0 = r["R_t"][0].T @ (r["p_o"][0] - r["p_t"][0])
    rel1 = r["R_t"][-1].T @ (r["p_o"][-1] - r["p_t"][-1])
    return np.linalg.norm((rel1 - rel0)[:2])


def test_tilted_tray_slides_iff_tan_exceeds_friction(results):
    # tolerance: mu = tan(theta) -+ 0.1 must slide / stick. MuJoCo's soft friction lets a
    # sticking box creep (about 2 mm/s here), so "sticks" means under 5 mm in 1.5 s.
    slide, stick = (_slip(results[f"tilt_mu{np.tan(TILT) + d:.2f}"]) for d in (-0.1, 0.1))
    print(f"tilted tray: slip {slide:.4f} m below tan, {stick:.4f} m above")
    assert slide > 0.05
    assert stick < 5e-3


@pytest.mark.parametrize("mass", [0.05, 0.5])
def test_accelerating_tray_slides_above_mu_g_whatever_the_mass(results, mass):
    stick, slide = _slip(results[f"accel_x0.5_m{mass}"]), _slip(results[f"accel_x2.0_m{mass}"])
    print(f"accelerating tray, mass {mass}: slip {stick:.4f} m at 0.5 mu g, {slide:.4f} at 2")
    assert stick < 1e-2 and slide > 0.05, (stick, slide)  # soft-friction creep < 1 cm


@pytest.mark.parametrize("w0", TUMBLE_SPINS)
def test_tumbling_box_keeps_its_energy_and_angular_momentum(results, w0):
    # torque-free flight conserves both; MJX's explicit gyroscopic term alone gained 0.8%
    # (20 rad/s) and x11.5 (100 rad/s) in these 1.5 s, then runs away to NaN (the spin after
    # a drop onto the floor). With Scene's implicit correction it loses a little instead,
    # as MuJoCo's C implicitfast does (measured: -0.7% and -3.6%).
    r = results[f"tumble_w{w0}"]
    size = np.asarray(TUMBLE_SIZE)
    inertia = TUMBLE_MASS / 12 * (np.sum(size**2) - size**2)
    w = r["vel"][:, 3:]
    energy = 0.5 * np.sum(inertia * w**2, -1)
    momentum = np.einsum("tij,tj->ti", r["R_o"], inertia * w)  # world frame
    print(f"tumble {w0} rad/s: energy end/start {energy[-1] / energy[0]:.4f}")
    assert np.all(r["dist"] > 0.3)  # no contact all along
    assert 0.94 < energy[-1] / energy[0] <= 1.0 + 1e-4, energy[-1] / energy[0]
    assert np.all(energy <= energy[0] * (1.0 + 1e-4))
    assert np.linalg.norm(momentum[-1] - momentum[0]) < 0.04 * np.linalg.norm(momentum[0])


def test_a_shifted_centre_of_mass_leaves_the_free_spin_as_it_was(results):
    """In free flight a rigid body turns about its centre of mass as its inertia there says,
    wherever that centre sits in the body: the same start spin, the same spin after. Before
    the box was compiled with its COM off its origin (ur5e.BOX_COM_SENTINEL), MJX dropped the
    mass matrix's translation-rotation coupling a COM offset set at run time brings, and a
    20 rad/s tumble 2 cm off-centre was up to 8.3 rad/s away within 0.2 s."""
    a, b = results["tumble_w20"], results["tumble_com"]
    n = 24  # 0.2 s
    assert np.all(b["dist"][:n] > 0.3)
    np.testing.assert_allclose(b["vel"][:n, 3:], a["vel"][:n, 3:], atol=2e-3)


def _dot_precisions(fn, *args):
    import collections
    import re

    text = jax.jit(fn).lower(*args).as_text()
    return collections.Counter(re.findall(r"dot_general .*precision = \[(\w+), \w+\]", text))


def test_physics_products_ask_for_full_float32():
    """A GPU of NVIDIA's Ampere generation or later computes a float32 product at JAX's
    default precision in TensorFloat-32 (10 mantissa bits): the env's step (its auto-reset
    included) and the deployed plan's simulation, success test included, ask for
    'highest' in every product (MJX's own box-box collision fixes 'high' in two);
    ``matmul_precision='default'`` gives the backend its choice again. Lowered, not run."""
    import dataclasses

    from dnpr.envs.reorient import ReorientEnv
    from dnpr.planning.simulate import simulate_params

    p = make_params(SIZE, 0.2, 0.5, 0.3)
    plan = (jnp.zeros((4, 6)), jnp.tile(jnp.asarray(ur5e.Q_HOME, jnp.float32), (5, 1)),
            jnp.zeros((5, 6)))
    for prec, other in (("highest", "DEFAULT"), ("default", "HIGHEST")):
        env = ReorientEnv(dataclasses.replace(EnvConfig(), matmul_precision=prec))
        counts = {"simulate": _dot_precisions(lambda p, *a: simulate_params(env, p, *a), p, *plan)}
        if prec == "highest":
            s = jax.eval_shape(env.reset_with, p)
            counts["step"] = _dot_precisions(env.step, s, jax.ShapeDtypeStruct((6,), jnp.float32))
        for name, c in counts.items():
            print(prec, name, dict(c))
            assert c[prec.upper()] > 50 and c[other] == 0, (name, c)
            assert set(c) <= {"HIGHEST", "DEFAULT", "HIGH"}, (name, c)


def test_tf32_rounding_keeps_10_mantissa_bits():
    """tests/tf32.py (the GPU's default float32 products, emulated for measurements:
    `python -m pytest tests/test_physics.py --emulate-tf32`) rounds to nearest, ties to
    even, and leaves other dtypes alone."""
    from tf32 import to_tf32

    x = jnp.array([1 + 2**-12, 1 + 2**-11, 1 + 3 * 2**-11, 1 + 2**-10, np.pi, -np.pi], jnp.float32)
    np.testing.assert_array_equal(to_tf32(x),
                                  [1.0, 1.0, 1 + 2**-9, 1 + 2**-10, 3.140625, -3.140625])
    assert to_tf32(jnp.arange(3)).dtype == jnp.int32


def test_batched_is_vmap_on_any_backend():
    """physics.batched: a sequential map on the CPU, vmap elsewhere, the same values and
    shapes either way, with shared (None) arguments and under jacfwd."""
    import jax

    from dnpr.envs import physics

    f = lambda x, y, z: jnp.sin(x) * y + z
    x, z = jnp.linspace(0.0, 1.0, 5), jnp.arange(5.0)
    got = physics.batched(f, in_axes=(0, None, 0))(x, 2.0, z)
    np.testing.assert_allclose(got, jax.vmap(f, in_axes=(0, None, 0))(x, 2.0, z), rtol=1e-6)
    jac = jax.jacfwd(lambda y: physics.batched(f, in_axes=(0, None, 0))(x, y, z))(2.0)
    np.testing.assert_allclose(jac, jnp.sin(x), rtol=1e-6)
    with pytest.raises(ValueError, match="in_axes must be 0 or None"):
        physics.batched(f, in_axes=(1, None, 0))(x, 2.0, z)


def _physics_reference():
    """scripts/physics_reference.py, the maker of the stored reference, as a module."""
    import importlib.util
    import os

    path = os.path.join(os.path.dirname(__file__), "..", "scripts", "physics_reference.py")
    spec = importlib.util.spec_from_file_location("physics_reference", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fixed_plans_keep_their_reference_trajectories():
    """Two stored plans (tests/data/physics_reference: the shipped bank's pitch-90 and
    roll-90 for two boxes, with their env) execute as they did when stored: the box within
    1 mm and 0.5 degrees of its reference at every knot, the outcome the same. The guard of
    a speed cut (the same physics, faster). The tolerance, from `python
    scripts/physics_reference.py`: a 1e-4 relative nudge of the plans' accelerations moves
    the boxes 0.08 mm and 0.06 degrees at most (a 1e-6 nudge, rounding's scale, 5 microns),
    the smallest physics change tried moves one of them 3.2 mm and 2.5 degrees (solver
    iterations 6 -> 8; 5 iterations 10-28 mm, contact time constant -10% 5-9 mm)."""
    ref_tool = _physics_reference()
    plans, ref = ref_tool.load_plans(), ref_tool.load_reference()
    got = ref_tool.execute(plans)
    dpos, drot = ref_tool.deviation(got, ref)
    assert np.all(dpos < 1e-3), dpos
    assert np.all(drot < 0.5), drot
    np.testing.assert_array_equal(got["success"], ref["success"])
    assert ref["success"].all()  # references of plans that succeed: a catch is in each


def test_a_prescribed_tray_is_where_the_planned_joints_put_it():
    """EnvConfig.arm 'prescribed': the tray's free joint, set from q, qd through the UR5e's
    forward kinematics, has the pose and the velocity MuJoCo gives the arm's tray at the
    same joints (each scene read by its own Scene: site pose, tray_velocity)."""
    import mujoco
    from mujoco import mjx

    arm, free = get_scene(EnvConfig()), get_scene(EnvConfig(arm="prescribed"))
    assert (free.mj_model.nv, free.mj_model.nu) == (12, 0)  # the tray's and the box's dofs
    np.testing.assert_allclose(free.mj_model.body_invweight0[free.tray_body],
                               arm.mj_model.body_invweight0[arm.tray_body])
    rng = np.random.default_rng(3)
    da, df = mujoco.MjData(arm.mj_model), mujoco.MjData(free.mj_model)
    for _ in range(4):
        q, qd = rng.uniform(-2.5, 2.5, 6), rng.uniform(-2.0, 2.0, 6)
        da.qpos[:6], da.qvel[:6] = q, qd
        mujoco.mj_forward(arm.mj_model, da)
        p, quat, v, w = (np.asarray(x, float) for x in free.tray_motion(
            jnp.asarray(q, jnp.float32), jnp.asarray(qd, jnp.float32)))
        df.qpos[:7], df.qvel[:6] = np.r_[p, quat], np.r_[v, w]
        mujoco.mj_forward(free.mj_model, df)
        np.testing.assert_allclose(df.site_xpos[free.tray_site], da.site_xpos[arm.tray_site],
                                   atol=1e-6)
        np.testing.assert_allclose(df.site_xmat[free.tray_site], da.site_xmat[arm.tray_site],
                                   atol=1e-6)
        np.testing.assert_allclose(free.tray_velocity(mjx.put_data(free.mj_model, df)),
                                   arm.tray_velocity(mjx.put_data(arm.mj_model, da)),
                                   atol=2e-5)


def test_a_prescribed_tray_follows_the_plan_exactly_and_carries_the_box():
    """Executed along a gentle 1 s motion (1 rad/s^2 peaks), a prescribed tray is at the
    forward kinematics of the planned q at every knot (the arm's PD lags by up to ~1 cm at a
    throw), the joints read back are the plan's, and a box of mu 0.5 rides it within a few
    mm of its start on the tray, as on the arm (3.1 / 3.9 mm over 2 s at this scale,
    measured on both)."""
    cfg = EnvConfig(arm="prescribed")
    scene = get_scene(cfg)
    p = make_params((0.1, 0.08, 0.06), 0.2, 0.5, 0.2, q5=1.37)
    T = 20
    t = np.arange(T) * cfg.ctrl_dt
    qdd = (np.sin(2 * np.pi * t / (T * cfg.ctrl_dt))[:, None]
           * np.array([1.0, 0.3, -0.6, 0.3, 0.2, 0.1])).astype(np.float32)
    q, qd = [np.asarray(scene.home_q(1.37))], [np.zeros(6, np.float32)]
    for k in range(T):  # eq. (1)
        q_next, qd_next = control.integrate(q[-1], qd[-1], qdd[k], cfg.ctrl_dt)
        q.append(q_next)
        qd.append(qd_next)
    q, qd = np.asarray(q, np.float32), np.asarray(qd, np.float32)
    _, (box_p, _, tray_p, tray_R, joints) = jax.jit(scene.execute)(
        scene.apply_params(scene.model, p), p, q, qd, qdd)
    np.testing.assert_array_equal(np.asarray(joints), q)
    pos0, R0 = ur5e.tray_site_in_flange()
    for k in range(T + 1):
        T_fk = ur5e.dh_fk(q[k].astype(float))
        R = ur5e.base_rotation(cfg.base_yaw)
        np.testing.assert_allclose(tray_p[k], R @ (T_fk[:3, :3] @ pos0 + T_fk[:3, 3]),
                                   atol=2e-5)
        np.testing.assert_allclose(tray_R[k], R @ T_fk[:3, :3] @ R0, atol=2e-5)
    on_tray = np.einsum("tji,tj->ti", np.asarray(tray_R), np.asarray(box_p - tray_p))
    assert np.abs(on_tray - on_tray[0]).max() < 5e-3
