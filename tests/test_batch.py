"""a1_brax/batch.py: lanes of one program, each written, checkpointed and resumed as a run.

That lane i computes what its task and seed alone compute is measured by
experiments/batch_equivalence.py (three compiles: too slow for the suite); here the lanes are
checked to play their own tasks through their metrics."""

import dataclasses
import errno
import json
import os

import pytest

from a1_brax import batch, checkpoint, runfiles, train
from a1_brax.config import ConfigError
from a1_brax.logger import read_metrics
from support import one_error_line

# 5-step episodes in 8-step rollouts: every world resets within each update, so the lanes'
# metrics cover the steps after an automatic reset too (the world must keep its task there).
TINY = ["env.num_worlds=8", "env.episode_length=5", "train.rollout_steps=8", "train.num_updates=2",
        "train.updates_per_call=1", "train.checkpoint_every=1", "ppo.hidden_sizes=[32,32]",
        "ppo.num_minibatches=2", "ppo.num_epochs=2"]


def _args(*pairs):
    return [arg for pair in pairs for arg in ("--set", pair)]


def test_lanes_must_differ_only_in_task_and_seed():
    lanes = batch.lane_configs(["forward", "turn_cw"], [0, 3], {}, None)
    assert [lane.name for lane in lanes] == ["forward-s0", "forward-s3", "turn_cw-s0", "turn_cw-s3"]
    assert [lane.cfg.train.seed for lane in lanes] == [0, 3, 0, 3]
    other = dataclasses.replace(lanes[1].cfg, ppo=dataclasses.replace(lanes[1].cfg.ppo, learning_rate=1e-3))
    with pytest.raises(ConfigError, match=r"in ppo\.learning_rate"):
        batch.check_lanes([lanes[0], batch.Lane("odd", other)])
    with pytest.raises(ConfigError, match="repeat"):
        batch.check_lanes([lanes[0], lanes[0]])
    with pytest.raises(ConfigError, match="task"):
        batch.lane_configs(["forwards"], [0], {}, None)


def test_cli_rejects_tasks_that_cannot_share_an_env(tmp_path, capsys):
    code = batch.main(["--tasks", "forward", "forward_speed", "--run-dir", str(tmp_path / "b")])
    assert code == 2 and "cannot share one env" in capsys.readouterr().err


def test_cli_trains_lanes_as_runs_stops_on_time_and_resumes(tmp_path, capsys, monkeypatch):
    run_dir = tmp_path / "batch"
    # A time limit of 1 s: the first chunk (compile included) passes it, so the batch stops there.
    assert batch.main(["--tasks", "forward", "turn_cw", "--run-dir", str(run_dir), "--time-limit", "1",
                       *_args(*TINY)]) == 0
    out = capsys.readouterr().out
    assert "time limit: stopped at update 1 (checkpoint saved)" in out
    assert f"stopped at update 1 of 2: continue with --resume {run_dir}" in out
    lanes = json.loads((run_dir / batch.LANES_FILE).read_text())
    assert [(lane["name"], lane["task"], lane["seed"]) for lane in lanes] == [("forward", "forward", 0),
                                                                             ("turn_cw", "turn_cw", 0)]
    for name in ("forward", "turn_cw"):
        assert checkpoint.read_config(run_dir / name).task.name == name
        assert checkpoint.CheckpointManager(run_dir / name).latest_step() == 1
    # Another trainer on one of its lanes: refused, nothing changed.
    with runfiles.RunLock(run_dir / "turn_cw"):
        assert batch.main(["--resume", str(run_dir)]) == 2
    assert f"{run_dir / 'turn_cw'} is in use by process {os.getpid()}" in one_error_line(capsys.readouterr().err)
    # Killed after logging update 2 of a lane but before its checkpoint: logged once, on resume.
    metrics = run_dir / "forward" / "metrics.jsonl"
    metrics.write_text(metrics.read_text() + json.dumps({"update": 2, "episode/count": 0.0}) + "\n")
    # Resumed together to the end, where the disk is full when turn_cw (after forward) saves.
    save = checkpoint.ocp.CheckpointManager.save

    def full_for_turn_cw(self, *args, **kwargs):
        if "turn_cw" in str(self.directory):
            raise OSError(errno.ENOSPC, "No space left on device")
        return save(self, *args, **kwargs)
    monkeypatch.setattr(checkpoint.ocp.CheckpointManager, "save", full_for_turn_cw)
    assert batch.main(["--resume", str(run_dir)]) == 2
    assert one_error_line(capsys.readouterr().err) == (
        "error: saving checkpoint 2 of lane turn_cw failed (No space left on device) after lanes forward "
        "had saved theirs: the lanes now stand at different updates, each with its previous checkpoints "
        f"kept; fix that, then continue each lane alone (python -m a1_brax.train --resume {run_dir}/<lane>)")
    monkeypatch.undo()
    assert [checkpoint.CheckpointManager(run_dir / name).latest_step() for name in ("forward", "turn_cw")] == [2, 1]
    assert checkpoint.load_policy(run_dir / "turn_cw")[3] == 1
    # Space freed, turn_cw continues alone to the end.
    assert train.main(["--resume", str(run_dir / "turn_cw")]) == 0
    assert f"done: {run_dir / 'turn_cw'}" in capsys.readouterr().out
    assert batch.main(["--resume", str(run_dir)]) == 0  # the lanes stand together again: done
    assert f"done: {run_dir}" in capsys.readouterr().out
    for name in ("forward", "turn_cw"):
        records = read_metrics(run_dir / name)
        assert [r["update"] for r in records] == [1, 2]
        cfg, _, _, update = checkpoint.load_policy(run_dir / name)
        assert update == 2 and cfg.task.name == name
    # Each lane logged its own task's tracked velocity, before and after its worlds' resets:
    # V_x for forward, -W_z for turn_cw.
    fwd, cw = read_metrics(run_dir / "forward"), read_metrics(run_dir / "turn_cw")
    assert all(r["episode/count"] >= 8 for r in fwd + cw)
    for r in fwd:
        assert r["velocity/tracked"] == pytest.approx(r["velocity/forward"], abs=1e-6)
    for r in cw:
        assert r["velocity/tracked"] == pytest.approx(-r["velocity/yaw_rate"], abs=1e-6)
    assert fwd[0]["reward/velocity"] != cw[0]["reward/velocity"]
    # Bad input is a clear error: a directory that is not a batch, flags a resume cannot take,
    # a negative time limit.
    assert batch.main(["--resume", str(tmp_path / "nothing")]) == 2
    assert "not a batch run" in capsys.readouterr().err
    assert batch.main(["--resume", str(run_dir), "--tasks", "backward"]) == 2
    assert "--tasks with --resume" in capsys.readouterr().err
    assert batch.main(["--resume", str(run_dir), "--time-limit", "-5"]) == 2
    assert "--time-limit -5" in capsys.readouterr().err


def test_batch_refuses_warm_starts_and_several_devices():
    for pair, match in (("train.init_policy=policies/forward.msgpack", "init_policy"),
                        ("train.devices=2", "one device")):
        lanes = batch.lane_configs(["forward", "turn_cw"], [0], dict([pair.split("=")]), None)
        with pytest.raises(ConfigError, match=match):
            batch.make_batch_trainer(lanes)
