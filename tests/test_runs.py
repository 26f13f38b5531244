"""The run loop (chunks, checkpoint cadence, signals) and the warm start."""

import os
import signal
import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import checkpoint, runs
from a1_brax import networks as nets
from a1_brax.config import load_config
from a1_brax.trainer import TrainingState, make_train
from support import TINY


def _counting_chunks(signal_at_call=None):
    """A fake `run_chunk` that adds n to `state.update` and, on call `signal_at_call`, sends
    this process SIGTERM (as a scheduler would, while the chunk runs); and its call log."""
    calls = []

    def run_chunk(state, n):
        calls.append(n)
        if len(calls) == signal_at_call:
            os.kill(os.getpid(), signal.SIGTERM)
        return types.SimpleNamespace(update=np.asarray(state.update + n)), {}
    return run_chunk, calls


def _chunk_cfg(checkpoint_every):
    return types.SimpleNamespace(train=types.SimpleNamespace(updates_per_call=10, checkpoint_every=checkpoint_every),
                                 steps_per_update=1)


def test_a_signal_checkpoints_after_the_chunk_in_flight_and_stops(capsys):
    """SIGTERM mid-chunk: that chunk completes and is saved, no more run, the previous handler
    comes back. A signal during a checkpoint waits for it, then stops the loop there."""
    before = signal.getsignal(signal.SIGTERM)
    run_chunk, calls = _counting_chunks(signal_at_call=2)
    saved = []
    state = runs.run_in_chunks(_chunk_cfg(1000), run_chunk, types.SimpleNamespace(update=0), 100,
                                save=lambda s: saved.append(int(s.update)), progress=lambda *a: "")
    assert int(state.update) == 20 and calls == [10, 10] and saved == [20]
    assert "SIGTERM: stopped at update 20 (checkpoint saved)" in capsys.readouterr().out
    assert signal.getsignal(signal.SIGTERM) is before

    def save_signalled(s):  # the signal comes during the save, which still completes
        os.kill(os.getpid(), signal.SIGTERM)
        saved.append(int(s.update))
    run_chunk, calls = _counting_chunks()
    state = runs.run_in_chunks(_chunk_cfg(10), run_chunk, types.SimpleNamespace(update=0), 100, save=save_signalled)
    assert int(state.update) == 10 and calls == [10] and saved == [20, 10]
    assert signal.getsignal(signal.SIGTERM) is before



def test_a_run_resumed_off_the_chunk_grid_gets_back_onto_it_and_its_checkpoints():
    """A run that ended at update 25 (num_updates 25, chunks of 10) and is resumed to 95 first
    runs 5 updates, so that its chunks end, and it checkpoints, at 30, 40, ... as a new run would."""
    run_chunk, calls = _counting_chunks()
    saved = []
    runs.run_in_chunks(_chunk_cfg(20), run_chunk, types.SimpleNamespace(update=25), 95,
                        save=lambda s: saved.append(int(s.update)))
    assert calls == [5, 10, 10, 10, 10, 10, 10, 5] and saved == [40, 60, 80, 95]

SECOND_SIGNAL = """
import os, signal, sys, time, types
import numpy as np
from a1_brax import runs
mode, marker = sys.argv[1], sys.argv[2]
def run_chunk(state, n):
    os.kill(os.getpid(), signal.SIGTERM)
    if mode == "chunk":
        os.kill(os.getpid(), signal.SIGTERM)  # the second ends the process here: no save
    return types.SimpleNamespace(update=np.asarray(state.update + n)), {}
def save(state):
    os.kill(os.getpid(), signal.SIGTERM)  # mode "save": the second comes during the checkpoint
    time.sleep(0.2)
    open(marker, "w").write(str(int(state.update)))
cfg = types.SimpleNamespace(train=types.SimpleNamespace(updates_per_call=10, checkpoint_every=1000))
runs.run_in_chunks(cfg, run_chunk, types.SimpleNamespace(update=0), 100, save=save)
print("the loop returned")
"""


@pytest.mark.parametrize("mode, checkpointed", [("chunk", False), ("save", True)])
def test_a_second_signal_ends_the_process_but_never_inside_a_checkpoint(tmp_path, mode, checkpointed):
    marker = tmp_path / "checkpoint"
    ended = subprocess.run([sys.executable, "-c", SECOND_SIGNAL, mode, str(marker)], capture_output=True,
                           text=True, timeout=300)
    assert ended.returncode == -signal.SIGTERM, ended.stdout + ended.stderr
    assert "the loop returned" not in ended.stdout
    assert marker.is_file() == checkpointed
    if checkpointed:
        assert marker.read_text() == "10"




# --- warm start (train.init_policy) ----------------------------------------------------------
def _fresh_state(trainer, seed: int = 0) -> TrainingState:
    """A training state without env worlds: all that `warm_start` reads or writes."""
    key = jax.random.PRNGKey(seed)
    params = nets.init_params(key, trainer.networks, trainer.env.observation_size, trainer.cfg.ppo)
    mean, std = trainer.env.obs_normalizer()
    return TrainingState(params=params, opt_state=trainer.optimizer.init(params),
                               normalizer=nets.Normalizer(mean=mean, std=std), env_state=None,
                               rng=key, update=jnp.zeros((), jnp.int32))


@pytest.fixture(scope="module")
def forward_policy_file(tiny, tmp_path_factory):
    """A tiny forward policy (49 observations) with weights that are not an init's."""
    cfg, trainer, _, _ = tiny
    ts = _fresh_state(trainer, seed=3)
    leaves, treedef = jax.tree.flatten(ts.params)
    keys = jax.random.split(jax.random.PRNGKey(4), len(leaves))
    params = jax.tree.unflatten(treedef, [x + 0.3 * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys)])
    path = tmp_path_factory.mktemp("warm") / "forward.msgpack"
    checkpoint.save_policy(path, cfg, params, ts.normalizer, update=7)
    return path, params


def test_warm_start_omni_acts_as_the_loaded_forward_policy(forward_policy_file):
    path, loaded = forward_policy_file
    trainer = make_train(load_config("omni", TINY))
    fresh = _fresh_state(trainer, seed=5)
    ts = runs.warm_start(trainer, fresh, path)
    obs = np.random.default_rng(0).normal(size=(16, 52)).astype(np.float32) * 0.5
    omni_mean, log_std = nets.action_distribution(trainer.networks, ts.normalizer, ts.params, jnp.asarray(obs))
    forward_networks = nets.make_networks(12, load_config("forward", TINY).ppo)
    forward_norm = nets.Normalizer(mean=ts.normalizer.mean[:49], std=ts.normalizer.std[:49])
    want, _ = nets.action_distribution(forward_networks, forward_norm, loaded, jnp.asarray(obs[:, :49]))
    np.testing.assert_allclose(np.asarray(omni_mean), np.asarray(want), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(log_std), np.asarray(loaded["log_std"]))
    jax.tree.map(np.testing.assert_array_equal, ts.params["critic"], fresh.params["critic"])  # critic: fresh
    adam = ts.opt_state.inner_state[1][0]  # clip_by_global_norm, then adam's (count, mu, nu)
    assert int(adam.count) == 0 and all(float(jnp.abs(m).max()) == 0 for m in jax.tree.leaves(adam.mu))


def test_warm_start_folds_another_normalisation_into_the_first_layer(forward_policy_file, tiny, tmp_path):
    """A policy saved with another observation mean and std (another robot model's standing
    height) acts, after the warm start, as it did under its own normalisation."""
    _, loaded = forward_policy_file
    cfg, trainer, _, _ = tiny
    mean, std = (np.asarray(a) for a in trainer.env.obs_normalizer())
    rng = np.random.default_rng(1)
    other = nets.Normalizer(mean=jnp.asarray(mean + 0.1 * rng.normal(size=mean.shape), jnp.float32),
                            std=jnp.asarray(std * rng.uniform(0.8, 1.25, size=std.shape), jnp.float32))
    path = tmp_path / "other-normalisation.msgpack"
    checkpoint.save_policy(path, cfg, loaded, other, update=7)
    ts = runs.warm_start(trainer, _fresh_state(trainer, seed=6), path)
    obs = jnp.asarray(mean + std * 0.5 * rng.normal(size=(16, mean.shape[0])), jnp.float32)
    got, _ = nets.action_distribution(trainer.networks, ts.normalizer, ts.params, obs)
    want, _ = nets.action_distribution(trainer.networks, other, loaded, obs)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-4, atol=1e-5)


def test_warm_start_rejects_a_policy_that_does_not_fit(forward_policy_file, tiny):
    path, _ = forward_policy_file
    wider = make_train(load_config("omni", {**TINY, "ppo.hidden_sizes": [64, 64]}))
    with pytest.raises(checkpoint.CheckpointError, match=r"ppo\.hidden_sizes"):
        runs.warm_start(wider, _fresh_state(wider), path)
    omni = make_train(load_config("omni", TINY))  # 52 observations into forward's 49: no
    omni_path = path.parent / "omni.msgpack"
    state = _fresh_state(omni)
    checkpoint.save_policy(omni_path, omni.cfg, state.params, state.normalizer, update=1)
    _, forward_trainer, _, _ = tiny
    with pytest.raises(checkpoint.CheckpointError, match="not a prefix"):
        runs.warm_start(forward_trainer, _fresh_state(forward_trainer), omni_path)
    with pytest.raises(checkpoint.CheckpointError, match="no policy at"):
        runs.warm_start(forward_trainer, _fresh_state(forward_trainer), path.parent / "missing.msgpack")


