"""``python -m dnpr.viewer PLAN.npz ...``: the same as ``python -m dnpr replay``."""

import sys

from dnpr.viewer.cli import main

sys.exit(main())
