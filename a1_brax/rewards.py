"""The paper's 9 reward terms, as small named functions of one world's step.

Each function returns the term *before* its Table 1 coefficient; the penalties include the k_c
factor, as the paper writes them. `compute_rewards` weights them with `RewardConfig`; the env
logs each weighted term as `reward/<name>` and their sum is the step's reward.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp

from a1_brax import tasks
from a1_brax.schema import RewardConfig, TaskConfig

TERMS = (
    "velocity", "transverse_rotation", "torso_height", "torque", "joint_speed", "slip", "work",
    "ground_impact", "z_acceleration",
)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RewardInputs:
    """Everything the terms read. Shapes are for one world."""

    k_c: jax.Array  # () curriculum factor
    command: jax.Array  # () desired speed V^ (m/s) or W^ (rad/s); omni: (3,) (V_x^, V_y^, W_z^)
    torso_height: jax.Array  # () h, m
    initial_height: jax.Array  # () h0, m
    lin_vel: jax.Array  # (3,) torso frame, m/s
    ang_vel: jax.Array  # (3,) torso frame, rad/s
    world_lin_vel: jax.Array  # (3,) world frame, m/s
    torque: jax.Array  # (12,) N*m, applied at the last physics substep
    joint_pos: jax.Array  # (12,) rad, now
    prev_joint_pos: jax.Array  # (12,) rad, one control step ago
    joint_vel: jax.Array  # (12,) rad/s
    foot_contact: jax.Array  # (4,) 0/1
    foot_vel: jax.Array  # (4, 3) world frame, m/s
    foot_ang_vel: jax.Array  # (4, 3) world frame, rad/s
    foot_force: jax.Array  # (4, 3) N
    prev_foot_force: jax.Array  # (4, 3) N, one control step ago


def velocity(x: RewardInputs, task: TaskConfig) -> jax.Array:
    return tasks.velocity_reward(task, x.lin_vel, x.ang_vel, x.command)


def transverse_rotation(x: RewardInputs, task: TaskConfig) -> jax.Array:
    return x.k_c * tasks.transverse_rotation(task, x.lin_vel, x.ang_vel, x.command)


def torso_height(x: RewardInputs, task: TaskConfig) -> jax.Array:
    return x.k_c * (x.torso_height - x.initial_height) ** 2


def torque(x: RewardInputs, task: TaskConfig) -> jax.Array:
    return x.k_c * jnp.sum(x.torque**2)


def joint_speed(x: RewardInputs, task: TaskConfig) -> jax.Array:
    return x.k_c * jnp.sum(x.joint_vel**2)


def slip(x: RewardInputs, task: TaskConfig) -> jax.Array:
    """Tangential (x, y) speed and yaw rate of the feet that touch the ground (docs/DESIGN.md)."""
    per_foot = jnp.sum(x.foot_vel[:, :2] ** 2, axis=-1) + x.foot_ang_vel[:, 2] ** 2
    return x.k_c * jnp.sum(x.foot_contact * per_foot)


def work(x: RewardInputs, task: TaskConfig) -> jax.Array:
    return x.k_c * jnp.abs(jnp.dot(x.torque, x.joint_pos - x.prev_joint_pos))


def ground_impact(x: RewardInputs, task: TaskConfig) -> jax.Array:
    return x.k_c * jnp.sum((x.foot_force - x.prev_foot_force) ** 2)


def z_acceleration(x: RewardInputs, task: TaskConfig) -> jax.Array:
    """Named for acceleration, written as the torso's vertical velocity squared (world frame)."""
    return x.k_c * x.world_lin_vel[2] ** 2


TERM_FUNCTIONS: dict[str, Callable[[RewardInputs, TaskConfig], jax.Array]] = {
    name: globals()[name] for name in TERMS
}


def compute_rewards(x: RewardInputs, task: TaskConfig, weights: RewardConfig) -> dict[str, jax.Array]:
    """Weighted terms {name: ()}; the step's reward is their sum."""
    return {name: getattr(weights, name) * fn(x, task) for name, fn in TERM_FUNCTIONS.items()}
