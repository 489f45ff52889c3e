"""System identification on synthetic data: PD gains from logs (friction from observed
slides: tests/test_sysid_object.py, a file of its own so the two slow fixtures run on
different pytest-xdist workers).

Logs are made by the simulator with hidden gains and sensor noise (q 2e-6 rad, qd 1e-3
rad/s), then identified with CPU-sized settings (1 s log, 32 envs, 5 CEM iterations).
Compiled programs are shared through a module fixture and the modules' own caches.
"""

import os

import chex
import jax
import numpy as np
import pytest

from dnpr import sysid
from dnpr.config import ConfigError, EnvConfig, TrainConfig, load_config
from dnpr.envs import physics, ur5e
from dnpr.sysid import arm, logs, motions

SMOKE = os.path.join(os.path.dirname(__file__), "..", "configs", "smoke.yaml")
P_GAINS = 32


# ------------------------------------------------------------------ gains
@pytest.fixture(scope="module")
def gains_case():
    rng = np.random.default_rng(1)
    kp, kd = rng.uniform(3000, 12000, 6), rng.uniform(100, 400, 6)
    log = sysid.synthesize_log(sysid.excitation(1.0), kp, kd, jax.random.PRNGKey(1),
                               pad_to=P_GAINS)
    fit = sysid.identify_gains(log, population=P_GAINS, iterations=5, key=jax.random.PRNGKey(2),
                               progress=print)
    return kp, kd, log, fit


def test_gains_recovered_within_5_percent(gains_case):
    kp, kd, _, fit = gains_case
    e_kp, e_kd = fit.kp / kp - 1, fit.kd / kd - 1
    print(fit.summary())
    print(f"kp error % {np.round(100 * e_kp, 2)}\nkd error % {np.round(100 * e_kd, 2)}")
    chex.assert_shape([fit.kp, fit.kd], (6,))
    assert np.abs(e_kp).max() < 0.05 and np.abs(e_kd).max() < 0.05
    assert not fit.saturated.any()


def test_cem_and_gradient_refinement_agree(gains_case):
    kp, kd, _, fit = gains_case
    d_kp, d_kd = np.log(fit.kp_cem / fit.kp), np.log(fit.kd_cem / fit.kd)
    print(f"CEM vs refined, log ratio: kp {np.round(d_kp, 3)} kd {np.round(d_kd, 3)}; "
          f"CEM elite std {np.round(fit.cem_std, 3)}")
    # 32 envs x 5 iterations of CEM alone land within 20% (measured 0.1-17%; its elites
    # can collapse along a joint's kd/kp valley), the refinement from there within 5% ...
    assert np.abs(d_kp).max() < 0.2 and np.abs(d_kd).max() < 0.2
    # ... and lowers the noise-weighted (maximum-likelihood) cost it minimizes, weights
    # = the refined residuals (the noise estimate): 1 + 1 per joint at the refined fit
    w_cem = (fit.rms_q_cem / fit.rms_q) ** 2 + (fit.rms_qd_cem / fit.rms_qd) ** 2
    print(f"noise-weighted cost of the CEM estimate per joint {np.round(w_cem, 2)} (refined: 2)")
    assert w_cem.sum() >= 12 - 1e-6


def test_fit_reaches_the_sensor_noise(gains_case):
    _, _, _, fit = gains_case
    np.testing.assert_array_less(fit.rms_q, 1.5 * 2e-6)
    np.testing.assert_array_less(fit.rms_qd, 1.5 * 1e-3)


def test_arm_model_is_the_scene_with_traced_gains():
    cfg = EnvConfig()
    other = EnvConfig(kp=(1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 7000.0),
                      kd=(10.0, 20.0, 30.0, 40.0, 50.0, 70.0))
    a, b = arm.get_arm(cfg), arm.ArmModel(other)
    m = arm.set_gains(a.model, other.kp, other.kd)
    np.testing.assert_allclose(m.actuator_gainprm, b.model.actuator_gainprm)
    np.testing.assert_allclose(m.actuator_biasprm, b.model.actuator_biasprm)
    scene = physics.get_scene(cfg)
    names = [f"link{i}" for i in range(1, 7)] + ["tray"]
    for n in names:  # same links, tray, armature as the scene; no box
        assert a.mj_model.body(n).mass == pytest.approx(scene.mj_model.body(n).mass)
    np.testing.assert_allclose(a.mj_model.dof_armature, scene.mj_model.dof_armature[:6])
    assert a.mj_model.opt.timestep == pytest.approx(cfg.physics_dt)
    q, qd = np.full(6, 0.3), np.full(6, -0.2)
    np.testing.assert_allclose(arm.pd_ctrl(q, qd, np.asarray(cfg.kp), np.asarray(cfg.kd)),
                               scene.pd_ctrl(q, qd), rtol=1e-6)


def test_excitation_within_ur5e_limits_and_exported(tmp_path):
    ex = sysid.excitation(10.0)
    t, q, qd, qdd = ex.resample(500)
    assert ex.limit_violations() == []
    assert np.abs(qd).max(0).max() <= motions.MAX_SPEED + 1e-9
    np.testing.assert_array_less(np.abs(qdd).max(0), np.asarray(motions.MAX_ACCELERATION) + 1e-9)
    np.testing.assert_allclose(q[[0, -1]], [ur5e.Q_HOME] * 2, atol=1e-12)
    np.testing.assert_allclose(qd[[0, -1]], 0, atol=1e-9)
    np.testing.assert_allclose(qdd[[0, -1]], 0, atol=1e-6)
    # closed-form derivatives agree with differences
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], atol=2e-4)
    path = ex.to_servoj_csv(str(tmp_path / "excite.csv"))
    rows = np.loadtxt(path, delimiter=",", skiprows=2)
    chex.assert_shape(rows, (5001, 13))


def test_fragment_loads_into_configs(gains_case, tmp_path):
    _, _, _, fit = gains_case
    frag = sysid.write_fragment(str(tmp_path / "gains.yaml"), fit.kp, fit.kd, "test")
    assert load_config(frag).env.kp == pytest.approx(tuple(fit.kp), rel=1e-5)
    merged = load_config(SMOKE, sysid.fragment_overrides(frag))
    assert merged.env.kd == pytest.approx(tuple(fit.kd), rel=1e-5)
    assert merged.num_envs == load_config(SMOKE).num_envs
    applied = sysid.apply_fragment(TrainConfig(), frag)
    assert applied.env.kp == merged.env.kp and isinstance(applied, TrainConfig)
    assert sysid.apply_fragment(EnvConfig(), frag).kd == merged.env.kd
    with pytest.raises(ConfigError, match="6 values"):
        sysid.apply_fragment(EnvConfig(), {"env": {"kp": [1.0] * 5}})
    with pytest.raises(ConfigError, match="unknown config key"):
        sysid.apply_fragment(EnvConfig(), {"env": {"stiffness": [1.0] * 6}})


def _columns(n=120, hz=120.0):
    t = np.arange(n) / hz
    q = ur5e.Q_HOME + 0.1 * np.sin(2 * np.pi * t)[:, None] * np.ones(6)
    d = {"t": t}
    for g in ("q_cmd", "q", "qd"):
        d.update({f"{g}_{j}": (q if g != "qd" else 0 * q)[:, j].copy() for j in range(6)})
    return d


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("q_3"), "missing column.*q_3"),
    (lambda d: d.pop("t"), "missing column.*t"),
    (lambda d: d["t"].__setitem__(40, d["t"][39]), "t is not strictly increasing at row 40"),
    (lambda d: d["qd_2"].__setitem__(17, np.nan), "qd_2 has NaN or inf at row 17"),
    (lambda d: [d.__setitem__(k, v[:10]) for k, v in list(d.items())], "too short"),
    (lambda d: d.__setitem__("q_cmd_5", np.full(120, 0.2)), "wrist_3.*do not move"),
])
def test_bad_logs_name_the_problem(edit, message):
    d = _columns()
    edit(d)
    with pytest.raises(logs.LogError, match=message):
        logs.from_columns(d)


def test_gains_duration_is_checked_against_the_log():
    """A --duration longer than the log warns that all of it is used (the README's CPU
    suggestion of 2 s on a 1 s synthetic log did nothing, silently); a non-positive or NaN
    one is refused."""
    from dnpr.sysid.gains import make_problem

    log = logs.from_columns(_columns())  # 120 rows at 120 Hz: 0.99 s
    with pytest.warns(UserWarning, match="the log spans 0.99 s, less than the duration 2 s"):
        make_problem(log, EnvConfig(), duration=2.0)
    for bad in (0.0, -1.0, float("nan"), "2"):
        with pytest.raises(logs.LogError, match="duration must be a positive number"):
            make_problem(log, EnvConfig(), duration=bad)


def test_log_csv_roundtrip_and_bad_csv(gains_case, tmp_path):
    log = gains_case[2]
    path = sysid.write_log(str(tmp_path / "log.csv"), log, "synthetic")
    back = sysid.read_log(path)
    np.testing.assert_allclose(back.q, log.q, atol=1e-8)
    assert back.qd_cmd_given
    text = open(path).read().splitlines()
    header = text[1].split(",")
    bad = tmp_path / "bad.csv"
    keep = [i for i, c in enumerate(header) if c != "qd_4"]
    bad.write_text("\n".join(",".join(line.split(",")[i] for i in keep) for line in text[1:]))
    with pytest.raises(logs.LogError, match="missing column.*qd_4"):
        sysid.read_log(str(bad))
    with pytest.raises(FileNotFoundError):
        sysid.read_log(str(tmp_path / "none.csv"))


def test_cli_gains(gains_case, tmp_path, capsys):
    from dnpr.cli.sysid import main

    path = sysid.write_log(str(tmp_path / "log.csv"), gains_case[2])
    main(["gains", path, "--population", str(P_GAINS), "--iterations", "1",
          "--refine-iterations", "1"])
    out = capsys.readouterr().out
    assert "CEM 1/1" in out and "fit error" in out and "env.kp=" in out
    assert load_config(str(tmp_path / "log.gains.yaml")).env.kp != EnvConfig().kp
