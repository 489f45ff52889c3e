"""``python -m dnpr.viewer PLAN.npz ...``: the same as ``python -m dnpr replay``."""

from dnpr.viewer.cli import main

main()
