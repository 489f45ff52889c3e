"""System identification on synthetic data: friction from observed slides.

Observations are made by the simulator with a hidden friction and 1 mm noise on the box
position, then identified with CPU-sized settings (16 envs, 2 starts). Compiled programs
are shared through a module fixture and the modules' own caches (same shapes everywhere).
"""

import chex
import jax
import numpy as np
import pytest

from dnpr import sysid
from dnpr.config import EnvConfig
from dnpr.envs import physics
from dnpr.robot.objects import ObjectModel
from dnpr.sysid import box_fit, observe

P_OBJECT = 16
BOX = (0.1, 0.1, 0.05)


HIDDEN_FRICTION = (0.15, 0.9)  # 0.45 dropped: ~85 s of the suite


@pytest.fixture(scope="module")
def slide_cases():
    motion = sysid.slide_motion()
    fits = []
    for k, mu in enumerate(HIDDEN_FRICTION):
        true = ObjectModel(BOX, 0.2, mu, 0.0)
        obs = sysid.synthesize_observation(motion, true, jax.random.PRNGKey(k), pad_to=P_OBJECT)
        fit = sysid.identify_object(obs, motion, ObjectModel(BOX, 0.2, 0.5, 0.0),
                                    population=P_OBJECT, starts=2, iterations=3,
                                    profile_mass=(k == 1))
        fits.append((mu, obs, fit))
    return motion, fits


def test_friction_recovered_within_10_percent(slide_cases):
    _, fits = slide_cases
    for mu, _, fit in fits:
        print(f"hidden mu {mu}: {fit.summary()} -> error {100 * (fit.friction / mu - 1):+.1f}%")
        assert abs(fit.friction / mu - 1) < 0.10
        assert fit.rms_mm < 4.0  # 1 mm noise per axis: ~1.7 mm of 3-D distance at best


def test_mass_observability_is_reported(slide_cases):
    """Honest, not a pass mark: the loss over mass at the fitted friction (see box_fit.py:
    fitting mass in scratch runs gave +25% / +210% errors)."""
    _, fits = slide_cases
    fit = fits[1][2]
    prof = np.array(fit.mass_profile)
    print("loss vs mass at the fitted friction (hidden mass 0.2 kg):",
          " ".join(f"{m:.3f}:{v:.2f}" for m, v in prof))
    chex.assert_shape(prof, (9, 2))
    assert np.all(np.isfinite(prof[:, 1]))


def test_slide_motion_returns_to_rest_within_limits():
    m = sysid.slide_motion()
    np.testing.assert_allclose(m.q[-1], m.q[0], atol=1e-5)
    np.testing.assert_allclose(m.qd[-1], 0, atol=1e-5)
    t, q, qd, qdd = m.resample(500)
    assert np.abs(q[:, 1] + q[:, 2] - q[0, 1] - q[0, 2]).max() < 1e-5  # tray keeps level
    from dnpr.robot.export import check_limits

    assert check_limits(t, q, qd, qdd, BOX, 0.2) == []


def _obs(**edit):
    t = np.arange(30) / 60.0
    scene = physics.get_scene(EnvConfig())
    pos0, quat0 = scene.initial_box_pose(ObjectModel(BOX, 0.2, 0.5, 0.0).to_params(0, 0.0))
    pos = np.tile(np.asarray(pos0), (30, 1))
    quat = np.tile(np.asarray(quat0), (30, 1))  # aligned with the tray, as the simulator
    d = {"t": t, "pos": pos, "quat": quat}
    d.update(edit)
    return observe.BoxObservation(d["t"], d["pos"], d["quat"])


@pytest.mark.parametrize("obs, message", [
    (lambda: _obs(t=np.r_[np.arange(29) / 60.0, 0.1]), "not strictly increasing at sample 29"),
    (lambda: _obs(pos=np.where(np.arange(30)[:, None] == 7, np.nan, _obs().pos)),
     "box_pos has NaN or inf at sample 7"),
    (lambda: observe.BoxObservation(np.arange(3) / 60.0, np.zeros((3, 3))), "too short"),
    (lambda: _obs(t=np.arange(30) / 20.0), "outside the motion"),
    (lambda: _obs(pos=_obs().pos + [0, 0, 0.05]), "does not start resting on the tray"),
    (lambda: _obs(quat=np.tile([1.0, 0, 0, 0], (30, 1))), "starts rotated by 90 deg"),
])
def test_bad_observations_name_the_problem(obs, message):
    with pytest.raises(observe.ObservationError, match=message):
        box_fit.make_problem(obs(), sysid.slide_motion(), ObjectModel(BOX, 0.2, 0.5, 0.0),
                             EnvConfig())


def test_observation_file_roundtrip_and_bad_files(slide_cases, tmp_path):
    motion, fits = slide_cases
    obs = fits[0][1]
    path = sysid.save_observation(str(tmp_path / "obs.npz"), obs, motion,
                                  ObjectModel(BOX, 0.2, 0.5, 0.0), synthetic_friction=0.15)
    back, m, guess, extra = sysid.load_observation(path)
    np.testing.assert_allclose(back.pos, obs.pos)
    np.testing.assert_allclose(m.qdd, motion.qdd)
    assert guess.size == BOX and float(extra["synthetic_friction"]) == 0.15
    np.savez(tmp_path / "bad.npz", format="dnpr-box-obs-1", t=obs.t)
    with pytest.raises(observe.ObservationError, match="missing field.*box_pos"):
        sysid.load_observation(str(tmp_path / "bad.npz"))
    np.savez(tmp_path / "plan.npz", format="dnpr-plan-1")
    with pytest.raises(observe.ObservationError, match="format tag"):
        sysid.load_observation(str(tmp_path / "plan.npz"))
    with pytest.raises(ValueError, match="start at rest at home"):
        box_fit.check_motion(sysid.Motion(motion.qdd, motion.q + 0.1, motion.qd, 0.05), EnvConfig())


def test_cli_object(slide_cases, tmp_path, capsys):
    from dnpr.cli.sysid import main

    path = str(tmp_path / "obs.npz")
    main(["synth-obs", path, "--friction", "0.4"])
    main(["object", path, "--population", str(P_OBJECT), "--starts", "1", "--iterations", "1"])
    out = capsys.readouterr().out
    assert "friction" in out and "hidden friction 0.400" in out
