"""The PPO trainer: chunks equal one scan, exact resume, the KL rule, the optimiser, GAE, and
learning on an easy signal."""

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import checkpoint
from a1_brax import networks as nets
from a1_brax.config import load_config
from a1_brax.trainer import Rollout, learning_rate, make_optimizer, make_train, set_learning_rate
from support import TINY


@pytest.fixture(scope="module")
def tiny_parts(tiny):
    """The pieces of TINY's update, each jitted once for the tests that call them directly."""
    _, trainer, _, _ = tiny
    return types.SimpleNamespace(rollout=jax.jit(trainer.rollout), samples=jax.jit(trainer.samples),
                                 epochs=jax.jit(trainer.epochs), learn=jax.jit(trainer.learn))


def test_chunks_equal_one_scan_and_metrics_are_logged(tiny):
    cfg, trainer, init, run = tiny
    ts0 = init(jax.random.PRNGKey(0))
    straight, metrics = run(ts0, 2)
    half, _ = run(init(jax.random.PRNGKey(0)), 1)
    half, _ = run(half, 1)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6), straight.params, half.params)
    assert int(straight.update) == 2
    for key in ["ppo/learning_rate", "ppo/kl", "curriculum/k_c", "episode/return", "reward/velocity", "loss/value"]:
        assert metrics[key].shape == (2,)
        assert np.all(np.isfinite(metrics[key]))
    # Linear curriculum, ramp over half of 4 updates: k_c = 0, 0.5 at updates 0, 1.
    np.testing.assert_allclose(metrics["curriculum/k_c"], [0.0, 0.5])
    # The learning rate in the optimiser state is the one the KL rule set last.
    assert float(learning_rate(straight.opt_state)) == pytest.approx(float(metrics["ppo/learning_rate"][-1]), rel=1e-6)


def test_resume_is_exact(tiny, tmp_path):
    """N updates straight equal N/2, save, restore into a fresh process state, N/2."""
    cfg, trainer, init, run = tiny
    straight, _ = run(init(jax.random.PRNGKey(0)), 2)  # the scan lengths of the test above: no recompiles
    first, _ = run(init(jax.random.PRNGKey(0)), 1)
    manager = checkpoint.CheckpointManager(tmp_path, keep=2)
    manager.save(first, cfg)
    restored = trainer.place(manager.restore_latest(init(jax.random.PRNGKey(123))))  # as the CLI resumes
    assert int(restored.update) == 1
    resumed, _ = run(restored, 1)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6), straight.params, resumed.params)
    assert float(learning_rate(straight.opt_state)) == pytest.approx(float(learning_rate(resumed.opt_state)), rel=1e-6)
    np.testing.assert_array_equal(straight.rng, resumed.rng)


def test_the_lr_rule_acts_before_every_minibatch_step(tiny, tiny_parts):
    """`epochs`' per-step metrics replayed through eq. (1) in plain Python: the first step's KL
    is 0 (the policy is still the rollout's), each step's LR is the rule applied to the previous
    one and that step's KL, the optimiser keeps the last, and `learn` logs their mean."""
    cfg, trainer, init, _ = tiny
    ts = init(jax.random.PRNGKey(0))
    k_roll, k_learn = jax.random.split(jax.random.PRNGKey(1))
    env_state, rollout, _ = tiny_parts.rollout(ts, k_roll)
    batch = tiny_parts.samples(ts, env_state, rollout)
    _, opt_state, per_step = tiny_parts.epochs(ts, batch, k_learn)
    kls = np.asarray(per_step["ppo/kl"])
    used = np.asarray(per_step["ppo/learning_rate_used"])
    assert kls.shape == used.shape == (cfg.ppo.num_epochs, cfg.ppo.num_minibatches)
    assert kls[0, 0] == pytest.approx(0.0, abs=1e-7)
    ppo = cfg.ppo
    lr, expected = ppo.learning_rate, []
    for kl in kls.ravel():
        if kl > 2 * ppo.kl_target:
            lr /= ppo.lr_factor
        elif kl < ppo.kl_target / 2:
            lr *= ppo.lr_factor
        lr = min(max(lr, ppo.lr_min), ppo.lr_max)
        expected.append(lr)
    np.testing.assert_allclose(used.ravel(), expected, rtol=1e-6)
    assert used.ravel()[0] == pytest.approx(2 * ppo.learning_rate, rel=1e-6)  # KL 0: doubled
    assert float(learning_rate(opt_state)) == pytest.approx(expected[-1], rel=1e-6)
    _, _, logged = tiny_parts.learn(ts, batch, k_learn)
    assert float(logged["ppo/learning_rate_used"]) == pytest.approx(float(np.mean(used)), rel=1e-5)
    assert float(logged["ppo/learning_rate"]) == pytest.approx(expected[-1], rel=1e-6)


def test_adam_moments_reset_replays_the_update_from_a_fresh_optimiser(tiny, tiny_parts):
    """`ppo.adam_moments = "reset"`: the update runs as the default one would from a freshly
    initialised optimiser holding the rule's rate; the default goes on from the carried moments."""
    cfg, trainer, init, run = tiny
    ts, _ = run(init(jax.random.PRNGKey(0)), 1)  # moments no longer zero
    k_roll, k_learn = jax.random.split(jax.random.PRNGKey(2))
    env_state, rollout, _ = tiny_parts.rollout(ts, k_roll)
    batch = tiny_parts.samples(ts, env_state, rollout)
    reset = make_train(load_config("forward", {**TINY, "ppo.adam_moments": "reset"}))
    fresh = set_learning_rate(trainer.optimizer.init(ts.params), learning_rate(ts.opt_state))
    got = jax.jit(reset.epochs)(ts, batch, k_learn)
    want = tiny_parts.epochs(trainer.place(ts.replace(opt_state=fresh)), batch, k_learn)  # placed: one compile
    carried = tiny_parts.epochs(ts, batch, k_learn)
    close = lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)
    jax.tree.map(close, got[0], want[0])  # parameters
    jax.tree.map(close, got[1], want[1])  # optimiser states: moments, step counts, rate
    close(got[2]["ppo/kl"], want[2]["ppo/kl"])
    first = lambda out: jax.tree.leaves(out[0]["actor"])[0]
    assert not np.allclose(first(got), first(carried))


def test_learns_to_walk_forward_on_the_velocity_signal():
    """k_c fixed at 0 (velocity reward only): the mean forward velocity must rise.

    Measured on a 2-core CPU (seeds 0, 1, 2; experiments/results/suite-time/
    learning-test-margin.txt): the last 5 updates' mean velocity is
    0.117, 0.122, 0.121 m/s above the first 5's at update 25, and 0.002-0.008 at update 10,
    before learning shows; the 0.08 bar sits between. (At 30 updates and a 0.15 bar, seed 2
    failed: 0.133.)"""
    cfg = load_config("forward", {
        "env.num_worlds": 64, "train.rollout_steps": 32, "train.num_updates": 25,
        "ppo.hidden_sizes": [64, 64], "ppo.num_minibatches": 4, "ppo.num_epochs": 4,
        "curriculum.schedule": "constant", "curriculum.constant": 0.0,
    })
    trainer = make_train(cfg)
    ts, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    v = np.asarray(metrics["velocity/forward"])
    r = np.asarray(metrics["reward/velocity"])
    assert v[-5:].mean() > v[:5].mean() + 0.08, v
    assert r[-5:].mean() > r[:5].mean(), r


def test_critic_learning_rate_splits_the_optimiser():
    """ppo.critic_learning_rate > 0: the critic takes Adam steps at its fixed rate while the KL
    rule's rate (set with set_learning_rate) moves only the actor and the log-std. Adam's
    first step is -rate * sign(gradient) per parameter, so the rates are read off directly."""
    params = {"actor": {"w": jnp.ones(3)}, "critic": {"w": jnp.ones(2)}, "log_std": jnp.zeros(2)}
    grads = {"actor": {"w": jnp.array([1.0, -2.0, 3.0])}, "critic": {"w": jnp.array([50.0, -0.1])},
             "log_std": jnp.array([0.5, -0.5])}
    shared = make_optimizer(load_config("forward").ppo)
    updates, _ = shared.update(grads, shared.init(params), params)
    np.testing.assert_allclose(updates["critic"]["w"], [-5e-4, 5e-4], rtol=1e-4)  # one rate: 5e-4
    split = make_optimizer(load_config("forward", {"ppo.critic_learning_rate": 1e-3}).ppo)
    state = split.init(params)
    assert float(learning_rate(state)) == pytest.approx(5e-4)
    state = set_learning_rate(state, jnp.asarray(2e-5))
    assert float(learning_rate(state)) == pytest.approx(2e-5)
    updates, _ = split.update(grads, state, params)
    np.testing.assert_allclose(updates["actor"]["w"], [-2e-5, 2e-5, -2e-5], rtol=1e-4)
    np.testing.assert_allclose(updates["log_std"], [-2e-5, 2e-5], rtol=1e-4)
    np.testing.assert_allclose(updates["critic"]["w"], [-1e-3, 1e-3], rtol=1e-4)


def test_critic_warmup_freezes_the_policy_and_the_lr_rule():
    """train.critic_warmup_updates = 1: the first update changes the critic only (actor and
    log-std bit for bit, the LR as configured); the second trains the policy again."""
    cfg = load_config("forward", {**TINY, "train.critic_warmup_updates": 1, "ppo.critic_learning_rate": 1e-3})
    trainer = make_train(cfg)
    run = jax.jit(trainer.run, static_argnums=1)
    ts0 = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    ts1, _ = run(ts0, 1)
    for part in ("actor", "log_std"):
        jax.tree.map(np.testing.assert_array_equal, ts1.params[part], ts0.params[part])
    assert float(learning_rate(ts1.opt_state)) == pytest.approx(cfg.ppo.learning_rate)
    moved = jax.tree.leaves(jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()), ts1.params["critic"], ts0.params["critic"]))
    assert max(moved) > 0
    ts2, _ = run(ts1, 1)
    moved = jax.tree.leaves(jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()), ts2.params["actor"], ts1.params["actor"]))
    assert max(moved) > 0


def test_advantages_bootstrap_truncations_from_the_final_observation_and_not_falls(tiny):
    """Trainer.advantages against a per-world loop written out by hand: a time-out bootstraps
    from V(final_obs), a fall from nothing, and neither lets the next episode's advantage in."""
    cfg, trainer, init, _ = tiny
    ts = init(jax.random.PRNGKey(0))
    num_steps, num_worlds, obs_dim = 4, 3, ts.env_state.obs.shape[-1]
    keys = jax.random.split(jax.random.PRNGKey(1), 4)
    obs = jax.random.normal(keys[0], (num_steps, num_worlds, obs_dim))
    final_obs = jax.random.normal(keys[1], (num_steps, num_worlds, obs_dim))
    last_obs = jax.random.normal(keys[2], (num_worlds, obs_dim))
    reward = jax.random.uniform(keys[3], (num_steps, num_worlds))
    # world 0 runs on; world 1 falls at t=1; world 2 times out at t=2 (and at t=3, the last step).
    done = jnp.array([[0, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1]], jnp.float32)
    truncation = jnp.array([[0, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0, 1]], jnp.float32)
    value_of = lambda o: np.asarray(nets.value(trainer.networks, ts.normalizer, ts.params, o))
    zeros = jnp.zeros((num_steps, num_worlds, 12))
    rollout = Rollout(
        obs=obs, action=zeros, log_prob=zeros[..., 0], mean=zeros, reward=reward,
        value=jnp.asarray(value_of(obs)), done=done, truncation=truncation, final_obs=final_obs,
    )
    advantages, targets = trainer.advantages(ts, types.SimpleNamespace(obs=last_obs), rollout)

    gamma, lam = cfg.ppo.gamma, cfg.ppo.gae_lambda
    values, final_values, last_values = value_of(obs), value_of(final_obs), value_of(last_obs)
    expected = np.zeros((num_steps, num_worlds))
    for w in range(num_worlds):
        running = 0.0
        for t in reversed(range(num_steps)):
            if truncation[t, w]:
                next_value, running = final_values[t, w], 0.0
            elif done[t, w]:
                next_value, running = 0.0, 0.0
            else:
                next_value = values[t + 1, w] if t + 1 < num_steps else last_values[w]
            delta = float(reward[t, w]) + gamma * next_value - values[t, w]
            running = delta + gamma * lam * running
            expected[t, w] = running
    np.testing.assert_allclose(advantages, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(targets, expected + values, rtol=1e-5, atol=1e-5)
