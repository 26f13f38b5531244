"""The Gaussian policy, its normaliser and make_policy."""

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
