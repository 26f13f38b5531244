"""Domain randomisation and pushes, driven by the curriculum factor k_c.

At each reset a world draws unit variates (stored in `state.info`); the physical values follow
the current k_c at every step (docs/DESIGN.md's reading of the paper):
- torso COM offset  = k_c * U(-r, r) per axis (m),
- friction          = c + k_c * (U(a, b) - c), c = (a + b) / 2,
- motor strength    = c + k_c * (U(a, b) - c) per joint (scales the PD torque and its limit).
Pushes are drawn every control step: a force of `push_force` N in a uniformly random 3-D direction
on the torso with probability `push_force_prob`, a torque of `push_torque` N*m likewise with
`push_torque_prob`; both last `push_duration` seconds and scale with k_c when
`push_follows_curriculum`. A push shorter than the physics step is applied for one substep with
its magnitude scaled by push_duration / sim_dt, which delivers the same impulse (`push_profile`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from a1_brax.config import RandomizationConfig


def sample_draws(rng: jax.Array) -> dict[str, jax.Array]:
    """Unit variates of one world: com (3,) in U(-1, 1), friction () and motor (12,) in U(0, 1)."""
    k_com, k_fric, k_motor = jax.random.split(rng, 3)
    return {
        "rand_com": jax.random.uniform(k_com, (3,), minval=-1.0, maxval=1.0),
        "rand_friction": jax.random.uniform(k_fric, ()),
        "rand_motor": jax.random.uniform(k_motor, (12,)),
    }


def _centred(unit: jax.Array, bounds: tuple[float, float], k_c: jax.Array) -> jax.Array:
    low, high = bounds
    centre = 0.5 * (low + high)
    return centre + k_c * (low + unit * (high - low) - centre)


def physical_values(info: dict, k_c: jax.Array, cfg: RandomizationConfig) -> dict[str, jax.Array]:
    """The world's COM offset (3,) m, friction () and motor strength (12,) at this k_c."""
    k_c = k_c if cfg.enabled else jnp.zeros_like(k_c)
    return {
        "com_offset": k_c * cfg.com_range * info["rand_com"],
        "friction": _centred(info["rand_friction"], cfg.friction_range, k_c),
        "motor_strength": _centred(info["rand_motor"], cfg.motor_strength_range, k_c),
    }


def randomized_model(model: mjx.Model, trunk_body: int, com_offset, friction) -> mjx.Model:
    """The model with the torso COM moved and every geom's sliding friction set to `friction`."""
    return model.replace(
        body_ipos=model.body_ipos.at[trunk_body].add(com_offset),
        geom_friction=model.geom_friction.at[:, 0].set(friction),
    )


def push_profile(cfg: RandomizationConfig, sim_dt: float) -> tuple[int, float]:
    """(substeps a push lasts, magnitude scale) for a push of `push_duration` seconds."""
    substeps = max(1, int(round(cfg.push_duration / sim_dt)))
    return substeps, min(1.0, cfg.push_duration / sim_dt)


def _unit_vector(rng: jax.Array) -> jax.Array:
    v = jax.random.normal(rng, (3,))
    return v / (jnp.linalg.norm(v) + 1e-9)


def sample_push(rng: jax.Array, k_c: jax.Array, cfg: RandomizationConfig) -> jax.Array:
    """(6,) force (N) and torque (N*m) on the torso for this control step (zeros if none)."""
    if not cfg.enabled:
        return jnp.zeros(6)
    k_fd, k_fp, k_td, k_tp = jax.random.split(rng, 4)
    scale = k_c if cfg.push_follows_curriculum else jnp.ones_like(k_c)
    force = cfg.push_force * _unit_vector(k_fd) * (jax.random.uniform(k_fp) < cfg.push_force_prob)
    torque = cfg.push_torque * _unit_vector(k_td) * (jax.random.uniform(k_tp) < cfg.push_torque_prob)
    return scale * jnp.concatenate([force, torque])
