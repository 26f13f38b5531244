"""The tasks as data: which velocity is rewarded, in which direction, how fast.

`linear` (forward, backward): r_velocity = clip(V_x * D / V_x^, 0, 1) (`velocity_shape =
                               "capped"`, the paper), or max(1 - |V_x * D / V_x^ - 1|, 0)
                               ("peaked", beyond the paper: less above V_x^ too; turn likewise),
                               r_transverse_rotation = k_c * (V_y^2 + W_z^2).
`speed` (forward_speed):       r_velocity = max(1 - |V_x / V_x^ - 1|, 0), same transverse term,
                               V_x^ sampled per episode and appended to the observation.
`turn` (turn_cw, turn_ccw):    r_velocity = clip(W_z * D / W_z^, 0, 1),
                               r_transverse_rotation = k_c * (V_x^2 + V_y^2).
`omni`:                        the command c = (V_x^, V_y^, W_z^) (3,), drawn per episode and every
                               `resample_every` steps (`sample_command`), appended to the observation;
                               r_velocity = (k_xy + k_z) / 2, k_xy = k(|v_xy - c_xy|, |c_xy|, f_v),
                               k_z = k(|W_z - c_z|, |c_z|, f_w), k(e, c, f) = max(1 - e / max(c, f), 0)
                               with the floors f = `tracking_floor`;
                               r_transverse_rotation = k_c * (|v_xy - c_xy|^2 + (W_z - c_z)^2).
On a paper command the mean pays (1 + V_x / 0.8) / 2 for forward (0.8, 0, 0) going straight up
to the target, so that a robot off one axis still learns from the other.
The paper tasks' command is a scalar (V^ or W^); `command_vector` writes any task's command as the
omni 3-vector (forward: (V^, 0, 0), backward: (-V^, 0, 0), turn_cw: (0, 0, -W^), ...).
Velocities are the torso's, in the torso frame (m/s, rad/s).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from a1_brax.config import paper_tasks
from a1_brax.schema import TaskConfig

MIN_DESIRED_SPEED = 0.05  # guards the division by V^ when a sampled target is near zero
COMMAND_AXES = ("vx", "vy", "wz")  # the omni command's components: V_x^, V_y^ (m/s), W_z^ (rad/s)


def command_obs_size(task: TaskConfig) -> int:
    """How many observations the command takes: 3 (omni, or `command_obs = "vector"`), 1 (the
    speed task's V^, the 50th dimension) or 0."""
    if task.kind == "omni" or task.command_obs == "vector":
        return 3
    return 1 if task.kind == "speed" else 0


def command_vector(task: TaskConfig, command: jax.Array) -> jax.Array:
    """(..., 3) the command as (V_x^, V_y^, W_z^); `command` (...,) for a paper task, (..., 3) for omni."""
    command = jnp.asarray(command, jnp.float32)
    if task.kind == "omni":
        return command
    signed, zero = task.direction * command, jnp.zeros_like(command)
    parts = (zero, zero, signed) if task.kind == "turn" else (signed, zero, zero)
    return jnp.stack(parts, axis=-1)


def command_observation(task: TaskConfig, command: jax.Array) -> jax.Array:
    """(..., command_obs_size) the command as the observation carries it."""
    size = command_obs_size(task)
    if size == 3:
        return command_vector(task, command)
    return jnp.asarray(command, jnp.float32)[..., None][..., :size]


def _sample_omni(task: TaskConfig, rng: jax.Array) -> jax.Array:
    k_mix, k_pick, k_paper, k_uniform = jax.random.split(rng, 4)
    paper = jnp.stack([command_vector(t, sample_command(t, k_paper)) for t in paper_tasks()])
    paper = paper[jax.random.randint(k_pick, (), 0, len(paper))]
    ranges = jnp.asarray([getattr(task.command_ranges, axis) for axis in COMMAND_AXES], jnp.float32)
    uniform = jax.random.uniform(k_uniform, (3,), minval=ranges[:, 0], maxval=ranges[:, 1])
    return jnp.where(jax.random.uniform(k_mix) < task.paper_command_prob, paper, uniform)


def sample_command(task: TaskConfig, rng: jax.Array) -> jax.Array:
    """The episode's command: () V^ sampled in `speed_range` for `speed`, fixed for `linear` and
    `turn`; (3,) for `omni`: with probability `paper_command_prob` one of the five paper tasks'
    (each equally likely, forward_speed's V^ drawn as that task draws it), else uniform in
    `command_ranges`."""
    if task.kind == "omni":
        return _sample_omni(task, rng)
    if task.kind == "speed":
        low, high = task.speed_range
        return jax.random.uniform(rng, (), minval=low, maxval=high)
    return jnp.asarray(task.desired_speed, jnp.float32)


def velocity_reward(task: TaskConfig, lin_vel: jax.Array, ang_vel: jax.Array, command: jax.Array):
    """() r_velocity, unweighted, in [0, 1]."""
    if task.kind == "omni":
        return _omni_tracking(task, lin_vel[:2], ang_vel[2], command)
    desired = jnp.maximum(command, MIN_DESIRED_SPEED)
    if task.kind == "speed":
        return _peaked(lin_vel[0] / desired)
    ratio = (lin_vel[0] if task.kind == "linear" else ang_vel[2]) * task.direction / desired
    return _peaked(ratio) if task.velocity_shape == "peaked" else jnp.clip(ratio, 0.0, 1.0)


def _peaked(ratio: jax.Array) -> jax.Array:
    """max(1 - |ratio - 1|, 0): 1 at the desired velocity, 0 at rest and at twice it."""
    return jnp.maximum(1.0 - jnp.abs(ratio - 1.0), 0.0)


def transverse_rotation(task: TaskConfig, lin_vel: jax.Array, ang_vel: jax.Array,
                        command: jax.Array) -> jax.Array:
    """() the squared velocities the task does not want (before k_c). Omni commands every planar
    velocity, so what it does not want is the planar velocity off the command:
    |v_xy - c_xy|^2 + (W_z - c_z)^2, which on the paper tasks' axes that are commanded to zero is
    the paper's term (docs/DESIGN.md)."""
    if task.kind == "omni":
        return jnp.sum((lin_vel[:2] - command[:2]) ** 2) + (ang_vel[2] - command[2]) ** 2
    if task.kind == "turn":
        return lin_vel[0] ** 2 + lin_vel[1] ** 2
    return lin_vel[1] ** 2 + ang_vel[2] ** 2


def _omni_tracking(task: TaskConfig, v_xy: jax.Array, w_z: jax.Array, command: jax.Array) -> jax.Array:
    """() the omni velocity term in [0, 1]: the planar and the yaw kernels, averaged."""
    floor_v, floor_w = task.tracking_floor
    # sqrt(x + eps) keeps the gradient finite at zero error; the error it adds is 1e-6 m/s.
    planar = jnp.sqrt(jnp.sum((v_xy - command[:2]) ** 2) + 1e-12)
    yaw = jnp.sqrt((w_z - command[2]) ** 2 + 1e-12)
    k_xy = jnp.maximum(1.0 - planar / jnp.maximum(jnp.linalg.norm(command[:2]), floor_v), 0.0)
    k_z = jnp.maximum(1.0 - yaw / jnp.maximum(jnp.abs(command[2]), floor_w), 0.0)
    return 0.5 * (k_xy + k_z)


def tracked_velocity(task: TaskConfig, lin_vel: jax.Array, ang_vel: jax.Array) -> jax.Array:
    """() the velocity the task commands, signed along D: V_x*D (m/s) or W_z*D (rad/s); omni: V_x
    (its tracking is in `tracking_errors`)."""
    if task.kind == "turn":
        return ang_vel[2] * task.direction
    return lin_vel[0] * task.direction


def tracking_errors(task: TaskConfig, lin_vel: jax.Array, ang_vel: jax.Array, command: jax.Array) -> jax.Array:
    """(3,) |V_x - V_x^|, |V_y - V_y^| (m/s), |W_z - W_z^| (rad/s) against `command_vector`."""
    measured = jnp.stack([lin_vel[0], lin_vel[1], ang_vel[2]])
    return jnp.abs(measured - command_vector(task, command))
