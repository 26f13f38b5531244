"""Typed, frozen configuration, loaded from `configs/*.toml` and validated on load.

`load_config(task, overrides, profile)` merges `configs/base.toml`, `configs/<task>.toml`, an
optional `configs/profiles/<profile>.toml` and `overrides` (dotted keys, e.g.
`{"env.num_worlds": 4096}` or the CLI's `--set env.num_worlds=4096`). Any unknown key, wrong type
or value outside its allowed set raises `ConfigError` naming the key and what is allowed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
import typing
from pathlib import Path
from typing import Any, Mapping

from a1_brax import resources

CONFIG_DIR = resources.config_dir()


class ConfigError(ValueError):
    """A bad task name, config key or config value."""


@dataclasses.dataclass(frozen=True)
class ObsNoiseConfig:
    """Std of the additive Gaussian observation noise per group, in raw units."""

    torso_height: float
    roll_pitch: float
    joint_pos: float
    joint_vel: float
    previous_joints: float
    lin_vel: float
    ang_vel: float
    contacts: float


@dataclasses.dataclass(frozen=True)
class ObsScaleConfig:
    """Constant std per observation group: obs = (raw - mean) / std. The means are the
    standing robot's (stand height, standing pose, zero velocities, contacts 0.5)."""

    torso_height: float
    roll_pitch: float
    joint_pos: float
    joint_vel: float
    previous_joints: float
    lin_vel: float
    ang_vel: float
    contacts: float
    command: float


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    # The robot model (`ROBOTS`): assets/<robot>/scene.xml, adapted at load time (robot.py).
    robot: str
    impl: str  # MJX implementation: "jax" (MJX-JAX) or "warp" (MuJoCo Warp; a1_brax/backend.py)
    num_worlds: int
    episode_length: int
    ctrl_dt: float
    sim_dt: float
    solver_iterations: int
    ls_iterations: int
    # MJX: per contact dimension, the deepest robot-vs-floor contacts the solver gets (robot.py).
    max_contact_points: int
    kp: float
    kd: float
    action_scale: float
    previous_joints: str
    arena_half_size: float
    min_torso_height: float
    max_tilt: float
    # A thigh or calf (not a foot) on the floor ends the episode too, as the trunk and hips do.
    fall_on_knee_contact: bool
    init_joint_noise: float
    obs_noise: ObsNoiseConfig
    obs_scale: ObsScaleConfig

    @property
    def substeps(self) -> int:
        return int(round(self.ctrl_dt / self.sim_dt))


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """Table 1's coefficients, one per term (the k of each term)."""

    velocity: float
    transverse_rotation: float
    torso_height: float
    torque: float
    joint_speed: float
    slip: float
    work: float
    ground_impact: float
    z_acceleration: float
    only_positive: bool  # train on max(reward, 0) (legged_gym's only_positive_rewards); eval reports the paper's sum


@dataclasses.dataclass(frozen=True)
class RandomizationConfig:
    enabled: bool
    com_range: float
    friction_range: tuple[float, float]
    motor_strength_range: tuple[float, float]
    push_force: float
    push_force_prob: float
    push_torque: float
    push_torque_prob: float
    push_duration: float
    push_follows_curriculum: bool
    # Beyond the paper (configs/profiles/robust.toml, docs/ROBUST.md): each [] (or 0) is off, the
    # model's own value. Each on range is a draw d ~ U(low, high), applied as
    # nominal + k_c * (d - nominal) with the model's value as the nominal (1 for the scales).
    mass_scale_range: tuple[float, ...]  # every body's mass and inertia x d
    link_com_range: float  # m, per axis: every body's COM moved by k_c * U(-r, r)
    joint_damping_range: tuple[float, ...]  # N*m*s/rad, the leg joints' (one draw a world)
    joint_frictionloss_range: tuple[float, ...]  # N*m, likewise; low > 0 (_check_robust_ranges)
    joint_armature_range: tuple[float, ...]  # kg*m^2, likewise
    kp_scale_range: tuple[float, ...]  # the PD law's kp x d, per joint
    kd_scale_range: tuple[float, ...]  # the PD law's kd x d, per joint
    latency_range: tuple[float, ...]  # s, multiples of env.sim_dt up to env.ctrl_dt
    contact_timeconst_range: tuple[float, ...]  # s, every geom's solref time constant
    # every geom's solimp (dmin, dmax, width), drawn on the segment between two ends
    contact_solimp_range: tuple[tuple[float, ...], ...]


@dataclasses.dataclass(frozen=True)
class CurriculumConfig:
    schedule: str
    ramp_fraction: float
    k_c0: float
    k_d: float
    constant: float


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    clip_epsilon: float
    gamma: float
    gae_lambda: float
    value_loss_coef: float
    entropy_coef: float
    learning_rate: float
    max_grad_norm: float
    kl_target: float
    lr_factor: float
    lr_min: float
    lr_max: float
    # > 0: the critic trains with its own Adam at this fixed rate, and the KL rule sets the
    # policy's (actor, log-std) rate alone; 0: one rate for both, the paper's (docs/DESIGN.md).
    critic_learning_rate: float
    # "carry": Adam's moments go on from update to update (the usual PPO); "reset": zeroed, with
    # its step count, at every update's first minibatch step, the KL rule's rate kept.
    adam_moments: str
    num_epochs: int
    num_minibatches: int
    hidden_sizes: tuple[int, ...]
    activation: str
    # What the actor and critic compute in (networks.DTYPES): "bfloat16" makes the PPO epochs
    # 1.5x faster on an H200 GPU (docs/PERF.md); parameters, Adam and the loss stay float32.
    network_dtype: str
    init_log_std: float


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    num_updates: int
    rollout_steps: int
    seed: int
    updates_per_call: int
    checkpoint_every: int
    keep_checkpoints: int
    # Data parallelism: worlds split over this many devices per process (0: all local devices);
    # checked against the machine by `train.make_train` (docs/DESIGN.md, "Several devices").
    devices: int
    # Warm start: a policy file (`policies/<task>.msgpack`, a run's policy.msgpack) whose actor
    # and log-std the run starts from; "" trains from scratch (train.warm_start).
    init_policy: str
    # Updates at the start of a run in which only the critic trains (actor and log-std frozen,
    # the KL rule paused): lets a fresh critic fit a warm-started actor before that actor follows it.
    critic_warmup_updates: int


@dataclasses.dataclass(frozen=True)
class CommandRangesConfig:
    """`omni`: uniform ranges [low, high] of the command, torso frame."""

    vx: tuple[float, float]  # m/s
    vy: tuple[float, float]  # m/s
    wz: tuple[float, float]  # rad/s


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    name: str
    kind: str
    direction: float
    desired_speed: float
    speed_range: tuple[float, float]
    # Control steps between two draws of the command within an episode (0: one per episode).
    resample_every: int
    # "auto": the task's own command observation (speed: V^, omni: the 3-vector, else none);
    # "vector": the command as (V_x^, V_y^, W_z^) for any task (an omni policy on a paper task).
    command_obs: str
    # linear and turn tasks: "capped", r_velocity = clip(v D / v^, 0, 1) (the paper), or "peaked",
    # max(1 - |v D / v^ - 1|, 0), which pays less above v^ as well (forward_speed's shape).
    velocity_shape: str
    paper_command_prob: float  # omni: probability that a draw is one of the five paper commands
    command_ranges: CommandRangesConfig  # omni: the other draws, uniform in these ranges
    # omni: the velocity term's kernel, "linear" (1 - |error| / max(|command|, floor), clipped at 0)
    # or "gaussian" (exp(-error^2 / tracking_sigma_sq)), for the planar velocity times the yaw rate.
    tracking_kernel: str
    # omni: how the planar and yaw kernels combine, "mean" ((k_xy + k_z) / 2, legged_gym's sum of
    # tracking terms) or "product" (k_xy * k_z: 0 unless both axes track).
    tracking_combine: str
    tracking_floor: tuple[float, float]  # linear kernel: the smallest scales, m/s (planar) and rad/s (yaw)
    tracking_sigma_sq: float  # gaussian kernel: sigma^2, (m/s)^2 and (rad/s)^2


@dataclasses.dataclass(frozen=True)
class DistillConfig:
    """`python -m a1_brax.distill`: DAgger from paper-task specialists into one omni student."""

    # Teacher policy files; a command goes to the first teacher whose own task issues it.
    teachers: tuple[str, ...]
    iterations: int  # rollouts, each followed by the supervised epochs
    # The executed action is the teacher's with probability beta = 1 - i / teacher_iterations
    # at iteration i (then the student's alone, DAgger's mixture).
    teacher_iterations: int
    learning_rate: float  # Adam, fixed
    num_epochs: int
    num_minibatches: int


@dataclasses.dataclass(frozen=True)
class Config:
    env: EnvConfig
    reward: RewardConfig
    randomization: RandomizationConfig
    curriculum: CurriculumConfig
    ppo: PPOConfig
    train: TrainConfig
    task: TaskConfig
    distill: DistillConfig

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


ROBOTS = ("a1", "menagerie_a1")
PAPER_TASKS = ("forward", "forward_speed", "backward", "turn_cw", "turn_ccw")
TASKS = PAPER_TASKS + ("omni",)
ALLOWED = {
    "env.robot": ROBOTS,
    "env.impl": ("jax", "warp"),
    "env.previous_joints": ("targets", "measured"),
    "curriculum.schedule": ("linear", "power", "constant"),
    "ppo.activation": ("elu", "relu", "tanh", "swish"),
    "ppo.network_dtype": ("float32", "bfloat16"),
    "ppo.adam_moments": ("carry", "reset"),
    "task.kind": ("linear", "speed", "turn", "omni"),
    "task.command_obs": ("auto", "vector"),
    "task.velocity_shape": ("capped", "peaked"),
    "task.tracking_kernel": ("linear", "gaussian"),
    "task.tracking_combine": ("mean", "product"),
    "task.direction": (1.0, -1.0),
    "task.name": TASKS,
}
POSITIVE = (
    "env.num_worlds", "env.episode_length", "env.ctrl_dt", "env.sim_dt", "env.solver_iterations",
    "env.ls_iterations", "env.max_contact_points", "env.action_scale", "env.arena_half_size", "ppo.learning_rate",
    "ppo.num_epochs", "ppo.num_minibatches", "ppo.kl_target", "train.num_updates",
    "train.rollout_steps", "train.updates_per_call", "train.checkpoint_every",
    "train.keep_checkpoints", "randomization.push_duration", "task.tracking_sigma_sq",
    "distill.iterations", "distill.learning_rate", "distill.num_epochs", "distill.num_minibatches",
    "env.kp", "env.min_torso_height", "env.max_tilt", "ppo.clip_epsilon", "ppo.max_grad_norm",
    "ppo.lr_min", "ppo.lr_max",
    *(f"env.obs_scale.{f.name}" for f in dataclasses.fields(ObsScaleConfig)),  # divisors
)
NON_NEGATIVE = (
    "env.kd", "env.init_joint_noise", "ppo.value_loss_coef", "ppo.entropy_coef",
    "randomization.com_range", "randomization.push_force", "randomization.push_torque",
    "randomization.link_com_range",
    *(f"env.obs_noise.{f.name}" for f in dataclasses.fields(ObsNoiseConfig)),
)
UNIT_INTERVAL = (
    "randomization.push_force_prob", "randomization.push_torque_prob", "ppo.gamma",
    "ppo.gae_lambda", "curriculum.ramp_fraction", "curriculum.k_c0", "curriculum.k_d",
    "curriculum.constant", "task.paper_command_prob",
)


def available_tasks() -> tuple[str, ...]:
    return TASKS


def available_profiles() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in (CONFIG_DIR / "profiles").glob("*.toml")))


def _read_toml(path: Path) -> dict[str, Any]:
    with open(path, "rb") as f:
        try:
            return tomllib.load(f)
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{path} is not valid TOML ({err}); fix that line") from err


def _merge(base: dict[str, Any], over: Mapping[str, Any], where: str) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if key not in base:
            raise ConfigError(f"unknown config key '{where}{key}' (allowed: {', '.join(sorted(base))})")
        if isinstance(base[key], dict):
            if not isinstance(value, Mapping):
                raise ConfigError(f"config key '{where}{key}' is a section, got {value!r}")
            out[key] = _merge(base[key], value, f"{where}{key}.")
        else:
            out[key] = value
    return out


def _parse_value(text: str) -> Any:
    """Parses a CLI value as a TOML value (`4096`, `0.5`, `true`, `[1, 2]`), else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _nest(overrides: Mapping[str, Any]) -> dict[str, Any]:
    nested: dict[str, Any] = {}
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = nested
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = _parse_value(value) if isinstance(value, str) else value
    return nested


def _coerce(value: Any, hint: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{key}' must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key '{key}' must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key '{key}' must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"config key '{key}' must be a finite number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key '{key}' must be a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key '{key}' must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key) for v in value)
        if len(value) != len(args):
            raise ConfigError(f"config key '{key}' must have {len(args)} entries, got {value!r}")
        return tuple(_coerce(v, a, key) for v, a in zip(value, args))
    raise TypeError(f"unsupported config type {hint}")


def _build(cls: type, data: Mapping[str, Any], where: str) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for field in dataclasses.fields(cls):
        key = f"{where}{field.name}"
        if field.name not in data:
            raise ConfigError(f"config key '{key}' is missing")
        hint = hints[field.name]
        if dataclasses.is_dataclass(hint):
            kwargs[field.name] = _build(hint, data[field.name], f"{key}.")
        else:
            kwargs[field.name] = _coerce(data[field.name], hint, key)
    return cls(**kwargs)


def value(cfg: Config, dotted: str) -> Any:
    """The value of a dotted key, e.g. value(cfg, "ppo.gamma")."""
    node: Any = cfg
    for part in dotted.split("."):
        node = getattr(node, part)
    return node


def _check(cfg: Config) -> None:
    get = functools.partial(value, cfg)

    for key, allowed in ALLOWED.items():
        if get(key) not in allowed:
            raise ConfigError(f"config key '{key}' = {get(key)!r}; allowed values: {list(allowed)}")
    for key in POSITIVE:
        if not get(key) > 0:
            raise ConfigError(f"config key '{key}' must be > 0, got {get(key)!r}")
    for key in NON_NEGATIVE:
        if not get(key) >= 0:
            raise ConfigError(f"config key '{key}' must be >= 0, got {get(key)!r}")
    for key in UNIT_INTERVAL:
        if not 0.0 <= get(key) <= 1.0:
            raise ConfigError(f"config key '{key}' must be in [0, 1], got {get(key)!r}")
    env = cfg.env
    ratio = env.ctrl_dt / env.sim_dt
    if abs(ratio - round(ratio)) > 1e-6:
        raise ConfigError(f"config key 'env.ctrl_dt' ({env.ctrl_dt}) must be a whole multiple of 'env.sim_dt' ({env.sim_dt})")
    if cfg.randomization.push_duration > env.ctrl_dt + 1e-9:
        raise ConfigError(f"config key 'randomization.push_duration' must be <= env.ctrl_dt ({env.ctrl_dt} s)")
    batch = env.num_worlds * cfg.train.rollout_steps
    if batch % cfg.ppo.num_minibatches:
        raise ConfigError(f"config key 'ppo.num_minibatches' ({cfg.ppo.num_minibatches}) must divide num_worlds * rollout_steps ({batch})")
    ppo = cfg.ppo
    if not ppo.lr_factor > 1.0:
        raise ConfigError(f"config key 'ppo.lr_factor' must be > 1 (eq. (1) divides and multiplies by it), got {ppo.lr_factor}")
    if not ppo.lr_min <= ppo.learning_rate <= ppo.lr_max:
        raise ConfigError(f"config keys 'ppo.lr_min' <= 'ppo.learning_rate' <= 'ppo.lr_max' must hold, got "
                          f"{ppo.lr_min} <= {ppo.learning_rate} <= {ppo.lr_max}")
    if cfg.task.kind == "speed" and not cfg.task.speed_range[1] > cfg.task.speed_range[0] >= 0.0:
        raise ConfigError(f"config key 'task.speed_range' must be [low, high] with 0 <= low < high, got {list(cfg.task.speed_range)}")
    if cfg.task.desired_speed <= 0.0:
        raise ConfigError(f"config key 'task.desired_speed' must be > 0, got {cfg.task.desired_speed}")
    if cfg.train.critic_warmup_updates < 0:
        raise ConfigError(f"config key 'train.critic_warmup_updates' must be >= 0, got {cfg.train.critic_warmup_updates}")
    if cfg.ppo.critic_learning_rate < 0.0:
        raise ConfigError(f"config key 'ppo.critic_learning_rate' must be >= 0 (0: the policy's), got {cfg.ppo.critic_learning_rate}")
    if cfg.task.resample_every < 0:
        raise ConfigError(f"config key 'task.resample_every' must be >= 0 (0: never), got {cfg.task.resample_every}")
    if not min(cfg.task.tracking_floor) > 0.0:
        raise ConfigError(f"config key 'task.tracking_floor' must be [m/s, rad/s], both > 0, got {list(cfg.task.tracking_floor)}")
    if not all(size > 0 for size in cfg.ppo.hidden_sizes):
        raise ConfigError(f"config key 'ppo.hidden_sizes' must be layer widths > 0, got {list(cfg.ppo.hidden_sizes)}")
    for key in ("friction_range", "motor_strength_range"):
        low, high = getattr(cfg.randomization, key)
        if not 0.0 <= low <= high:
            raise ConfigError(f"config key 'randomization.{key}' must be [low, high] with 0 <= low <= high, got {[low, high]}")
    _check_robust_ranges(cfg)
    if cfg.train.checkpoint_every % cfg.train.updates_per_call:
        raise ConfigError(f"config key 'train.checkpoint_every' ({cfg.train.checkpoint_every}) must be a multiple of "
                          f"'train.updates_per_call' ({cfg.train.updates_per_call}): checkpoints are taken between chunks")
    if cfg.distill.teacher_iterations < 0:
        raise ConfigError(f"config key 'distill.teacher_iterations' must be >= 0, got {cfg.distill.teacher_iterations}")
    for axis in ("vx", "vy", "wz"):
        low, high = getattr(cfg.task.command_ranges, axis)
        if not low <= high:
            raise ConfigError(f"config key 'task.command_ranges.{axis}' must be [low, high] with low <= high, "
                              f"got {[low, high]}")


def _check_robust_ranges(cfg: Config) -> None:
    """The ranges beyond the paper: each [] (off) or [low, high], finite, ordered, low allowed."""
    rnd, env = cfg.randomization, cfg.env
    # key: (smallest low, whether low must exceed it, the reason)
    least_low = {
        "mass_scale_range": (0.0, True, "a scale"),
        "joint_damping_range": (0.0, False, "a damping"),
        # MJX builds a joint's frictionloss constraint at put_model only where the model has
        # frictionloss > 0, and treats a zero bound there as a velocity constraint.
        "joint_frictionloss_range": (0.0, True, "MJX needs a frictionloss > 0"),
        "joint_armature_range": (0.0, False, "an inertia"),
        "kp_scale_range": (0.0, True, "a scale"),
        "kd_scale_range": (0.0, True, "a scale"),
        "latency_range": (0.0, False, "a delay"),
        # MuJoCo raises a smaller time constant to 2 sim_dt (its `refsafe`).
        "contact_timeconst_range": (2 * env.sim_dt, False, "2 * env.sim_dt"),
    }
    for key, (least, strict, why) in least_low.items():
        bounds = getattr(rnd, key)
        if not bounds:
            continue
        ok = len(bounds) == 2 and bounds[0] <= bounds[1]
        ok = ok and (bounds[0] > least if strict else bounds[0] >= least - 1e-12)
        if not ok:
            raise ConfigError(f"config key 'randomization.{key}' must be [] (off) or [low, high] with "
                              f"{least:g} {'<' if strict else '<='} low <= high ({why}), got {list(bounds)}")
    if rnd.latency_range:
        steps = [b / env.sim_dt for b in rnd.latency_range]
        if any(abs(s - round(s)) > 1e-6 for s in steps) or rnd.latency_range[1] > env.ctrl_dt + 1e-9:
            raise ConfigError(f"config key 'randomization.latency_range' must be whole multiples of env.sim_dt "
                              f"({env.sim_dt} s) up to env.ctrl_dt ({env.ctrl_dt} s), got {list(rnd.latency_range)}")
    ends = rnd.contact_solimp_range
    if ends and (len(ends) != 2 or any(len(e) != 3 or not (0.0 < e[0] <= 1.0 and 0.0 < e[1] <= 1.0 and e[2] > 0.0)
                                        for e in ends)):
        raise ConfigError(f"config key 'randomization.contact_solimp_range' must be [] (off) or two ends "
                          f"[[dmin, dmax, width], [dmin, dmax, width]] with 0 < dmin, dmax <= 1 and width > 0 (m), "
                          f"got {[list(e) for e in ends]}")


def _profile_layers(profile: str, seen: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """`configs/profiles/<profile>.toml` and the profiles it extends (`extends = "<name>"`),
    the furthest first: each layer goes over the one before."""
    if profile not in available_profiles():
        raise ConfigError(f"unknown profile '{profile}'; valid profiles: {', '.join(available_profiles())}")
    if profile in seen:
        raise ConfigError(f"profile '{profile}' extends itself: {' -> '.join(seen + (profile,))}")
    data = _read_toml(CONFIG_DIR / "profiles" / f"{profile}.toml")
    parent = data.pop("extends", None)
    return ([] if parent is None else _profile_layers(parent, seen + (profile,))) + [data]


def load_config(
    task: str = "forward",
    overrides: Mapping[str, Any] | None = None,
    profile: str | None = None,
) -> Config:
    """Loads and validates the config of `task` (one of `TASKS`).

    Args:
      task: task name, e.g. "turn_cw".
      overrides: dotted keys to values, applied last, e.g. {"env.num_worlds": 4096}.
      profile: optional `configs/profiles/<profile>.toml` (over the profile it `extends`, if any),
        applied before the overrides.
    """
    if task not in TASKS:
        raise ConfigError(f"unknown task '{task}'; valid tasks: {', '.join(TASKS)}")
    data = _read_toml(CONFIG_DIR / "base.toml")
    data = _merge(data, _read_toml(CONFIG_DIR / f"{task}.toml"), "")
    for layer in _profile_layers(profile) if profile is not None else []:
        data = _merge(data, layer, "")
    data = _merge(data, _nest(overrides or {}), "")
    cfg = _build(Config, data, "")
    _check(cfg)
    return cfg


def as_scored(cfg: Config) -> Config:
    """`cfg` with what evaluation holds equal for every policy, whatever it was trained with:
    the paper's randomisation and pushes (`configs/base.toml`'s [randomization], nothing of the
    robust profile's) and the default fall rule (`env.fall_on_knee_contact`)."""
    base = load_config("forward")
    env = dataclasses.replace(cfg.env, fall_on_knee_contact=base.env.fall_on_knee_contact)
    return dataclasses.replace(cfg, env=env, randomization=base.randomization)


def config_from_dict(data: Mapping[str, Any]) -> Config:
    """Rebuilds (and validates) a `Config` saved with `Config.to_dict()`, e.g. in a run dir."""
    base = _read_toml(CONFIG_DIR / "base.toml")
    cfg = _build(Config, _merge(base, data, ""), "")
    _check(cfg)
    return cfg


def with_overrides(cfg: Config, overrides: Mapping[str, Any]) -> Config:
    """`cfg` with dotted-key overrides applied (validated like `load_config`)."""
    if not overrides:
        return cfg
    data = _merge(cfg.to_dict(), _nest(overrides), "")
    cfg = _build(Config, data, "")
    _check(cfg)
    return cfg
