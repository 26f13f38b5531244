"""GAE, PPO loss, KL and the learning-rate rule against numbers computed another way."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import losses, networks as nets
from a1_brax.config import load_config


def gae_reference(rewards, values, next_values, terminations, dones, gamma, lam):
    """Plain-Python GAE, one world at a time, written from the GAE paper's definition."""
    T, N = rewards.shape
    adv = np.zeros((T, N))
    for n in range(N):
        running = 0.0
        for t in reversed(range(T)):
            bootstrap = 0.0 if terminations[t, n] else next_values[t, n]
            delta = rewards[t, n] + gamma * bootstrap - values[t, n]
            if dones[t, n]:
                running = 0.0
            running = delta + gamma * lam * running
            adv[t, n] = running
    return adv, adv + values


def test_gae_matches_python_loop_with_terminations_and_truncations():
    rng = np.random.default_rng(0)
    T, N = 37, 5
    rewards = rng.normal(size=(T, N))
    values = rng.normal(size=(T, N))
    next_values = rng.normal(size=(T, N))
    terminations = rng.random((T, N)) < 0.1
    truncations = (~terminations) & (rng.random((T, N)) < 0.1)
    dones = terminations | truncations
    assert terminations.any() and truncations.any()
    adv, ret = losses.compute_gae(
        jnp.asarray(rewards), jnp.asarray(values), jnp.asarray(next_values),
        jnp.asarray(terminations, jnp.float32), jnp.asarray(dones, jnp.float32), 0.998, 0.95)
    ref_adv, ref_ret = gae_reference(rewards, values, next_values, terminations, dones, 0.998, 0.95)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ref_ret, rtol=1e-5, atol=1e-5)


def test_gae_truncation_bootstraps_and_termination_does_not():
    # One step, reward 1, V(s)=0, V(next)=10: truncation keeps gamma*10, termination drops it.
    r, v, nv = jnp.ones((1, 2)), jnp.zeros((1, 2)), jnp.full((1, 2), 10.0)
    term = jnp.array([[1.0, 0.0]])
    done = jnp.array([[1.0, 1.0]])
    adv, _ = losses.compute_gae(r, v, nv, term, done, 0.9, 0.95)
    np.testing.assert_allclose(adv, [[1.0, 1.0 + 0.9 * 10.0]], rtol=1e-6)


def test_diagonal_gaussian_kl_matches_monte_carlo():
    rng = np.random.default_rng(1)
    mp, mq = rng.normal(size=3), rng.normal(size=3)
    lp, lq = rng.normal(scale=0.3, size=3), rng.normal(scale=0.3, size=3)
    x = mp + np.exp(lp) * rng.normal(size=(400_000, 3))
    logp = lambda x, m, l: np.sum(-0.5 * ((x - m) / np.exp(l)) ** 2 - l - 0.5 * math.log(2 * math.pi), -1)
    mc = np.mean(logp(x, mp, lp) - logp(x, mq, lq))
    kl = float(losses.diagonal_gaussian_kl(jnp.asarray(mp), jnp.asarray(lp), jnp.asarray(mq), jnp.asarray(lq)))
    assert kl == pytest.approx(mc, abs=0.02)
    assert float(losses.diagonal_gaussian_kl(jnp.asarray(mp), jnp.asarray(lp), jnp.asarray(mp), jnp.asarray(lp))) == pytest.approx(0.0, abs=1e-7)


@pytest.mark.parametrize("kl, expected", [(0.05, 0.5e-3 / 2), (0.001, 0.5e-3 * 2), (0.01, 0.5e-3), (0.0199, 0.5e-3), (0.0051, 0.5e-3)])
def test_learning_rate_rule_three_regimes(kl, expected):
    cfg = load_config("forward").ppo  # kl_target 0.01, factor 2
    lr = losses.adapt_learning_rate(jnp.asarray(0.5e-3), jnp.asarray(kl), cfg)
    assert float(lr) == pytest.approx(expected, rel=1e-6)


def test_learning_rate_rule_is_bounded():
    cfg = load_config("forward").ppo
    assert float(losses.adapt_learning_rate(jnp.asarray(cfg.lr_max), jnp.asarray(0.0), cfg)) == pytest.approx(cfg.lr_max)
    assert float(losses.adapt_learning_rate(jnp.asarray(cfg.lr_min), jnp.asarray(1.0), cfg)) == pytest.approx(cfg.lr_min)


def test_ppo_loss_matches_hand_computation():
    cfg = load_config("forward", {"ppo.hidden_sizes": [8], "ppo.entropy_coef": 0.01}).ppo
    networks = nets.make_networks(2, cfg)
    params = nets.init_params(jax.random.PRNGKey(0), networks, 3, cfg)
    params["log_std"] = jnp.array([-0.5, 0.2])
    normalizer = nets.Normalizer(mean=jnp.array([0.1, -0.2, 0.3]), std=jnp.array([1.0, 2.0, 0.5]))
    rng = np.random.default_rng(2)
    B = 16
    obs = rng.normal(size=(B, 3)).astype(np.float32)
    action = rng.normal(size=(B, 2)).astype(np.float32)
    old_log_prob = rng.normal(scale=0.5, size=B).astype(np.float32) - 2.0
    old_mean = rng.normal(size=(B, 2)).astype(np.float32)
    advantage = rng.normal(size=B).astype(np.float32)
    target = rng.normal(size=B).astype(np.float32)
    batch = losses.Samples(obs=jnp.asarray(obs), action=jnp.asarray(action), log_prob=jnp.asarray(old_log_prob),
                         old_mean=jnp.asarray(old_mean), advantage=jnp.asarray(advantage), target_value=jnp.asarray(target))
    old_log_std = jnp.array([-0.4, 0.1])
    loss, metrics = losses.compute_ppo_loss(params, old_log_std, networks, normalizer, batch, cfg)

    # The same quantities by hand, in numpy.
    x = np.clip((obs - np.asarray(normalizer.mean)) / np.asarray(normalizer.std), -10, 10)
    mean = np.asarray(networks.actor.apply(params["actor"], jnp.asarray(x)))
    value = np.asarray(networks.critic.apply(params["critic"], jnp.asarray(x)))[:, 0]
    log_std = np.asarray(params["log_std"])
    logp = np.sum(-0.5 * ((action - mean) / np.exp(log_std)) ** 2 - log_std - 0.5 * np.log(2 * np.pi), -1)
    ratio = np.exp(logp - old_log_prob)
    adv = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
    surr = np.minimum(ratio * adv, np.clip(ratio, 0.8, 1.2) * adv)
    entropy = np.sum(log_std + 0.5 * np.log(2 * np.pi * np.e))
    expected = -surr.mean() + 0.5 * np.mean((value - target) ** 2) - 0.01 * entropy
    assert float(loss) == pytest.approx(expected, rel=1e-4, abs=1e-5)
    assert float(metrics["loss/policy"]) == pytest.approx(-surr.mean(), rel=1e-4, abs=1e-6)
    assert float(metrics["loss/value"]) == pytest.approx(np.mean((value - target) ** 2), rel=1e-4)
    assert float(metrics["loss/clip_fraction"]) == pytest.approx(np.mean(np.abs(ratio - 1) > 0.2))
