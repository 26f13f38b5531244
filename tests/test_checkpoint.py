"""Policy files and training-state checkpoints: round trips, corruption, interrupted saves."""

import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import checkpoint, networks as nets
from a1_brax.config import load_config


@pytest.fixture(scope="module")
def policy_setup():
    cfg = load_config("turn_cw", {"ppo.hidden_sizes": [16, 16]})
    networks = nets.make_networks(12, cfg.ppo)
    params = nets.init_params(jax.random.PRNGKey(0), networks, 49, cfg.ppo)
    normalizer = nets.Normalizer(mean=jnp.linspace(0, 1, 49), std=jnp.full(49, 0.7))
    return cfg, networks, params, normalizer


def test_policy_round_trip_gives_identical_actions(policy_setup, tmp_path):
    cfg, networks, params, normalizer = policy_setup
    path = tmp_path / "policy.msgpack"
    checkpoint.save_policy(path, cfg, params, normalizer, update=7)
    cfg2, params2, normalizer2, update = checkpoint.load_policy(path)
    assert cfg2 == cfg and update == 7
    obs = jax.random.normal(jax.random.PRNGKey(1), (5, 49))
    a1, _ = nets.make_policy(networks, normalizer, params, True)(obs, None)
    a2, _ = nets.make_policy(networks, jax.tree.map(jnp.asarray, normalizer2),
                             jax.tree.map(jnp.asarray, params2), True)(obs, None)
    np.testing.assert_array_equal(a1, a2)
    assert checkpoint.load_policy(tmp_path)[3] == 7  # a run directory works too


def test_corrupt_or_missing_policy_gives_a_clear_error(policy_setup, tmp_path):
    cfg, _, params, normalizer = policy_setup
    path = tmp_path / "policy.msgpack"
    checkpoint.save_policy(path, cfg, params, normalizer, update=1)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(checkpoint.CheckpointError, match="not a readable"):
        checkpoint.load_policy(path)
    with pytest.raises(checkpoint.CheckpointError, match="no policy"):
        checkpoint.load_policy(tmp_path / "missing")
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(checkpoint.CheckpointError, match="corrupt"):
        checkpoint.read_config(tmp_path)


def test_interrupted_or_corrupt_save_keeps_the_previous_checkpoint(tmp_path):
    manager = checkpoint.CheckpointManager(tmp_path, keep=3)
    template = {"w": jnp.zeros(3), "empty": jnp.zeros((0,))}
    manager._manager.save(1, args=checkpoint.ocp.args.StandardSave(checkpoint._to_savable({"w": jnp.ones(3), "empty": jnp.zeros((0,))})))
    manager._manager.wait_until_finished()
    # A save killed half-way leaves orbax's temporary folder, which is never taken as a checkpoint.
    (tmp_path / "checkpoints" / "2.orbax-checkpoint-tmp").mkdir()
    restored = checkpoint.CheckpointManager(tmp_path).restore_latest(template)
    np.testing.assert_array_equal(restored["w"], np.ones(3))
    # A finished but corrupted newer checkpoint falls back to the older one.
    shutil.copytree(tmp_path / "checkpoints" / "1", tmp_path / "checkpoints" / "3")
    for f in (tmp_path / "checkpoints" / "3").rglob("*"):
        if f.is_file() and f.stat().st_size > 0:
            f.write_bytes(b"garbage")
    manager = checkpoint.CheckpointManager(tmp_path)
    restored = manager.restore_latest(template)
    np.testing.assert_array_equal(restored["w"], np.ones(3))
    # It is kept aside, not deleted, and the resumed run can save step 3 again.
    assert [p.name.split("-")[0] for p in (tmp_path / "unusable-checkpoints").iterdir()] == ["3"]
    assert manager.latest_step() == 1
    manager._manager.save(3, args=checkpoint.ocp.args.StandardSave(checkpoint._to_savable({"w": jnp.full(3, 2.0), "empty": jnp.zeros((0,))})))
    manager._manager.wait_until_finished()
    np.testing.assert_array_equal(checkpoint.CheckpointManager(tmp_path).restore_latest(template)["w"], np.full(3, 2.0))


def test_mismatched_checkpoint_is_rejected(tmp_path):
    manager = checkpoint.CheckpointManager(tmp_path)
    manager._manager.save(1, args=checkpoint.ocp.args.StandardSave({"['w']": jnp.ones(3)}))
    manager._manager.wait_until_finished()
    with pytest.raises(checkpoint.CheckpointError, match="no usable checkpoint"):
        checkpoint.CheckpointManager(tmp_path).restore_latest({"w": jnp.zeros(5)})
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.CheckpointManager(tmp_path / "empty").restore_latest({"w": jnp.zeros(5)})


def _training_state(value: float, task: int | None):
    """A small TrainingState whose env info has a task index (`task`) or, as before batches, none."""
    from brax.envs.base import State
    from a1_brax.trainer import TrainingState

    info = {"rng": jnp.full(2, value)} | ({} if task is None else {"task": jnp.asarray(task, jnp.int32)})
    env = State(pipeline_state=None, obs=jnp.full(4, value), reward=jnp.zeros(()), done=jnp.zeros(()),
                metrics={}, info=info)
    return TrainingState(params={"w": jnp.full(3, value)}, opt_state=(), normalizer=None, env_state=env,
                         rng=jnp.zeros(2, jnp.uint32), update=jnp.asarray(int(value), jnp.int32))


def test_the_task_index_is_not_saved_and_older_checkpoints_restore(tmp_path):
    """A world's task index is set on restore (the run's 0, a batch lane's own); checkpoints
    from before it existed restore into a template that has it."""
    assert ".env_state.info['task']" not in checkpoint._to_savable(_training_state(1.0, task=2))
    old = checkpoint.CheckpointManager(tmp_path / "old")
    old._manager.save(5, args=checkpoint.ocp.args.StandardSave(checkpoint._to_savable(_training_state(5.0, None))))
    old._manager.wait_until_finished()
    restored = checkpoint.CheckpointManager(tmp_path / "old").restore_latest(_training_state(0.0, task=1))
    assert int(restored.update) == 5 and int(restored.env_state.info["task"]) == 1
    np.testing.assert_array_equal(restored.params["w"], np.full(3, 5.0))


def _small_state(update: int, value: float):
    """A small TrainingState that CheckpointManager.save takes (actor, log-std, normaliser)."""
    from a1_brax.trainer import TrainingState

    params = {"actor": {"w": jnp.full(3, value)}, "log_std": jnp.zeros(2), "critic": {"w": jnp.ones(2)}}
    return TrainingState(params=params, opt_state=(), normalizer=nets.Normalizer(jnp.zeros(4), jnp.ones(4)),
                         env_state=jnp.zeros(2), rng=jnp.zeros(2, jnp.uint32), update=jnp.asarray(update, jnp.int32))


def test_a_full_disk_during_a_save_keeps_the_previous_checkpoint_and_says_so(tmp_path, monkeypatch):
    import errno
    import os

    cfg = load_config("forward", {"ppo.hidden_sizes": [16, 16]})
    manager = checkpoint.CheckpointManager(tmp_path, resume_dir=tmp_path / "batch")
    manager.save(_small_state(2, 1.0), cfg)
    policy = (tmp_path / checkpoint.POLICY_FILE).read_bytes()

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")
    # The training state's write fails (orbax / tensorstore), as on a full disk.
    monkeypatch.setattr(checkpoint.ocp.CheckpointManager, "save", full)
    with pytest.raises(checkpoint.CheckpointError) as caught:
        manager.save(_small_state(4, 2.0), cfg)
    assert str(caught.value) == (
        f"saving checkpoint 4 of {tmp_path} failed (No space left on device); the previous checkpoint, "
        f"update 2, is kept: free some disk space, then continue from it with --resume {tmp_path / 'batch'}")
    monkeypatch.undo()
    # The training state is written, then the disk fills: its policy files fail at their fsync.
    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(checkpoint.CheckpointError, match=r"checkpoint 6 of .* is saved, but writing its policy "
                                                         r"files failed \(No space left on device; policy.msgpack still"):
        manager.save(_small_state(6, 3.0), cfg)
    monkeypatch.undo()
    reopened = checkpoint.CheckpointManager(tmp_path)
    assert reopened.all_steps() == [2, 6]
    assert (tmp_path / checkpoint.POLICY_FILE).read_bytes() == policy  # whole, the previous one
    assert sorted(p.name for p in (tmp_path / checkpoint.SNAPSHOT_DIR).iterdir()) == ["000002.msgpack"]
    assert checkpoint.load_policy(tmp_path)[3] == 2
    np.testing.assert_array_equal(reopened.restore_latest(_small_state(0, 0.0)).params["actor"]["w"], np.full(3, 3.0))
