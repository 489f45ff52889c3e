"""What every ``dnpr`` command shares: exit codes, one-line refusals, output paths checked
before any work, help text with defaults, and progress on stderr (``--quiet`` silences it).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import textwrap
import time

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_CODES = (
    (EXIT_OK, "success (plan --simulate, replay: the simulated plan succeeded; eval: the "
              "evaluation ran, its success rates are the result)"),
    (EXIT_FAILED, "the plan failed: in simulation (plan --simulate, replay; the requested "
                  "files are still written) or over a UR5e limit (plan --csv)"),
    (EXIT_BAD_INPUT, "bad input, refused before any work: a bad number or name, a missing "
                     "file, a file that is not what it should be, an output path that "
                     "cannot be written"),
)
"""The exit statuses of ``dnpr plan``, ``replay`` and ``eval`` (their --help and the README)."""

EXIT_CODES_HELP = "exit status:\n" + "\n".join(
    textwrap.fill(text, 88, initial_indent=f"  {c}  ", subsequent_indent="     ")
    for c, text in EXIT_CODES)

_quiet = False


def refuse(prog: str, message: str, code: int = EXIT_BAD_INPUT):
    """Exit with ``prog: message`` as one line on stderr and status ``code``. The SystemExit
    also carries the line (``str(e)``), for callers that catch it."""
    line = f"{prog}: {message}"
    print(line, file=sys.stderr, flush=True)
    e = SystemExit(line)
    e.code = code
    raise e


def output_problem(path: str) -> str | None:
    """Why ``path`` cannot be written as a file (checked before the work that makes it), or
    None. Nothing is created."""
    path = os.fspath(path)
    if not path:
        return "an empty path"
    if os.path.isdir(path):
        return "is a directory"
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        return f"no directory {folder} to write {os.path.basename(path)} into"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"directory {folder} is not writable"
    if os.path.exists(path) and not os.access(path, os.W_OK):
        return "exists and is not writable"
    return None


def figure_formats() -> list[str]:
    """The file suffixes matplotlib writes a figure as on its own (png, pdf, svg, ...; not
    pgf, which needs a LaTeX installation)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return sorted(set(FigureCanvasAgg.get_supported_filetypes()) - {"pgf"})


def check_outputs(prog: str, paths: dict, figures=()) -> None:
    """Refuse (status 2) the first of ``{flag: path}`` (None: not asked for) that cannot be
    written, naming the flag and the path; two flags naming one file (the second would
    overwrite the first); and a flag of ``figures`` whose suffix matplotlib does not write."""
    seen = {}
    for flag, path in paths.items():
        if path is None:
            continue
        why = output_problem(path)
        if why:
            refuse(prog, f"{flag} {path}: {why}")
        same = seen.setdefault(os.path.realpath(path), flag)
        if same != flag:
            refuse(prog, f"{flag} {path}: the file {same} also names; give each output its own")
        if flag in figures:
            ext = os.path.splitext(path)[1].lstrip(".").lower()
            if ext not in (kinds := figure_formats()):
                refuse(prog, f"{flag} {path}: a figure is written as one of "
                             f".{', .'.join(kinds)} (by its suffix), not {'.' + ext if ext else 'no suffix'}")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written; each option's help ends with its default
    (unless it has none, or its help already names one)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (default is None or default is False or default is argparse.SUPPRESS
                or "default" in text
                or action.option_strings == [] and action.nargs in ("*", "?")):
            return text
        if isinstance(default, (list, tuple)):
            default = " ".join(str(x) for x in default)
        return f"{text} (default: {default})"


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose refusals are one line, ``prog: message``, status 2 (argparse
    prints its usage first; ``--help`` shows it)."""

    def error(self, message):
        refuse(self.prog, message)


def parser(prog: str, description: str, epilog: str | None = None) -> argparse.ArgumentParser:
    """A ``Parser`` with ``HelpFormatter``; ``description`` (a docstring will do) is
    refilled, ``epilog`` shown as written."""
    return Parser(prog=prog, description=textwrap.fill(" ".join(description.split()), 88),
                  epilog=epilog, formatter_class=HelpFormatter)


def positive(kind=float, zero: bool = False):
    """An argparse ``type``: a number of ``kind`` > 0 (>= 0 with ``zero``), else the
    option's one-line refusal naming the value."""
    def convert(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {kind.__name__} number") from None
        if not math.isfinite(v) or v < 0 or (v == 0 and not zero):
            raise argparse.ArgumentTypeError(
                f"must be {'>= 0' if zero else '> 0'}, got {text}")
        return v

    convert.__name__ = kind.__name__  # argparse names the type in its messages
    return convert


def metres(text):
    """An argparse ``type`` for a box edge [m]: > 0, and no longer than a metre (an edge of
    10 is someone's centimetres: the UR5e's tray is 26 cm wide)."""
    v = positive()(text)
    if v > 1.0:
        raise argparse.ArgumentTypeError(
            f"{text} m? sizes are in metres (a {v:g} cm edge is {v / 100:g})")
    return v


metres.__name__ = "length"
OBJECT_FIELDS = ("size", "mass", "friction", "restitution")


def add_object_options(ap, defaults: dict | None = None, fields=OBJECT_FIELDS,
                       role: str = "box") -> None:
    """The object model's options, declared once for every command that takes a box:
    ``--size W L H`` [m], ``--mass`` [kg], ``--friction MU``, ``--restitution``, each
    checked as a positive number (restitution >= 0); a field without a default in
    ``defaults`` is required. ``role`` names the box in the help ("true box", ...)."""
    defaults = defaults or {}
    g = ap.add_argument_group("object model")
    spec = {
        "size": dict(type=metres, nargs=3, metavar=("W", "L", "H"),
                     help=f"{role} size [m]: W along the tray's x, L along its y, H along its "
                          "normal"),
        "mass": dict(type=positive(), help=f"{role} mass [kg]"),
        "friction": dict(type=positive(), metavar="MU",
                         help=f"{role}-tray friction coefficient (MuJoCo has one: mu_s = mu_k)"),
        "restitution": dict(type=positive(zero=True),
                            help=f"{role}-tray coefficient of restitution, 0 to 1"),
    }
    for name in fields:
        kw = dict(spec[name])
        if name in defaults:
            kw["default"] = defaults[name]
        else:
            kw["required"] = True
        g.add_argument(f"--{name}", **kw)


def add_quiet(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--quiet", "-q", action="store_true",
                    help="no stage lines or progress bars on stderr (results still print)")


def set_quiet(quiet: bool) -> None:
    global _quiet
    _quiet = bool(quiet)


def stage(line: str, enabled: bool = True) -> float:
    """Print one stage line to stderr (unless quiet or not ``enabled``) before a long step;
    returns the time, for ``done``."""
    if enabled and not _quiet:
        print(f"{line} ...", file=sys.stderr, flush=True)
    return time.perf_counter()


def done(what: str, t0: float, enabled: bool = True) -> None:
    """``what in S s`` on stderr (unless quiet or not ``enabled``), after ``stage``'s step."""
    if enabled and not _quiet:
        print(f"{what} in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)


def bar(total: int, desc: str, unit: str, enabled: bool = True):
    """A tqdm progress bar on stderr, off when quiet or not ``enabled``."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=_quiet or not enabled,
                dynamic_ncols=True, file=sys.stderr)
