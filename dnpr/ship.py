"""Ship a trained run as the policy ``dnpr.plan`` uses by default (``checkpoints/reorient``).

    python -m dnpr ship RUN_DIR --eval EVAL.json [--dest checkpoints/reorient]

RUN_DIR is a training run directory (``policy/``, ``checkpoints/``, ``metrics.csv``) and
EVAL.json what ``python -m dnpr eval --checkpoint RUN_DIR/policy --json EVAL.json`` wrote
for it (issue 4: ``--n 4096`` on the GPU). Before anything is written it checks that the
evaluation is of this run's arrays (their fingerprint), that the latest checkpoint is the
update the policy was exported at, and that its config is the policy's. The destination
then holds, replaced as a whole (a half-shipped directory is never left behind):
policy.json, arrays.npz, config.yaml, metrics.csv, curves.png (Fig. 3), the evaluation as
``eval_<cpu|gpu>_n<N>_seed<S>.json`` and the orbax train state of the latest update under
``train_state/<update>`` (what ``scripts/device_train.sh --from-shipped`` continues).
``tests/test_shipped_policy.py`` and ``tests/test_train_reorient.py`` read what they check
from these files, so shipping needs no test edits; the README's account of the shipped
policy and BUILD_NOTES.md are the shipper's to update.
"""

from __future__ import annotations

import csv
import os
import shutil

import yaml

from dnpr.evalfile import BAR_MEAN, BAR_MIN, SHIPPED_POLICY, eval_file_name, read_eval, write_eval


def ship(run_dir: str, eval_json: str, dest: str) -> dict:
    """Check the run against its evaluation, then replace ``dest`` with it -> the evaluation."""
    from dnpr.agents.policy import fingerprint, load_policy
    from dnpr.config import flatten, from_dict, to_dict
    from dnpr.plots import plot_curves
    from dnpr.train import latest_checkpoint, saved_config

    policy, cfg = load_policy(os.path.join(run_dir, "policy"))
    result = read_eval(eval_json)
    about = result["policy"]
    if about["fingerprint"] != fingerprint(policy):
        raise ValueError(f"{eval_json} evaluated arrays {about['fingerprint']}, but "
                         f"{run_dir}/policy holds {fingerprint(policy)}: evaluate this run")
    step, ckpt = latest_checkpoint(run_dir)
    metrics = os.path.join(run_dir, "metrics.csv")
    with open(metrics) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{metrics} has no rows: the run finished no update")
    if int(rows[-1]["update"]) != step:
        raise ValueError(f"{metrics} ends at update {rows[-1]['update']}, the latest "
                         f"checkpoint is {step}")
    a, b = flatten(to_dict(from_dict(saved_config(run_dir)))), flatten(to_dict(cfg))
    differ = [f"{k}: {a.get(k)!r} vs {b.get(k)!r}" for k in sorted(set(a) | set(b))
              if a.get(k) != b.get(k)]
    if differ:  # e.g. a resumed chunk stopped before its first update: no new checkpoint
        raise ValueError(f"{ckpt}'s config differs from {run_dir}/policy's ("
                         + "; ".join(differ) + ")")

    dest = os.path.abspath(dest)
    stage, old = dest + ".shipping", dest + ".replaced"
    for d in (stage, old):
        shutil.rmtree(d, ignore_errors=True)
    os.makedirs(stage)
    for name in ("policy.json", "arrays.npz"):
        shutil.copy2(os.path.join(run_dir, "policy", name), stage)
    with open(os.path.join(stage, "config.yaml"), "w") as f:
        yaml.safe_dump(to_dict(cfg), f, sort_keys=False)
    shutil.copy2(metrics, stage)
    plot_curves(stage, os.path.join(stage, "curves.png"))
    shutil.copytree(ckpt, os.path.join(stage, "train_state", str(step)))
    write_eval(os.path.join(stage, eval_file_name(result)), result)
    if os.path.exists(dest):
        os.replace(dest, old)
    os.replace(stage, dest)
    shutil.rmtree(old, ignore_errors=True)
    return result


def report(result: dict) -> str:
    per = {n: v["success"] for n, v in result["mean"]["per_target"].items()}
    mean = result["mean"]["success_mean_over_targets"]
    ok = mean >= BAR_MEAN and min(per.values()) >= BAR_MIN
    lines = [f"{n:>10} {s:6.3f}" for n, s in per.items()]
    lines.append(f"{'average':>10} {mean:6.3f}  (issue 4's bar: >= {BAR_MEAN} on average, none "
                 f"< {BAR_MIN}: {'met' if ok else 'NOT met'})")
    return "\n".join(lines)


def main(argv=None):
    from dnpr import console

    ap = console.parser("dnpr ship", "Ship a trained run as the policy dnpr.plan uses by "
                        "default, after checking that the evaluation is of its arrays, the "
                        "latest checkpoint is the exported update and the configs agree.")
    ap.add_argument("run_dir", help="training run directory (policy/, checkpoints/, metrics.csv)")
    ap.add_argument("--eval", required=True, help="dnpr eval --json output for RUN_DIR/policy")
    ap.add_argument("--dest", default=SHIPPED_POLICY,
                    help="the directory to replace with the shipped policy")
    args = ap.parse_args(argv)
    from dnpr.agents.policy import PolicyLoadError
    from dnpr.train import CheckpointError

    try:
        result = ship(args.run_dir, args.eval, args.dest)
    except (ValueError, FileNotFoundError, PolicyLoadError, CheckpointError) as e:
        raise SystemExit(f"dnpr ship: {e}") from None
    print(f"shipped {args.run_dir} -> {args.dest} (evaluated on {result['policy']['device']}, "
          f"n {result['mean']['n']}):\n{report(result)}\n"
          "left to the shipper: the README's account of the shipped policy, BUILD_NOTES.md, "
          "and `python -m pytest tests/test_shipped_policy.py tests/test_train_reorient.py`")
