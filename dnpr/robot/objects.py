"""The user's object model and its validation against the trained ranges."""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Sequence

import numpy as np

from dnpr.config import RandomizationConfig
from dnpr.envs.physics import ObjectParams, make_params
from dnpr.envs.ur5e import TRAY_LENGTH, TRAY_WIDTH

# the box centre must lie on the tray's top face (it is square: either axis)
TRAY_HALF = min(TRAY_LENGTH, TRAY_WIDTH) / 2


class ExtrapolationWarning(UserWarning):
    """An object lies outside the ranges the policy was trained on."""


_OBJECT_OUT = "object outside the training ranges: "


def as_float(field: str, value) -> float:
    """``value`` as one Python float, or a ValueError naming ``field`` (a bool or a string
    is not taken for a number: ``mass=True`` is not 1 kg)."""
    if isinstance(value, (bool, np.bool_, str, bytes)) or (
            hasattr(value, "dtype") and np.dtype(value.dtype).kind in "bSU"):
        raise ValueError(f"{field} must be one real number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{field} must be one real number, got {value!r}") from None


def as_floats(field: str, value) -> np.ndarray:
    """``value`` (a number, a sequence or an array of them) as a float64 array of its
    shape, each element checked as ``as_float`` checks one; a numeric array passes whole."""
    if hasattr(value, "dtype") and np.dtype(value.dtype).kind in "fiu":
        return np.asarray(value, np.float64)
    raw = np.asarray(value, dtype=object)
    return np.asarray([as_float(field, x) for x in raw.ravel()], np.float64).reshape(raw.shape)


def as_list(value, kind: type, call: str) -> tuple[bool, list]:
    """``value``, one ``kind`` or a non-empty sequence of them -> (it was one, the list);
    anything else (None, a number, an empty list) is a TypeError naming ``call``."""
    if isinstance(value, kind):
        return True, [value]
    try:
        items = list(value)
    except TypeError:  # None, a number: not a sequence at all
        items = []
    if not items or not all(isinstance(x, kind) for x in items):
        raise TypeError(f"{call} takes a{'n' if kind.__name__[0] in 'AEIOU' else ''} "
                        f"{kind.__name__} or a non-empty list of them, got {value!r:.80}")
    return False, items


@dataclasses.dataclass(frozen=True)
class ObjectModel:
    """A cuboid: size (w, l, h) [m], mass [kg], friction (mu_s, mu_k) or one mu, restitution.

    The trained policy and MJX both model one sliding coefficient, so mu_s and mu_k must be
    equal (the paper's sensitivity study and real runs set them equal too). The box starts
    centred on the tray with w along the tray's x, l along its y and h along its normal
    (the shipped bank's env: tray-relative targets; at q5 = pi/2 the tray's x points
    straight out from the arm, world +X, and at q5 = 0 along world +Y: the README's
    glossary). The earlier policy's env (``targets_frame: world``) aligns the box with the
    robot base's x, y, z instead. Table I draws all three edges from one range.
    """

    size: tuple[float, float, float]
    mass: float
    friction: float | tuple[float, float] = 0.5
    restitution: float = 0.0

    def __post_init__(self):
        raw = np.ravel(np.asarray(self.size, dtype=object))
        size = tuple(as_float(f"size[{i}]", x) for i, x in enumerate(raw))
        if len(size) != 3:
            raise ValueError(f"size must be (w, l, h) in metres, got {self.size!r}")
        for name, v in zip("wlh", size):
            if not math.isfinite(v) or v <= 0:
                raise ValueError(f"size.{name} must be a positive finite length [m], got {v}")
        mass = as_float("mass", self.mass)
        if not math.isfinite(mass) or mass <= 0:
            raise ValueError(f"mass must be a positive finite value [kg], got {mass}")
        fr = np.ravel(np.asarray(self.friction, dtype=object))
        fr = np.asarray([as_float("friction", x) for x in fr])
        if fr.size not in (1, 2) or not np.all(np.isfinite(fr)) or np.any(fr < 0):
            raise ValueError(f"friction must be mu or (mu_s, mu_k), finite and >= 0, got {self.friction!r}")
        if fr.size == 2 and abs(fr[0] - fr[1]) > 1e-9:
            raise ValueError(
                f"friction: mu_s={fr[0]} != mu_k={fr[1]}; the policy and MJX model one "
                "sliding coefficient, pass equal values"
            )
        e = as_float("restitution", self.restitution)
        if not math.isfinite(e) or not 0.0 <= e <= 1.0:
            raise ValueError(f"restitution must be within [0, 1], got {e}")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "friction", float(fr[0]))
        object.__setattr__(self, "restitution", e)

    def out_of_range(self, ranges: RandomizationConfig) -> list[str]:
        """Descriptions of every field outside the trained ``ranges`` (empty if inside)."""
        bad = []
        for name, v in zip(("w", "l", "h"), self.size):
            if not ranges.size[0] - 1e-9 <= v <= ranges.size[1] + 1e-9:
                bad.append(f"size.{name}={v} outside the trained {ranges.size}")
        for field in ("mass", "friction", "restitution"):
            lo, hi = getattr(ranges, field)
            v = getattr(self, field)
            if not lo - 1e-9 <= v <= hi + 1e-9:
                bad.append(f"{field}={v} outside the trained ({lo}, {hi})")
        return bad

    def check_range(self, ranges: RandomizationConfig, allow_extrapolation: bool = False):
        """Raise ValueError (or warn, with ``allow_extrapolation``) outside the trained ranges."""
        refuse_or_warn(_OBJECT_OUT, self.out_of_range(ranges), allow_extrapolation)

    def to_params(self, target: int, q5: float = 0.0, placement=(0.0, 0.0),
                  com_offset=(0.0, 0.0, 0.0)) -> ObjectParams:
        return make_params(self.size, self.mass, self.friction, self.restitution,
                           float(q5_array(q5, 1)[0]), target, placement, com_offset)


def q5_array(q5, n: int) -> np.ndarray:
    """The initial wrist-2 angle, one float or one per object -> float32 [n]; rejects a wrong
    shape and a NaN or infinite angle, naming the value."""
    a = as_floats("q5", q5)
    if a.ndim > 1 or (a.ndim == 1 and a.shape[0] != n):
        raise ValueError(f"q5 must be one angle [rad] or one per object ({n}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"q5 must be a finite angle [rad], got {q5!r}")
    return np.broadcast_to(a, (n,)).astype(np.float32)


def refuse_or_warn(prefix: str, bad: list[str], allow_extrapolation: bool):
    """Out-of-range descriptions -> ValueError, or one ExtrapolationWarning each with
    ``allow_extrapolation``, pointing at the caller of the function that called the check
    (the planning API's caller)."""
    if bad and not allow_extrapolation:
        raise ValueError(prefix + "; ".join(bad) + " (pass allow_extrapolation=True to plan anyway)")
    for msg in bad:
        warnings.warn(msg, ExtrapolationWarning, stacklevel=4)


def check_inputs(objects: Sequence[ObjectModel], q5, ranges: RandomizationConfig,
                 allow_extrapolation: bool = False):
    """The planning API's range checks: every object, and q5 (one or one per object; float32
    tolerance, as the planner holds it), against the trained ``ranges``; raise ValueError
    (or warn, with ``allow_extrapolation``) outside them. q5 outside its range: the policy
    never saw the tray start turned further."""
    for o in objects:
        refuse_or_warn(_OBJECT_OUT, o.out_of_range(ranges), allow_extrapolation)
    lo, hi = ranges.q5
    bad = sorted({float(v) for v in q5_array(q5, np.size(q5)) if not lo - 1e-6 <= v <= hi + 1e-6})
    refuse_or_warn("", [f"q5={bad[0] if len(bad) == 1 else bad} outside the trained "
                        f"({lo:.4g}, {hi:.4g}) rad"]
                    if bad else [], allow_extrapolation)


def offsets_array(objects: Sequence[ObjectModel], placement, com_offset):
    """Placement [m, tray x/y] and COM offset [m, box x/y/z] (one, or one per object) ->
    float32 [n, 2], [n, 3]; rejects a wrong shape, a NaN, a box centre off the tray, and a
    centre of mass outside its box, naming the value."""
    n = len(objects)
    out = []
    for name, value, k in (("placement_offset", placement, 2), ("com_offset", com_offset, 3)):
        try:
            a = as_floats(name, value)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be {k} lengths [m], got {value!r}") from None
        if a.shape not in ((k,), (n, k)):
            raise ValueError(f"{name} must be {k} lengths [m] or one such row per object ({n}), "
                             f"got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite, got {value!r}")
        out.append(np.broadcast_to(a, (n, k)))
    place, com = out
    if np.any(np.abs(place) > TRAY_HALF + 1e-9):
        raise ValueError(f"placement_offset {place[np.any(np.abs(place) > TRAY_HALF + 1e-9, -1)][0]} "
                         f"puts the box centre off the tray (|x|, |y| <= {TRAY_HALF} m)")
    for o, c in zip(objects, com):
        half = np.asarray(o.size) / 2
        if np.any(np.abs(c) > half + 1e-9):
            raise ValueError(f"com_offset {tuple(float(x) for x in c)} lies outside the box "
                             f"of size {o.size} "
                             f"(each |offset| <= half its side)")
    return place.astype(np.float32), com.astype(np.float32)


def q5_bin(q5, edges) -> np.ndarray:
    """Index of the bin of ``edges`` (ascending) that holds each q5 (or any value binned so:
    an evaluation's restitution and friction); the end bins take any value beyond them."""
    return np.clip(np.searchsorted(edges, q5, side="right") - 1, 0, len(edges) - 2)


def stack_params(objects: Sequence[ObjectModel], targets: Sequence[int], q5=0.0) -> ObjectParams:
    """Many objects and targets -> one ObjectParams with a leading batch axis."""
    if len(objects) != len(targets):
        raise ValueError(f"got {len(objects)} objects but {len(targets)} targets")
    q5 = q5_array(q5, len(objects))
    # numpy leaves: jit moves them to the device in one go (a jnp.asarray per field cost
    # a third of a single plan's latency)
    return ObjectParams(
        size=np.array([o.size for o in objects], np.float32),
        mass=np.array([o.mass for o in objects], np.float32),
        friction=np.array([o.friction for o in objects], np.float32),
        restitution=np.array([o.restitution for o in objects], np.float32),
        q5=q5,
        target=np.asarray(targets, np.int32),
        placement=np.zeros((len(objects), 2), np.float32),
        com_offset=np.zeros((len(objects), 3), np.float32),
    )
