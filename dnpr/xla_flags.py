"""XLA options dnpr sets for itself, before JAX starts a backend.

XLA's CPU fusion emitters (JAX 0.10's default) compile MJX's batched physics into code that
costs many times more per element than the legacy emitters (BUILD_NOTES "Throughput"):
``mjx.kinematics`` of the scene, 16 arms under vmap, 18 ms a call with them against 0.5 ms
without; the env step under vmap 108 against 4,600 policy steps/s; plans and simulations
mapped one by one, as ``physics.batched`` runs them on a CPU, twice as fast; compiles a
third shorter. The option is a CPU one: a GPU's programs are the same either way. Importing dnpr
adds it to ``XLA_FLAGS`` unless that already names it (the user's choice stands) or the
installed jaxlib is outside the versions known to have it; it takes effect only if no JAX
backend has started yet: import dnpr before the first JAX computation, or set the variable
yourself.
"""

from __future__ import annotations

import importlib.metadata
import os

OPTION = "xla_cpu_use_fusion_emitters"
FLAG = f"--{OPTION}=false"
JAXLIB_WITH_OPTION = ((0, 5), (0, 11))
"""jaxlib versions [from, to) taken to know the option: XLA aborts the process on a flag it
does not know, and later XLA removed this one (run here on 0.10.2 only; the option came
with the emitters, and the device image's 0.11.2 is left alone)."""


def apply(environ=os.environ) -> bool:
    """Add ``FLAG`` to ``XLA_FLAGS`` unless it names the option already, the installed jaxlib
    is not one known to have it, or a backend has started. Returns whether the CPU backend runs (or will run) with the legacy emitters."""
    flags = environ.get("XLA_FLAGS", "")
    if OPTION in flags:
        return FLAG in flags.split()
    if not _jaxlib_knows_option() or _backend_started():
        return False
    environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
    return True


def _jaxlib_knows_option() -> bool:
    try:
        version = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:
        return False
    try:
        major_minor = tuple(int(part) for part in version.split(".")[:2])
    except ValueError:
        return False
    lo, hi = JAXLIB_WITH_OPTION
    return lo <= major_minor < hi


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # a JAX without the module: assume the backend is yet to start
        return False
    return xla_bridge.backends_are_initialized()


LEGACY_CPU_EMITTERS = apply()
"""Whether this process's CPU backend compiles with the legacy fusion emitters."""
