"""Training driver: resume equivalence, data parallelism, config errors, run outputs."""

import csv
import os
import subprocess
import sys
import textwrap
import types

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from dnpr.agents.policy import load_policy
from dnpr.config import ConfigError, from_dict, to_dict, validate
from dnpr.envs.toy import PointMass
from dnpr.cli.train import main
from dnpr.training import (CheckpointError, check_resume_config, make_train, restore_checkpoint,
                           run, saved_config)
from dnpr.training.checkpoints import _drop_closed_loop_errors

TINY = {
    "num_envs": 8,
    "updates_per_chunk": 2,
    "checkpoint_every": 2,
    "keep_checkpoints": 2,
    "ppo": {"actor_hidden": [16, 16], "critic_hidden": [16, 16], "horizon": 8,
            "num_epochs": 2, "num_minibatches": 2},
}
TINY_ARGS = ["num_envs=8", "updates_per_chunk=2", "checkpoint_every=2", "keep_checkpoints=2",
             "ppo.actor_hidden=[16,16]", "ppo.critic_hidden=[16,16]", "ppo.horizon=8",
             "ppo.num_epochs=2", "ppo.num_minibatches=2"]


def tiny_cfg(**kw):
    return from_dict({**TINY, **kw})


@pytest.fixture(scope="module")
def resumed_runs(tmp_path_factory):
    """4 straight updates vs 2 + checkpoint + resume + 2 more (one env object, so the
    compiled chunk is shared)."""
    root = tmp_path_factory.mktemp("runs")
    env = PointMass()
    straight = run(tiny_cfg(num_updates=4), env, str(root / "straight"), progress=False)
    first = run(tiny_cfg(num_updates=2), env, str(root / "first"), progress=False)
    resumed = run(tiny_cfg(num_updates=4), env, str(root / "resumed"),
                  resume=str(root / "first"), progress=False)
    return root, straight, first, resumed


def test_resume_matches_straight_run(resumed_runs):
    _, straight, first, resumed = resumed_runs
    assert first["update"] == 2 and resumed["update"] == straight["update"] == 4
    # The full state: params, Adam moments, normalizers, env states, PRNG key, counters.
    chex.assert_trees_all_close(resumed["train_state"], straight["train_state"],
                                rtol=1e-5, atol=1e-6)
    for k in ("loss", "reward", "approx_kl", "lr"):
        np.testing.assert_allclose(resumed["metrics"][k], straight["metrics"][k], rtol=1e-4)


def test_run_outputs(resumed_runs):
    root, straight, _, _ = resumed_runs
    d = root / "straight"
    assert (d / "config.yaml").is_file()
    assert sorted(os.listdir(d / "checkpoints")) == ["2", "4"]
    with open(d / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["update"]) for r in rows] == [1, 2, 3, 4]
    for key in ("env_steps", "wall_time", "loss", "actor_loss", "value_loss", "entropy",
                "approx_kl", "clip_fraction", "explained_variance", "lr", "reward",
                "done_rate", "terminated_rate", "episode_length", "env/dist"):
        assert key in rows[0], key
    assert int(rows[-1]["env_steps"]) == 4 * 8 * 8
    policy, cfg = load_policy(str(d / "policy"))
    assert cfg.num_updates == 4
    chex.assert_trees_all_close(policy.actor_params, straight["train_state"].params.actor)
    # The resumed run appended to nothing (fresh dir) but wrote its own rows 3..4.
    with open(root / "resumed" / "metrics.csv") as f:
        assert [int(r["update"]) for r in csv.DictReader(f)] == [3, 4]


def test_resume_without_env_states(tmp_path):
    """checkpoint_env_state=false (the GPU runs): the learner state comes back exactly, the
    episodes restart from fresh envs, and training continues."""
    env = PointMass()
    cfg2 = tiny_cfg(num_updates=2, checkpoint_env_state=False)
    first = run(cfg2, env, str(tmp_path / "a"), progress=False)
    cfg4 = tiny_cfg(num_updates=4, checkpoint_env_state=False)
    fns = make_train(cfg4, env)
    ts = restore_checkpoint(str(tmp_path / "a"), cfg4, fns)
    chex.assert_trees_all_close(ts.params, first["train_state"].params)
    chex.assert_trees_all_close(ts.opt_state, first["train_state"].opt_state)
    assert int(ts.update) == 2
    out = run(cfg4, env, str(tmp_path / "a"), resume=str(tmp_path / "a"), progress=False)
    assert out["update"] == 4 and np.isfinite(out["metrics"]["loss"])


def test_csv_log_continues_an_older_file(tmp_path):
    from dnpr.training.loop import _CsvLog

    path = str(tmp_path / "metrics.csv")
    with open(path, "w") as f:
        f.write("update,env_steps,wall_time,loss\n1,8,10.0,0.5\n2,16,20.0,0.4\n")
    log = _CsvLog(path, append=True)
    assert log.wall_offset == 20.0
    log.write([{"update": 3, "env_steps": 24, "wall_time": 25.0, "loss": 0.3,
                "episode_success": 0.1}])
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert [r["update"] for r in rows] == ["1", "2", "3"]
    assert rows[0]["episode_success"] == "" and rows[2]["episode_success"] == "0.1"
    assert rows[1]["loss"] == "0.4"


def test_resume_accepts_a_field_added_later_at_its_default():
    saved = to_dict(tiny_cfg())
    del saved["reg_success_scale"]  # as a checkpoint from before the field existed
    check_resume_config(saved, tiny_cfg(), "old")
    with pytest.raises(ConfigError, match="reg_success_scale"):
        check_resume_config(saved, tiny_cfg(reg_success_scale=False), "old")
    # the entropy bonus and the noise correlation may change on resume (no array of the
    # state depends on them), as from a checkpoint written before noise_rho existed
    check_resume_config(saved, tiny_cfg(ppo={**TINY["ppo"], "entropy_coef": 0.005}), "old")
    del saved["ppo"]["noise_rho"]
    check_resume_config(saved, tiny_cfg(ppo={**TINY["ppo"], "noise_rho": 0.9}), "old")
    # a curriculum over targets (no saved array depends on it)
    curriculum = {"randomization": {"target_weights": [2, 2, 2, 2, 1, 1]}}
    check_resume_config(saved, tiny_cfg(env=curriculum), "old")
    # a floor under the action std (the parameter is unchanged; only its use is floored)
    check_resume_config(saved, tiny_cfg(ppo={**TINY["ppo"], "min_log_std": -2.3}), "old")


def test_resume_with_correlated_noise_matches_straight_run(tmp_path):
    """AR(1) noise restarts each rollout from the train state's key, so it adds nothing to
    the state and 2 + 2 resumed updates still equal 4 straight ones."""
    env, ppo = PointMass(), {**TINY["ppo"], "noise_rho": 0.9}
    straight = run(tiny_cfg(num_updates=4, ppo=ppo), env, str(tmp_path / "s"), progress=False)
    run(tiny_cfg(num_updates=2, ppo=ppo), env, str(tmp_path / "f"), progress=False)
    resumed = run(tiny_cfg(num_updates=4, ppo=ppo), env, str(tmp_path / "r"),
                  resume=str(tmp_path / "f"), progress=False)
    chex.assert_trees_all_close(resumed["train_state"], straight["train_state"],
                                rtol=1e-5, atol=1e-6)
    assert np.isfinite(straight["metrics"]["loss"])


def test_resume_refuses_changed_config(resumed_runs):
    root = resumed_runs[0]
    with pytest.raises(ConfigError, match="ppo.gamma"):
        run(tiny_cfg(num_updates=4, ppo={**TINY["ppo"], "gamma": 0.9}), PointMass(),
            str(root / "bad"), resume=str(root / "first"), progress=False)
    with pytest.raises(FileNotFoundError, match="checkpoints"):
        run(tiny_cfg(num_updates=4), PointMass(), str(root / "bad"),
            resume=str(root / "nowhere"), progress=False)


def test_cli(resumed_runs, capsys):
    root = resumed_runs[0]
    # Resuming a finished run through the CLI: restores, trains nothing, re-exports.
    policy_file = root / "first" / "policy" / "policy.json"
    policy_file.unlink()
    assert main(["train", "--env", "toy", "--resume", str(root / "first"), "--no-progress",
                 "num_updates=2", *TINY_ARGS]) == 0
    out, err = capsys.readouterr()
    assert "done: 2 updates" in out and policy_file.is_file()
    assert (f"{root / 'first'} was complete (update 2 of num_updates=2): nothing trained"
            in err and "num_updates=N` (N > 2)" in err), err
    # a refused resume is one line naming the field, not a traceback
    with pytest.raises(SystemExit):
        main(["train", "--env", "toy", "--resume", str(root / "first"), "--no-progress",
              "num_updates=4", *TINY_ARGS, "ppo.horizon=4"])
    assert "ppo.horizon: cannot resume" in capsys.readouterr().err
    # the refused resume in place left the run's config.yaml as it was
    assert yaml.safe_load((root / "first" / "config.yaml").read_text())["ppo"]["horizon"] == 8
    # Without --config a resume continues the checkpoint's own config: no need to repeat
    # every override the run was started with (only the fields that change).
    assert main(["train", "--env", "toy", "--resume", str(root / "first"), "--no-progress",
                 "num_updates=2", "ppo.entropy_coef=0.01"]) == 0
    assert "done: 2 updates" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["train", "--env", "toy", "--resume", str(root / "first"), "--no-progress",
              "num_updates=2", "ppo.horizon=4"])
    assert "ppo.horizon: cannot resume" in capsys.readouterr().err
    for config in ([], ["--config", str(root / "first" / "config.yaml")]):
        with pytest.raises(SystemExit):
            main(["train", "--env", "toy", "--resume", str(root / "nowhere"), "--no-progress",
                  *config])
        assert "no checkpoints to resume" in capsys.readouterr().err


def test_cli_refuses_a_run_dir_holding_a_run(resumed_runs, capsys):
    """A fresh run into a directory holding a run (orbax's StepAlreadyExistsError
    traceback, the first checkpoint later): one line saying what to do, before the env is
    built. Resuming in place is not refused."""
    import re

    root = resumed_runs[0]
    for argv in (["--run-dir", str(root / "first")],  # e.g. a second `--config smoke.yaml`
                 ["--resume", str(root / "first"), "--run-dir", str(root / "straight")]):
        with pytest.raises(SystemExit) as e:
            main(["train", "--env", "toy", *argv, "--no-progress", "num_updates=2", *TINY_ARGS])
        assert e.value.code == 2
        run_dir = argv[-1]
        assert re.search(re.escape(run_dir) + r" already holds a run \(a checkpoint at update "
                         r"\d+\): continue it with --resume " + re.escape(run_dir)
                         + ", or give another --run-dir", capsys.readouterr().err)


def test_corrupt_checkpoint_is_named(resumed_runs, tmp_path, capsys):
    """A truncated train state or a junk config in the latest checkpoint: CheckpointError
    naming the checkpoint (not kilobytes of tensorstore spec), one line from the CLI."""
    import shutil

    run_dir = tmp_path / "run"
    shutil.copytree(resumed_runs[0] / "first", run_dir)
    step = run_dir / "checkpoints" / "2"
    cfg = tiny_cfg(num_updates=4)
    fns = make_train(cfg, PointMass())
    assert int(restore_checkpoint(str(run_dir), cfg, fns).update) == 2
    # orbax's leftovers after a failed read are dropped, anything else still reported
    hook = sys.unraisablehook
    assert getattr(hook, "drops_closed_loop_errors", False)
    seen = []
    filtered = _drop_closed_loop_errors(lambda u: seen.append(str(u.exc_value)))
    for e in (RuntimeError("Event loop is closed"), RuntimeError("other"), ValueError("x")):
        filtered(types.SimpleNamespace(exc_value=e))
    assert seen == ["other", "x"]
    data = [p for p in (step / "state").rglob("*") if p.is_file() and p.parent.name == "d"]
    assert data, "no array data files found under the checkpoint's state/"
    for p in data:
        p.write_bytes(p.read_bytes()[:16])
    with pytest.raises(CheckpointError, match=r"checkpoints/2 \(its train state\): corrupt"):
        restore_checkpoint(str(run_dir), cfg, fns)
    with pytest.raises(SystemExit):
        main(["train", "--env", "toy", "--resume", str(run_dir), "--no-progress",
              "num_updates=4"])
    err = capsys.readouterr().err
    assert "corrupt or unreadable checkpoint" in err and "Traceback" not in err
    assert len(err.splitlines()[-1]) < 600
    (step / "config" / "metadata").write_text("{not json")
    with pytest.raises(CheckpointError, match=r"checkpoints/2 \(its config\): corrupt"):
        saved_config(str(run_dir))


def test_interrupted_run_keeps_its_progress(resumed_runs, tmp_path, capsys, monkeypatch):
    """Ctrl-C (or scripts/device.sh train's SIGINT at its time limit) after a finished chunk: the
    CLI says where the checkpoint is in one line, exits 130, and the run resumes from it."""
    import shutil

    import tqdm.auto

    class Interrupted(tqdm.auto.tqdm):  # the signal arrives right after updates 3-4
        def update(self, n=1):
            raise KeyboardInterrupt

    run_dir = tmp_path / "run"
    shutil.copytree(resumed_runs[0] / "first", run_dir)  # stopped at update 2
    (run_dir / "policy" / "policy.json").unlink()
    monkeypatch.setattr(tqdm.auto, "tqdm", Interrupted)
    assert main(["train", "--env", "toy", "--resume", str(run_dir), "--no-progress",
                 "num_updates=6"]) == 130
    err = capsys.readouterr().err
    assert f"interrupted: update 4's checkpoint and the policy are in {run_dir}" in err
    assert "Traceback" not in err
    assert (run_dir / "policy" / "policy.json").is_file()  # exported on the way out
    with open(run_dir / "metrics.csv") as f:
        assert [int(r["update"]) for r in csv.DictReader(f)] == [1, 2, 3, 4]
    monkeypatch.undo()
    assert main(["train", "--env", "toy", "--resume", str(run_dir), "--no-progress",
                 "num_updates=6"]) == 0
    assert "done: 6 updates" in capsys.readouterr().out


def test_bad_sizes_raise():
    with pytest.raises(ConfigError, match="num_envs"):
        validate(tiny_cfg(num_updates=2), num_devices=3)
    with pytest.raises(ConfigError, match="num_minibatches"):
        tiny_cfg(num_updates=2, ppo={**TINY["ppo"], "num_minibatches": 7})
    with pytest.raises(ConfigError, match="env.hold_kd: -1.0 must be a number >= 0"):
        tiny_cfg(num_updates=2, env={"hold_kd": -1.0})
    with pytest.raises(ConfigError, match=r"env.action_delta: 2.0 is not within \[0, 1\]"):
        tiny_cfg(num_updates=2, env={"action_delta": 2.0})
    with pytest.raises(ConfigError, match=r"ppo.noise_rho: 1.0 is not within \[0, 1\)"):
        tiny_cfg(num_updates=2, ppo={**TINY["ppo"], "noise_rho": 1.0})
    for bad in ("abc", float("inf"), True):
        with pytest.raises(ConfigError, match="ppo.min_log_std"):
            tiny_cfg(num_updates=2, ppo={**TINY["ppo"], "min_log_std": bad})


def test_every_number_of_the_config_has_its_range_beside_it():
    """Each numeric field of each section declares its check next to it (``_spec``), and a
    section checks itself however it is made: from YAML (the dotted path named), in code
    and by dataclasses.replace (the field named)."""
    import dataclasses

    from dnpr import config as c

    unchecked = []
    for cls in (c.TrainConfig, c.EnvConfig, c.RandomizationConfig, c.RewardConfig,
                c.PPOConfig):
        hints = c._hints(cls)
        for f in dataclasses.fields(cls):
            kind = hints[f.name]
            numeric = kind in (int, float, c.Range, float | None) or kind in (
                tuple[float, ...], tuple[int, ...])
            if numeric and "check" not in f.metadata and f.name != "seed":
                unchecked.append(f"{cls.__name__}.{f.name}")
    assert not unchecked, unchecked
    with pytest.raises(ConfigError, match=r"^friction: range \(0.0, 1.0\) must be > 0$"):
        c.RandomizationConfig(friction=(0.0, 1.0))
    with pytest.raises(ConfigError, match="^substeps: 0 must be a positive number$"):
        dataclasses.replace(c.EnvConfig(), substeps=0)
    with pytest.raises(ConfigError, match="^env.reward.kernel_a: -1.0 must be a positive"):
        from_dict({"env": {"reward": {"kernel_a": -1}}})
    with pytest.raises(ConfigError, match=r"^ppo.min_lr: 0.1 is above ppo.max_lr 0.01$"):
        from_dict({"ppo": {"min_lr": 0.1, "max_lr": 0.01}})


def test_config_file_errors_are_named(tmp_path):
    """A config file that is not YAML, or a value of the wrong kind in it or in an
    override: ConfigError naming the file and field (before: yaml's or float()'s
    traceback)."""
    from dnpr.config import load_config

    cases = [("num_envs: [1, 2\n", r"not valid YAML \(.* at line 2, column 1\)"),
             ("num_envs: many\n", "num_envs: expected an integer, got 'many'"),
             ("num_updates: .inf\n", "num_updates: expected an integer, got inf"),
             ("env:\n  kp: [1, 2, x, 4, 5, 6]\n", r"env.kp\[2\]: expected a number, got 'x'"),
             ("ppo:\n  learning_rate: true\n", "ppo.learning_rate: expected a number, got True")]
    for i, (text, message) in enumerate(cases):
        path = tmp_path / f"{i}.yaml"
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_config(str(path))
    with pytest.raises(ConfigError, match=r"override 'num_envs=\[1,': its value is not valid YAML"):
        load_config(None, ["num_envs=[1,"])
    (tmp_path / "binary.yaml").write_bytes(b"\xff\xfe\x00junk")
    with pytest.raises(ConfigError, match="binary.yaml: not a text file"):
        load_config(str(tmp_path / "binary.yaml"))
    with pytest.raises(ConfigError, match="a directory, not a YAML file"):
        load_config(str(tmp_path))
    (tmp_path / "zero.yaml").write_text("0\n")
    with pytest.raises(ConfigError, match="zero.yaml: top level must be a mapping"):
        load_config(str(tmp_path / "zero.yaml"))
    assert load_config(None, ["seed=9007199254740993"]).seed == 2**53 + 1
    from dnpr.sysid.fragment import read_fragment

    (tmp_path / "gains.yaml").write_text("env: {kp: [1, 2\n")
    with pytest.raises(ConfigError, match="gains.yaml: not valid YAML"):
        read_fragment(str(tmp_path / "gains.yaml"))


_TWO_DEVICES = textwrap.dedent("""
    import sys, jax, numpy as np
    from jax.sharding import Mesh
    from dnpr.config import ConfigError, from_dict
    from dnpr.envs.toy import PointMass
    from dnpr.training import make_train
    assert len(jax.devices()) == 2, jax.devices()
    tiny, env, out = %r, PointMass(), {}
    for n in ((1, 2) if sys.argv[2] == "both" else (2,)):
        mesh = Mesh(np.array(jax.devices()[:n]), ("data",))
        fns = make_train(from_dict({**tiny, "num_updates": 2}), env, mesh)
        ts, _ = fns.train_chunk(fns.init(jax.random.PRNGKey(0)))
        assert len(ts.env_state.obs["actor"].sharding.device_set) == n
        assert len(ts.params.actor["params"]["log_std"].sharding.device_set) == n  # replicated
        for i, x in enumerate(jax.tree.leaves(jax.device_get(ts.params))):
            out[f"d{n}_{i}"] = np.asarray(x)
    np.savez(sys.argv[1], **out)
    try:
        make_train(from_dict({**tiny, "num_envs": 3, "num_updates": 2,
                              "ppo": {**tiny["ppo"], "num_minibatches": 1}}), env)
    except ConfigError as e:
        print("CONFIG_ERROR:", e)
""")


def test_two_devices_match_one(tmp_path, resumed_runs):
    """2 updates sharded over 2 (forced host) devices == the same 2 updates on 1 device.

    On a CPU-only host the 1-device reference is the fixture's first run (same config, seed
    0, this process's single CPU device), which saves a compile; elsewhere (GPU) the
    subprocess computes it on one CPU device itself, since GPU matmuls round differently."""
    reuse = jax.default_backend() == "cpu" and len(jax.devices()) == 1
    script, out = tmp_path / "two.py", tmp_path / "params.npz"
    script.write_text(_TWO_DEVICES % (TINY,))
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, str(script), str(out), "two" if reuse else "both"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "CONFIG_ERROR:" in proc.stdout and "num_envs" in proc.stdout, proc.stdout
    data = np.load(out)
    two = [data[f"d2_{i}"] for i in range(sum(k.startswith("d2_") for k in data.files))]
    if reuse:
        params = jax.device_get(resumed_runs[2]["train_state"].params)
        one = [np.asarray(x) for x in jax.tree.leaves(params)]
    else:
        one = [data[f"d1_{i}"] for i in range(len(two))]
    chex.assert_trees_all_close(one, two, rtol=1e-4, atol=1e-6)


class _RegPointMass(PointMass):
    """PointMass that reports a ``reg_signal`` and echoes the penalty scale it was given."""

    def _with(self, state, signals):
        sig = jnp.clip(1.0 - state.metrics["dist"], 0.0, 1.0)
        seen = jnp.asarray(1.0 if signals is None else signals.scale) + 0.0 * sig
        metrics = dict(state.metrics, reg_signal=sig, seen_reg_scale=seen)
        return state.replace(metrics=metrics)

    def reset(self, key):
        return self._with(super().reset(key), None)

    def step(self, state, action, signals=None):
        return self._with(super().step(state, action), signals)


def test_reg_scale_is_last_rollout_mean_of_reg_signal():
    env = _RegPointMass()
    cfg = tiny_cfg(num_updates=2, reg_success_scale=True)
    fns = make_train(cfg, env)
    ts0 = fns.init(jax.random.PRNGKey(0))
    assert ts0.signals.mean_step is None  # a penalty scale alone
    np.testing.assert_allclose(ts0.signals.scale, jnp.mean(ts0.env_state.metrics["reg_signal"]))
    ts, m = fns.train_chunk(ts0)
    seen, sig = m["env/seen_reg_scale"], m["env/reg_signal"]
    np.testing.assert_allclose(seen[0], ts0.signals.scale, rtol=1e-6)
    np.testing.assert_allclose(seen[1], sig[0], rtol=1e-5)  # update 2 used update 1's mean
    np.testing.assert_allclose(ts.signals.scale, sig[1], rtol=1e-5)


def test_reg_scale_floor():
    env = _RegPointMass()
    fns = make_train(tiny_cfg(num_updates=2, reg_success_scale=True, reg_scale_min=0.9), env)
    ts0 = fns.init(jax.random.PRNGKey(0))
    ts, m = fns.train_chunk(ts0)
    sig = m["env/reg_signal"]
    assert float(sig[1]) < 0.9, "the toy signal must lie under the floor for this test"
    np.testing.assert_allclose(ts.signals.scale, 0.9, rtol=1e-6)
    np.testing.assert_allclose(m["env/seen_reg_scale"], 0.9, rtol=1e-6)
    with pytest.raises(ConfigError, match="reg_scale_min"):
        tiny_cfg(reg_scale_min=1.5)


def test_reg_scale_is_one_without_reg_signal(resumed_runs):
    assert float(resumed_runs[1]["train_state"].signals.scale) == 1.0  # PointMass has none


@pytest.mark.parametrize("override", [
    {"lr_schedule": "linear"}, {"lr_schedule": "fixed"},
    {"normalize_values": False, "normalize_advantages": False, "activation": "tanh"},
    {"noise_rho": 0.5, "lr_schedule": "fixed"},
])
def test_other_options_trace(override):
    """Every schedule/option combination traces (lowering only: no compile, fast)."""
    fns = make_train(tiny_cfg(num_updates=2, ppo={**TINY["ppo"], **override}), PointMass())
    fns.train_chunk.lower(fns.abstract_state)


PPO_REFERENCE = {  # tests/data/ppo_two_updates.npz: two updates of the PPO before its steps
    # became top-level functions (iid noise; AR(1) noise with the adaptive lr and value norm)
    "iid": {},
    "ar1_adaptive": {"ppo": {**TINY["ppo"], "noise_rho": 0.5, "lr_schedule": "adaptive",
                             "normalize_values": True}},
}


@pytest.mark.parametrize("variant", sorted(PPO_REFERENCE))
def test_two_updates_keep_their_numbers(variant):
    """The PPO step as named functions computes what the closure it replaced computed:
    parameters and every metric after two updates of the toy env, to float32 rounding."""
    ref = np.load(os.path.join(os.path.dirname(__file__), "data", "ppo_two_updates.npz"))
    cfg = from_dict({**TINY, "num_updates": 2, **PPO_REFERENCE[variant]})
    fns = make_train(cfg, PointMass())
    ts, metrics = fns.train_chunk(fns.init(jax.random.PRNGKey(0)))
    leaves = jax.tree.leaves(ts.params)
    assert len(leaves) == len([k for k in ref if k.startswith(f"{variant}/param")])
    for i, leaf in enumerate(leaves):
        np.testing.assert_allclose(leaf, ref[f"{variant}/param{i}"], rtol=1e-4, atol=1e-6)
    names = {k.split("/metric/", 1)[1] for k in ref if k.startswith(f"{variant}/metric/")}
    assert names == set(metrics), names ^ set(metrics)
    for k in names:
        np.testing.assert_allclose(metrics[k], ref[f"{variant}/metric/{k}"], rtol=1e-4,
                                   atol=1e-6, err_msg=k)


def test_a_shipped_train_state_restores_its_signals(tmp_path):
    """Checkpoints hold the batch signals packed as one array under ``reg_scale``
    (``Signals.pack``): the shipped roll-90 train state, written so, restores its rho and
    mean episode step as ``Signals``, which a checkpoint would store as the same array."""
    import json
    import shutil

    from dnpr.config import from_dict
    from dnpr.envs import make
    from dnpr.evalfile import SHIPPED_POLICY
    from dnpr.training.checkpoints import _checkpointed, restore_checkpoint, saved_config

    src = os.path.join(SHIPPED_POLICY, "roll-90", "train_state")
    shutil.copytree(src, tmp_path / "checkpoints")
    cfg = from_dict(saved_config(str(tmp_path)))
    assert cfg.env.reward.variant == "authors" and cfg.env.reward.signals == "batch"
    ts = restore_checkpoint(str(tmp_path), cfg, make_train(cfg, make(cfg.env)))
    assert ts.signals.scale.shape == () and ts.signals.mean_step.shape == ()
    assert 0.0 < float(ts.signals.scale) < 1.0 and 0.0 < float(ts.signals.mean_step) <= 96.0
    stored = _checkpointed(ts, cfg)
    assert "signals" not in stored
    np.testing.assert_array_equal(stored["reg_scale"], [ts.signals.scale, ts.signals.mean_step])
    meta = json.loads((tmp_path / "checkpoints" / str(int(ts.update)) / "state" / "_METADATA")
                      .read_text())["tree_metadata"]
    assert "('reg_scale',)" in meta
