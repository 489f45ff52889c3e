"""Ship a trained run as a single policy (``ship``), or a bank of them (``ship_bank``,
the default that ``dnpr.plan`` uses: ``checkpoints/bank``).

    python -m dnpr ship RUN_DIR --eval EVAL.json --dest DIR
    python -m dnpr ship --route TARGET=RUN|chain|legs:T1,T2,... --dest DIR [--eval EVAL.json]

RUN_DIR is a training run directory (``policy/``, ``checkpoints/``, ``metrics.csv``) and
EVAL.json what ``python -m dnpr eval --checkpoint RUN_DIR/policy --json EVAL.json`` wrote
for it (``--n 4096`` on the GPU). Before anything is written it checks that the
evaluation is of this run's arrays (their fingerprint), that the latest checkpoint is the
update the policy was exported at, and that its config is the policy's. The destination
then holds, replaced as a whole (a half-shipped directory is never left behind):
policy.json, arrays.npz, config.yaml, metrics.csv, curves.png (Fig. 3), the evaluation as
``eval_<cpu|gpu>_n<N>_seed<S>.json`` and the orbax train state of the latest update under
``train_state/<update>`` (what ``scripts/device.sh train --from DIR`` continues).
``tests/test_shipped_policy.py`` and ``tests/test_train_reorient.py`` read what they check
from these files, so shipping needs no test edits; the README's account of the shipped
policy and BUILD_NOTES.md are the shipper's to update.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile

import yaml

from dnpr import targets
from dnpr.agents.policy import fingerprint, load_policy
from dnpr.config import flatten, from_dict, to_dict
from dnpr.evalfile import bar_verdict, eval_file_name, read_eval, write_eval
from dnpr.planning.policies import (BANK_FILE, BANK_FORMAT, LOW_FRICTION, compose,
                                    fingerprint_routes, low_legs)
from dnpr.plots import plot_curves, read_metrics
from dnpr.training import latest_checkpoint, saved_config


def ship(run_dir: str, eval_json: str, dest: str) -> dict:
    """Check the run against its evaluation, then replace ``dest`` with it -> the evaluation."""
    _check_dest(dest, [run_dir])
    policy, cfg = load_policy(os.path.join(run_dir, "policy"))
    result = read_eval(eval_json)
    about = result["policy"]
    if about["fingerprint"] != fingerprint(policy):
        raise ValueError(f"{eval_json} evaluated arrays {about['fingerprint']}, but "
                         f"{run_dir}/policy holds {fingerprint(policy)}: evaluate this run")
    step, ckpt = latest_checkpoint(run_dir)
    metrics = os.path.join(run_dir, "metrics.csv")
    try:
        last = int(read_metrics(metrics)["update"][-1])
    except ValueError:
        raise ValueError(f"{metrics} has no rows: the run finished no update") from None
    if last != step:
        raise ValueError(f"{metrics} ends at update {last}, the latest checkpoint is {step}")
    a, b = flatten(to_dict(from_dict(saved_config(run_dir)))), flatten(to_dict(cfg))
    differ = [f"{k}: {a.get(k)!r} vs {b.get(k)!r}" for k in sorted(set(a) | set(b))
              if a.get(k) != b.get(k)]
    if differ:  # e.g. a resumed chunk stopped before its first update: no new checkpoint
        raise ValueError(f"{ckpt}'s config differs from {run_dir}/policy's ("
                         + "; ".join(differ) + ")")

    with _replaced_whole(dest) as stage:
        for name in ("policy.json", "arrays.npz"):
            shutil.copy2(os.path.join(run_dir, "policy", name), stage)
        with open(os.path.join(stage, "config.yaml"), "w") as f:
            yaml.safe_dump(to_dict(cfg), f, sort_keys=False)
        shutil.copy2(metrics, stage)
        plot_curves(stage, os.path.join(stage, "curves.png"))
        shutil.copytree(ckpt, os.path.join(stage, "train_state", str(step)))
        write_eval(os.path.join(stage, eval_file_name(result)), result)
    return result  # (what was read from dest before is not served again: policies._stamp)


def dest_problem(dest: str) -> str | None:
    """Why ``dest`` may not be replaced by a shipped policy or bank, or None. Only a
    directory that is a dnpr policy export (``policy.json``) or bank (``bank.json``), an
    empty directory, or a path that does not exist yet (in an existing directory) may be:
    anything else is a user's and is never touched."""
    if not dest or not dest.strip():
        return "--dest is empty: name the directory to write (a new one, or a policy or bank)"
    full = os.path.abspath(dest)
    here = os.path.realpath(os.getcwd())
    if here == os.path.realpath(full) or here.startswith(os.path.realpath(full) + os.sep):
        return (f"--dest {dest} is the working directory or holds it: run ship from "
                "elsewhere, or name another directory")
    if os.path.islink(full) or (os.path.exists(full) and not os.path.isdir(full)):
        return (f"--dest {dest} is a file, not a policy or bank directory: it is left as it "
                "is; name a new directory")
    if os.path.isdir(full):
        held = sorted(os.listdir(full))
        if held and not any(os.path.isfile(os.path.join(full, f))
                            for f in ("policy.json", "bank.json")):
            return (f"--dest {dest} holds {', '.join(held[:3])}{', ...' if len(held) > 3 else ''}"
                    ", not a dnpr policy (policy.json) or bank (bank.json): it is left as it "
                    "is; name a new directory")
        return None
    if not os.path.isdir(os.path.dirname(full)):
        return f"--dest {dest}: its directory {os.path.dirname(full)} does not exist"
    return None


def _check_dest(dest: str, sources=()):
    """``dest_problem``, and no training run among ``sources`` inside ``dest`` (replacing
    ``dest`` would delete it; a bank's own member exports are copied before and may be)."""
    problem = dest_problem(dest)
    if problem is None:
        inside = [r for r in sources if not _planned_by_others(r)
                  and os.path.realpath(r).startswith(os.path.realpath(dest) + os.sep)
                  and os.path.isdir(os.path.join(r, "checkpoints"))]
        if inside:
            problem = (f"--dest {dest} holds the training run {inside[0]}, which replacing it "
                       "would delete: name another directory")
    if problem is not None:
        raise ValueError(problem)


@contextlib.contextmanager
def _replaced_whole(dest: str):
    """A fresh staging directory to fill; on leaving, it replaces ``dest`` as a whole (a
    half-shipped directory is never left behind; on an error, ``dest`` stays as it was).
    The staging and the replaced copies are new hidden directories beside ``dest``, so no
    other path is touched; the replaced one goes only once the new one is in place."""
    dest = os.path.abspath(dest)
    parent, name = os.path.split(dest)
    stage = tempfile.mkdtemp(prefix=f".{name}.shipping-", dir=parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(stage, 0o777 & ~umask)  # as a directory made by hand (mkdtemp's is private)
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    old = None
    try:
        if os.path.exists(dest):
            old = tempfile.mkdtemp(prefix=f".{name}.replaced-", dir=parent)
            os.replace(dest, os.path.join(old, name))
        os.replace(stage, dest)
    except BaseException:  # the swap itself failed: put the old one back
        if old is not None and not os.path.exists(dest) and os.path.exists(os.path.join(old, name)):
            os.replace(os.path.join(old, name), dest)
        shutil.rmtree(stage, ignore_errors=True)
        raise
    finally:  # no junk beside dest either way
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


LEGS_PREFIX = "legs:"
"""A route source ``legs:yaw+90,pitch-90,...``: the target composed of those targets' plans."""


def _planned_by_others(source: str) -> bool:
    return source == "chain" or source.startswith(LEGS_PREFIX)


def _export_of(run: str) -> str:
    """A training run's policy export (RUN/policy), or ``run`` itself where it is one (a
    shipped policy, a bank's member)."""
    sub = os.path.join(run, "policy")
    return sub if os.path.isfile(os.path.join(sub, "policy.json")) else run


LOW_MARK = ":mu<"
"""A route key ``TARGET:mu<X``: the route of that target's boxes modelled with friction
under X (``policies.LOW_FRICTION``); its source is a run, ``chain`` or ``legs:...``, whose
half turn or legs then take their own low-friction routes where they have them."""


LOW_SUB = "-low-friction"
"""The suffix of the subdirectory of a run that only plans boxes of low-friction routes."""


def _legs(source: str) -> list[str]:
    """The targets a ``legs:T1,T2,...`` source names."""
    return [x.strip() for x in source[len(LEGS_PREFIX):].split(",")]


def split_low(routes: dict) -> tuple[dict, dict]:
    """Route sources {key: source} -> ({target: source}, {target: (threshold, source)} of
    the ``LOW_MARK`` keys); a bad key or threshold raises ValueError naming it."""
    main, low = {}, {}
    for key, source in routes.items():
        if LOW_MARK not in key:
            main[key] = source
            continue
        name, below = key.split(LOW_MARK, 1)
        try:
            b = float(below)
        except ValueError:
            b = float("nan")
        if not 0 < b <= 1:
            raise ValueError(f"{key}: the friction under which boxes take this route must be "
                             f"in (0, 1], got {below!r}")
        if name not in targets.TARGETS:
            raise ValueError(f"{key}: {name!r} is not a target ({', '.join(targets.TARGETS)})")
        low[name] = (b, source)
    return main, low


def ship_bank(routes: dict, dest: str, eval_json: str | None = None) -> dict | None:
    """Write a bank (``dnpr.planning.policies``) to ``dest``, replacing it whole: ``routes``
    maps each of the six targets to a training run directory (or a policy export: a
    shipped policy, another bank's member), to ``"chain"`` for a 180-degree target made as
    two of its half turn's plans, or to ``"legs:T1,T2,..."`` for a target composed of
    those targets' plans (``policies.compose``); a key ``TARGET:mu<X`` names the route
    (a run, ``chain`` or legs) of that target's boxes modelled with friction under X (a
    chained or composed one plans its half turn or legs by their own low-friction routes
    where they have them, with the same threshold: ``policies.low_legs``). Each run's
    export, config,
    metrics and curves (and the train state an export carries, which training continues)
    go in a subdirectory named after the first target it plans. ``dest`` is a new or empty
    directory, or a policy or bank (``dest_problem``); nothing else is replaced. With
    ``eval_json`` (``dnpr eval --checkpoint`` of the bank as written, ``--json``), the
    evaluation is checked to be of these routes and shipped beside ``bank.json``; returns
    it (None without one)."""
    _check_dest(dest, list(routes.values()))
    routes, lows = split_low(routes)
    if set(routes) != set(targets.TARGETS):
        raise ValueError(f"a bank names a route for each of the six targets {list(targets.TARGETS)}"
                         f"; got {sorted(routes)}")
    runs, entries, files = {}, {}, {}

    def direct(name, run, half=None, sub=None):  # (entry, file entry) of a run or chain
        chain = run == "chain"  # route; half: the half turn's run (default its main route)
        if chain:
            if name not in targets.HALF_TURNS:
                raise ValueError(f"{name}: only {', '.join(targets.HALF_TURNS)} can be chained")
            run = half or routes[targets.HALF_TURNS[name]]
            if _planned_by_others(run):
                raise ValueError(f"{name}: its half turn {targets.HALF_TURNS[name]} needs a run")
        sub = runs.setdefault(os.path.abspath(run), sub or name)
        policy, cfg = load_policy(_export_of(run))
        if chain and cfg.env.targets_frame != "tray":
            raise ValueError(f"{name}: chaining needs a run with tray-relative targets")
        return (policy, cfg, chain), {"policy": sub, **({"chain": True} if chain else {})}

    for name in targets.TARGETS:
        if not routes[name].startswith(LEGS_PREFIX):
            entries[name], files[name] = direct(name, routes[name])
    for name in targets.TARGETS:
        if routes[name].startswith(LEGS_PREFIX):
            legs = _legs(routes[name])
            entries[name] = compose(name, legs, entries)  # each leg planned by a run
            files[name] = {"legs": legs}
    entries = {n: entries[n] for n in targets.TARGETS}
    files = {n: files[n] for n in targets.TARGETS}
    low = {}  # runs first, then the chains and legs that plan by them
    for name, (below, run) in sorted(lows.items(), key=lambda x: _planned_by_others(x[1][1])):
        if run.startswith(LEGS_PREFIX):
            legs = _legs(run)
            entry = compose(name, legs, low_legs(name, below, legs, entries, low))
            where = {"legs": legs}
        else:
            half = targets.HALF_TURNS.get(name) if run == "chain" else None
            if half in low:
                low_legs(name, below, [half], entries, low)  # one threshold for both
            entry, where = direct(name, run, half=lows[half][1] if half in low else None,
                                  sub=f"{name}{LOW_SUB}")
        low[name] = (below, entry)
        files[name] = {**files[name], LOW_FRICTION: {"below": below, **where}}
    result = None
    if eval_json is not None:
        result = read_eval(eval_json)
        if result["policy"]["fingerprint"] != fingerprint_routes(entries, low):
            raise ValueError(f"{eval_json} evaluated {result['policy']['fingerprint']}, not "
                             "this bank's routes: evaluate the bank as written")
    with _replaced_whole(dest) as stage:
        for run, sub in runs.items():
            out = os.path.join(stage, sub)
            os.makedirs(out)
            for f in ("policy.json", "arrays.npz"):
                shutil.copy2(os.path.join(_export_of(run), f), out)
            with open(os.path.join(out, "config.yaml"), "w") as f:
                yaml.safe_dump(to_dict(load_policy(_export_of(run))[1]), f, sort_keys=False)
            if os.path.exists(os.path.join(run, "metrics.csv")):
                shutil.copy2(os.path.join(run, "metrics.csv"), out)
                plot_curves(out, os.path.join(out, "curves.png"))
            if os.path.isdir(os.path.join(run, "train_state")):  # an export that carries it
                shutil.copytree(os.path.join(run, "train_state"), os.path.join(out, "train_state"))
            elif os.path.isdir(os.path.join(run, "checkpoints")):  # a training run: its latest
                step, ckpt = latest_checkpoint(run)
                shutil.copytree(ckpt, os.path.join(out, "train_state", str(step)))
        with open(os.path.join(stage, BANK_FILE), "w") as f:
            json.dump({"format": BANK_FORMAT, "targets": files}, f, indent=1)
        if result is not None:
            write_eval(os.path.join(stage, eval_file_name(result)), result)
    return result  # (a bank read before from dest is not served again: policies._stamp)


def report(result: dict) -> str:
    per = {n: v["success"] for n, v in result["mean"]["per_target"].items()}
    mean = result["mean"]["success_mean_over_targets"]
    lines = [f"{n:>10} {s:6.3f}" for n, s in per.items()]
    lines.append(f"{'average':>10} {mean:6.3f}  ({bar_verdict(result)})")
    return "\n".join(lines)
