"""Command line: ``dnpr COMMAND [options]`` (or ``python -m dnpr``); ``dnpr --help`` lists
the commands, ``dnpr COMMAND --help`` their options. Exit statuses: ``dnpr.console``.

Every command lives in this package, the top floor of the house: ``commands`` (plan,
replay, sweep, plot-curves, demo, and the helpers they share), ``eval``, ``train``,
``ship`` and ``sysid``. The library modules below keep no ``main``; each command parses
its options, refuses bad input in one line (status 2) before any work, and calls them.
"""

from __future__ import annotations

import sys

from dnpr.console import EXIT_BAD_INPUT, EXIT_CODES_HELP, EXIT_OK


def _evaluate(argv):
    from dnpr.cli import eval as ev

    return ev.main(argv)


def _train(argv):
    from dnpr.cli import train

    return train.main(argv)


def _ship(argv):
    from dnpr.cli import ship

    return ship.main(argv)


def _sysid(argv):
    from dnpr.cli import sysid

    return sysid.main(argv)


def _planning(name):
    def run(argv):
        from dnpr.cli import commands

        return getattr(commands, name)(argv)

    return run


COMMANDS = {
    "plan": (_planning("plan"),
             "plan one box's throw (save, servoJ CSV, --simulate, --html replay)"),
    "replay": (_planning("replay"),
               "simulate a saved plan and write its 3D replay as one HTML file"),
    "eval": (_evaluate, "deployment-mode evaluation: success per target over Table I objects"),
    "sweep": (_planning("sweep"),
              "Fig. 4: success against object-model errors around one object"),
    "train": (_train, "train the PPO policy (config file, key=value overrides, --resume)"),
    "plot-curves": (_planning("plot_curves"), "plot a training run's learning curves (Fig. 3)"),
    "ship": (_ship, "make a trained, evaluated run (or a bank of runs) the default policy"),
    "sysid": (_sysid, "system identification: joint PD gains, box friction on the tray"),
    "demo": (_planning("demo"), "roll out the env with random actions (the env smoke job)"),
}


def usage() -> str:
    width = max(map(len, COMMANDS))
    return ("usage: dnpr COMMAND [options]   (or python -m dnpr; dnpr COMMAND --help for its "
            "options)\n\ncommands:\n"
            + "\n".join(f"  {name:<{width}}  {text}" for name, (_, text) in COMMANDS.items())
            + f"\n\n{EXIT_CODES_HELP}\n")


def main(argv=None):
    """Run one command; returns its exit status (train's 130 when interrupted)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in ("-h", "--help"):
        print(usage(), end="")
        return EXIT_OK
    if not argv or argv[0] not in COMMANDS:
        said = f"dnpr: unknown command {argv[0]!r}\n" if argv else "dnpr: a command is needed\n"
        print(said + usage(), end="", file=sys.stderr)
        return EXIT_BAD_INPUT
    status = COMMANDS[argv[0]][0](argv[1:])
    return EXIT_OK if status is None else status
