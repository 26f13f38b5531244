"""PPO's maths as pure functions: GAE, the clipped loss, the KL and the learning-rate rule.

Shapes: T rollout steps, N worlds, B samples in a minibatch, A = 12 action dimensions.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from a1_brax import networks as nets
from a1_brax.schema import PPOConfig


def compute_gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminations: jax.Array,
    dones: jax.Array,
    gamma: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimates and value targets, both (T, N).

    Args:
      rewards, values: r_t and V(s_t), (T, N).
      next_values: V of the state after step t, (T, N): V(s_{t+1}) within an episode and
        V(final observation) where step t truncated the episode (time limit, bounding box).
      terminations: 1 where step t ended the episode by a fall or a non-finite state (no
        bootstrap), (T, N).
      dones: 1 where step t ended the episode for any reason (stops the GAE recursion), (T, N).
    """
    deltas = rewards + gamma * (1.0 - terminations) * next_values - values

    def backward(carry, xs):
        delta, done = xs
        advantage = delta + gamma * gae_lambda * (1.0 - done) * carry
        return advantage, advantage

    _, advantages = jax.lax.scan(
        backward, jnp.zeros_like(values[0]), (deltas, dones), reverse=True
    )
    return advantages, advantages + values


@struct.dataclass
class Samples:
    """PPO samples, leading axis B (or T, N before flattening)."""

    obs: jax.Array  # (B, obs) raw observations
    action: jax.Array  # (B, A)
    log_prob: jax.Array  # (B,) under the rollout policy
    old_mean: jax.Array  # (B, A) rollout policy's mean
    advantage: jax.Array  # (B,)
    target_value: jax.Array  # (B,) GAE value targets


def diagonal_gaussian_kl(mean_p, log_std_p, mean_q, log_std_q) -> jax.Array:
    """(...,) KL(p || q) of diagonal Gaussians, summed over the action dimensions."""
    var_p, var_q = jnp.exp(2 * log_std_p), jnp.exp(2 * log_std_q)
    kl = log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5
    return jnp.sum(kl, axis=-1)


def compute_ppo_loss(
    params: dict,
    old_log_std: jax.Array,
    networks: nets.Networks,
    normalizer: nets.Normalizer,
    batch: Samples,
    cfg: PPOConfig,
    advantage_stats: tuple[jax.Array, jax.Array] | None = None,
) -> tuple[jax.Array, dict]:
    """Clipped surrogate + value loss - entropy bonus, with its metrics.

    loss = -mean(min(rho A, clip(rho, 1-eps, 1+eps) A)) + c_v mean((V - V_target)^2) - c_e H
    with advantages normalised over the minibatch: by `advantage_stats` = (mean, std) where
    given (data-parallel training passes those of the whole minibatch, all devices' shards),
    else by `batch`'s own mean and std.
    """
    mean, log_std = nets.action_distribution(networks, normalizer, params, batch.obs)
    log_prob = nets.gaussian_log_prob(batch.action, mean, log_std)
    ratio = jnp.exp(log_prob - batch.log_prob)
    if advantage_stats is None:
        advantage_stats = (batch.advantage.mean(), batch.advantage.std())
    adv_mean, adv_std = advantage_stats
    adv = (batch.advantage - adv_mean) / (adv_std + 1e-8)
    surrogate = jnp.minimum(
        ratio * adv, jnp.clip(ratio, 1 - cfg.clip_epsilon, 1 + cfg.clip_epsilon) * adv
    )
    policy_loss = -jnp.mean(surrogate)
    values = nets.value(networks, normalizer, params, batch.obs)
    value_loss = jnp.mean((values - batch.target_value) ** 2)
    entropy = nets.gaussian_entropy(log_std)
    loss = policy_loss + cfg.value_loss_coef * value_loss - cfg.entropy_coef * entropy
    kl = jnp.mean(diagonal_gaussian_kl(batch.old_mean, old_log_std, mean, log_std))
    return loss, {
        "loss/total": loss,
        "loss/policy": policy_loss,
        "loss/value": value_loss,
        "loss/entropy": entropy,
        "loss/approx_kl": kl,
        "loss/clip_fraction": jnp.mean(jnp.abs(ratio - 1) > cfg.clip_epsilon),
        "policy/std": jnp.mean(jnp.exp(log_std)),
    }


def adapt_learning_rate(lr: jax.Array, kl: jax.Array, cfg: PPOConfig) -> jax.Array:
    """The paper's eq. (1): divide by `lr_factor` (2) above 2 kl_target, multiply below
    kl_target / 2, else keep; bounded to [lr_min, lr_max]."""
    lr = jnp.where(kl > 2.0 * cfg.kl_target, lr / cfg.lr_factor, lr)
    lr = jnp.where(kl < 0.5 * cfg.kl_target, lr * cfg.lr_factor, lr)
    return jnp.clip(lr, cfg.lr_min, cfg.lr_max)
