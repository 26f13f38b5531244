"""The Gaussian policy, its normaliser and make_policy."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import networks as nets
from a1_brax.config import load_config


@pytest.fixture(scope="module")
def setup():
    cfg = load_config("forward").ppo
    networks = nets.make_networks(12, cfg)
    params = nets.init_params(jax.random.PRNGKey(0), networks, 49, cfg)
    normalizer = nets.Normalizer(mean=jnp.linspace(-1, 1, 49), std=jnp.linspace(0.5, 2, 49))
    return cfg, networks, params, normalizer


def test_paper_network_shapes(setup):
    cfg, networks, params, _ = setup
    assert tuple(cfg.hidden_sizes) == (512, 512)
    kernels = [v["kernel"].shape for v in params["actor"]["params"].values()]
    assert kernels == [(49, 512), (512, 512), (512, 12)]
    assert [v["kernel"].shape for v in params["critic"]["params"].values()][-1] == (512, 1)
    np.testing.assert_allclose(np.exp(params["log_std"]), math.exp(cfg.init_log_std), rtol=1e-6)


def test_log_prob_and_entropy_match_formulas():
    rng = np.random.default_rng(0)
    a, m, ls = rng.normal(size=(5, 3)), rng.normal(size=(5, 3)), rng.normal(scale=0.3, size=3)
    ref = np.sum(-((a - m) ** 2) / (2 * np.exp(2 * ls)) - np.log(np.sqrt(2 * np.pi) * np.exp(ls)), -1)
    np.testing.assert_allclose(nets.gaussian_log_prob(jnp.asarray(a), jnp.asarray(m), jnp.asarray(ls)), ref, rtol=1e-5)
    assert float(nets.gaussian_entropy(jnp.asarray(ls))) == pytest.approx(np.sum(0.5 * np.log(2 * np.pi * np.e * np.exp(2 * ls))), rel=1e-6)


def test_deterministic_policy_returns_the_mean_and_normalises(setup):
    _, networks, params, normalizer = setup
    obs = jax.random.normal(jax.random.PRNGKey(1), (7, 49))
    det = nets.make_policy(networks, normalizer, params, deterministic=True)
    action, extras = det(obs, jax.random.PRNGKey(2))
    np.testing.assert_allclose(action, extras["mean"])
    manual = networks.actor.apply(params["actor"], jnp.clip((obs - normalizer.mean) / normalizer.std, -10, 10))
    np.testing.assert_allclose(action, manual, rtol=1e-5, atol=1e-6)
    stoch = nets.make_policy(networks, normalizer, params, deterministic=False)
    a1, _ = stoch(obs, jax.random.PRNGKey(3))
    a2, _ = stoch(obs, jax.random.PRNGKey(4))
    assert not np.allclose(a1, a2)
    # Sample std matches exp(log_std).
    many = jnp.repeat(obs[:1], 20000, axis=0)
    samples, _ = stoch(many, jax.random.PRNGKey(5))
    np.testing.assert_allclose(np.std(samples, 0), np.exp(params["log_std"]), rtol=0.05)


def test_bfloat16_network_keeps_float32_parameters_and_matches_a_numpy_forward(setup):
    """ppo.network_dtype = "bfloat16": the same float32 parameters (one tree for both dtypes),
    a float32 output, and values within bfloat16's rounding (8 mantissa bits, ~0.4% a
    rounding) of a float64 NumPy forward pass of the same ELU MLP."""
    cfg, _, params, normalizer = setup
    half = nets.make_networks(12, dataclasses.replace(cfg, network_dtype="bfloat16"))
    half_params = nets.init_params(jax.random.PRNGKey(0), half, 49, cfg)
    assert jax.tree.map(lambda a: (a.shape, a.dtype), half_params) == jax.tree.map(lambda a: (a.shape, a.dtype), params)
    obs = np.random.default_rng(1).normal(size=(64, 49))
    x = np.clip((obs - np.asarray(normalizer.mean)) / np.asarray(normalizer.std), -nets.OBS_CLIP, nets.OBS_CLIP)
    layers = list(params["critic"]["params"].values())
    for layer in layers[:-1]:
        x = x @ np.asarray(layer["kernel"], np.float64) + np.asarray(layer["bias"])
        x = np.where(x > 0, x, np.expm1(np.minimum(x, 0)))
    ref = (x @ np.asarray(layers[-1]["kernel"], np.float64) + np.asarray(layers[-1]["bias"]))[:, 0]
    got = nets.value(half, normalizer, params, jnp.asarray(obs, jnp.float32))
    assert got.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(got), ref, rtol=0.05, atol=0.05 * np.abs(ref).mean())
    assert not np.allclose(np.asarray(got), ref, rtol=1e-5, atol=1e-6)  # it did compute in bfloat16


def test_fold_input_map_acts_on_x_as_the_layer_on_the_mapped_input():
    """fold_input_map(layer, M, o) applied to x equals layer applied to M x + o."""
    rng = np.random.default_rng(0)
    layer = {"kernel": rng.normal(size=(5, 3)).astype(np.float32), "bias": rng.normal(size=3).astype(np.float32)}
    matrix, offset, x = rng.normal(size=(5, 4)), rng.normal(size=5), rng.normal(size=4)
    folded = nets.fold_input_map(layer, matrix, offset)
    assert folded["kernel"].shape == (4, 3) and folded["kernel"].dtype == np.float32
    expected = (matrix @ x + offset) @ layer["kernel"].astype(np.float64) + layer["bias"]
    np.testing.assert_allclose(x @ folded["kernel"] + folded["bias"], expected, rtol=1e-5, atol=1e-5)
