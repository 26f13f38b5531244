"""The configuration's schema: typed, frozen dataclasses, the allowed values and the checks.

config.py loads a `Config` from `configs/*.toml` and overrides, then `check(cfg)` validates it
here: any value outside its allowed set raises `ConfigError` naming the key and what is allowed.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any


class ConfigError(ValueError):
    """A bad task name, config key or config value."""


@dataclasses.dataclass(frozen=True)
class ObsGroups:
    """One value per observation group (env.OBS_GROUPS), in the group's raw units."""

    torso_height: float
    roll_pitch: float
    joint_pos: float
    joint_vel: float
    previous_joints: float
    lin_vel: float
    ang_vel: float
    contacts: float


@dataclasses.dataclass(frozen=True)
class ObsNoiseConfig(ObsGroups):
    """Std of the additive Gaussian observation noise per group, in raw units."""


@dataclasses.dataclass(frozen=True)
class ObsScaleConfig(ObsGroups):
    """Constant std per observation group: obs = (raw - mean) / std. The means are the
    standing robot's (stand height, standing pose, zero velocities, contacts 0.5)."""

    command: float


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    # The robot model (`ROBOTS`): assets/<robot>/scene.xml, adapted at load time (robot.py).
    robot: str
    # MJX implementation: "auto" (MJX-Warp on a GPU with warp-lang installed, else MJX-JAX),
    # "jax" (MJX-JAX) or "warp" (MuJoCo Warp); a1_brax/backend.py.
    impl: str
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
    # checked against the machine by `mesh.make_mesh` (docs/DESIGN.md, "Several devices").
    devices: int
    # Warm start: a policy file (`policies/<task>.msgpack`, a run's policy.msgpack) whose actor
    # and log-std the run starts from; "" trains from scratch (runs.warm_start).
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
    # omni: the velocity term's kernels, 1 - |error| / max(|command|, floor) clipped at 0, of the
    # planar velocity and the yaw rate, averaged; the floors in m/s (planar) and rad/s (yaw).
    tracking_floor: tuple[float, float]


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

    @property
    def steps_per_update(self) -> int:
        """Env steps (samples) of one update: num_worlds * rollout_steps."""
        return self.env.num_worlds * self.train.rollout_steps


ROBOTS = ("a1", "menagerie_a1")
PAPER_TASKS = ("forward", "forward_speed", "backward", "turn_cw", "turn_ccw")
TASKS = PAPER_TASKS + ("omni",)
ALLOWED = {
    "env.robot": ROBOTS,
    "env.impl": ("auto", "jax", "warp"),
    "curriculum.schedule": ("linear", "power", "constant"),
    "ppo.activation": ("elu", "relu", "tanh", "swish"),
    "ppo.network_dtype": ("float32", "bfloat16"),
    "ppo.adam_moments": ("carry", "reset"),
    "task.kind": ("linear", "speed", "turn", "omni"),
    "task.command_obs": ("auto", "vector"),
    "task.velocity_shape": ("capped", "peaked"),
    "task.direction": (1.0, -1.0),
    "task.name": TASKS,
}
POSITIVE = (
    "env.num_worlds", "env.episode_length", "env.ctrl_dt", "env.sim_dt", "env.solver_iterations",
    "env.ls_iterations", "env.max_contact_points", "env.action_scale", "env.arena_half_size", "ppo.learning_rate",
    "ppo.num_epochs", "ppo.num_minibatches", "ppo.kl_target", "train.num_updates",
    "train.rollout_steps", "train.updates_per_call", "train.checkpoint_every",
    "train.keep_checkpoints", "randomization.push_duration",
    "distill.iterations", "distill.learning_rate", "distill.num_epochs", "distill.num_minibatches",
    "env.kp", "env.min_torso_height", "env.max_tilt", "ppo.clip_epsilon", "ppo.max_grad_norm",
    "ppo.lr_min", "ppo.lr_max", "task.desired_speed",
    *(f"env.obs_scale.{f.name}" for f in dataclasses.fields(ObsScaleConfig)),  # divisors
)
NON_NEGATIVE = (
    "env.kd", "env.init_joint_noise", "ppo.value_loss_coef", "ppo.entropy_coef",
    "randomization.com_range", "randomization.push_force", "randomization.push_torque",
    "randomization.link_com_range", "train.critic_warmup_updates", "ppo.critic_learning_rate",
    "task.resample_every", "distill.teacher_iterations",
    *(f"env.obs_noise.{f.name}" for f in dataclasses.fields(ObsNoiseConfig)),
)
UNIT_INTERVAL = (
    "randomization.push_force_prob", "randomization.push_torque_prob", "ppo.gamma",
    "ppo.gae_lambda", "curriculum.ramp_fraction", "curriculum.k_c0", "curriculum.k_d",
    "curriculum.constant", "task.paper_command_prob",
)


def value(cfg: Config, dotted: str) -> Any:
    """The value of a dotted key, e.g. value(cfg, "ppo.gamma")."""
    node: Any = cfg
    for part in dotted.split("."):
        node = getattr(node, part)
    return node


def check(cfg: Config) -> None:
    """ConfigError naming the first key of `cfg` whose value is not allowed."""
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
    check_minibatches(cfg, "ppo.num_minibatches")
    ppo = cfg.ppo
    if not ppo.lr_factor > 1.0:
        raise ConfigError(f"config key 'ppo.lr_factor' must be > 1 (eq. (1) divides and multiplies by it), got {ppo.lr_factor}")
    if not ppo.lr_min <= ppo.learning_rate <= ppo.lr_max:
        raise ConfigError(f"config keys 'ppo.lr_min' <= 'ppo.learning_rate' <= 'ppo.lr_max' must hold, got "
                          f"{ppo.lr_min} <= {ppo.learning_rate} <= {ppo.lr_max}")
    if cfg.task.kind == "speed" and not cfg.task.speed_range[1] > cfg.task.speed_range[0] >= 0.0:
        raise ConfigError(f"config key 'task.speed_range' must be [low, high] with 0 <= low < high, got {list(cfg.task.speed_range)}")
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

def check_minibatches(cfg: Config, key: str, devices: int = 1, why: str = "") -> None:
    """ConfigError unless the worlds split evenly over `devices` and the minibatch count `key`
    (`ppo.num_minibatches`, `distill.num_minibatches`) divides each device's batch,
    num_worlds / devices * rollout_steps. `why`: what set `devices`, for the messages."""
    worlds, steps, count = cfg.env.num_worlds, cfg.train.rollout_steps, value(cfg, key)
    if worlds % devices:
        raise ConfigError(
            f"config key 'env.num_worlds' ({worlds}) must be divisible by the number of devices "
            f"({devices}{why}): set env.num_worlds to a multiple of {devices} or train.devices to a "
            f"divisor of {worlds}")
    if (worlds // devices * steps) % count:
        batch = (f"num_worlds * rollout_steps ({worlds * steps})" if devices == 1 else
                 f"each device's batch, num_worlds / devices * rollout_steps = {worlds // devices} * {steps} "
                 f"({devices} devices{why})")
        raise ConfigError(f"config key '{key}' ({count}) must divide {batch}")

