"""Actor and critic MLPs, the Gaussian policy, and `make_policy` for rollout, eval and export.

Parameters are one dict `{"actor", "critic", "log_std"}` (all trained). The observation
normaliser is a constant `Normalizer` kept beside them (in the training state and in saved
policies): every network call normalises raw observations first, so a policy needs nothing
from the environment to act.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from a1_brax.schema import PPOConfig

ACTIVATIONS = {"elu": nn.elu, "relu": nn.relu, "tanh": nn.tanh, "swish": nn.swish}
DTYPES = {"float32": jnp.float32, "bfloat16": jnp.bfloat16}  # ppo.network_dtype
OBS_CLIP = 10.0  # normalised observations are clipped to +-OBS_CLIP


@struct.dataclass
class Normalizer:
    """Constant observation normalisation: (obs - mean) / std, both (obs,)."""

    mean: jax.Array
    std: jax.Array

    def __call__(self, obs: jax.Array) -> jax.Array:
        return jnp.clip((obs - self.mean) / self.std, -OBS_CLIP, OBS_CLIP)


class MLP(nn.Module):
    """Fully connected network, orthogonal init; the last layer's init gain is `out_gain`.

    `dtype` (a DTYPES key) is what the layers compute in; the parameters are float32 whatever
    it is, and so is the output."""

    hidden_sizes: Sequence[int]
    out_size: int
    activation: str
    out_gain: float
    dtype: str = "float32"

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act, dtype = ACTIVATIONS[self.activation], DTYPES[self.dtype]
        for size in self.hidden_sizes:
            x = act(nn.Dense(size, dtype=dtype, kernel_init=nn.initializers.orthogonal(math.sqrt(2)))(x))
        out = nn.Dense(self.out_size, dtype=dtype, kernel_init=nn.initializers.orthogonal(self.out_gain))(x)
        return out.astype(jnp.float32)


@struct.dataclass
class Networks:
    """The two MLP modules (static) of one configuration."""

    actor: MLP = struct.field(pytree_node=False)
    critic: MLP = struct.field(pytree_node=False)
    action_size: int = struct.field(pytree_node=False)


def make_networks(action_size: int, cfg: PPOConfig) -> Networks:
    return Networks(
        actor=MLP(tuple(cfg.hidden_sizes), action_size, cfg.activation, 0.01, cfg.network_dtype),
        critic=MLP(tuple(cfg.hidden_sizes), 1, cfg.activation, 1.0, cfg.network_dtype),
        action_size=action_size,
    )


def init_params(rng: jax.Array, networks: Networks, obs_size: int, cfg: PPOConfig) -> dict:
    k_actor, k_critic = jax.random.split(rng)
    dummy = jnp.zeros((1, obs_size))
    return {
        "actor": networks.actor.init(k_actor, dummy),
        "critic": networks.critic.init(k_critic, dummy),
        "log_std": jnp.full((networks.action_size,), cfg.init_log_std, jnp.float32),
    }


def action_distribution(networks: Networks, normalizer: Normalizer, params: dict, obs: jax.Array):
    """Mean (..., 12) and log-std (12,) of the Gaussian policy at raw observations `obs`."""
    return networks.actor.apply(params["actor"], normalizer(obs)), params["log_std"]


def value(networks: Networks, normalizer: Normalizer, params: dict, obs: jax.Array) -> jax.Array:
    """(...,) state values at raw observations."""
    return networks.critic.apply(params["critic"], normalizer(obs))[..., 0]


def gaussian_log_prob(action: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """(...,) log-density of a diagonal Gaussian, summed over the action dimensions."""
    z = (action - mean) / jnp.exp(log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi), axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    return jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e), axis=-1)


def make_policy(
    networks: Networks, normalizer: Normalizer, params: dict, deterministic: bool
) -> Callable[[jax.Array, jax.Array], tuple[jax.Array, dict]]:
    """`policy(obs, rng) -> (action, extras)`: the one policy used by rollout, eval and export.

    `extras` holds `log_prob` (...,) and `mean` (..., 12) for PPO; deterministic returns the mean.
    """

    def policy(obs: jax.Array, rng: jax.Array) -> tuple[jax.Array, dict]:
        mean, log_std = action_distribution(networks, normalizer, params, obs)
        if deterministic:
            action = mean
        else:
            action = mean + jnp.exp(log_std) * jax.random.normal(rng, mean.shape)
        return action, {"log_prob": gaussian_log_prob(action, mean, log_std), "mean": mean}

    return policy


def fold_input_map(layer: dict, matrix, offset) -> dict:
    """A dense layer's {"kernel" (n, h), "bias" (h,)} rewritten to act on x as the given layer
    acts on matrix @ x + offset (matrix (n, m), offset (n,)): kernel matrix^T K, bias b + offset K.
    Computed in float64 on the host, returned in the layer's dtypes (numpy arrays)."""
    kernel = np.asarray(layer["kernel"], np.float64)
    bias = np.asarray(layer["bias"], np.float64) + np.asarray(offset, np.float64) @ kernel
    return {"kernel": (np.asarray(matrix, np.float64).T @ kernel).astype(np.asarray(layer["kernel"]).dtype),
            "bias": bias.astype(np.asarray(layer["bias"]).dtype)}
