"""``dnpr sysid COMMAND``: fit the simulator to the real robot (USAGE lists the commands;
``dnpr.sysid`` does the work)."""

from __future__ import annotations

import os
import sys
import time

from dnpr import console
from dnpr.console import check_outputs, refuse

USAGE = """usage: dnpr sysid COMMAND [options]   (dnpr sysid COMMAND --help for its options)

commands:
  excite OUT.csv     the joint excitation as a servoJ CSV (run it, log t, q_cmd, q, qd)
  gains LOG.csv      identify kp, kd; writes a config fragment (env: {kp, kd})
  slide OUT.csv      the forward-backward tray motion (servoJ CSV + motion .npz)
  object OBS.npz     identify the box friction (and mass) from an observed slide
  synth-log OUT.csv  a synthetic log from the simulator with hidden gains (demo, tests)
  synth-obs OUT.npz  a synthetic slide observation with a hidden friction (demo, tests)
"""
CONFIG_HELP = "training config whose env to simulate (default: the default env)"


def _progress(t0):
    return lambda line: print(f"[{time.perf_counter() - t0:6.1f} s] {line}", flush=True)


def _cfg(path):
    from dnpr.config import load_config

    return load_config(path).env


def gains(argv):
    ap = console.parser("dnpr sysid gains", "Identify joint PD gains from a tracking log "
                        "(its columns: the README, or dnpr.sysid.logs).")
    ap.add_argument("log", help="CSV with t, q_cmd_0..5, q_0..5, qd_0..5 [, qd_cmd_0..5]")
    ap.add_argument("--out", default=None, help="config fragment (default: LOG.gains.yaml)")
    ap.add_argument("--population", type=console.positive(int), default=1024,
                    help="CEM population (envs)")
    ap.add_argument("--iterations", type=console.positive(int), default=6, help="CEM iterations")
    ap.add_argument("--refine-iterations", type=console.positive(int, zero=True), default=12,
                    help="Gauss-Newton iterations")
    ap.add_argument("--duration", type=console.positive(), default=None, metavar="S",
                    help="use the first S seconds (default: the whole log)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the search")
    ap.add_argument("--config", default=None, help=CONFIG_HELP)
    args = ap.parse_args(argv)

    import jax

    from dnpr.config import ConfigError
    from dnpr.sysid.gains import identify_gains
    from dnpr.sysid.logs import LogError

    out = args.out or os.path.splitext(args.log)[0] + ".gains.yaml"
    check_outputs("dnpr sysid gains", {"--out": out})
    t0 = time.perf_counter()
    try:
        fit = identify_gains(args.log, population=args.population, iterations=args.iterations,
                             refine_iterations=args.refine_iterations,
                             key=jax.random.PRNGKey(args.seed), cfg=_cfg(args.config),
                             duration=args.duration, out=out, progress=_progress(t0))
    except (LogError, ConfigError, FileNotFoundError) as e:
        refuse("dnpr sysid gains", str(e))
    print(fit.summary())
    from dnpr.sysid.fragment import fragment_overrides

    print(f"wrote {out}; train with it: python -m dnpr train --config CFG.yaml "
          + " ".join(f"'{o}'" for o in fragment_overrides(out)))


def object_(argv):
    ap = console.parser("dnpr sysid object", "Identify a box's friction (and mass) from its "
                        "observed slide on the tray.")
    ap.add_argument("obs", help="OBS.npz (format: dnpr.sysid.observe)")
    ap.add_argument("--motion", default=None,
                    help="the motion .npz `sysid slide` wrote (default: the one in OBS.npz)")
    console.add_object_options(ap, {"size": None, "mass": None}, ("size", "mass"))
    ap.add_argument("--fit-mass", action="store_true", help="fit the mass too (poorly observable)")
    ap.add_argument("--population", type=console.positive(int), default=16,
                    help="simulations per search iteration")
    ap.add_argument("--starts", type=console.positive(int), default=2,
                    help="independent starts of the search")
    ap.add_argument("--iterations", type=console.positive(int), default=4,
                    help="search iterations per start")
    ap.add_argument("--noise", type=console.positive(), default=1e-3,
                    help="observation noise [m]")
    ap.add_argument("--method", default="smoothed", choices=("smoothed", "ad"),
                    help="derivatives: Gaussian-smoothed, or raw forward-mode AD")
    ap.add_argument("--config", default=None, help=CONFIG_HELP)
    args = ap.parse_args(argv)

    from dnpr.config import ConfigError
    from dnpr.robot.objects import ObjectModel
    from dnpr.sysid.friction import identify_object
    from dnpr.sysid.observe import ObservationError, load_motion, load_observation

    t0 = time.perf_counter()
    try:
        obs, motion, guess, extra = load_observation(args.obs)
        if args.motion:
            motion = load_motion(args.motion)
        if motion is None:
            raise ObservationError(f"{args.obs} holds no tray motion: pass --motion")
        size = args.size or (guess.size if guess else None)
        mass = args.mass or (guess.mass if guess else None)
        if size is None or mass is None:
            raise ObservationError(f"{args.obs} holds no object guess: pass --size and --mass")
        guess = ObjectModel(tuple(size), mass, guess.friction if guess else 0.5,
                            guess.restitution if guess else 0.0)
        obs.validate(motion.duration, args.obs)
        fit = identify_object(obs, motion, guess, fit_mass=args.fit_mass,
                              population=args.population, starts=args.starts,
                              iterations=args.iterations, noise=args.noise, method=args.method,
                              cfg=_cfg(args.config), progress=_progress(t0))
    except (ObservationError, ConfigError, FileNotFoundError, ValueError) as e:
        refuse("dnpr sysid object", str(e))
    print(fit.summary())
    if "synthetic_friction" in extra:
        print(f"(synthetic observation: hidden friction {float(extra['synthetic_friction']):.3f}, "
              f"mass {float(extra['synthetic_mass']):.3f} kg)")


def excite(argv):
    ap = console.parser("dnpr sysid excite", "Export the joint excitation as a servoJ CSV.")
    ap.add_argument("out", help="servoJ CSV to write")
    ap.add_argument("--duration", type=console.positive(), default=10.0,
                    help="length of the excitation [s]")
    ap.add_argument("--hz", type=console.positive(), default=500.0, help="servoJ rate [Hz]")
    ap.add_argument("--override-limits", action="store_true",
                    help="write it even where it exceeds a UR5e limit")
    args = ap.parse_args(argv)
    check_outputs("dnpr sysid excite", {"OUT": args.out})
    from dnpr.robot.export import LimitError
    from dnpr.sysid.motions import excitation

    ex = excitation(args.duration)
    try:
        ex.to_servoj_csv(args.out, args.hz, args.override_limits)
    except LimitError as e:
        refuse("dnpr sysid excite", str(e))
    print(f"wrote {args.out}: {args.duration:.1f} s at {args.hz:.0f} Hz; peak amplitude per "
          f"joint {ex.amplitude.sum(1).round(3).tolist()} rad")


def slide(argv):
    ap = console.parser("dnpr sysid slide", "Export the forward-backward tray motion "
                        "(servoJ CSV and motion .npz).")
    ap.add_argument("out", help="servoJ CSV to write (the motion goes beside it, .motion.npz)")
    console.add_object_options(ap, {"size": (0.1, 0.1, 0.05), "mass": 0.2}, ("size", "mass"),
                               role="box (for the torque limits)")
    ap.add_argument("--acceleration", type=console.positive(), default=25.0,
                    help="peak tray acceleration of the sharp stroke [m/s^2]")
    ap.add_argument("--q5", type=float, default=0.0, help="wrist-2 angle [rad]")
    ap.add_argument("--hz", type=console.positive(), default=500.0, help="servoJ rate [Hz]")
    args = ap.parse_args(argv)
    check_outputs("dnpr sysid slide", {"OUT": args.out,
                                       "its motion": os.path.splitext(args.out)[0] + ".motion.npz"})
    from dnpr.robot.export import LimitError
    from dnpr.sysid.motions import slide_motion
    from dnpr.sysid.observe import save_motion

    m = slide_motion(args.acceleration, args.q5)
    try:
        m.to_servoj_csv(args.out, args.size, args.mass, args.hz)
    except LimitError as e:
        refuse("dnpr sysid slide", str(e))
    npz = save_motion(os.path.splitext(args.out)[0] + ".motion.npz", m)
    print(f"wrote {args.out} ({m.duration:.2f} s at {args.hz:.0f} Hz) and {npz}; start the "
          "box at rest, centred and axis-aligned on the tray, film it, t = 0 at motion start")


def synth_log(argv):
    ap = console.parser("dnpr sysid synth-log", "A synthetic tracking log from the simulator "
                        "with hidden gains (to try `sysid gains` without a robot).")
    ap.add_argument("out", help="log CSV to write")
    ap.add_argument("--kp", type=float, nargs=6, default=(7000, 9000, 5000, 8000, 6500, 5500),
                    help="hidden proportional gains per joint")
    ap.add_argument("--kd", type=float, nargs=6, default=(300, 200, 250, 150, 280, 220),
                    help="hidden derivative gains per joint")
    ap.add_argument("--duration", type=console.positive(), default=1.0,
                    help="length of the log [s]")
    ap.add_argument("--seed", type=int, default=0, help="seed of the encoder noise")
    args = ap.parse_args(argv)
    check_outputs("dnpr sysid synth-log", {"OUT": args.out})
    import jax

    from dnpr.sysid.arm import synthesize_log
    from dnpr.sysid.motions import excitation
    from dnpr.sysid.logs import write_log

    log = synthesize_log(excitation(args.duration), args.kp, args.kd, jax.random.PRNGKey(args.seed))
    write_log(args.out, log, f"synthetic: hidden kp {list(args.kp)} kd {list(args.kd)}")
    print(f"wrote {args.out}: {len(log.t)} rows over {log.duration:.2f} s")


def synth_obs(argv):
    ap = console.parser("dnpr sysid synth-obs", "A synthetic slide observation from the "
                        "simulator with a hidden friction (to try `sysid object` without a "
                        "robot).")
    ap.add_argument("out", help="observation .npz to write")
    console.add_object_options(ap, {"size": (0.1, 0.1, 0.05), "mass": 0.2, "friction": 0.4},
                               ("size", "mass", "friction"), role="hidden box")
    ap.add_argument("--noise", type=console.positive(zero=True), default=1e-3,
                    help="observation noise [m]")
    ap.add_argument("--seed", type=int, default=0, help="seed of the observation noise")
    args = ap.parse_args(argv)
    check_outputs("dnpr sysid synth-obs", {"OUT": args.out})
    import jax

    from dnpr.robot.objects import ObjectModel
    from dnpr.sysid.motions import slide_motion
    from dnpr.sysid.box_fit import synthesize_observation
    from dnpr.sysid.observe import save_observation

    true = ObjectModel(tuple(args.size), args.mass, args.friction, 0.0)
    m = slide_motion()
    obs = synthesize_observation(m, true, jax.random.PRNGKey(args.seed), args.noise,
                                 pad_to=16)  # the object command's default population
    guess = ObjectModel(tuple(args.size), args.mass, 0.5, 0.0)
    save_observation(args.out, obs, m, guess, synthetic_friction=args.friction,
                     synthetic_mass=args.mass)
    print(f"wrote {args.out}: {len(obs.t)} samples over {obs.t[-1]:.2f} s")


COMMANDS = {"gains": gains, "object": object_, "excite": excite, "slide": slide,
            "synth-log": synth_log, "synth-obs": synth_obs}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "sysid":  # accept being handed the subcommand too
        argv = argv[1:]
    if argv and argv[0] in ("-h", "--help"):
        print(USAGE, end="")
        return 0
    if not argv or argv[0] not in COMMANDS:
        said = f"dnpr sysid: unknown command {argv[0]!r}\n" if argv else ""
        print(said + USAGE, end="", file=sys.stderr)
        sys.exit(2)
    COMMANDS[argv[0]](argv[1:])
