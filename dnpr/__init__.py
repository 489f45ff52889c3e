"""dnpr: dynamic non-prehensile object reorientation (UR5e + tray) in JAX/MJX.

    import dnpr
    plan = dnpr.plan(dnpr.ObjectModel(size=(0.1, 0.08, 0.06), mass=0.2, friction=0.5,
                                      restitution=0.2), "yaw-90")
    outcome = dnpr.simulate(plan)
"""

import contextlib as _contextlib
import io as _io

from dnpr import xla_flags as _xla_flags  # noqa: F401  (XLA_FLAGS, before any JAX backend)

# MJX prints "Failed to import warp" (and mujoco_warp) on import where its optional Warp
# backend is absent, as on any machine without it; dnpr uses the JAX backend. Drop those
# two lines and pass anything else MJX prints through.
with _contextlib.redirect_stdout(_io.StringIO()) as _out:
    import mujoco.mjx  # noqa: F401
for _line in _out.getvalue().splitlines():
    if not _line.startswith(("Failed to import warp", "Failed to import mujoco_warp")):
        print(_line)

from dnpr.planning import (  # noqa: F401
    Bank,
    ExtrapolationWarning,
    LimitError,
    ObjectModel,
    Outcome,
    Plan,
    UnsolvedTargetWarning,
    load_bank,
    load_policy,
    plan,
    simulate,
)
from dnpr.planning.sensitivity import sensitivity  # noqa: F401
from dnpr.planning.sweep import sweep  # noqa: F401
from dnpr.targets import TARGETS  # noqa: F401
from dnpr import sysid  # noqa: F401,E402  (system identification; ~20 ms on import)

__version__ = "0.1.0"
