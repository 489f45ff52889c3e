"""A smoke training on the real MJX env: no NaN, a checkpoint with real MJX state (zero-size
arrays included) that restores and resumes, and a policy export that loads."""

import csv
import json
import math
import os

import jax
import numpy as np
import pytest

from dnpr import evalfile, plots, shipping, targets
from dnpr.agents.policy import fingerprint, load_policy
from dnpr.config import load_config
from dnpr.planning.evaluate import summarize
from dnpr.training import run

SMOKE = os.path.join(os.path.dirname(__file__), "..", "configs", "smoke.yaml")
OVERRIDES = ["num_envs=4", "ppo.horizon=4", "ppo.num_minibatches=2", "ppo.num_epochs=1",
             "updates_per_chunk=2", "checkpoint_every=2", "ppo.actor_hidden=[32]",
             "ppo.critic_hidden=[32]"]


def test_smoke_training_on_the_real_env(env, tmp_path):
    run_dir = str(tmp_path / "run")
    cfg = load_config(SMOKE, OVERRIDES + ["num_updates=2"])
    first = run(cfg, env, run_dir, progress=False)
    assert first["update"] == 2
    cfg4 = load_config(SMOKE, OVERRIDES + ["num_updates=4"])
    out = run(cfg4, env, run_dir, resume=run_dir, progress=False)
    assert out["update"] == 4
    with open(os.path.join(run_dir, "metrics.csv")) as f:
        rows = list(csv.DictReader(f))
    assert [int(r["update"]) for r in rows] == [1, 2, 3, 4]
    for r in rows:
        for k in ("loss", "reward", "approx_kl", "env/ori", "env/distance", "reg_scale"):
            assert math.isfinite(float(r[k])), (k, r[k])
    # per-target episode success and length: a fraction / a length, NaN where none ended
    for name in targets.TARGETS:
        for r in rows:
            s, n = float(r[f"success/{name}"]), float(r[f"length/{name}"])
            assert math.isnan(s) or 0.0 <= s <= 1.0, (name, s)
            assert math.isnan(n) == math.isnan(s) and (math.isnan(n) or 1 <= n <= 16), (name, n)
    assert "env/group" not in rows[0]
    # the first episode after the start and after the resume: the envs start together
    span = -(-cfg4.env.episode_length // cfg4.ppo.horizon)
    assert [float(r["warmup"]) for r in rows] == [float(u - s <= span) for u, s in
                                                  ((1, 0), (2, 0), (3, 2), (4, 2))]
    png = plots.plot_curves(run_dir)
    with open(png, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert sorted(os.listdir(os.path.join(run_dir, "checkpoints"))) == ["2", "4"]
    policy, saved = load_policy(os.path.join(run_dir, "policy"))
    assert saved.num_envs == 4
    a = policy.mean_action(np.zeros(29, np.float32))
    assert a.shape == (6,) and np.all(np.isfinite(a))
    assert np.all(np.isfinite(jax.tree.leaves(out["train_state"].params)[0]))
    _ship_the_smoke_run(run_dir, policy, tmp_path / "shipped")


def _ship_the_smoke_run(run_dir, policy, dest):
    """``dnpr ship`` refuses an evaluation of other arrays, then ships the run whole. The
    evaluation JSON is written here (its outcomes made up: evaluating is tested elsewhere)
    with the smoke policy's fingerprint, as ``dnpr eval --json`` writes it."""
    ok = np.array([1, 1, 0, 0, 1, 1], bool)  # per target index 0..5
    z = np.zeros(6)
    res = {"n": 6, "seed": 7, "mode": "mean", **summarize(np.arange(6), ok, ~ok, z, z, z)}
    about = {"checkpoint": run_dir, "fingerprint": fingerprint(policy), "device": "cpu"}
    good, bad = dest.parent / "eval.json", dest.parent / "eval_other.json"
    good.write_text(json.dumps({"policy": about, "mean": res, "sampled": res}))
    bad.write_text(json.dumps({"policy": {**about, "fingerprint": "0" * 16}, "mean": res}))
    with pytest.raises(ValueError, match="evaluated arrays 0000"):
        shipping.ship(run_dir, str(bad), str(dest))
    assert not dest.exists()
    shipping.ship(run_dir, str(good), str(dest))
    assert sorted(os.listdir(dest)) == ["arrays.npz", "config.yaml", "curves.png",
                                        "eval_cpu_n6_seed7.json", "metrics.csv", "policy.json",
                                        "train_state"]
    assert os.listdir(dest / "train_state") == ["4"]
    shipped, cfg = load_policy(str(dest))
    assert fingerprint(shipped) == fingerprint(policy) and cfg.num_envs == 4
    assert load_config(str(dest / "config.yaml")) == cfg
    result = evalfile.shipped_eval(str(dest))
    assert result["policy"]["fingerprint"] == fingerprint(policy)
    solved = [t.name for t, s in zip(targets.TARGET_LIST, ok) if s]
    assert evalfile.solved_targets(result) == solved
    shipping.ship(run_dir, str(good), str(dest))  # again: the old one is replaced, not merged
    assert len(os.listdir(dest)) == 7 and not os.path.exists(f"{dest}.replaced")


def test_shipped_gpu_checkpoint_restores_on_cpu(tmp_path):
    """The train state committed beside the shipped policy (written on a GPU, without env
    states) restores here with its config, so a later GPU run can continue it: as
    ``scripts/device.sh train --from DIR`` does, from the checkpoint's own config with
    only resumable fields overridden (the curriculum and entropy bonus of the next call)."""
    from dnpr.config import from_dict, to_dict
    from dnpr.envs import make
    from dnpr.evalfile import LEGACY_POLICY as SHIPPED_POLICY
    from dnpr.training import make_train, restore_checkpoint, saved_config

    os.symlink(os.path.abspath(os.path.join(SHIPPED_POLICY, "train_state")),
               tmp_path / "checkpoints")
    saved = saved_config(str(tmp_path))
    assert to_dict(from_dict(saved)) == to_dict(load_config(os.path.join(SHIPPED_POLICY,
                                                                         "config.yaml")))
    cfg = from_dict(saved, ["reg_scale_min=0.25", "ppo.entropy_coef=0.005",
                            "env.randomization.target_weights=[2,2,2,2,1,1]"])
    fns = make_train(cfg, make(cfg.env))
    ts = restore_checkpoint(str(tmp_path), cfg, fns)
    policy, _ = load_policy(SHIPPED_POLICY)
    (step,) = os.listdir(os.path.join(SHIPPED_POLICY, "train_state"))
    with open(os.path.join(SHIPPED_POLICY, "metrics.csv")) as f:
        last = list(csv.DictReader(f))[-1]
    assert int(ts.update) == int(step) == int(last["update"])
    np.testing.assert_allclose(jax.tree.leaves(ts.params.actor)[0],
                               jax.tree.leaves(policy.actor_params)[0], rtol=1e-6)


def test_a_run_continued_observing_the_start_acts_as_before_until_it_learns(tmp_path):
    """``env.observe_start`` turned on where a run continues (``train --from`` a shipped
    train state written without it): the first layers, their Adam moments and the
    observation statistics widen by the start's three entries at index 29, so the widened
    actor's action is the old one's whatever the start, and the critic's first layer and
    the learner state are the old ones around the new rows. Turning it off is refused."""
    from dnpr.agents.policy import make_policy
    from dnpr.config import ConfigError, from_dict
    from dnpr.envs import make
    from dnpr.envs.reorient import ACTOR_OBS, START_OBS
    from dnpr.evalfile import LEGACY_POLICY
    from dnpr.training import make_train, restore_checkpoint, saved_config

    os.symlink(os.path.abspath(os.path.join(LEGACY_POLICY, "train_state")),
               tmp_path / "checkpoints")
    saved = saved_config(str(tmp_path))
    old_cfg, new_cfg = from_dict(saved), from_dict(saved, ["env.observe_start=true"])
    old = restore_checkpoint(str(tmp_path), old_cfg, make_train(old_cfg, make(old_cfg.env)))
    new_env = make(new_cfg.env)
    assert new_env.observation_size == {"actor": ACTOR_OBS + START_OBS, "critic": 59 + START_OBS}
    new = restore_checkpoint(str(tmp_path), new_cfg, make_train(new_cfg, new_env))
    assert int(new.update) == int(old.update)

    def first_kernel(params):
        return params["params"]["MLP_0"]["Dense_0"]["kernel"]

    for net in ("actor", "critic"):
        k_old = first_kernel(getattr(old.params, net))
        k_new = first_kernel(getattr(new.params, net))
        assert k_new.shape[0] == k_old.shape[0] + START_OBS
        np.testing.assert_array_equal(k_new[ACTOR_OBS:ACTOR_OBS + START_OBS], 0.0)
        np.testing.assert_array_equal(np.delete(k_new, np.s_[ACTOR_OBS:ACTOR_OBS + START_OBS],
                                                axis=0), k_old)
    for stats in ("actor_stats", "critic_stats"):
        o, n = getattr(old, stats), getattr(new, stats)
        np.testing.assert_array_equal(n.mean[ACTOR_OBS:ACTOR_OBS + START_OBS], 0.0)
        np.testing.assert_array_equal(n.var[ACTOR_OBS:ACTOR_OBS + START_OBS], 1.0)
        np.testing.assert_array_equal(np.delete(n.var, np.s_[ACTOR_OBS:ACTOR_OBS + START_OBS]),
                                      o.var)
        assert float(n.count) == float(o.count)
    mu_old, mu_new = (jax.tree.leaves(s.opt_state) for s in (old, new))
    assert len(mu_old) == len(mu_new)
    wide = [(a, b) for a, b in zip(mu_old, mu_new) if a.shape != b.shape]
    assert len(wide) == 4  # Adam's mu and nu of the two first kernels
    for a, b in wide:
        np.testing.assert_array_equal(b[ACTOR_OBS:ACTOR_OBS + START_OBS], 0.0)
        np.testing.assert_array_equal(np.delete(b, np.s_[ACTOR_OBS:ACTOR_OBS + START_OBS],
                                                axis=0), a)
    # the widened actor acts as the old one on any start
    obs = np.random.default_rng(0).normal(size=(5, ACTOR_OBS)).astype(np.float32)
    start = np.random.default_rng(1).normal(size=(5, START_OBS)).astype(np.float32)
    def act(ts, cfg, o):
        return make_policy(cfg.ppo, 6, ts.params.actor, ts.actor_stats).mean_action(o)

    np.testing.assert_allclose(act(new, new_cfg, np.concatenate([obs, start], 1)),
                               act(old, old_cfg, obs), rtol=1e-5, atol=1e-6)
    # a run observing the start cannot continue without it
    from dnpr.training.checkpoints import checkpoint_manager, save_checkpoint

    (tmp_path / "wide").mkdir()
    mngr = checkpoint_manager(str(tmp_path / "wide" / "checkpoints"), new_cfg)
    save_checkpoint(mngr, new, new_cfg)
    mngr.wait_until_finished()
    mngr.close()
    with pytest.raises(ConfigError, match="env.observe_start: cannot resume"):
        restore_checkpoint(str(tmp_path / "wide"), old_cfg,
                           make_train(old_cfg, make(old_cfg.env)))
