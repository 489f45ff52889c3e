"""dnpr: dynamic non-prehensile object reorientation (UR5e + tray) in JAX/MJX.

    import dnpr
    plan = dnpr.plan(dnpr.ObjectModel(size=(0.1, 0.08, 0.06), mass=0.2, friction=0.5,
                                      restitution=0.2), "pitch-180")
    outcome = dnpr.simulate(plan)
"""

from dnpr.planning import (  # noqa: F401
    ExtrapolationWarning,
    LimitError,
    ObjectModel,
    Outcome,
    Plan,
    UnsolvedTargetWarning,
    load_policy,
    plan,
    simulate,
)
from dnpr.planning.sensitivity import sensitivity  # noqa: F401
from dnpr.planning.sweep import sweep  # noqa: F401
from dnpr.targets import TARGETS  # noqa: F401
from dnpr import sysid  # noqa: F401,E402  (system identification; ~20 ms on import)

__version__ = "0.1.0"
