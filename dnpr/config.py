"""Frozen configuration dataclasses, loaded from ``configs/*.yaml``.

Every tunable number of the project lives here exactly once: randomization ranges (paper
Table I), reward weights (Table III), physics and control settings, PPO hyper-parameters.
Configs are frozen and hashable, so they can be static arguments of ``jax.jit``.

``load_config(path, overrides)`` reads YAML, applies ``key=value`` overrides with dotted
names (``ppo.learning_rate=3e-4``) and rejects unknown keys and inconsistent values with a
message that names the field.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, Literal, Mapping, Sequence, get_args, get_origin, get_type_hints

import yaml

from dnpr import targets

Range = tuple[float, float]

RESUMABLE = {"resumable": True}
"""Field metadata: a resumed run may change this field (it changes no array of the saved
state: loss, exploration, curriculum and logging settings, the object and q5 ranges)."""
MassDistribution = Literal["uniform", "log_uniform"]
RewardVariant = Literal["paper", "authors"]
SignalScope = Literal["batch", "per_target"]
MatmulPrecision = Literal["highest", "default"]
TargetsFrame = Literal["tray", "world"]
Cone = Literal["pyramidal", "elliptic"]
LrSchedule = Literal["adaptive", "fixed", "linear"]
Activation = Literal["elu", "gelu", "relu", "tanh", "silu"]


@dataclasses.dataclass(frozen=True)
class RandomizationConfig:
    """Per-episode sampling ranges (paper Table I), each drawn uniformly unless stated."""

    size: Range = (0.05, 0.15)
    """Box width/length/height [m], each drawn independently."""
    mass: Range = dataclasses.field(default=(0.05, 0.5), metadata=RESUMABLE)
    """Box mass [kg]."""
    mass_distribution: MassDistribution = dataclasses.field(default="uniform",
                                                            metadata=RESUMABLE)
    """How the mass is drawn within ``mass``: 'uniform' (Table I) or 'log_uniform' (the
    authors' code)."""
    friction: Range = dataclasses.field(default=(0.1, 1.0), metadata=RESUMABLE)
    """Object/tray friction; one coefficient used as both mu_s and mu_k."""
    restitution: Range = dataclasses.field(default=(0.0, 1.0), metadata=RESUMABLE)
    """Object/tray coefficient of restitution, mapped to MuJoCo solref."""
    q5: Range = dataclasses.field(default=(0.0, math.pi / 2), metadata=RESUMABLE)
    """Initial wrist-2 (fifth joint) angle [rad]: yaws the horizontal tray."""
    target_weights: tuple[float, ...] = dataclasses.field(
        default=(1.0,) * targets.NUM_TARGETS, metadata=RESUMABLE)
    """Relative probability of each rotation direction, in ``dnpr.targets.TARGET_LIST``
    order (pitch-90, pitch-180, roll-90, roll-180, yaw-90, yaw+90). The paper: uniform. A
    training curriculum may favour unsolved directions; evaluation always draws uniformly."""


REWARD_VARIANTS = get_args(RewardVariant)
"""RewardConfig.variant's values (dnpr.envs.rewards)."""
SIGNAL_SCOPES = get_args(SignalScope)
"""RewardConfig.signals' values."""


@dataclasses.dataclass(frozen=True)
class RewardConfig:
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
    live: float = 1.0
    """Constant survival reward r_L."""
    ori: float = 1.0
    """Orientation reward r_Ori = trace(R_O^T R_goal), in [-1, 3]."""
    rot: float = 1.0
    """Rotation-direction reward r_Rot = sum_i (R_t[:, i] x R_{t-1}[:, i]) . U."""
    pos: float = 1.0
    """EE/object XY distance penalty r_p = -||p_O - p_EE||_xy."""
    success: float = 50.0
    """Sparse success reward alpha * K(3 - r_Ori) * K(d_p)."""
    joint_pos: float = 1.0
    """Penalty -||q - q0|| (scaled by the mean success)."""
    joint_vel: float = 0.1
    """Penalty -||qd|| (Table III's r_qdot, scaled by the mean success)."""
    action: float = 1.0
    """Penalty -||a|| (scaled by the mean success)."""
    action_rate: float = 1.0
    """Penalty -||a - a_prev|| (scaled by the mean success)."""
    kernel_a: float = 10.0
    """Logistic kernel K(x) = 1 / (exp(a x) + b + exp(-a x)): sharpness a."""
    kernel_b: float = 2.0
    """Logistic kernel offset b (K(0) = 1 / (2 + b))."""
    axis_cos_threshold: float = 0.5
    """Success needs the box's z and y axes each within arccos(this) of the goal's (0.5:
    60 degrees), both in the target frame (the authors' test; the paper's r_Ori > 2 bounds
    the whole rotation by 60 degrees instead)."""
    dist_threshold: float = 0.1
    """Success needs the EE/object distance d_p below this [m]."""


MATMUL_PRECISIONS = get_args(MatmulPrecision)
"""EnvConfig.matmul_precision's values (dnpr.envs.physics.physics_precision)."""
TARGET_FRAMES = get_args(TargetsFrame)
"""EnvConfig.targets_frame's values."""


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The reorientation MDP: control, physics and episode settings."""

    base_yaw: float = math.pi
    """The robot base's turn about the vertical from the UR DH base frame [rad]: pi (ROS
    base_link, the authors') has the arm reach along world +X at shoulder pan 0, so the world
    is the frame of the paper's target Euler angles."""
    home: tuple[float, ...] = (0.0, -math.pi / 4, math.pi / 2, -math.pi / 4, 0.0, 0.0)
    """Home joint angles [rad] (the authors': tray out in front, elbow mid-range); joints
    2+3+4 must sum to 0 (tray horizontal for every q5); joint 5 is replaced by the drawn q5."""
    targets_frame: TargetsFrame = "tray"
    """'tray': the box starts aligned with the tray, and the goal, r_Rot's axis U and the
    success test turn with the tray (the authors' code); 'world': the box starts aligned
    with the robot base and the targets are fixed in the world (kept for comparison). The
    tray frame: x along the tray (the flange axis), z its normal; at home it is the world
    frame for q5 = pi/2 (tray straight out along +X) and yawed +90 degrees for q5 = 0."""
    ctrl_dt: float = 0.05
    """Policy period [s] (20 Hz); eq. (1) integrates over this."""
    substeps: int = 6
    """Physics steps per policy step (6 -> 120 Hz physics, as the paper)."""
    episode_length: int = 100
    """Steps before truncation (100 x 50 ms = 5 s)."""
    action_scale: float = 40.0
    """Joint acceleration [rad/s^2] of a unit action."""
    max_jerk_step: float = 10.0
    """Largest change of joint acceleration per policy step [rad/s^2] (paper: 10)."""
    hold_kp: float = 0.0
    """Feedback toward home added to the requested acceleration [1/s^2], on the planner's
    own q estimate (0: the paper; ``dnpr.control.command``)."""
    hold_kd: float = 0.0
    """Damping of the planned joint velocity in the same feedback [1/s] (0: the paper)."""
    action_delta: float = 0.0
    """0: the action is the normalized acceleration (the paper). > 0: the action changes the
    normalized acceleration by this gain per step (the authors' draft: 0.2)."""
    solver_iterations: int = 6
    """MJX Newton iterations (capped: a batched while-loop waits for its slowest env; 4 lets
    a box on a tilted tray slide where friction should hold it, 6 matches 20)."""
    ls_iterations: int = 6
    """MJX line-search iterations."""
    cone: Cone = "pyramidal"
    """Friction cone: 'pyramidal' or 'elliptic'."""
    matmul_precision: MatmulPrecision = "highest"
    """Precision of the physics' float32 matrix products: 'highest' (full float32 on every
    backend) or 'default' (the backend's own: TensorFloat-32, 10 mantissa bits, on NVIDIA
    Ampere and later GPUs, which the GPU runs before this option used; a CPU computes
    float32 either way). Policy networks keep the backend's default."""
    contact_timeconst: float = 0.02
    """Box/tray contact time constant [s]; sets stiffness 1/tc^2 (solref is negative)."""
    plastic_speed: float = 0.2
    """Box/tray relative speed [m/s] (+ 0.05 m x angular) under which a shallow contact is
    critically damped: restitution acts on impacts, not on a resting box (which an
    underdamped contact keeps rocking; BUILD_NOTES.md)."""
    plastic_penetration: float = 0.002
    """Penetration [m] under which a slow contact counts as resting (an impact's is cm)."""
    kp: tuple[float, ...] = (6000.0, 6000.0, 6000.0, 6000.0, 6000.0, 6000.0)
    """Joint PD stiffness [Nm/rad] (the authors' IsaacLab draft: 6000)."""
    kd: tuple[float, ...] = (250.0, 250.0, 250.0, 250.0, 250.0, 250.0)
    """Joint PD damping [Nm s/rad] (the authors' IsaacLab draft: 250)."""
    gravity_compensation: bool = True
    """Compensate arm gravity in the actuators, as the UR controller does."""
    drop_height: float = 1.0
    """Early termination when |z_EE - z_O| exceeds this [m]."""
    drop_below: float | None = None
    """Early termination also when the box centre is more than this [m] below the tray top
    (the authors': 0.1; None: the paper, only ``drop_height``)."""
    randomization: RandomizationConfig = RandomizationConfig()
    reward: RewardConfig = RewardConfig()

    @property
    def physics_dt(self) -> float:
        return self.ctrl_dt / self.substeps


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Clipped PPO (RL-Games style) hyper-parameters."""

    actor_hidden: tuple[int, ...] = (512, 256, 128)
    """Actor MLP hidden layer sizes."""
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    """Critic MLP hidden layer sizes."""
    activation: Activation = "elu"
    """Hidden activation: 'elu', 'gelu', 'relu', 'tanh' or 'silu'."""
    init_log_std: float = 0.0
    """Initial state-independent log standard deviation of the actions."""
    min_log_std: float | None = dataclasses.field(default=None, metadata=RESUMABLE)
    """Floor of that log standard deviation (None: none, the paper). Resumable: a run
    whose std collapsed can be continued with its exploration held at exp(min_log_std)."""
    noise_rho: float = dataclasses.field(default=0.0, metadata=RESUMABLE)
    """Step-to-step correlation of the exploration noise, in [0, 1): AR(1) noise
    eps_t = rho eps_{t-1} + sqrt(1 - rho^2) xi_t (0: i.i.d., plain PPO; 0.9: ~10 steps)."""
    learning_rate: float = 1e-3
    """Initial Adam learning rate."""
    lr_schedule: LrSchedule = "adaptive"
    """'adaptive' (KL-driven, RL-Games) or 'fixed' (constant) or 'linear' (decay to 0)."""
    kl_threshold: float = 0.008
    """Adaptive schedule: KL target; lr /1.5 above 2x, x1.5 below 0.5x."""
    min_lr: float = 1e-6
    """Adaptive schedule lower bound."""
    max_lr: float = 1e-2
    """Adaptive schedule upper bound."""
    gamma: float = 0.99
    """Discount."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_eps: float = 0.2
    """Surrogate and value clipping range."""
    value_coef: float = 2.0
    """Value-loss coefficient (RL-Games critic_coef)."""
    entropy_coef: float = dataclasses.field(default=0.0, metadata=RESUMABLE)
    """Entropy bonus coefficient."""
    bounds_coef: float = 1e-3
    """Bounds loss on the action mean beyond +-bound."""
    bounds: float = 1.1
    """Soft bound of the action mean for the bounds loss."""
    max_grad_norm: float = 1.0
    """Global-norm gradient clipping."""
    horizon: int = 32
    """Rollout steps per env per update."""
    num_epochs: int = 5
    """Passes over the batch per update."""
    num_minibatches: int = 4
    """Minibatches per epoch."""
    normalize_advantages: bool = True
    """Normalize advantages per minibatch."""
    normalize_values: bool = True
    """Running mean/std normalization of the value target."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A training run: env, PPO and driver settings."""

    name: str = dataclasses.field(default="run", metadata=RESUMABLE)
    """Run name (directory under runs/ by default)."""
    seed: int = 0
    """Root PRNG seed."""
    num_envs: int = 4096
    """Parallel environments (divisible by the device count)."""
    num_updates: int = dataclasses.field(default=1000, metadata=RESUMABLE)
    """PPO updates in total."""
    updates_per_chunk: int = dataclasses.field(default=10, metadata=RESUMABLE)
    """Updates per jitted chunk between logs/checkpoints."""
    checkpoint_every: int = dataclasses.field(default=50, metadata=RESUMABLE)
    """Updates between checkpoints."""
    keep_checkpoints: int = 3
    """Checkpoints kept by the orbax manager."""
    checkpoint_env_state: bool = True
    """Save env states in checkpoints (exact resume); off for big GPU runs (~12 KB per env)."""
    reg_success_scale: bool = True
    """Scale regularization penalties by the running mean success reward (paper III-A-4)."""
    reg_scale_min: float = dataclasses.field(default=0.0, metadata=RESUMABLE)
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


class ConfigError(ValueError):
    """A config file or override names an unknown field or holds an inconsistent value."""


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
    return cls(**kwargs)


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


def _sections(cfg, prefix: str = ""):
    """(dotted path prefix, section) for ``cfg`` and every config section inside it."""
    yield prefix, cfg
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            yield from _sections(v, f"{prefix}{f.name}.")


def _check_choices(cfg) -> None:
    """Every field annotated with a ``Literal`` holds one of its values (ConfigError naming
    the field): the one check of every choice field."""
    for prefix, section in _sections(cfg):
        hints = get_type_hints(type(section))
        for f in dataclasses.fields(section):
            if get_origin(hints[f.name]) is Literal:
                choices, value = get_args(hints[f.name]), getattr(section, f.name)
                if value not in choices:
                    raise ConfigError(f"{prefix}{f.name}: '{value}' is not "
                                      + " or ".join(f"'{c}'" for c in choices))


def resumable_fields(cls=None, prefix: str = "") -> tuple[str, ...]:
    """The dotted paths of the fields marked ``RESUMABLE`` (field metadata): what a resumed
    run may change."""
    cls = cls or TrainConfig
    out = []
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(f.default):
            out += resumable_fields(type(f.default), f"{prefix}{f.name}.")
        elif f.metadata.get("resumable"):
            out.append(prefix + f.name)
    return tuple(out)


POSITIVE_FIELDS = ("num_envs", "num_updates", "updates_per_chunk", "checkpoint_every",
                   "keep_checkpoints", "env.substeps", "env.episode_length", "env.ctrl_dt",
                   "env.action_scale", "ppo.horizon", "ppo.num_epochs", "ppo.num_minibatches",
                   "ppo.learning_rate", "ppo.min_lr", "ppo.max_lr", "ppo.kl_threshold",
                   "ppo.clip_eps", "ppo.max_grad_norm", "env.reward.dist_threshold")
"""Counts, durations, rates and sizes that must be > 0: checked first, before any work."""


def _field(cfg, path: str):
    for key in path.split("."):
        cfg = getattr(cfg, key)
    return cfg


def validate(cfg: TrainConfig, num_devices: int = 1) -> TrainConfig:
    """Check each field's range, then cross-field consistency; raise ConfigError naming
    the field."""
    for path in POSITIVE_FIELDS:
        v = _field(cfg, path)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or not v > 0:
            raise ConfigError(f"{path}: {v!r} must be a positive number")
    for path in ("ppo.actor_hidden", "ppo.critic_hidden"):
        v = _field(cfg, path)
        if not v or not all(isinstance(x, int) and x > 0 for x in v):
            raise ConfigError(f"{path}: {v!r} must be one or more positive layer widths")
    r = cfg.env.randomization
    for name in ("size", "mass", "friction", "restitution", "q5"):
        lo, hi = getattr(r, name)
        if not lo <= hi:
            raise ConfigError(f"env.randomization.{name}: range ({lo}, {hi}) is inverted")
    w = r.target_weights
    if (len(w) != targets.NUM_TARGETS or not all(math.isfinite(x) and x >= 0 for x in w)
            or sum(w) <= 0):
        raise ConfigError(f"env.randomization.target_weights: {tuple(w)} must be "
                          f"{targets.NUM_TARGETS} finite weights >= 0, not all 0, one per "
                          f"target in the order {', '.join(targets.TARGETS)}")
    if r.size[0] <= 0 or r.mass[0] <= 0:
        raise ConfigError("env.randomization.size/mass must be positive")
    if not r.friction[0] > 0:
        raise ConfigError(f"env.randomization.friction: {tuple(r.friction)} must be > 0")
    if not 0.0 <= r.restitution[0] <= r.restitution[1] <= 1.0:
        raise ConfigError(f"env.randomization.restitution: {tuple(r.restitution)} must lie "
                          "within [0, 1]")
    if cfg.env.substeps < 1 or cfg.env.episode_length < 1:
        raise ConfigError("env.substeps and env.episode_length must be >= 1")
    if not (cfg.env.hold_kp >= 0 and cfg.env.hold_kd >= 0):
        raise ConfigError(f"env.hold_kp/hold_kd must be >= 0, got {cfg.env.hold_kp}, "
                          f"{cfg.env.hold_kd}")
    if not 0.0 <= cfg.env.action_delta <= 1.0:
        raise ConfigError(f"env.action_delta must be within [0, 1], got {cfg.env.action_delta}")
    if len(cfg.env.kp) != 6 or len(cfg.env.kd) != 6:
        raise ConfigError("env.kp and env.kd need 6 values, one per joint")
    _check_choices(cfg)
    home = cfg.env.home
    if len(home) != 6 or not all(math.isfinite(x) for x in home):
        raise ConfigError(f"env.home: {tuple(home)} must be 6 finite joint angles [rad]")
    if abs(home[1] + home[2] + home[3]) > 1e-6:
        raise ConfigError(f"env.home: joints 2+3+4 sum to {home[1] + home[2] + home[3]:.6g}, "
                          "not 0: the tray would not be horizontal")
    if not math.isfinite(cfg.env.base_yaw):
        raise ConfigError(f"env.base_yaw: {cfg.env.base_yaw} is not finite")
    d = cfg.env.drop_below
    if d is not None and (isinstance(d, bool) or not isinstance(d, (int, float)) or not d > 0):
        raise ConfigError(f"env.drop_below: {d!r} is not a positive distance or null")
    if not 0.0 < cfg.env.reward.axis_cos_threshold < 1.0:
        raise ConfigError(f"env.reward.axis_cos_threshold: {cfg.env.reward.axis_cos_threshold}"
                          " is not within (0, 1)")
    if cfg.num_envs % num_devices:
        raise ConfigError(
            f"num_envs: {cfg.num_envs} is not divisible by the {num_devices} devices"
        )
    if cfg.batch_size % cfg.ppo.num_minibatches:
        raise ConfigError(
            f"ppo.num_minibatches: {cfg.ppo.num_minibatches} does not divide the batch "
            f"num_envs*horizon = {cfg.batch_size}"
        )
    m = cfg.ppo.min_log_std
    if m is not None and (isinstance(m, bool) or not isinstance(m, (int, float))
                          or not math.isfinite(m)):
        raise ConfigError(f"ppo.min_log_std: {m!r} is not a finite number or null")
    if not 0.0 <= cfg.ppo.noise_rho < 1.0:
        raise ConfigError(f"ppo.noise_rho: {cfg.ppo.noise_rho} is not within [0, 1)")
    if not 0.0 <= cfg.reg_scale_min <= 1.0:
        raise ConfigError(f"reg_scale_min: {cfg.reg_scale_min} is not within [0, 1]")
    if cfg.num_updates % cfg.updates_per_chunk:
        raise ConfigError(
            f"updates_per_chunk: {cfg.updates_per_chunk} does not divide "
            f"num_updates {cfg.num_updates}"
        )
    return cfg


def uniform_targets(env_cfg: EnvConfig | None) -> EnvConfig | None:
    """The env as plans are made, simulated and evaluated in: every rotation direction
    equally likely (a training curriculum's ``randomization.target_weights`` left out).
    None (the default env, as ``envs.make`` takes it) is returned as it is."""
    if env_cfg is None:
        return None
    r = env_cfg.randomization
    uniform = RandomizationConfig().target_weights
    if tuple(r.target_weights) == uniform:
        return env_cfg
    return dataclasses.replace(
        env_cfg, randomization=dataclasses.replace(r, target_weights=uniform))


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
    return {} if data is None else data


def packaged_config(name: str) -> str:
    """The path of a config that ships inside the package (``dnpr/configs/NAME.yaml``;
    ``configs/`` at the checkout's top links to it): found from an installed wheel and from
    any working directory. ValueError naming the ones there for an unknown name."""
    from importlib import resources

    folder = resources.files("dnpr") / "configs"
    path = folder / f"{name}.yaml"
    if not path.is_file():
        have = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))
        raise ValueError(f"no packaged config '{name}'; there are: {', '.join(have)}")
    return str(path)


def load_config(path: str | None = None, overrides: Sequence[str] = ()) -> TrainConfig:
    """Load ``path`` (YAML) with overrides; ``None`` gives the defaults."""
    data: dict = {}
    if path is not None:
        data = read_yaml(path)
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: top level must be a mapping")
    return from_dict(data, overrides)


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
