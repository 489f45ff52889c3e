"""``python -m dnpr.viewer PLAN.npz --html replay.html``: the ``dnpr replay`` command."""

from __future__ import annotations


def main(argv=None) -> int:
    """``python -m dnpr replay PLAN.npz --html replay.html [--no-simulate] [--joints PNG]``
    (the command lives in ``dnpr.cli``); returns its exit status."""
    from dnpr.cli import replay as replay_command

    return replay_command(argv)
