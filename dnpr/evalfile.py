"""Deployment-mode evaluation files: the JSON ``dnpr eval --json`` writes, its checks, and
where the shipped policy lives.

The lowest layer that reads an evaluation: ``dnpr.planning`` (the unsolved-target warning
of ``dnpr.plan``, ``dnpr eval``'s writer) and ``dnpr.shipping`` (above planning) both import
it; it imports only ``dnpr.files`` and ``dnpr.targets``.
"""

from __future__ import annotations

import glob
import json
import math
import os

from dnpr.files import atomic_write
from dnpr.targets import TARGETS

_CHECKPOINTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "checkpoints")
"""The shipped policies: package data (pyproject's package-data lists what loading them
reads; their train states stay in the checkout); ``checkpoints/`` at the top links here."""
SHIPPED_POLICY = os.path.join(_CHECKPOINTS, "bank")
"""What ``dnpr.plan`` uses by default: the bank of policies, one route per target
(``dnpr.planning.policies``), with its evaluation (``dnpr ship --route`` writes it)."""
LEGACY_POLICY = os.path.join(_CHECKPOINTS, "reorient")
"""The earlier one-network policy (the legacy conventions), kept with its train state; the
bank's yaw member is a copy of its export."""

BAR_MIN = 0.60
"""The deployment-mode success under which ``dnpr.plan`` warns that its evaluation has not
solved a target at the plan's q5 (``UnsolvedTargetWarning``)."""

BARS = {"authors": (0.90, 0.75), "real": (0.85, 0.60), "table1": (0.70, None)}
"""The shipping bars per object ranges (``dnpr eval --ranges``), each (least average over
the six directions, least any one direction may have, or None): deployment mode at the q5
``dnpr.plan`` picks (``--q5 chosen``). The authors' code's ranges are where the paper
earned its ">80%"; 'real' is its real boxes' contact (mu = e = 0.25); Table I's whole
ranges bounce and slip (BUILD_NOTES "Evaluation and shipping")."""


def bar_verdict(result: dict) -> str:
    """What a ``dnpr eval`` result says against its ranges' bar, in words: the bar and
    'met' / 'NOT met', or why no bar applies (drawn q5, a subset of targets, other ranges)."""
    about, mean = result["policy"], result["mean"]
    ranges = about.get("object_ranges")
    if ranges not in BARS:
        return f"no shipping bar for the {ranges} ranges (bars: {', '.join(BARS)})"
    if mean.get("q5") != "chosen" or about.get("targets") != "all":
        return (f"no shipping bar: the {ranges} bar is of the six directions at the chosen "
                "q5 (--q5 chosen)")
    avg, least = BARS[ranges]
    per = [v["success"] for v in mean["per_target"].values()]
    ok = mean["success_mean_over_targets"] >= avg and (least is None or min(per) >= least)
    rule = f">= {avg} on average" + ("" if least is None else f", none < {least}")
    return f"the {ranges} ranges' bar, {rule}: {'met' if ok else 'NOT met'}"


def check_eval(result, path: str) -> dict:
    """``result`` if it has what ``dnpr eval --json`` writes and what shipping and the
    planner's unsolved-target warning read, else a ValueError naming ``path`` and the part."""
    def need(ok, what):
        if not ok:
            raise ValueError(f"{path}: not a dnpr eval result ({what})")

    need(isinstance(result, dict), f"a JSON {type(result).__name__}, not an object")
    about, mean = result.get("policy"), result.get("mean")
    need(isinstance(about, dict) and all(isinstance(about.get(k), str)
                                         for k in ("fingerprint", "device")),
         "no 'policy' with its 'fingerprint' and 'device'")
    need(isinstance(mean, dict), "no 'mean' section")
    for k in ("n", "seed", "success_mean_over_targets", "q5_bin_edges", "per_target"):
        need(k in mean, f"'mean' has no '{k}'")
    edges, per = mean["q5_bin_edges"], mean["per_target"]
    need(isinstance(edges, list) and len(edges) >= 2, "'q5_bin_edges' is not a list of edges")
    need(isinstance(per, dict) and set(per) == set(TARGETS),
         f"'per_target' must name the six targets {list(TARGETS)}")
    for name, v in per.items():
        need(isinstance(v, dict) and isinstance(v.get("success"), (int, float))
             and isinstance(v.get("n"), int) and isinstance(v.get("success_by_q5"), list)
             and len(v["success_by_q5"]) == len(edges) - 1,
             f"'{name}' lacks its run count 'n', a 'success' rate or one 'success_by_q5' "
             "per q5 bin")
    return result


def eval_file_name(result: dict) -> str:
    """The name an evaluation is shipped under, from what it records."""
    dev = "cpu" if "cpu" in result["policy"]["device"].lower() else "gpu"
    return f"eval_{dev}_n{result['mean']['n']}_seed{result['mean']['seed']}.json"


def shipped_eval(dest: str, check: bool = True) -> dict:
    """The one evaluation JSON shipped in ``dest`` (its dict, path under ``"path"``)."""
    files = sorted(glob.glob(os.path.join(dest, "eval_*.json")))
    if len(files) != 1:
        raise FileNotFoundError(f"{dest}: expected one eval_*.json, found {len(files)}")
    return {**read_eval(files[0], check), "path": files[0]}


def read_eval(path: str, check: bool = True) -> dict:
    """The evaluation JSON at ``path``, checked (``check_eval``) unless not ``check``;
    ValueError if it is not JSON or (checked) not a dnpr eval result."""
    with open(path) as f:
        try:
            result = json.load(f)
        except ValueError as e:  # json.JSONDecodeError, UnicodeDecodeError
            raise ValueError(f"{path}: not JSON ({e}): a corrupt evaluation") from None
    if not isinstance(result, dict):
        raise ValueError(f"{path}: not a dnpr eval result (a JSON {type(result).__name__}, "
                         "not an object)")
    # dnpr eval writes a rate of no runs as null
    result = {k: _null_to_nan(v) if k in ("mean", "sampled") else v for k, v in result.items()}
    return check_eval(result, path) if check else result


def nan_to_null(tree):
    """``tree`` (dicts, lists, numbers) with each NaN or infinite float as None (JSON
    null), which every JSON reader takes (a bare NaN or Infinity is not JSON); ``read_eval``
    reads null back as NaN."""
    if isinstance(tree, dict):
        return {k: nan_to_null(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [nan_to_null(v) for v in tree]
    return None if isinstance(tree, float) and not math.isfinite(tree) else tree


def write_eval(path: str, result: dict) -> str:
    """``result`` as strict JSON at ``path``, written whole or not at all."""
    text = json.dumps(nan_to_null(result), indent=1, allow_nan=False)

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    return atomic_write(path, write)


def _null_to_nan(tree):
    if isinstance(tree, dict):
        return {k: _null_to_nan(v) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_null_to_nan(v) for v in tree]
    return float("nan") if tree is None else tree


def solved_targets(result: dict, bar: float = BAR_MIN) -> list[str]:
    """Directions whose mean-action deployment success in ``result`` is at least ``bar``."""
    return [n for n, v in result["mean"]["per_target"].items() if v["success"] >= bar]
