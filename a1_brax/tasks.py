"""The paper's five tasks as data: which velocity is rewarded, in which direction, how fast.

`linear` (forward, backward): r_velocity = clip(V_x * D / V_x^, 0, 1),
                               r_transverse_rotation = k_c * (V_y^2 + W_z^2).
`speed` (forward_speed):       r_velocity = max(1 - |V_x / V_x^ - 1|, 0), same transverse term,
                               V_x^ sampled per episode and appended to the observation.
`turn` (turn_cw, turn_ccw):    r_velocity = clip(W_z * D / W_z^, 0, 1),
                               r_transverse_rotation = k_c * (V_x^2 + V_y^2).
Velocities are the torso's, in the torso frame (m/s, rad/s).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from a1_brax.config import TaskConfig

MIN_DESIRED_SPEED = 0.05  # guards the division by V^ when a sampled target is near zero


def has_command_obs(task: TaskConfig) -> bool:
    """Whether the target speed is part of the observation (the 50th dimension)."""
    return task.kind == "speed"


def sample_command(task: TaskConfig, rng: jax.Array) -> jax.Array:
    """() the episode's desired speed: sampled in `speed_range` for `speed`, else fixed."""
    if task.kind == "speed":
        low, high = task.speed_range
        return jax.random.uniform(rng, (), minval=low, maxval=high)
    return jnp.asarray(task.desired_speed, jnp.float32)


def velocity_reward(task: TaskConfig, lin_vel: jax.Array, ang_vel: jax.Array, command: jax.Array):
    """() r_velocity, unweighted, in [0, 1]."""
    desired = jnp.maximum(command, MIN_DESIRED_SPEED)
    if task.kind == "linear":
        return jnp.clip(lin_vel[0] * task.direction / desired, 0.0, 1.0)
    if task.kind == "speed":
        return jnp.maximum(1.0 - jnp.abs(lin_vel[0] / desired - 1.0), 0.0)
    return jnp.clip(ang_vel[2] * task.direction / desired, 0.0, 1.0)


def transverse_rotation(task: TaskConfig, lin_vel: jax.Array, ang_vel: jax.Array) -> jax.Array:
    """() the squared velocities the task does not want (before k_c)."""
    if task.kind == "turn":
        return lin_vel[0] ** 2 + lin_vel[1] ** 2
    return lin_vel[1] ** 2 + ang_vel[2] ** 2


def tracked_velocity(task: TaskConfig, lin_vel: jax.Array, ang_vel: jax.Array) -> jax.Array:
    """() the velocity the task commands, signed along D: V_x*D (m/s) or W_z*D (rad/s)."""
    if task.kind == "turn":
        return ang_vel[2] * task.direction
    return lin_vel[0] * task.direction
