"""``dnpr train``: the training driver's command line (``dnpr.training`` holds the driver)."""

from __future__ import annotations

import csv
import os
import sys
from typing import Sequence

import jax

from dnpr import console
from dnpr.config import ConfigError, from_dict, load_config, packaged_configs
from dnpr.training import CheckpointError, init_distributed, latest_checkpoint, run, saved_config


def _same_dir(a: str, b: str) -> bool:
    return os.path.realpath(a) == os.path.realpath(b)


def _held_run(run_dir: str) -> str | None:
    """What says ``run_dir`` holds a run already (its latest checkpoint, or a metrics.csv
    with rows), or None (absent, empty, or a start that wrote nothing yet)."""
    try:
        return f"a checkpoint at update {latest_checkpoint(run_dir)[0]}"
    except FileNotFoundError:
        pass
    csv_path = os.path.join(run_dir, "metrics.csv")
    if os.path.isfile(csv_path):
        with open(csv_path, newline="") as f:
            rows = sum(1 for _ in csv.DictReader(f))
        if rows:
            return f"metrics.csv with {rows} updates"
    return None


def _parser():
    parser = console.parser("dnpr train", "Train the PPO policy: a progress bar, metrics.csv, "
                            "orbax checkpoints and a policy export in the run directory.")
    parser.add_argument("--config", default=None,
                        help="YAML config (if omitted: with --resume the checkpoint's own "
                             "config, else the defaults)")
    parser.add_argument("--resume", default=None, metavar="DIR",
                        help="run directory to continue from its latest checkpoint "
                             "(default: a fresh run)")
    parser.add_argument("--run-dir", default=None, metavar="DIR",
                        help="output directory, which must not hold another run (default: "
                             "the --resume directory, else runs/NAME, NAME the config's name)")
    parser.add_argument("--env", default="reorient", choices=("reorient", "toy"),
                        help="'toy' trains the PointMass task (demos, tests)")
    parser.add_argument("--no-progress", "--quiet", action="store_true", dest="no_progress",
                        help="no progress bar")
    dist = parser.add_argument_group(
        "several hosts (jax.distributed: one process per host, same command and run dir)")
    dist.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                      help="address of process 0, where the JAX coordinator listens")
    dist.add_argument("--num-processes", type=int, default=None, metavar="N",
                      help="number of processes (hosts) in the run")
    dist.add_argument("--process-id", type=int, default=None, metavar="I",
                      help="this process's index, 0..N-1 (0 writes logs and exports)")
    dist.add_argument("--distributed", action="store_true",
                      help="call jax.distributed.initialize() and let JAX detect the "
                           "cluster (Slurm, Open MPI, Kubernetes; the address also from "
                           "JAX_COORDINATOR_ADDRESS); flags given above override what it "
                           "detects")
    parser.add_argument("overrides", nargs="*", help="dotted key=value config overrides")
    return parser


def _config(parser, args):
    """(the run's config, its run directory, whether a resumed run is already complete),
    each doubt refused in one line before the env is built."""
    if args.config is not None and not os.path.exists(args.config):
        parser.error(f"--config {args.config}: no such file (the packaged configs: "
                     + ", ".join(f"configs/{n}.yaml" for n in packaged_configs()) + ")")
    done = None  # the resumed checkpoint's update
    try:
        if args.resume and args.config is None:  # continue the checkpoint's own config
            source = f"config of the checkpoint in {args.resume}"
            cfg = from_dict(saved_config(args.resume), args.overrides)
        else:
            source = args.config or "default config"
            cfg = load_config(args.config, args.overrides)
        if args.resume:  # found now, not after the env is built
            source = f"--resume {args.resume}"
            done = latest_checkpoint(args.resume)[0]
    except (ConfigError, FileNotFoundError, CheckpointError) as e:
        parser.error(str(e) if str(e).startswith(source) else f"{source}: {e}")
    run_dir = args.run_dir or args.resume or os.path.join("runs", cfg.name)
    if os.path.exists(run_dir) and not os.path.isdir(run_dir):
        parser.error(f"--run-dir {run_dir} is a file: give a directory (new or empty)")
    complete = False
    if done is not None:
        if done > cfg.num_updates:
            parser.error(f"num_updates: {cfg.num_updates} is below the checkpoint's "
                         f"{done} in {args.resume}")
        complete = done == cfg.num_updates
    held = None if args.resume and _same_dir(run_dir, args.resume) else _held_run(run_dir)
    if held:  # a second fresh run there would trip over the first one's checkpoints
        parser.error(f"{run_dir} already holds a run ({held}): continue it with --resume "
                     f"{run_dir}, or give another --run-dir")
    return cfg, run_dir, complete


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: ``train --config PATH [--resume DIR] [--run-dir DIR] [--env toy] [key=value ...]``
    ``[--coordinator HOST:PORT --num-processes N --process-id I | --distributed]``.

    Returns 0 (an exit status) after printing a one-line summary (on process 0)."""
    argv = list(argv) if argv is not None else None
    if argv and argv[0] == "train":  # accept being handed the subcommand too
        argv = argv[1:]
    parser = _parser()
    args = parser.parse_intermixed_args(argv)  # overrides may come anywhere
    try:  # before anything touches JAX
        init_distributed(args.coordinator, args.num_processes, args.process_id,
                         auto=args.distributed)
    except ValueError as e:
        parser.error(str(e))

    cfg, run_dir, complete = _config(parser, args)
    if args.env == "toy":
        from dnpr.envs.toy import PointMass

        env = PointMass()
    else:
        from dnpr.envs import make

        env = make(cfg.env)
    try:
        out = run(cfg, env, run_dir, resume=args.resume, progress=not args.no_progress)
    except (ConfigError, CheckpointError) as e:  # a refused resume: one line, no traceback
        parser.error(str(e))
    except KeyboardInterrupt:  # Ctrl-C or a time limit's SIGINT: run() saved its progress
        if jax.process_index() == 0:
            try:
                where = f"update {latest_checkpoint(run_dir)[0]}'s checkpoint"
            except (FileNotFoundError, CheckpointError):
                where = "no checkpoint"
            print(f"interrupted: {where} and the policy are in {run_dir}; continue with "
                  f"`dnpr train --resume {run_dir}`", file=sys.stderr)
        return 130
    m = out["metrics"]
    summary = ", ".join(f"{k}={m[k]:.4g}" for k in ("reward", "episode_return") if k in m)
    if jax.process_index() == 0:
        print(f"done: {out['update']} updates, {out['env_steps']} env steps, "
              f"{out['wall_time']:.1f} s -> {run_dir} ({summary})")
        if complete:
            print(f"{args.resume} was complete (update {out['update']} of num_updates="
                  f"{cfg.num_updates}): nothing trained, its policy exported again; to train "
                  f"on: `dnpr train --resume {args.resume} num_updates=N` (N > "
                  f"{out['update']})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
