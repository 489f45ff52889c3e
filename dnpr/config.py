"""Frozen configuration dataclasses, loaded from ``configs/*.yaml``.

Every number a run may tune lives here exactly once, with its check: randomization ranges
(paper Table I), reward weights (Table III), physics and control settings, PPO
hyper-parameters. Configs are frozen and hashable, so they can be static arguments of
``jax.jit``. The fixed constants that are not a run's to tune live, documented, beside the
code they define:

- ``dnpr.envs.rewards.AUTHORS_*``: the authors' reward constants (their code's, fixed:
  ``RewardConfig.variant`` chooses the variant, not its numbers);
- ``dnpr.envs.ur5e``: the robot's parameters (limits, kinematics, tray geometry);
- ``dnpr.planning.simulate.REST_SPEED``: when an executed plan's box counts as resting;
- ``dnpr.planning.chain.RETURN_STEPS``: the return home between two half turns;
- ``dnpr.planning.policies.Q5_BIN_MIN_RUNS``: when an evaluation's q5 bin speaks for a plan;
- ``dnpr.evalfile.BARS``, ``BAR_MIN``: the shipping bars per object ranges a report
  states, and the rate under which ``dnpr.plan`` warns.

``load_config(path, overrides)`` reads YAML, applies ``key=value`` overrides with dotted
names (``ppo.learning_rate=3e-4``) and rejects unknown keys and inconsistent values with a
message that names the field.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import os
from typing import (Any, Callable, Literal, Mapping, Sequence, get_args, get_origin,
                    get_type_hints)

import yaml

from dnpr import targets

Range = tuple[float, float]

MassDistribution = Literal["uniform", "log_uniform"]
RewardVariant = Literal["paper", "authors"]
SignalScope = Literal["batch", "per_target"]
MatmulPrecision = Literal["highest", "default"]
TargetsFrame = Literal["tray", "world"]
Cone = Literal["pyramidal", "elliptic"]
Arm = Literal["pd", "prescribed"]
LrSchedule = Literal["adaptive", "fixed", "linear"]
Activation = Literal["elu", "gelu", "relu", "tanh", "silu"]


class ConfigError(ValueError):
    """A config file or override names an unknown field or holds an inconsistent value."""


class FieldError(ConfigError):
    """One field of one section holds a value outside its range (raised by the section
    itself on construction; ``from_dict`` names the field by its dotted path)."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field, self.problem = field, problem


# The range of a field is declared beside it: ``_spec(default, check, resumable)``. A check
# takes the value and returns what is wrong with it, or None.
Check = Callable[[Any], "str | None"]


def _real(v) -> bool:
    """A finite real number (numpy's scalars included), not a bool."""
    return not isinstance(v, bool) and isinstance(v, numbers.Real) and math.isfinite(v)


def positive(v) -> str | None:
    """A count, duration, rate, size or gain that must be > 0."""
    return None if _real(v) and v > 0 else f"{v!r} must be a positive number"


def non_negative(v) -> str | None:
    return None if _real(v) and v >= 0 else f"{v!r} must be a number >= 0"


def finite(v) -> str | None:
    return None if _real(v) else f"{v!r} must be a finite number"


def within(lo: float, hi: float, *, open_lo: bool = False, open_hi: bool = False) -> Check:
    """A number in [lo, hi] (or the open ends named)."""
    text = f"{'(' if open_lo else '['}{lo:g}, {hi:g}{')' if open_hi else ']'}"

    def check(v):
        ok = _real(v) and (v > lo if open_lo else v >= lo) and (v < hi if open_hi else v <= hi)
        return None if ok else f"{v!r} is not within {text}"
    return check


def optional(check: Check) -> Check:
    """None, or a value passing ``check``."""
    def checked(v):
        problem = None if v is None else check(v)
        return f"{problem} or null" if problem else None
    return checked


def span(lo: float = -math.inf, hi: float = math.inf, *, open_lo: bool = False) -> Check:
    """A (low, high) range of finite numbers with low <= high, both within [lo, hi] (low > lo
    with ``open_lo``)."""
    def check(v):
        if len(v) != 2 or not all(_real(x) for x in v):
            return f"{tuple(v)!r} must be two finite numbers (low, high)"
        a, b = v
        if not a <= b:
            return f"range ({a}, {b}) is inverted"
        if not ((a > lo) if open_lo else (a >= lo)) or not b <= hi:
            if hi == math.inf:
                return f"range ({a}, {b}) must be {'>' if open_lo else '>='} {lo:g}"
            return f"range ({a}, {b}) must lie within {'(' if open_lo else '['}{lo:g}, {hi:g}]"
        return None
    return check


def per_joint(each: Check) -> Check:
    """Six values, one per joint, each passing ``each``."""
    def check(v):
        if len(v) != 6:
            return f"{tuple(v)!r} needs 6 values, one per joint"
        bad = [p for x in v if (p := each(x))]
        return f"{tuple(v)!r}: {bad[0]}" if bad else None
    return check


def widths(v) -> str | None:
    """One or more positive layer widths."""
    ok = v and all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in v)
    return None if ok else f"{v!r} must be one or more positive layer widths"


def target_weights(v) -> str | None:
    if (len(v) != targets.NUM_TARGETS or not all(_real(x) and x >= 0 for x in v)
            or sum(v) <= 0):
        return (f"{tuple(v)} must be {targets.NUM_TARGETS} finite weights >= 0, not all 0, "
                f"one per target in the order {', '.join(targets.TARGETS)}")
    return None


def names_of(choices: tuple[str, ...]) -> Check:
    """Distinct names, each one of ``choices``."""
    def check(v):
        bad = [x for x in v if x not in choices]
        if bad:
            return f"{tuple(v)!r}: {bad[0]!r} is not one of {', '.join(choices)}"
        return f"{tuple(v)!r} names a term twice" if len(set(v)) != len(v) else None
    return check


ABLATABLE = ("live", "ori", "rot", "success", "pos")
"""The reward terms the paper's Fig. 3 ablates: r_L, R_Ori, r_Rot, r_Succ and r_p, the
names ``RewardConfig.ablate`` takes; which of each variant's terms they switch off is
``dnpr.envs.rewards.ABLATED_TERMS``."""


def horizontal_home(v) -> str | None:
    """Six finite joint angles whose joints 2 + 3 + 4 sum to 0 (the tray horizontal)."""
    if len(v) != 6 or not all(_real(x) for x in v):
        return f"{tuple(v)} must be 6 finite joint angles [rad]"
    if abs(v[1] + v[2] + v[3]) > 1e-6:
        return (f"joints 2+3+4 sum to {v[1] + v[2] + v[3]:.6g}, not 0: the tray would not "
                "be horizontal")
    return None


def _spec(default, check: Check | None = None, *, resumable: bool = False):
    """A config field with its range check and whether a resumed run may change it."""
    meta = {"check": check} if check else {}
    if resumable:
        meta["resumable"] = True
    return dataclasses.field(default=default, metadata=meta)


@functools.cache
def _hints(cls) -> dict:
    return get_type_hints(cls)


class _Section:
    """A config section checks its own fields when it is made (from YAML, in code or by
    ``dataclasses.replace``): each ``Literal`` field holds one of its values, each field
    with a check passes it. FieldError names the field."""

    def __post_init__(self):
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if get_origin(hints[f.name]) is Literal and v not in get_args(hints[f.name]):
                raise FieldError(f.name, f"'{v}' is not "
                                 + " or ".join(f"'{c}'" for c in get_args(hints[f.name])))
            check = f.metadata.get("check")
            if check is not None and (problem := check(v)):
                raise FieldError(f.name, problem)


@dataclasses.dataclass(frozen=True)
class RandomizationConfig(_Section):
    """Per-episode sampling ranges (paper Table I), each drawn uniformly unless stated."""

    size: Range = _spec((0.05, 0.15), span(0.0, open_lo=True))
    """Box width/length/height [m], each drawn independently."""
    mass: Range = _spec((0.05, 0.5), span(0.0, open_lo=True), resumable=True)
    """Box mass [kg]."""
    mass_distribution: MassDistribution = _spec("uniform", resumable=True)
    """How the mass is drawn within ``mass``: 'uniform' (Table I) or 'log_uniform' (the
    authors' code)."""
    friction: Range = _spec((0.1, 1.0), span(0.0, open_lo=True), resumable=True)
    """Object/tray friction; one coefficient used as both mu_s and mu_k."""
    restitution: Range = _spec((0.0, 1.0), span(0.0, 1.0), resumable=True)
    """Object/tray coefficient of restitution, mapped to MuJoCo solref."""
    q5: Range = _spec((0.0, math.pi / 2), span(), resumable=True)
    """Initial wrist-2 (fifth joint) angle [rad]: yaws the horizontal tray."""
    yaw: Range = _spec((0.0, 0.0), span(-math.pi / 4, math.pi / 4), resumable=True)
    """The box's start turned about the tray's normal from aligned [rad] (the goal turns
    with it). (0, 0), the paper's: aligned. The second half of a chained 180 starts a few
    degrees off, where roll-90 loses up to a fifth of its boxes (BUILD_NOTES "Banks");
    training only: every plan assumes the box aligned."""
    placement_x: Range = _spec((0.0, 0.0), span(-0.1, 0.1), resumable=True)
    """The box centre's start offset on the tray along the tray's x [m] (Fig. 4's placement
    offset). (0, 0), the paper's: centred. Training only, as ``yaw``: every plan assumes the
    box centred."""
    placement_y: Range = _spec((0.0, 0.0), span(-0.1, 0.1), resumable=True)
    """The same along the tray's y [m]: the first half of a chained roll-180 leaves the box
    a median 4 cm toward -y (BUILD_NOTES "Banks")."""
    target_weights: tuple[float, ...] = _spec((1.0,) * targets.NUM_TARGETS, target_weights,
                                              resumable=True)
    """Relative probability of each rotation direction, in ``dnpr.targets.TARGET_LIST``
    order (pitch-90, pitch-180, roll-90, roll-180, yaw-90, yaw+90). The paper: uniform. A
    training curriculum may favour unsolved directions; evaluation always draws uniformly."""
    follow_success: float = _spec(0.0, within(0.0, 1.0), resumable=True)
    """Target weights that follow per-direction success: each new episode's direction is
    drawn with weight ``target_weights[t] * (1 - follow_success * rho[t])``, rho[t] the
    authors' batch success signal of direction t's envs (``reward.signals: per_target``).
    0: fixed weights; 0.9: a direction every env of which succeeds keeps a tenth of its
    weight. Training only, as the weights."""


REWARD_VARIANTS = get_args(RewardVariant)
"""RewardConfig.variant's values (dnpr.envs.rewards)."""
SIGNAL_SCOPES = get_args(SignalScope)
"""RewardConfig.signals' values."""


@dataclasses.dataclass(frozen=True)
class RewardConfig(_Section):
    """Reward weights (paper Table III), success-kernel constants and the success test."""

    variant: RewardVariant = "paper"
    """'paper': Table III with these weights; 'authors': the reward of the authors' code,
    with its curriculum on the mean episode step (dnpr.envs.rewards; its constants are
    theirs and fixed, only the success test below is shared)."""
    signals: SignalScope = "batch"
    """What the authors' batch signals (rho, which gates the penalties, and the mean episode
    step of the curriculum s) average over: 'batch', the whole batch as in their code;
    'per_target', each env's own target's envs (so one direction's successes do not set
    another's penalty scale). Fixed for a run (it sets the train state's signal shape)."""
    ablate: tuple[str, ...] = _spec((), names_of(ABLATABLE))
    """Reward terms switched off (the paper's Fig. 3 ablations): any of ``ABLATABLE``, in
    either variant (``rewards.ABLATED_TERMS`` maps them to the authors' terms). The terms
    are still computed and logged; they leave the reward only."""
    live: float = _spec(1.0, finite)
    """Constant survival reward r_L."""
    ori: float = _spec(1.0, finite)
    """Orientation reward r_Ori = trace(R_O^T R_goal), in [-1, 3]."""
    rot: float = _spec(1.0, finite)
    """Rotation-direction reward r_Rot = sum_i (R_t[:, i] x R_{t-1}[:, i]) . U."""
    pos: float = _spec(1.0, finite)
    """EE/object XY distance penalty r_p = -||p_O - p_EE||_xy."""
    success: float = _spec(50.0, finite)
    """Sparse success reward alpha * K(3 - r_Ori) * K(d_p)."""
    joint_pos: float = _spec(1.0, finite)
    """Penalty -||q - q0|| (scaled by the mean success)."""
    joint_vel: float = _spec(0.1, finite)
    """Penalty -||qd|| (Table III's r_qdot, scaled by the mean success)."""
    action: float = _spec(1.0, finite)
    """Penalty -||a|| (scaled by the mean success)."""
    action_rate: float = _spec(1.0, finite)
    """Penalty -||a - a_prev|| (scaled by the mean success)."""
    touchdown: float = _spec(0.0, within(0.0, math.inf))
    """Penalty per m/s of the box's approach speed toward the tray at a touchdown (a
    box/tray contact that begins within the control step), in either variant: for a catch
    that rides down with the box (the paper's conclusion on high-impact catches). 0, the
    paper's and the authors': off, and not computed."""
    kernel_a: float = _spec(10.0, positive)
    """Logistic kernel K(x) = 1 / (exp(a x) + b + exp(-a x)): sharpness a."""
    kernel_b: float = _spec(2.0, within(-2.0, math.inf, open_lo=True))
    """Logistic kernel offset b (K(0) = 1 / (2 + b))."""
    axis_cos_threshold: float = _spec(0.5, within(0.0, 1.0, open_lo=True, open_hi=True))
    """Success needs the box's z and y axes each within arccos(this) of the goal's (0.5:
    60 degrees), both in the target frame (the authors' test; the paper's r_Ori > 2 bounds
    the whole rotation by 60 degrees instead)."""
    dist_threshold: float = _spec(0.1, positive)
    """Success needs the EE/object distance d_p below this [m]."""


MATMUL_PRECISIONS = get_args(MatmulPrecision)
"""EnvConfig.matmul_precision's values (dnpr.envs.physics.physics_precision)."""
TARGET_FRAMES = get_args(TargetsFrame)
"""EnvConfig.targets_frame's values."""


@dataclasses.dataclass(frozen=True)
class EnvConfig(_Section):
    """The reorientation MDP: control, physics and episode settings."""

    base_yaw: float = _spec(math.pi, finite)
    """The robot base's turn about the vertical from the UR DH base frame [rad]: pi (ROS
    base_link, the authors') has the arm reach along world +X at shoulder pan 0, so the world
    is the frame of the paper's target Euler angles."""
    home: tuple[float, ...] = _spec((0.0, -math.pi / 4, math.pi / 2, -math.pi / 4, 0.0, 0.0),
                                    horizontal_home)
    """Home joint angles [rad] (the authors': tray out in front, elbow mid-range); joints
    2+3+4 must sum to 0 (tray horizontal for every q5); joint 5 is replaced by the drawn q5."""
    targets_frame: TargetsFrame = "tray"
    """'tray': the box starts aligned with the tray, and the goal, r_Rot's axis U and the
    success test turn with the tray (the authors' code); 'world': the box starts aligned
    with the robot base and the targets are fixed in the world (kept for comparison). The
    tray frame: x along the tray (the flange axis), z its normal; at home it is the world
    frame for q5 = pi/2 (tray straight out along +X) and yawed +90 degrees for q5 = 0."""
    ctrl_dt: float = _spec(0.05, positive)
    """Policy period [s] (20 Hz); eq. (1) integrates over this."""
    substeps: int = _spec(6, positive)
    """Physics steps per policy step (6 -> 120 Hz physics, as the paper)."""
    episode_length: int = _spec(100, positive)
    """Steps before truncation (100 x 50 ms = 5 s)."""
    action_scale: float = _spec(40.0, positive)
    """Joint acceleration [rad/s^2] of a unit action."""
    max_jerk_step: float = _spec(10.0, positive)
    """Largest change of joint acceleration per policy step [rad/s^2] (paper: 10)."""
    hold_kp: float = _spec(0.0, non_negative)
    """Feedback toward home added to the requested acceleration [1/s^2], on the planner's
    own q estimate (0: the paper; ``dnpr.control.command``)."""
    hold_kd: float = _spec(0.0, non_negative)
    """Damping of the planned joint velocity in the same feedback [1/s] (0: the paper)."""
    action_delta: float = _spec(0.0, within(0.0, 1.0))
    """0: the action is the normalized acceleration (the paper). > 0: the action changes the
    normalized acceleration by this gain per step (the authors' draft: 0.2)."""
    solver_iterations: int = _spec(6, positive)
    """MJX Newton iterations (capped: a batched while-loop waits for its slowest env; 4 lets
    a box on a tilted tray slide where friction should hold it, 6 matches 20)."""
    ls_iterations: int = _spec(6, positive)
    """MJX line-search iterations."""
    cone: Cone = "pyramidal"
    """Friction cone: 'pyramidal' or 'elliptic'."""
    matmul_precision: MatmulPrecision = "highest"
    """Precision of the physics' float32 matrix products: 'highest' (full float32 on every
    backend) or 'default' (the backend's own: TensorFloat-32, 10 mantissa bits, on NVIDIA
    Ampere and later GPUs, which the GPU runs before this option used; a CPU computes
    float32 either way). Policy networks keep the backend's default."""
    contact_timeconst: float = _spec(0.02, positive)
    """Box/tray contact time constant [s]; sets stiffness 1/tc^2 (solref is negative)."""
    plastic_speed: float = _spec(0.5, non_negative, resumable=True)
    """Bounce threshold [m/s]: a box/tray contact that begins with an approach slower than
    this (normal relative speed + 0.05 m x angular) is critically damped until it ends, as
    is a shallow, slow one (a box resting on the tray, which an underdamped contact keeps
    rocking; BUILD_NOTES.md); restitution acts on the faster impacts only. 0.5 is PhysX's
    (IsaacLab's ``bounce_threshold_velocity``, which the authors' simulator ran): an approach
    at 0.4 m/s does not bounce, one at 0.8 does. Resumable: a physics setting a specialist
    may be continued on (runs before it: 0.2, with the resting test alone)."""
    plastic_penetration: float = _spec(0.002, non_negative, resumable=True)
    """Penetration [m] under which a contact slower than ``plastic_speed`` counts as resting
    (an impact's is cm)."""
    kp: tuple[float, ...] = _spec((6000.0,) * 6, per_joint(positive))
    """Joint PD stiffness [Nm/rad] (the authors' IsaacLab draft: 6000)."""
    kd: tuple[float, ...] = _spec((250.0,) * 6, per_joint(non_negative))
    """Joint PD damping [Nm s/rad] (the authors' IsaacLab draft: 250)."""
    gravity_compensation: bool = True
    """Compensate arm gravity in the actuators, as the UR controller does."""
    arm: Arm = _spec("pd", resumable=True)
    """How the tray follows the planned joint trajectory: 'pd' (the arm's six joints
    simulated, driven by PD toward eq. (1)'s q, qd at every physics step, as the authors'
    IsaacLab arm; the tray lags by up to ~1 cm) or 'prescribed' (no arm in the physics: the
    tray is a free body set at every physics step to the pose and twist the planned q, qd
    give through the UR5e's forward kinematics, as a stiff position-controlled robot
    tracks, so the scene's tree is the tray and the box; ``dnpr.envs.physics.Scene``).
    Resumable: a physics setting a policy may be continued on."""
    observe_start: bool = _spec(False, resumable=True)
    """Append the box's start on the tray to the actor's observation (``ReorientEnv``:
    placement x, y and start yaw, scaled by ``START_OBS_SCALE``), so one policy can plan
    for a box that does not start centred and aligned, as the second half of a chained
    180 does (False: the paper's 29-d observation, every shipped policy). A run may turn
    it on when it continues (``dnpr.training.checkpoints``: the first layers widen with
    zero weights, so the policy acts as before until it learns to use the start)."""
    drop_height: float = _spec(1.0, positive)
    """Early termination when |z_EE - z_O| exceeds this [m]."""
    drop_below: float | None = _spec(None, optional(positive))
    """Early termination also when the box centre is more than this [m] below the tray top
    (the authors': 0.1; None: the paper, only ``drop_height``)."""
    randomization: RandomizationConfig = RandomizationConfig()
    reward: RewardConfig = RewardConfig()

    @property
    def physics_dt(self) -> float:
        return self.ctrl_dt / self.substeps


@dataclasses.dataclass(frozen=True)
class PPOConfig(_Section):
    """Clipped PPO (RL-Games style) hyper-parameters."""

    actor_hidden: tuple[int, ...] = _spec((512, 256, 128), widths)
    """Actor MLP hidden layer sizes."""
    critic_hidden: tuple[int, ...] = _spec((512, 256, 128), widths)
    """Critic MLP hidden layer sizes."""
    activation: Activation = "elu"
    """Hidden activation: 'elu', 'gelu', 'relu', 'tanh' or 'silu'."""
    init_log_std: float = _spec(0.0, finite)
    """Initial state-independent log standard deviation of the actions."""
    min_log_std: float | None = _spec(None, optional(finite), resumable=True)
    """Floor of that log standard deviation (None: none, the paper). Resumable: a run
    whose std collapsed can be continued with its exploration held at exp(min_log_std)."""
    noise_rho: float = _spec(0.0, within(0.0, 1.0, open_hi=True), resumable=True)
    """Step-to-step correlation of the exploration noise, in [0, 1): AR(1) noise
    eps_t = rho eps_{t-1} + sqrt(1 - rho^2) xi_t (0: i.i.d., plain PPO; 0.9: ~10 steps)."""
    learning_rate: float = _spec(1e-3, positive)
    """Initial Adam learning rate."""
    lr_schedule: LrSchedule = "adaptive"
    """'adaptive' (KL-driven, RL-Games) or 'fixed' (constant) or 'linear' (decay to 0)."""
    kl_threshold: float = _spec(0.008, positive)
    """Adaptive schedule: KL target; lr /1.5 above 2x, x1.5 below 0.5x."""
    min_lr: float = _spec(1e-6, positive)
    """Adaptive schedule lower bound."""
    max_lr: float = _spec(1e-2, positive)
    """Adaptive schedule upper bound."""
    gamma: float = _spec(0.99, within(0.0, 1.0))
    """Discount."""
    gae_lambda: float = _spec(0.95, within(0.0, 1.0))
    """GAE lambda."""
    clip_eps: float = _spec(0.2, positive)
    """Surrogate and value clipping range."""
    value_coef: float = _spec(2.0, non_negative)
    """Value-loss coefficient (RL-Games critic_coef)."""
    entropy_coef: float = _spec(0.0, non_negative, resumable=True)
    """Entropy bonus coefficient."""
    bounds_coef: float = _spec(1e-3, non_negative)
    """Bounds loss on the action mean beyond +-bound."""
    bounds: float = _spec(1.1, positive)
    """Soft bound of the action mean for the bounds loss."""
    max_grad_norm: float = _spec(1.0, positive)
    """Global-norm gradient clipping."""
    horizon: int = _spec(32, positive)
    """Rollout steps per env per update."""
    num_epochs: int = _spec(5, positive)
    """Passes over the batch per update."""
    num_minibatches: int = _spec(4, positive)
    """Minibatches per epoch."""
    normalize_advantages: bool = True
    """Normalize advantages per minibatch."""
    normalize_values: bool = True
    """Running mean/std normalization of the value target."""


@dataclasses.dataclass(frozen=True)
class TrainConfig(_Section):
    """A training run: env, PPO and driver settings."""

    name: str = _spec("run", resumable=True)
    """Run name (directory under runs/ by default)."""
    seed: int = 0
    """Root PRNG seed."""
    num_envs: int = _spec(4096, positive)
    """Parallel environments (divisible by the device count)."""
    num_updates: int = _spec(1000, positive, resumable=True)
    """PPO updates in total."""
    updates_per_chunk: int = _spec(10, positive, resumable=True)
    """Updates per jitted chunk between logs/checkpoints."""
    checkpoint_every: int = _spec(50, positive, resumable=True)
    """Updates between checkpoints."""
    keep_checkpoints: int = _spec(3, positive)
    """Checkpoints kept by the orbax manager."""
    checkpoint_env_state: bool = True
    """Save env states in checkpoints (exact resume); off for big GPU runs (~12 KB per env)."""
    reg_success_scale: bool = True
    """Scale regularization penalties by the running mean success reward (paper III-A-4)."""
    reg_scale_min: float = _spec(0.0, within(0.0, 1.0), resumable=True)
    """Floor of that scale (0: the paper). A departure for runs where the unregularized arm
    flails until it flings the box away (BUILD_NOTES.md, the first GPU runs)."""
    env: EnvConfig = EnvConfig()
    ppo: PPOConfig = PPOConfig()

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.ppo.horizon

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.ppo.num_minibatches


def _convert(value: Any, target: Any, path: str) -> Any:
    """Coerce a YAML value to the type of the default ``target``."""
    if dataclasses.is_dataclass(target):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        return _from_dict(type(target), value, path + ".")
    if isinstance(target, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if target and isinstance(target[0], (int, float)):
            return tuple(_convert(v, target[0], f"{path}[{i}]") for i, v in enumerate(value))
        return tuple(value)
    if isinstance(target, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true/false, got {value!r}")
        return value
    if isinstance(target, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value  # exact (a float round trip loses digits past 2**53)
        try:
            whole = not isinstance(value, bool) and float(value) == int(float(value))
        except (TypeError, ValueError, OverflowError):  # 'many', None, inf
            whole = False
        if not whole:
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return int(float(value))
    if isinstance(target, float):
        try:
            if isinstance(value, bool):
                raise TypeError
            return float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{path}: expected a number, got {value!r}") from None
    if isinstance(target, str):
        return str(value)
    return value


def _from_dict(cls, data: Mapping[str, Any], prefix: str = ""):
    fields = {f.name: f for f in dataclasses.fields(cls)}
    default = cls()
    kwargs = {}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(
                f"unknown config key '{prefix}{key}' (valid: {', '.join(sorted(fields))})"
            )
        kwargs[key] = _convert(value, getattr(default, key), prefix + key)
    try:
        return cls(**kwargs)
    except FieldError as e:  # the section's own check: name the field by its dotted path
        raise ConfigError(f"{prefix}{e}") from None


def _parse_override(text: str) -> tuple[list[str], Any]:
    if "=" not in text:
        raise ConfigError(f"override '{text}' is not of the form key=value")
    key, raw = text.split("=", 1)
    try:
        return key.strip().split("."), yaml.safe_load(raw)
    except yaml.YAMLError as e:
        raise ConfigError(f"override '{text}': its value is not valid YAML "
                          f"({_yaml_problem(e)})") from None


def _yaml_problem(e: yaml.YAMLError) -> str:
    """PyYAML's reason and place in one line."""
    mark = getattr(e, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return f"{getattr(e, 'problem', None) or e}{where}"


def _nested_set(data: dict, keys: Sequence[str], value: Any) -> None:
    for k in keys[:-1]:
        data = data.setdefault(k, {})
        if not isinstance(data, dict):
            raise ConfigError(f"override path '{'.'.join(keys)}' crosses a non-mapping")
    data[keys[-1]] = value


def resumable_fields(cls=None, prefix: str = "") -> tuple[str, ...]:
    """The dotted paths of the fields declared ``resumable`` (``_spec``'s field metadata):
    what a resumed run may change (no array of the saved state depends on them: loss,
    exploration, curriculum and logging settings, the object and q5 ranges; and
    ``env.observe_start``, turned on, whose arrays the restore widens)."""
    cls = cls or TrainConfig
    out = []
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(f.default):
            out += resumable_fields(type(f.default), f"{prefix}{f.name}.")
        elif f.metadata.get("resumable"):
            out.append(prefix + f.name)
    return tuple(out)


def validate(cfg: TrainConfig, num_devices: int = 1) -> TrainConfig:
    """The checks across fields and sections (each field's own range is checked by its
    section when it is made); ConfigError naming the field."""
    if cfg.num_envs % num_devices:
        raise ConfigError(
            f"num_envs: {cfg.num_envs} is not divisible by the {num_devices} devices"
        )
    if cfg.batch_size % cfg.ppo.num_minibatches:
        raise ConfigError(
            f"ppo.num_minibatches: {cfg.ppo.num_minibatches} does not divide the batch "
            f"num_envs*horizon = {cfg.batch_size}"
        )
    r = cfg.env.randomization
    if r.follow_success > 0 and (cfg.env.reward.variant, cfg.env.reward.signals) != (
            "authors", "per_target"):
        raise ConfigError(f"env.randomization.follow_success: {r.follow_success} needs the "
                          "per-direction success of env.reward.variant authors with "
                          "env.reward.signals per_target")
    if cfg.ppo.min_lr > cfg.ppo.max_lr:
        raise ConfigError(f"ppo.min_lr: {cfg.ppo.min_lr} is above ppo.max_lr {cfg.ppo.max_lr}")
    if cfg.num_updates % cfg.updates_per_chunk:
        raise ConfigError(
            f"updates_per_chunk: {cfg.updates_per_chunk} does not divide "
            f"num_updates {cfg.num_updates}"
        )
    return cfg


START_OFFSETS = ("yaw", "placement_x", "placement_y")
"""The randomization ranges of the box's start pose on the tray, training only."""


def uniform_targets(env_cfg: EnvConfig | None) -> EnvConfig | None:
    """The env as plans are made, simulated and evaluated in: every rotation direction
    equally likely and the box aligned at the start (a training curriculum's
    ``randomization.target_weights`` and ``follow_success``, and the start ``yaw`` and
    ``placement_*`` ranges, left out). None (the default env, as ``envs.make`` takes it)
    is returned as it is."""
    if env_cfg is None:
        return None
    r = env_cfg.randomization
    uniform = RandomizationConfig().target_weights
    start = {f: (0.0, 0.0) for f in START_OFFSETS}
    if (tuple(r.target_weights) == uniform and r.follow_success == 0
            and all(tuple(getattr(r, f)) == (0, 0) for f in START_OFFSETS)):
        return env_cfg
    return dataclasses.replace(env_cfg, randomization=dataclasses.replace(
        r, target_weights=uniform, follow_success=0.0, **start))


def from_dict(data: Mapping[str, Any], overrides: Sequence[str] = ()) -> TrainConfig:
    """Build a validated TrainConfig from a nested mapping plus ``key=value`` overrides."""
    data = _deep_copy(dict(data or {}))
    for text in overrides:
        keys, value = _parse_override(text)
        _nested_set(data, keys, value)
    return validate(_from_dict(TrainConfig, data))


def read_yaml(path) -> Any:
    """The YAML document at ``path`` ({} if empty); ConfigError naming the file, the
    reason and the place if it is not YAML."""
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except yaml.YAMLError as e:
        raise ConfigError(f"{os.fspath(path)}: not valid YAML ({_yaml_problem(e)})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{os.fspath(path)}: not a text file (YAML expected)") from None
    except IsADirectoryError:
        raise ConfigError(f"{os.fspath(path)}: a directory, not a YAML file") from None
    except FileNotFoundError:
        raise ConfigError(f"{os.fspath(path)}: no such file") from None
    return {} if data is None else data


def packaged_configs() -> list[str]:
    """The names of the configs that ship inside the package (``dnpr/configs/*.yaml``)."""
    from importlib import resources

    return sorted(f.name[:-5] for f in (resources.files("dnpr") / "configs").iterdir()
                  if f.name.endswith(".yaml"))


def packaged_config(name: str) -> str:
    """The path of a config that ships inside the package (``dnpr/configs/NAME.yaml``;
    ``configs/`` at the checkout's top links to it): found from an installed wheel and from
    any working directory. ValueError naming the ones there for an unknown name."""
    from importlib import resources

    folder = resources.files("dnpr") / "configs"
    path = folder / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"no packaged config '{name}'; there are: {', '.join(packaged_configs())}")
    return str(path)


def _merged(base: dict, over: dict) -> dict:
    """``over`` written over ``base``, section by section (a mapping merges, any other value
    replaces)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def read_config_file(path: str, _seen: tuple = ()) -> dict:
    """The YAML config at ``path`` as a dict, with ``extends: OTHER.yaml`` (a path relative
    to the file) resolved: the other config first, this one's fields written over it, so
    a variant names only what it changes."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise ConfigError(f"{path}: extends must name a config file, got {parent!r}")
    base = os.path.join(os.path.dirname(os.fspath(path)), parent)
    if not os.path.isfile(base):
        raise ConfigError(f"{path}: extends {parent}: no such file beside it")
    if os.path.realpath(base) in _seen + (os.path.realpath(path),):
        raise ConfigError(f"{path}: extends {parent}, which extends it back")
    return _merged(read_config_file(base, _seen + (os.path.realpath(path),)), data)


def load_config(path: str | None = None, overrides: Sequence[str] = ()) -> TrainConfig:
    """Load ``path`` (YAML, ``extends`` resolved) with overrides; ``None`` gives the
    defaults."""
    return from_dict({} if path is None else read_config_file(path), overrides)


def to_dict(cfg) -> dict:
    """Plain nested dict (tuples as lists), the inverse of ``from_dict``."""

    def conv(v):
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v

    return conv(dataclasses.asdict(cfg))


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict:
    """A nested config dict -> {"ppo.learning_rate": 3e-4, ...}."""
    out = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _deep_copy(d):
    if isinstance(d, dict):
        return {k: _deep_copy(v) for k, v in d.items()}
    return d
