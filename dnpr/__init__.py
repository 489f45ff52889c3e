"""dnpr: dynamic non-prehensile object reorientation (UR5e + tray) in JAX/MJX."""

from dnpr.targets import TARGETS  # noqa: F401

__version__ = "0.1.0"
