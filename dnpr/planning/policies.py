"""Which policy plans which target: policy exports, banks of them, their evaluations, and the
envs they plan and are simulated in.

A *policy export* (``dnpr.agents.policy``) plans every target itself. A *bank* is a
directory with ``bank.json`` naming, per target, the export (a subdirectory) that plans it
and whether it does so directly or as two half turns, or the other targets whose plans
compose it (``legs``, each planned by its own route; ``dnpr.planning.chain``)::

    {"format": "dnpr-bank-1",
     "targets": {"pitch-90": {"policy": "pitch-90"},
                 "pitch-180": {"policy": "pitch-90", "chain": true},
                 "roll-180": {"legs": ["yaw+90", "pitch-90", "pitch-90", "yaw-90"]}, ...}}

A target may also name a route for boxes modelled as slippery (``low_friction``: friction
under ``below``), which plans those objects instead (``Bank.route(target, friction)``)::

    "roll-180": {"legs": [...], "low_friction": {"below": 0.3, "policy": "roll-90",
                                                 "chain": true}}

A low-friction route may itself chain or compose: its half turn, or each of its legs, is
then planned as that target plans the same slippery box (by the leg's own low-friction
route where it has one, with the same threshold: ``low_legs``)::

    "pitch-90": {"policy": "pitch-90", "low_friction": {"below": 0.3,
                                                          "policy": "pitch-90-low-friction"}},
    "pitch-180": {"policy": "pitch-90", "chain": true,
                  "low_friction": {"below": 0.3, "policy": "pitch-90-low-friction",
                                   "chain": true}},
    "roll-180": {"legs": [...], "low_friction": {"below": 0.3, "legs": [...]}}

Either may hold one deployment-mode evaluation (``eval_*.json``, ``dnpr eval --json``) of
exactly its arrays: the planner then warns for a target it mostly fails, and picks the
initial wrist angle q5 a target does best at when the caller names none (``Route.q5``).

``resolve(policy)`` turns every form the public API takes into a ``Bank``; ``route(target)``
then gives the (policy, env, chain) a target is planned with. The caches live here, once.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import warnings

import numpy as np

from dnpr import targets
from dnpr.agents.policy import Policy, PolicyLoadError, fingerprint
from dnpr.agents.policy import load_policy as read_export
from dnpr.config import RandomizationConfig, TrainConfig, uniform_targets
from dnpr.envs import make
from dnpr.envs.reorient import ReorientEnv
from dnpr.planning.chain import Legs
from dnpr.evalfile import BAR_MIN, LEGACY_POLICY, SHIPPED_POLICY, check_eval, shipped_eval
from dnpr.robot.objects import q5_bin

BANK_FILE, BANK_FORMAT = "bank.json", "dnpr-bank-1"

Q5_BIN_MIN_RUNS = 10
"""A q5 bin of the evaluation speaks for a plan's q5 when it holds at least this many runs
of the target (else the target's rate over all q5 does)."""


class UnsolvedTargetWarning(UserWarning):
    """The policy's own deployment-mode evaluation says plans for this target mostly fail."""


class BankError(ValueError):
    """A bank directory's ``bank.json`` is missing a target, names a missing export, or is
    not a bank file."""


@functools.lru_cache(maxsize=8)
def planning_env(env_cfg):
    """The env a policy plans and is simulated in: its training env with the Table I
    target draw (a curriculum's target weights only shaped training)."""
    return make(uniform_targets(env_cfg))


@dataclasses.dataclass(frozen=True, eq=False)
class Route:
    """How one target is planned: ``policy`` (a ``Policy``), its training config ``cfg``,
    ``env`` (``planning_env`` of it), ``chain`` (False: directly; True: two half turns; a
    ``chain.Legs``: composed of other targets' plans, ``policy`` then the tuple of the
    legs' policies and ``cfg`` the legs' common ranges, ``compose``) and ``q5``, the
    initial wrist-2 angle used when the caller gives none."""

    target: str
    policy: Policy
    cfg: TrainConfig | None
    env: ReorientEnv
    chain: bool | Legs
    q5: float

    @property
    def how(self) -> str:
        """How this route plans, in words: 'directly', 'chained', or its legs."""
        if isinstance(self.chain, Legs):
            return " + ".join(self.chain.names)
        return "chained" if self.chain else "directly"


def fallback_q5(target: str, q5_range) -> float:
    """q5 for a target when no evaluation says better: the top of the range for pitch
    (at q5 = pi/2 the lifting joints turn the tray about its own Y; at 0 none does), the
    bottom for roll and yaw (at q5 = 0 they turn it about its X; BUILD_NOTES "Home pose,
    targets and frames")."""
    return float(q5_range[1] if target.startswith("pitch") else q5_range[0])


LOW_PER_TARGET = "per_target_low_friction"
"""The key of an evaluation's per-target results over only the boxes that its bank's
low-friction routes planned (``evaluate``): each low route's q5 is chosen from them."""


def best_q5(evaluation: dict | None, target: str, q5_range, low: bool = False) -> float:
    """The centre of the q5 bin where ``target`` succeeded most often in ``evaluation``
    (bins of at least ``Q5_BIN_MIN_RUNS`` runs whose centre lies in the policy's trained
    ``q5_range``, which a specialist may have narrowed; the lower bin on a tie), else
    ``fallback_q5``. ``low``: for the target's low-friction route, from the boxes it
    planned (``LOW_PER_TARGET``) where the evaluation has them, else from all."""
    if evaluation is not None:
        edges = evaluation["mean"]["q5_bin_edges"]
        v = evaluation["mean"]["per_target"].get(target)
        lows = evaluation["mean"].get(LOW_PER_TARGET, {}) if low else {}
        if lows.get(target) and any(c >= Q5_BIN_MIN_RUNS for c in lows[target]["n_by_q5"]):
            v = lows[target]
        inside = lambda b: q5_range[0] <= 0.5 * (b[0] + b[1]) <= q5_range[1]
        bins = [b for b in q5_bins(v, edges) if b is not None and inside(b)] if v else []
        if bins and max(b[2] for b in bins) > 0:
            lo, hi, _, _ = max(bins, key=lambda b: (b[2], -b[0]))
            return float(0.5 * (lo + hi))
    return fallback_q5(target, q5_range)


def q5_bins(v: dict, edges: list) -> list[tuple | None]:
    """Per q5 bin of one target's evaluation: (lo, hi, success, runs), or None where the bin
    holds too few runs to speak for it (or the evaluation predates per-bin counts)."""
    counts = v.get("n_by_q5", [0] * (len(edges) - 1))
    return [(edges[b], edges[b + 1], r, c) if c >= Q5_BIN_MIN_RUNS and np.isfinite(r) else None
            for b, (r, c) in enumerate(zip(v["success_by_q5"], counts))]


@dataclasses.dataclass(frozen=True, eq=False)
class Bank:
    """Target name -> ``Route``; ``low``: target name -> (friction threshold, ``Route``)
    for a target whose boxes modelled under that friction are planned by another route;
    ``evaluation``: the deployment-mode evaluation of exactly these routes, or None;
    ``path``: the directory it was read from, or None."""

    routes: dict
    evaluation: dict | None = None
    path: str | None = None
    low: dict = dataclasses.field(default_factory=dict)

    def route(self, target, friction=None) -> Route:
        """The route that plans ``target`` (a name or index) for a box modelled with
        ``friction`` (None: the target's main route, whatever the box)."""
        name = targets.TARGET_LIST[targets.target_index(target)].name
        low = self.low.get(name)
        if low is not None and friction is not None and float(friction) < low[0]:
            return low[1]
        return self.routes[name]

    def routes_for(self, ids, friction) -> list:
        """The route of each object: target indices [n] and modelled frictions [n]."""
        return [self.route(int(i), f) for i, f in zip(np.asarray(ids), np.asarray(friction))]

    @property
    def every_route(self) -> list:
        """Every route of the bank: the targets' main ones, then their low-friction ones."""
        return list(self.routes.values()) + [r for _, r in self.low.values()]

    @property
    def single(self):
        """The one (Policy, env) that plans every target directly, or None for a bank of
        several policies or with chained targets."""
        one = None if self.low else _single(self._entries())
        return None if one is None else (one, next(iter(self.routes.values())).env)

    def _entries(self) -> dict:
        return {n: (r.policy, r.cfg, r.chain) for n, r in self.routes.items()}

    def _low_entries(self) -> dict:
        return {n: (b, (r.policy, r.cfg, r.chain)) for n, (b, r) in self.low.items()}

    @property
    def fingerprint(self) -> str:
        """What an evaluation of this bank records: the one policy's array fingerprint, or
        ``fingerprint_routes`` of a bank of several (or with chained targets)."""
        return _fingerprint(self._entries(), self._low_entries())

    def with_cfgs(self, edit) -> "Bank":
        """This bank with each route's train config replaced by ``edit(cfg)`` (e.g. other
        object ranges for an evaluation), its env with it; the evaluation is dropped."""
        entries = {n: (p, edit(cfg), c) for n, (p, cfg, c) in self._entries().items()}
        q5 = {n: r.q5 for n, r in self.routes.items()}
        low = {n: (b, _route(n, (r.policy, edit(r.cfg), r.chain), r.q5))
               for n, (b, r) in self.low.items()}
        return Bank(_routes(entries, lambda n, c: q5[n]), None, self.path, low)

    def warn_unsolved(self, ids, q5s) -> None:
        """Warn for each (target index, q5) whose success in the evaluation is under the
        per-direction bar (a plan for it would likely fail when executed): never a silent
        wrong plan. The rate is the evaluation's at the plan's q5 (its bin) where that bin
        holds enough runs, else over all q5; the warning names a q5 range where the target
        does reach the bar, if the evaluation has one."""
        if self.evaluation is None:
            return
        result = self.evaluation
        edges = result["mean"]["q5_bin_edges"]
        for i, b in dict.fromkeys(zip(ids, q5_bin(q5s, edges).tolist())):
            name = targets.TARGET_LIST[i].name
            v = result["mean"]["per_target"].get(name)
            if v is None:
                continue
            rate, runs, cell = _rate_in_bin(v, edges, b)
            if rate >= BAR_MIN:
                continue
            where = f" with q5 in [{cell[0]:.2f}, {cell[1]:.2f}] rad" if cell else ""
            good = [x for x in q5_bins(v, edges) if x and x[2] >= BAR_MIN]
            hint = (f"; it reaches {good[-1][2]:.0%} with q5 in [{good[-1][0]:.2f}, "
                    f"{good[-1][1]:.2f}] rad (plan(..., q5=...))") if good else ""
            warnings.warn(
                f"{name}: this policy's plans succeeded in {rate:.0%} of {runs} deployment-"
                f"mode runs{where} ({os.path.basename(result['path'])}){hint}; check the "
                "plan with dnpr.simulate before executing it", UnsolvedTargetWarning,
                stacklevel=3)


    def success_at(self, target: str, q5: float) -> float | None:
        """``target``'s success in the evaluation at ``q5`` (its bin where that bin holds
        enough runs, else over all q5, as ``warn_unsolved`` judges a plan), or None
        without an evaluation of it."""
        v = self.evaluation and self.evaluation["mean"]["per_target"].get(target)
        if not v:
            return None
        edges = self.evaluation["mean"]["q5_bin_edges"]
        return _rate_in_bin(v, edges, int(q5_bin(np.asarray([q5]), edges)[0]))[0]


def _rate_in_bin(v: dict, edges: list, b: int) -> tuple:
    """(success, runs, the bin's (lo, hi, ...) or None) of one target's evaluation ``v`` in
    q5 bin ``b``, over all q5 where that bin holds too few runs to speak for it."""
    cell = q5_bins(v, edges)[b]
    return (cell[2], cell[3], cell) if cell else (v["success"], v["n"], None)


def _route(name: str, entry: tuple, q5: float) -> Route:
    p, cfg, chain = entry
    return Route(name, p, cfg, planning_env(cfg.env if cfg is not None else None), chain, q5)


def _routes(entries: dict, q5_of) -> dict:
    """{target: (policy, cfg, chain)} -> {target: Route}, q5 from ``q5_of(target, cfg)``."""
    return {name: _route(name, e, q5_of(name, e[1])) for name, e in entries.items()}


def _q5_range(cfg):
    return (cfg.env.randomization if cfg is not None else RandomizationConfig()).q5


def fingerprint_routes(entries: dict, low: dict | None = None) -> str:
    """One fingerprint of a bank: its targets' policies' arrays and how each plans
    (``low``: {target: (friction threshold, entry)} of its low-friction routes)."""
    how = lambda p, c: ([[fingerprint(x) for x in p], list(c.names)] if isinstance(c, Legs)
                        else [fingerprint(p), bool(c)])
    data = {n: how(p, c) for n, (p, _, c) in sorted(entries.items())}
    if low:  # a bank without any keeps the fingerprint it had before they existed
        data = {"routes": data, "low_friction": {n: [b, how(p, c)] for n, (b, (p, _, c))
                                                 in sorted(low.items())}}
    return "bank-" + hashlib.sha256(json.dumps(data).encode()).hexdigest()[:16]


def compose(target: str, names, entries: dict):
    """The entry (policies, cfg, ``chain.Legs``) of ``target`` composed of the targets
    ``names``, from ``entries`` {target: (policy, cfg, chain)} that plan each leg directly.
    Its cfg is the first leg's with each object range and the q5 range narrowed to what
    every leg was trained on (what the planning API then checks); the legs must start
    from one home. ValueError naming what does not fit."""
    legs = Legs(tuple(names))
    legs.check(target)
    bad = [n for n in legs.names if n not in entries or entries[n][2]]
    if bad:
        raise ValueError(f"{target}: its leg {bad[0]} is not planned directly (each leg must "
                         "be one policy's plan, not chained or composed)")
    direct = [entries[n] for n in legs.names]
    cfgs = [cfg for _, cfg, _ in direct]
    if any(c is None or c.env.targets_frame != "tray" for c in cfgs):
        raise ValueError(f"{target}: composing needs legs with tray-relative targets")
    envs = tuple(planning_env(c.env) for c in cfgs)
    homes = {tuple(np.round(np.asarray(e.scene.home_q(q5)), 6)) for e in envs for q5 in (0.0, 1.0)}
    if len(homes) != 2:
        raise ValueError(f"{target}: its legs' policies start from different home poses")
    r = [c.env.randomization for c in cfgs]
    narrow = {k: (max(getattr(x, k)[0] for x in r), min(getattr(x, k)[1] for x in r))
              for k in ("size", "mass", "friction", "restitution", "q5")}
    empty = [k for k, (lo, hi) in narrow.items() if lo > hi]
    if empty:
        raise ValueError(f"{target}: its legs were trained on {empty[0]} ranges that do not "
                         "overlap")
    env = dataclasses.replace(cfgs[0].env, randomization=dataclasses.replace(r[0], **narrow))
    cfg = dataclasses.replace(cfgs[0], env=env)
    return tuple(p for p, _, _ in direct), cfg, Legs(legs.names, envs)


def low_legs(target: str, below: float, names, entries: dict, low: dict) -> dict:
    """The entries {target: (policy, cfg, chain)} that plan the legs (or the half turn)
    ``names`` of ``target``'s low-friction route under ``below``: each leg's own
    low-friction route from ``low`` {target: (threshold, entry)} where it has one, else its
    main route from ``entries``. A leg whose own route switches at another threshold would
    plan some of the route's boxes by its main route: ValueError naming it."""
    out = {}
    for n in names:
        if n in low:
            if not np.isclose(low[n][0], below):
                raise ValueError(f"{target}: its low-friction route (friction under {below:g}) "
                                 f"has the leg {n}, whose own switches under {low[n][0]:g}: give "
                                 "both one threshold")
            out[n] = low[n][1]
        else:
            out[n] = entries[n]
    return out


def _single(entries: dict):
    """The one policy of {target: (policy, cfg, chain)} that plans every target directly,
    or None."""
    policies = {id(p): p for p, _, _ in entries.values()}
    return None if len(policies) > 1 or any(c for _, _, c in entries.values()) \
        else next(iter(policies.values()))


def _fingerprint(entries: dict, low: dict | None = None) -> str:
    """What an evaluation of these routes records: the one policy's array fingerprint, or
    ``fingerprint_routes`` of several (or with chained targets, or low-friction routes)."""
    one = None if low else _single(entries)
    return fingerprint(one) if one is not None else fingerprint_routes(entries, low)


def _evaluation_of(path: str, fp: str):
    """The evaluation in ``path`` if it is of arrays ``fp``, else None; a corrupt one
    raises (its warnings would be lost silently)."""
    try:
        result = shipped_eval(path, check=False)
    except FileNotFoundError:  # an export without an evaluation (a training run's)
        return None
    except ValueError as e:  # not JSON: its warnings and q5 choice would be lost silently
        raise PolicyLoadError(f"{e} (the evaluation beside the policy in {path}: fix or "
                              "remove it)") from None
    about = result.get("policy")
    if not (isinstance(about, dict) and about.get("fingerprint") == fp):
        return None  # an evaluation of other arrays (or too old to say) says nothing
    try:
        return check_eval(result, result["path"])
    except ValueError as e:
        raise PolicyLoadError(f"{e} (the evaluation beside the policy in {path}: fix or "
                              "remove it)") from None


def _stamp(path: str) -> tuple:
    """What a directory's policy files are now: (name, inode, mtime, size) of each file in
    it and in its subdirectories one level down (a bank's members; train states left
    out). A cache keyed on it is keyed on the content on disk: a ship that rewrites the
    directory makes new files (new inodes), so nothing read before is served again."""
    out = []
    for base in [path] + sorted(e.path for e in os.scandir(path) if e.is_dir()
                                and e.name != "train_state") if os.path.isdir(path) else []:
        for e in sorted(os.scandir(base), key=lambda e: e.name):
            if e.is_file():
                st = e.stat()
                out.append((os.path.relpath(e.path, path), st.st_ino, st.st_mtime_ns, st.st_size))
    return tuple(out)


def _read_export(path: str):
    return _read_export_at(path, _stamp(path))


@functools.lru_cache(maxsize=8)
def _read_export_at(path: str, stamp: tuple):
    return read_export(path)


LOW_FRICTION = "low_friction"
"""The key of a bank entry's route for boxes modelled under a friction threshold."""


def read_bank_file(path: str) -> tuple[dict, dict]:
    """``bank.json`` of the bank in ``path`` -> ({target: (export dir, chain)}, {target:
    (friction threshold, export dir, chain)} of the low-friction routes), checked; a
    composed target's entry is (None, its legs' names), (threshold, None, legs) for a
    composed low-friction route."""
    file = os.path.join(path, BANK_FILE)
    try:
        with open(file) as f:
            data = json.load(f)
    except ValueError as e:
        raise BankError(f"{file}: not JSON ({e})") from None
    if not isinstance(data, dict) or data.get("format") != BANK_FORMAT:
        raise BankError(f"{file}: not a dnpr bank (no '{BANK_FORMAT}' format tag)")
    entries = data.get("targets")
    if not isinstance(entries, dict) or set(entries) != set(targets.TARGETS):
        raise BankError(f"{file}: 'targets' must name the six targets {list(targets.TARGETS)}")
    out = {}
    for name, e in entries.items():
        if isinstance(e, dict) and "legs" in e:
            out[name] = (None, _legs_entry(file, name, e["legs"], ""))
            continue
        out[name] = _direct_entry(file, path, name, e, "")
    low = {}
    for name, e in entries.items():
        if isinstance(e, dict) and LOW_FRICTION in e:
            low[name] = _low_entry(file, path, name, e[LOW_FRICTION])
    return out, low


def _low_entry(file: str, path: str, name: str, e) -> tuple:
    """One target's checked ``low_friction`` entry -> (threshold, export dir, chain), or
    (threshold, None, its legs' names) for a composed one."""
    below = e.get("below") if isinstance(e, dict) else None
    if isinstance(below, bool) or not isinstance(below, (int, float)) or not 0 < below <= 1:
        raise BankError(f"{file}: {name}'s '{LOW_FRICTION}' needs 'below', a friction in "
                        f"(0, 1], got {below!r}")
    if "legs" in e:
        return (float(below), None, _legs_entry(file, name, e["legs"], f"'{LOW_FRICTION}' "))
    return (float(below), *_direct_entry(file, path, name, e, f"'{LOW_FRICTION}' "))


def _legs_entry(file: str, name: str, legs, what: str) -> tuple:
    """A checked 'legs' list (``what`` names the entry after the target) -> its names."""
    if not (isinstance(legs, list) and all(isinstance(x, str) for x in legs)):
        raise BankError(f"{file}: {name}'s {what}'legs' must be a list of target names")
    try:
        Legs(tuple(legs)).check(name)
    except ValueError as err:
        raise BankError(f"{file}: {err}") from None
    return tuple(legs)


def _direct_entry(file: str, path: str, name: str, e, what: str) -> tuple:
    """A checked entry naming a policy export beside the file (and whether it chains)
    -> (export dir, chain); ``what`` names the entry in messages after the target."""
    sub = e.get("policy") if isinstance(e, dict) else None
    if not isinstance(sub, str) or not os.path.isdir(os.path.join(path, sub)):
        raise BankError(f"{file}: {name}'s {what}'policy' must name a policy export directory "
                        f"beside it, got {sub!r}")
    chain = bool(e.get("chain", False))
    if chain and name not in targets.HALF_TURNS:
        raise BankError(f"{file}: {name} has no half turn to chain (only "
                        f"{', '.join(targets.HALF_TURNS)} do)")
    return os.path.join(path, sub), chain


def load_bank(path: str, with_evaluation: bool = True) -> Bank:
    """The bank (or single policy export) in directory ``path``, with its evaluation
    unless not ``with_evaluation`` (then q5 falls back to ``fallback_q5``). Read once per
    content on disk (``_stamp``): a bank rewritten in place is read again."""
    bank = _load_bank(path, with_evaluation, _stamp(path))
    one = bank.single
    if one is not None and bank.evaluation is not None:  # every call: _evaluated keeps the
        key = _content_key(one[0], next(iter(bank.routes.values())).cfg)  # latest 8 in use
        _evaluated.pop(key, None)
        _evaluated[key] = bank
        while len(_evaluated) > 8:
            _evaluated.pop(next(iter(_evaluated)))
    return bank


@functools.lru_cache(maxsize=8)
def _load_bank(path: str, with_evaluation: bool, stamp: tuple) -> Bank:
    if os.path.exists(os.path.join(path, BANK_FILE)):
        where, low_where = read_bank_file(path)
        entries = {n: (*_read_export(d), c) for n, (d, c) in where.items() if d is not None}
        for n, (d, legs) in where.items():
            if d is None:
                try:
                    entries[n] = compose(n, legs, entries)
                except ValueError as e:
                    raise BankError(f"{os.path.join(path, BANK_FILE)}: {e}") from None
        entries = {n: entries[n] for n in targets.TARGETS}
        low = {n: (b, (*_read_export(d), c)) for n, (b, d, c) in low_where.items()
               if d is not None}
        for n, (b, d, legs) in low_where.items():
            if d is None:
                try:
                    low[n] = (b, compose(n, legs, low_legs(n, b, legs, entries, low)))
                except ValueError as e:
                    raise BankError(f"{os.path.join(path, BANK_FILE)}: {e}") from None
    else:
        policy, cfg = _read_export(path)
        entries, low = {n: (policy, cfg, False) for n in targets.TARGETS}, {}
    evaluation = _evaluation_of(path, _fingerprint(entries, low)) if with_evaluation else None
    q5_of = lambda n, cfg: best_q5(evaluation, n, _q5_range(cfg))
    # a low-friction route's q5: the best bin of the boxes it planned, inside its own
    # trained q5 range
    low = {n: (b, _route(n, e, best_q5(evaluation, n, _q5_range(e[1]), low=True)))
           for n, (b, e) in low.items()}
    return Bank(_routes(entries, q5_of), evaluation, path, low)


def clear_caches() -> None:
    """Forget the banks and exports read so far (never needed for correctness: the caches
    are keyed on the files' content; it frees their memory)."""
    _load_bank.cache_clear()
    _read_export_at.cache_clear()
    _evaluated.clear()


def _content_key(policy, cfg) -> tuple:
    return fingerprint(policy), cfg


_evaluated: dict[tuple, Bank] = {}
"""(arrays' fingerprint, train config) -> the evaluated Bank of a single policy export
``load_bank`` read, the 8 latest: a ``load_policy`` pair passed back to the API keeps its
evaluation's warnings and q5 (keyed on content: the same arrays and config have the same
evaluation, whichever object holds them)."""


def load_policy(path: str | None = None):
    """What ``path`` holds, loaded: (policy, train config) for one policy export, the
    ``Bank`` for a bank directory; no argument: what ships (``SHIPPED_POLICY``, a bank).
    Either is what ``dnpr.plan`` and ``dnpr.simulate`` take as ``policy=``."""
    bank = load_bank(os.path.abspath(path or SHIPPED_POLICY))
    if bank.single is None:
        return bank
    r = next(iter(bank.routes.values()))
    return r.policy, r.cfg


def resolve(policy) -> Bank:
    """The ``policy`` argument of the planning API -> a ``Bank``.

    None: the shipped checkpoint; a str or path: a policy export or bank directory; a
    (Policy, TrainConfig) pair as ``load_policy`` returns; a bare Policy: with the default
    env; a Bank: itself.
    """
    if isinstance(policy, Bank):
        return policy
    if policy is None or isinstance(policy, (str, os.PathLike)):
        return load_bank(os.path.abspath(SHIPPED_POLICY if policy is None
                                         else os.fspath(policy)))
    if (isinstance(policy, tuple) and len(policy) == 2 and isinstance(policy[0], Policy)
            and isinstance(policy[1], TrainConfig)):
        p, cfg = policy
    elif isinstance(policy, Policy):
        p, cfg = policy, None
    else:
        raise TypeError("policy must be None (the shipped checkpoint), a policy export or "
                        "bank directory, a (Policy, TrainConfig) pair as load_policy returns, "
                        f"or a Policy; got {type(policy).__name__}")
    known = _evaluated.get(_content_key(p, cfg)) if cfg is not None else None
    if known is not None:
        return known
    return Bank(_routes({n: (p, cfg, False) for n in targets.TARGETS},
                        lambda n, c: fallback_q5(n, _q5_range(c))))


def resolve_policy(policy, target=None):
    """(Policy, env) that plans ``target`` directly; with no target, the one policy of
    ``policy`` (a ValueError for a bank of several, or a chained target)."""
    bank = resolve(policy)
    if target is None:
        one = bank.single
        if one is None:
            raise ValueError("this bank plans each target with its own policy: name the target")
        return one
    r = bank.route(target)
    return r.policy, r.env


def shipped_env_config():
    """The env the shipped policy (its first target's) was trained in: what ``simulate``
    and the viewer use for a plan that does not carry its own."""
    r = next(iter(resolve(None).routes.values()))
    return r.cfg.env


def home_of(plan, env_cfg) -> np.ndarray | None:
    """The home pose [6] of ``env_cfg`` at ``plan``'s q5 if the plan does not start there,
    else None (float32 tolerance)."""
    home = np.asarray(planning_env(env_cfg).scene.home_q(plan.q5))
    return None if np.allclose(np.asarray(plan.q[0], float), home, atol=1e-4) else home


def env_of(plan):
    """The env config ``plan`` executes in: its own (``Plan.env``). A plan without one (a
    file written before plans carried their env) starts at the home of the env it was made
    in: the shipped policy's, else the earlier policy's (``LEGACY_POLICY``, the one such
    plans came from); one at neither home gets the shipped env, which refuses it."""
    if plan.env is not None:
        return plan.env
    shipped = shipped_env_config()
    legacy = _read_export(os.path.abspath(LEGACY_POLICY))[1].env
    return next((cfg for cfg in (shipped, legacy) if home_of(plan, cfg) is None), shipped)


def q5_choice(policy=None) -> dict:
    """{target: the q5 ``dnpr.plan`` uses for it when none is given} for ``policy``."""
    return {n: r.q5 for n, r in resolve(policy).routes.items()}


__all__ = ["Bank", "Route", "BankError", "UnsolvedTargetWarning", "resolve", "resolve_policy",
           "load_policy", "load_bank", "planning_env", "shipped_env_config", "env_of", "home_of",
           "q5_choice",
           "best_q5", "fallback_q5", "Q5_BIN_MIN_RUNS"]
