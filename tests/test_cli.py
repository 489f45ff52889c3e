"""The command line as a user meets it: exit statuses, refusals before any work, help text,
progress on stderr, readable results. No test here compiles MJX: the planner and the
simulator are replaced by stand-ins where a command would reach them."""

import importlib
import argparse
import os
import collections
import subprocess
import sys
import zipfile

import numpy as np
import pytest

import dnpr
from dnpr.evalfile import LEGACY_POLICY, SHIPPED_POLICY as SHIPPED
from dnpr import cli, console
from dnpr.planning.policies import shipped_env_config
from dnpr.planning.simulate import Outcome

BOX = dnpr.ObjectModel((0.1, 0.08, 0.06), 0.2, 0.5, 0.2)
PLAN_ARGS = ["plan", "--size", "0.1", "0.08", "0.06", "--mass", "0.2", "--friction", "0.5",
             "--target", "yaw-90"]
T = 4


def _plan(qdd=0.1, start=None):
    """A short plan from the shipped env's home (q5 0), or from ``start``."""
    qdd = np.full((T, 6), qdd)
    qd = np.vstack([np.zeros(6), np.cumsum(qdd * 0.05, 0)])
    start = np.asarray(shipped_env_config().home) if start is None else start
    q = start + np.vstack([np.zeros(6), np.cumsum(qd[:-1] * 0.05, 0)])
    return dnpr.Plan(qdd, q, qd, BOX, "yaw-90")


def _outcome(success, shape=()):
    full = lambda a: np.broadcast_to(np.asarray(a), shape + np.shape(a)).copy()
    q = np.outer(np.arange(T + 1), np.full(6, 0.01))  # 0.01 rad per 50 ms step: 0.2 rad/s
    return Outcome(success=full(success), ori_error=full(np.radians(3.21)), distance=full(0.012),
                   score=full(0.9), box_pos=full(np.zeros((T + 1, 3))),
                   box_rot=full(np.tile(np.eye(3), (T + 1, 1, 1))),
                   tray_pos=full(np.zeros((T + 1, 3))),
                   tray_rot=full(np.tile(np.eye(3), (T + 1, 1, 1))), q=full(q),
                   terminated=full(False), target=full(np.int32(4)), dt=0.05)


@pytest.fixture(autouse=True)
def loud():
    yield
    console.set_quiet(False)  # a --quiet command leaves the flag set in this process


def _no_work(*_, **__):
    raise AssertionError("the command started its work before refusing")


@pytest.fixture
def stand_ins(monkeypatch, tmp_path):
    """dnpr.plan / dnpr.simulate / the replay writer replaced; returns the simulated
    outcome's holder (set ["success"])."""
    state = {"success": True}
    monkeypatch.setattr(dnpr, "plan", lambda *a, **k: _plan())
    monkeypatch.setattr(dnpr, "simulate", lambda p: _outcome(state["success"]))
    from dnpr import viewer

    def save_html(source, path, fps=60):
        open(path, "w").write("replay")
        return path

    monkeypatch.setattr(viewer, "save_html", save_html)
    return state


def _exit(argv, capsys):
    """(status, stderr) of ``dnpr ARGV`` run in this process."""
    try:
        status = cli.main(argv)
    except SystemExit as e:
        status = e.code
    return status, capsys.readouterr().err


@pytest.mark.parametrize("argv, flag", [
    (PLAN_ARGS + ["--out", "{missing}/p.npz"], "--out"),
    (PLAN_ARGS + ["--csv", "{missing}/s.csv"], "--csv"),
    (PLAN_ARGS + ["--html", "{missing}/r.html"], "--html"),
    (PLAN_ARGS + ["--csv", "{tmp}"], "--csv"),
    (["replay", "{plan}", "--html", "{missing}/r.html"], "--html"),
    (["replay", "{plan}", "--joints", "{missing}/j.png"], "--joints"),
    (["replay", "{plan}", "--ori", "{missing}/o.png"], "--ori"),
    (["sweep", "--png", "{missing}/s.png"], "--png"),
    (["eval", "--json", "{missing}/e.json"], "--json"),
    (["sysid", "excite", "{missing}/e.csv"], "OUT"),
    (["sysid", "slide", "{missing}/s.csv"], "OUT"),
    (["sysid", "synth-log", "{missing}/l.csv"], "OUT"),
    (["sysid", "synth-obs", "{missing}/o.npz"], "OUT"),
])
def test_output_paths_are_checked_before_any_work(argv, flag, tmp_path, monkeypatch, capsys):
    """A path that cannot be written is one line naming the flag and the path, status 2,
    before any planning, simulation, evaluation or identification."""
    from dnpr.planning import api, policies
    from dnpr.sysid import arm, motions

    for module, name in ((dnpr, "plan"), (dnpr, "simulate"), (dnpr, "sweep"), (api, "Plan"),
                         (policies, "load_bank"), (motions, "excitation"),
                         (motions, "slide_motion"), (arm, "synthesize_log")):
        monkeypatch.setattr(module, name, _no_work)
    subs = {"missing": str(tmp_path / "missing_dir"), "tmp": str(tmp_path),
            "plan": str(tmp_path / "p.npz")}
    status, err = _exit([a.format(**subs) for a in argv], capsys)
    assert status == console.EXIT_BAD_INPUT, err
    path = next(a.format(**subs) for a in argv if a.startswith("{") and a != "{plan}")
    assert f"{flag} {path}:" in err.splitlines()[-1], err
    assert "Traceback" not in err


def test_replay_needs_meshcat_said_before_work(monkeypatch, tmp_path, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "meshcat" else real(name, *a))
    monkeypatch.setattr(dnpr, "plan", _no_work)
    status, err = _exit(PLAN_ARGS + ["--html", str(tmp_path / "r.html")], capsys)
    assert status == 2 and 'pip install -e ".[viewer]"' in err, err


@pytest.mark.parametrize("success, status", [(True, 0), (False, 1)])
def test_plan_simulate_exit_status(success, status, stand_ins, tmp_path, capsys):
    stand_ins["success"] = success
    html = tmp_path / "r.html"
    got, err = _exit(PLAN_ARGS + ["--simulate", "--html", str(html)], capsys)
    assert got == status, err
    assert html.is_file()  # written whether or not the plan succeeded
    assert ("the plan failed in simulation" in err) == (not success)
    assert _exit(PLAN_ARGS, capsys)[0] == 0  # not simulated: planned is success


def test_plan_over_a_limit_exits_1(stand_ins, monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(dnpr, "plan", lambda *a, **k: _plan(qdd=400.0))
    status, err = _exit(PLAN_ARGS + ["--csv", str(tmp_path / "s.csv")], capsys)
    assert status == 1 and "limit" in err, err
    assert _exit(PLAN_ARGS + ["--csv", str(tmp_path / "s.csv"), "--override-limits"],
                 capsys)[0] == 0


@pytest.mark.parametrize("success, flags, status", [
    (True, [], 0), (False, [], 1), (False, ["--no-simulate"], 0)])
def test_replay_exit_status(success, flags, status, stand_ins, tmp_path, capsys):
    stand_ins["success"] = success
    path = _plan().save(str(tmp_path / "p.npz"))
    got, err = _exit(["replay", path, "--html", str(tmp_path / "r.html"), *flags], capsys)
    assert got == status, err
    assert (tmp_path / "r.html").is_file()


def test_replay_names_a_file_that_is_not_a_plan(tmp_path, capsys):
    text = tmp_path / "notes.npz"
    text.write_text("not numpy at all\n")
    npy = tmp_path / "array.npz"
    with open(npy, "wb") as f:
        np.save(f, np.zeros(3))
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    for path, said in ((text, "is not a dnpr plan: not an .npz archive"),
                       (npy, "is not a dnpr plan: not an .npz archive"),
                       (other, "is not a dnpr plan (no dnpr-plan-1 format tag)"),
                       (tmp_path, "is a directory, not a dnpr plan")):
        status, err = _exit(["replay", str(path), "--html", str(tmp_path / "r.html")], capsys)
        assert status == 2 and said in err and "allow_pickle" not in err, err
    assert zipfile.is_zipfile(other)


def test_eval_bad_input_exits_2(capsys):
    assert _exit(["eval", "--n", "0"], capsys)[0] == 2


def test_plan_and_outcome_repr_is_one_short_line():
    p, o = _plan(), _outcome(False)
    for text in (repr(p), repr(o)):
        assert "\n" not in text and len(text) < 320, text
    assert repr(p).startswith("Plan(yaw-90, 0.20 s = 4 x 50 ms") and "peak joint speed" in repr(p)
    assert repr(o).startswith("Outcome(yaw-90: failure, final orientation error 3.2 deg, "
                              "d_p 0.012 m, not dropped, 0.20 s, peak joint speed 0.20 rad/s")
    assert o.box_pos.shape == (T + 1, 3) and p.qdd.shape == (T, 6)  # one attribute away
    many = repr(_outcome(True, (3,)))
    assert "3 runs [3]: 3 succeeded, 0 dropped" in many and "\n" not in many
    import jax

    jax.jit(lambda x: (repr(x), x.score)[1])(_outcome(True))  # repr of a traced Outcome


def test_save_returns_the_file_numpy_writes(tmp_path):
    path = _plan().save(str(tmp_path / "plan"))
    assert path.endswith("plan.npz") and dnpr.Plan.load(path).target == "yaw-90"


def _parsers(monkeypatch, capsys):
    """Every command's ArgumentParser, caught at its parse call (nothing runs)."""
    class Caught(Exception):
        pass

    def catch(self, *a, **k):
        raise Caught(self)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", catch)
    monkeypatch.setattr(argparse.ArgumentParser, "parse_intermixed_args", catch)
    from dnpr.cli.sysid import COMMANDS as SYSID

    found = {}
    commands = [[c] for c in cli.COMMANDS if c != "sysid"]
    for argv in commands + [["sysid", c] for c in SYSID]:
        with pytest.raises(Caught) as e:
            cli.main(argv)
        found[" ".join(argv)] = e.value.args[0]
    return found


def test_every_option_says_what_it_does_and_its_default(monkeypatch, capsys):
    found = _parsers(monkeypatch, capsys)
    assert len(found) == len(cli.COMMANDS) - 1 + 6
    for name, ap in found.items():
        text = ap.format_help()
        assert "``" not in text and ap.description, name
        fmt = ap._get_formatter()
        for action in ap._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{name} {action.dest}: no help text"
            shown = fmt._get_help_string(action)
            if action.default is not None and action.default is not False and action.option_strings:
                assert "default" in shown, f"{name} {action.dest}: default not said"


def test_top_level_help_lists_each_command():
    run = lambda *a: subprocess.run([sys.executable, "-m", "dnpr", *a], capture_output=True,
                                    text=True, timeout=120)
    h = run("--help")
    assert h.returncode == 0
    for name, (_, text) in cli.COMMANDS.items():
        assert f"  {name}" in h.stdout and text in h.stdout
    assert "exit status:" in h.stdout
    bad = run("nonsense")
    assert bad.returncode == 2 and "unknown command 'nonsense'" in bad.stderr
    assert run().returncode == 2


def test_exit_codes_in_the_readme():
    import pathlib

    readme = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
    section = readme.split("## Command line: exit codes and progress")[1].split("\n## ")[0]
    for code, _ in console.EXIT_CODES:
        assert f"`{code}`" in section


def test_friction_takes_one_value(stand_ins, capsys):
    assert _exit(PLAN_ARGS, capsys)[0] == 0
    status, err = _exit(PLAN_ARGS[:-2] + ["--friction", "0.5", "0.4", "--target", "yaw-90"],
                        capsys)
    assert status == 2 and "0.4" in err


@pytest.mark.parametrize("quiet", [False, True])
def test_stage_lines_on_stderr_and_quiet(quiet, stand_ins, capsys):
    status, err = _exit(PLAN_ARGS + ["--simulate"] + (["--quiet"] if quiet else []), capsys)
    assert status == 0
    assert ("compiling the simulation, first call only" in err) != quiet, err
    assert ("compiling the planner, first call only" in err) != quiet, err


def test_train_refuses_a_directory_holding_a_run(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("update,env_steps,wall_time\n1,64,0.5\n2,128,0.9\n")
    status, err = _exit(["train", "--env", "toy", "--run-dir", str(run), "--no-progress"],
                        capsys)
    assert status == 2
    assert (f"{run} already holds a run (metrics.csv with 2 updates): continue it with "
            f"--resume {run}, or give another --run-dir") in err, err


def test_sweep_bar_counts_kinds_in_one_shape(monkeypatch, capsys):
    """One call per kind of error, each route's cases in batches of one size (one compile),
    a bar on stderr counting the kinds; the results come out per kind as before."""
    import jax.numpy as jnp

    from dnpr.planning import sweep as sw

    sim = importlib.import_module("dnpr.planning.simulate")  # the package names a function so

    sizes = []

    def fake(env, chained=False, sampled=False):
        def run(policy, model, true, keys=None):
            sizes.append(model.mass.shape[0])
            return _Success(jnp.asarray(model.mass > 0))
        return run

    monkeypatch.setattr(sim, "compiled_plan_and_simulate", fake)
    errors = {"mass": [-0.5, 0.0, 0.5], "com": [0.0], "placement": [-0.01, 0.01]}
    res = sw.sweep([BOX], ["yaw-90", "yaw+90"], errors=errors, progress=True)
    # the yaws share one route: 6, 2 and 4 cases in batches of 3 (the most errors per kind)
    assert sizes == [3] * 5
    assert {k: v["success"].tolist() for k, v in res.items()} == {
        "mass": [1.0, 1.0, 1.0], "com": [1.0], "placement": [1.0, 1.0]}
    assert "3/3" in capsys.readouterr().err


def test_fig4_draws_one_line_per_direction(tmp_path, monkeypatch):
    """plots.plot_sweeps (scripts/fig4.py's figure): one panel per kind, one line per
    labelled sweep plus the starred ground truth, a PNG file."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    from dnpr.plots import plot_sweeps

    res = lambda s: {"mass": {"errors": [-0.5, 0.0, 0.5], "success": [s, 1.0, s]},
                     "com": {"errors": [-0.01, 0.0, 0.01], "success": [0.5, 0.9, 0.4]}}
    shown = []
    real_savefig = plt.Figure.savefig

    def spy(fig, path, **kw):
        shown.append([[line.get_label() for line in ax.get_lines()] for ax in fig.axes])
        return real_savefig(fig, path, **kw)

    monkeypatch.setattr(plt.Figure, "savefig", spy)
    out = plot_sweeps({"pitch-90": res(0.2), "yaw-90": res(0.8)}, tmp_path / "f.png")
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out
    assert len(shown[0]) == 2  # two panels
    assert [n for n in shown[0][0] if not n.startswith("_")] == ["pitch-90", "ground truth",
                                                                 "yaw-90"]


class _Success:
    def __init__(self, success):
        self.success = self.terminated = success
        self.ori_error = self.distance = success.astype(float)


@pytest.mark.parametrize("quiet", [False, True])
def test_eval_bar_counts_batches(quiet, monkeypatch, capsys):
    import jax.numpy as jnp

    from dnpr.planning import evaluate as ev

    def fake(policy, env, model, true, keys=None, chained=False):
        zero = jnp.zeros_like(model.mass)
        out = collections.namedtuple("Out", "success terminated ori_error distance")
        return out(model.mass > 0, zero > 0, zero, zero)

    sim = importlib.import_module("dnpr.planning.simulate")  # the package names a function so
    monkeypatch.setattr(sim, "plan_and_simulate", fake)
    sim.compiled_plan_and_simulate.cache_clear()  # its jitted functions trace plan_and_simulate
    console.set_quiet(quiet)
    policy, cfg = dnpr.load_policy(LEGACY_POLICY)
    try:
        res = ev.evaluate(policy, cfg, n=5, seed=0, batch=2, progress=True)
    finally:  # no later test is served the fake's traces
        sim.compiled_plan_and_simulate.cache_clear()
    assert res["n"] == 5 and res["success_mean_over_targets"] == 1.0
    assert ("3/3" in capsys.readouterr().err) != quiet


@pytest.mark.parametrize("method, said", [("smoothed", "5 plans, 9 simulations in one call"),
                                          ("ad", "4/4")])
def test_sensitivity_says_what_runs(method, said, monkeypatch, capsys):
    import jax.numpy as jnp

    from dnpr.planning import sensitivity as sn

    scores = lambda policy, params, theta, u_rep, u_phy: jnp.zeros(1 + 4 * u_rep.shape[0])
    plans = lambda policy, params: (jnp.zeros((T, 6)), jnp.zeros((T + 1, 6)), jnp.zeros((T + 1, 6)))
    monkeypatch.setattr(sn, "_smoothed_scores", lambda env, steps, chained: scores)
    monkeypatch.setattr(sn, "_compiled", lambda env, steps, chained: {
        "plan": plans,
        "physics": lambda *a: jnp.float32(0.5), "replanning_ad": lambda *a: jnp.zeros(2),
        "physics_ad": lambda *a: jnp.zeros(2)})
    out = sn.sensitivity(BOX, "yaw-90", method=method, samples=2, progress=True)
    assert out["method"] == method
    assert said in capsys.readouterr().err
    sn.sensitivity(BOX, "yaw-90", method=method, samples=2)  # progress off: silent
    assert capsys.readouterr().err == ""


BAD_INPUTS = [  # (argv, the field the one line names); {tmp} is the test's directory
    (["train", "--config", "configs/smoke.yaml", "num_envs=0"], "num_envs"),
    (["train", "--config", "{tmp}/neg.yaml"], "num_envs"),
    (["train", "--config", "configs/smoke.yaml", "ppo.horizon=0"], "ppo.horizon"),
    (["train", "--config", "configs/smoke.yaml", "num_updates=-2"], "num_updates"),
    (["train", "--config", "configs/smoke.yaml", "num_updates=-1"], "num_updates"),
    (["sysid", "excite", "{tmp}/e.csv", "--duration", "-1"], "--duration"),
    (["sysid", "synth-obs", "{tmp}/o.npz", "--friction", "-0.5"], "--friction"),
    (["sysid", "slide", "{tmp}/s.csv", "--mass", "-1"], "--mass"),
    (["sysid", "excite", "{tmp}/e.csv", "--hz", "0"], "--hz"),
    (["sysid", "object", "{tmp}/text.npz"], "not an observation or motion file"),
    (PLAN_ARGS + ["--out", "{tmp}/somedir"], "--out"),
    (["ship", "{tmp}/somedir", "--eval", "{tmp}/missing.json"], "--eval"),
    (PLAN_ARGS[:-1] + ["pitch+90"], "--target"),
    (["ship", "--route", "yaw-90={tmp}/missing", "--route", "yaw-90={tmp}/somedir"],
     "--route yaw-90 is given 2 times"),
    (["sweep", "--png", "{tmp}/s.xyz"], "--png"),
    (["plan", "--size", "10", "8", "6", "--mass", "0.2", "--friction", "0.5", "--target",
      "yaw-90"], "sizes are in metres"),
    (["replay", "{tmp}/p.npz", "--fps", "0"], "--fps"),
    (["replay", "{tmp}/p.npz", "--fps", "-20"], "--fps"),
    (["train", "--config", "{tmp}/nothere.yaml"], "--config {tmp}/nothere.yaml: no such file"),  # the sweep ran, then matplotlib refused
    (["plot-curves", "{tmp}/metrics.csv", "--out", "{tmp}/c.xyz"], "--out"),
    (["plot-curves", "{tmp}/other.csv"], "not a training run's metrics.csv"),
    (["plot-curves", "{tmp}/header.csv"], "has no rows"),
    (["train", "--env", "toy", "--run-dir", "{tmp}/text.npz"], "is a file"),
    (PLAN_ARGS + ["--out", "{tmp}/same.npz", "--csv", "{tmp}/same.npz"], "--csv"),
    (PLAN_ARGS + ["--out", "{tmp}/same", "--csv", "{tmp}/same.npz"], "--csv"),
    (PLAN_ARGS + ["--out", ""], "--out"),
    (["replay", "{tmp}/p.npz", "--joints", "{tmp}/j.html"], "--joints"),
]


@pytest.mark.parametrize("argv, field", BAD_INPUTS)
def test_bad_input_is_one_line_naming_the_field_and_writes_nothing(argv, field, tmp_path,
                                                                   monkeypatch, capsys):
    """Each row (found by trying a fresh clone as a new user would): status 2, one line on
    stderr naming the field, before any work, and no file or directory written."""
    from dnpr.planning import policies

    _plan().save(str(tmp_path / "p.npz"))  # (reads the shipped bank: before it is barred)
    for module, name in ((dnpr, "plan"), (policies, "load_bank")):
        monkeypatch.setattr(module, name, _no_work)
    monkeypatch.chdir(tmp_path)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    (tmp_path / "configs").symlink_to(os.path.join(root, "configs"))
    (tmp_path / "neg.yaml").write_text("name: neg\nnum_envs: -4\n")
    (tmp_path / "text.npz").write_text("not an archive")
    (tmp_path / "somedir").mkdir()
    (tmp_path / "metrics.csv").write_text("update,env_steps\n1,64\n")
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    (tmp_path / "header.csv").write_text("update,env_steps\n")
    before = sorted(p.name for p in tmp_path.rglob("*") if "configs" not in p.parts)
    status, err = _exit([a.format(tmp=tmp_path) for a in argv], capsys)
    lines = [x for x in err.splitlines() if x.strip()]
    assert status == console.EXIT_BAD_INPUT, err
    assert len(lines) == 1 and field.format(tmp=tmp_path) in lines[0], err
    after = sorted(p.name for p in tmp_path.rglob("*") if "configs" not in p.parts)
    assert after == before, (after, before)


def test_readme_sample_output_has_the_shape_the_cli_prints():
    """The README's sample plan and outcome lines (regenerated from a real run) have the
    shape `dnpr plan --simulate` prints today: the same words, numbers and target anywhere."""
    import re

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    lines = [x.strip() for x in open(os.path.join(root, "README.md")).read().splitlines()]
    target = lambda s: re.sub(r"(pitch|roll|yaw)[-+]\d+", "T", s)  # README and _plan differ
    shape = lambda s: re.sub(r"-?\d+(\.\d+)?", "N", target(s))
    shown_plan = next(x for x in lines if x.startswith("plan for "))
    shown_outcome = next(x for x in lines if x.startswith("simulated open loop:"))
    assert shape(_plan().summary()) == shape(shown_plan)
    assert shape(f"simulated open loop: {_outcome(True).summary()}") == shape(shown_outcome)


def test_replay_of_a_plan_file_without_its_env(monkeypatch, tmp_path, capsys):
    """A plan file written before plans carried their env executes in the env whose home it
    starts at (the earlier policy's, which made such plans); one edited off every home, or
    with another step, is refused in one line before any work, with a fix to type."""
    from dnpr.agents.policy import load_policy
    from dnpr.planning import policies
    from dnpr.planning.api import execution_problem

    legacy = load_policy(LEGACY_POLICY)[1].env
    old = _plan(start=np.asarray(legacy.home))
    assert old.env is None and policies.env_of(old) == legacy
    assert execution_problem(old) is None
    assert policies.env_of(_plan()) == shipped_env_config()
    monkeypatch.setattr(dnpr, "simulate", _no_work)
    off = _plan(start=np.full(6, 0.3)).save(str(tmp_path / "off.npz"))
    coarse = dnpr.Plan(*(getattr(_plan(), k) for k in ("qdd", "q", "qd")), BOX, "yaw-90",
                       dt=0.1).save(str(tmp_path / "coarse.npz"))
    for path, said in ((off, "not at the home of its env"), (coarse, "holds 100 ms steps")):
        status, err = _exit(["replay", path, "--html", str(tmp_path / "r.html")], capsys)
        lines = [x for x in err.splitlines() if x.strip()]
        assert status == 2 and len(lines) == 1 and said in lines[0], err
        assert "dnpr plan" in lines[0] or "--no-simulate" in lines[0]
    assert not (tmp_path / "r.html").exists()


def test_eval_of_a_bank_draws_from_table1_unless_its_routes_share_ranges(monkeypatch, capsys):
    """The shipped bank's specialists trained on different q5 and object ranges: by default
    its evaluation draws every target's objects from Table I (and says so); `--ranges policy`
    (the first route's ranges for all) is refused before any work."""
    from dnpr.cli import eval as cli_eval
    from dnpr.config import RandomizationConfig
    from dnpr.planning.evaluate import OBJECT_RANGES

    seen = {}

    def stop(bank, *a, **k):
        seen["ranges"] = {n: r.cfg.env.randomization for n, r in bank.routes.items()}
        raise SystemExit(0)

    monkeypatch.setattr(cli_eval, "evaluate", stop)
    assert _exit(["eval", "--n", "4", "--mean-only"], capsys)[0] == 0
    table1 = RandomizationConfig()
    for name, r in seen["ranges"].items():
        assert all(getattr(r, f) == getattr(table1, f) for f in OBJECT_RANGES), name
    monkeypatch.setattr(cli_eval, "evaluate", _no_work)
    status, err = _exit(["eval", "--n", "4", "--ranges", "policy"], capsys)
    assert status == 2 and "trained on different object ranges" in err, err
    # an object range given with --set would be replaced by Table I's: refused, not dropped
    status, err = _exit(["eval", "--n", "4", "--set", "env.randomization.friction=[0.2,0.3]"],
                        capsys)
    assert status == 2 and "--ranges table1 replaces the object ranges" in err, err


def test_eval_prints_its_table_and_its_ranges_bar_and_writes_what_it_printed(
        monkeypatch, capsys, tmp_path):
    """`dnpr eval`'s report, its evaluation stood in by the shipped bank's committed
    real-contact one (no physics): the per-target table, the real ranges' bar judged as
    the JSON beside the bank has it, and the JSON it writes carrying the same rates."""
    import json

    from dnpr import evalfile
    from dnpr.cli import eval as cli_eval

    (path,) = [p for p in os.listdir(SHIPPED) if p.startswith("chosen_q5_real_eval_")]
    committed = evalfile.read_eval(os.path.join(SHIPPED, path))
    monkeypatch.setattr(cli_eval, "evaluate", lambda *a, **k: committed["mean"])
    out_json = tmp_path / "e.json"
    argv = ["eval", "--n", "4096", "--mean-only", "--ranges", "real", "--q5", "chosen",
            "--json", str(out_json)]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert "4096 objects (real ranges)" in text
    verdict = evalfile.bar_verdict(committed)
    assert f"mean actions against {verdict}" in text and "real ranges' bar" in verdict
    roll = committed["mean"]["per_target"]["roll-180"]["success"]
    assert "roll-180" in text and f"{roll:.3f}" in text
    back = json.loads(out_json.read_text())
    assert back["policy"]["object_ranges"] == "real" and back["policy"]["targets"] == "all"
    assert back["mean"]["success_mean_over_targets"] == pytest.approx(
        committed["mean"]["success_mean_over_targets"])


def test_a_policy_path_that_names_the_wrong_thing_says_which_is_meant(tmp_path):
    """A bank's bank.json, a policy's policy.json or a training run's directory given where
    a policy or bank directory belongs: the message names the directory meant."""
    from dnpr.agents.policy import load_policy

    with pytest.raises(FileNotFoundError, match="bank.json is a file: give the policy or bank "
                                                "directory that holds it"):
        dnpr.load_policy(os.path.join(SHIPPED, "bank.json"))
    run = tmp_path / "run"
    (run / "policy").mkdir(parents=True)
    for f in ("policy.json", "arrays.npz"):
        (run / "policy" / f).write_bytes(open(os.path.join(LEGACY_POLICY, f), "rb").read())
    with pytest.raises(FileNotFoundError, match=f"{run} is a training run directory: its "
                                                f"policy export is {run / 'policy'}"):
        load_policy(str(run))
    assert load_policy(str(run / "policy"))[0] is not None


def test_plan_csv_whose_write_fails_late_is_one_line(stand_ins, monkeypatch, tmp_path, capsys):
    """The --csv folder passes the check before planning, then the write fails (removed,
    full): one line naming --csv, exit 2, no traceback."""
    def full_disk(self, path, *a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(dnpr.Plan, "to_servoj_csv", full_disk)
    status, err = _exit(PLAN_ARGS + ["--csv", str(tmp_path / "s.csv")], capsys)
    lines = [x for x in err.splitlines() if x.strip() and "planning" not in x]
    assert status == 2 and len(lines) == 1, err
    assert "--csv" in lines[0] and "No space left on device" in lines[0] and "Traceback" not in err


def test_plot_curves_compares_runs_in_the_papers_four_panels(tmp_path, capsys):
    """Several runs (a reward and its ablations): Fig. 3's panels, one line each, and the
    table of their end values; refused without --out or with two runs of one label."""
    header = ("update,env_steps,env/is_success,env/ori_similarity,env/distance,episode_length,"
              "episode_success,episodes\n")
    for name, s in (("full", 0.8), ("no_live", 0.3)):
        (tmp_path / name).mkdir()
        rows = "".join(f"{u},{u * 64},{s},{s},0.05,{20 + u},{s / 2},10\n" for u in range(1, 13))
        (tmp_path / name / "metrics.csv").write_text(header + rows)
    out = tmp_path / "fig3.png"
    status = cli.main(["plot-curves", f"{tmp_path / 'full'}=proposed",
                       f"{tmp_path / 'no_live'}=no live", "--out", str(out)])
    printed = capsys.readouterr().out
    assert status == 0 and out.stat().st_size > 10_000
    lines = {x.split()[0]: x.split() for x in printed.splitlines() if x.split()}
    assert lines["proposed"][2] == "0.8" and lines["no"][3] == "0.3", printed
    assert lines["proposed"][-1] == "0.4", printed  # and the episodes ending in success
    for argv, said in (([str(tmp_path / "full"), str(tmp_path / "no_live")], "--out is needed"),
                       ([f"{tmp_path / 'full'}=a", f"{tmp_path / 'no_live'}=a", "--out",
                         str(tmp_path / "x.png")], "two runs have one label")):
        status, err = _exit(["plot-curves", *argv], capsys)
        assert status == 2 and said in err, err
