"""The training CLI: it trains, resumes, refuses bad input, and keeps a run through faults."""

import json
import os
import shutil

import jax
import numpy as np
import pytest

from a1_brax import checkpoint, runfiles, train
from a1_brax import eval as evaluation
from support import TINY, one_error_line

CLI_ARGS = ["--task", "forward"] + [a for k, v in TINY.items() for a in ("--set", f"{k}={json.dumps(v)}")]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """TINY trained by the CLI: 4 updates, checkpoints (and policy snapshots) at 2 and 4. Tests
    change copies of it (`_copy`)."""
    run_dir = tmp_path_factory.mktemp("cli") / "run"
    assert train.main(CLI_ARGS + ["--run-dir", str(run_dir)]) == 0
    return run_dir


def _copy(run_dir, tmp_path):
    return shutil.copytree(run_dir, tmp_path / "run")


def _kept(run_dir) -> dict:
    """What a fault must not lose or change: the bytes of the config, metrics and policy files,
    and the checkpoints' steps."""
    files = {str(p.relative_to(run_dir)): p.read_bytes() for p in run_dir.rglob("*")
             if p.is_file() and (p.suffix in (".json", ".jsonl", ".msgpack"))}
    return files | {"checkpoints": sorted(checkpoint.CheckpointManager(run_dir)._manager.all_steps())}


def _updates(run_dir) -> list[int]:
    return [json.loads(line)["update"] for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_cli_trains_resumes_and_rejects_bad_input(cli_run, tmp_path, capsys):
    args = CLI_ARGS
    run_dir = _copy(cli_run, tmp_path)
    assert (run_dir / "policy.msgpack").is_file() and (run_dir / "config.json").is_file()
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(l)["update"] for l in lines] == [1, 2, 3, 4]
    assert train.main(["--resume", str(run_dir), "--set", "train.num_updates=6"]) == 0
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(l)["update"] for l in lines][-2:] == [5, 6]
    out = capsys.readouterr().out
    assert "resumed" in out and "steps/s" in out and "k_c" in out
    starts = [json.loads(l)["update"] for l in (run_dir / "hosts.jsonl").read_text().splitlines()]
    assert starts == [0, 4]  # where it ran, per start: the new run and its resume
    assert train.main(["--task", "walk_on_hands"]) == 2
    assert "valid tasks" in capsys.readouterr().err
    assert train.main(["--task", "forward", "--set", "curriculum.schedule=cubic"]) == 2
    assert "allowed values" in capsys.readouterr().err
    assert train.main(["--resume", str(tmp_path / "nowhere")]) == 2
    assert "nowhere is not a run directory (config.json is missing)" in one_error_line(capsys.readouterr().err)
    # a resume keeps its task, directory and what its checkpoints are built from: refused, the
    # key named, nothing written
    before = _kept(run_dir)
    for extra, words in ((["--task", "backward"], "--task with --resume"),
                         (["--profile", "fast"], "--profile with --resume"),
                         (["--set", "env.num_worlds=16"], "'env.num_worlds' cannot change on --resume"),
                         (["--set", "ppo.critic_learning_rate=0.001"],
                          "'ppo.critic_learning_rate' cannot change from 0.0 to 0.001 on --resume")):
        assert train.main(["--resume", str(run_dir)] + extra) == 2
        assert words in one_error_line(capsys.readouterr().err)
    assert _kept(run_dir) == before
    (tmp_path / "afile").write_text("")
    assert train.main(args + ["--run-dir", str(tmp_path / "afile")]) == 2
    assert "is a file, not a run directory" in capsys.readouterr().err
    assert train.main(args + ["--run-dir", str(run_dir)]) == 2  # never trains over an existing run
    assert "--resume" in capsys.readouterr().err
    assert train.main(args + ["--run-dir", str(tmp_path / "warm"), "--set", "train.init_policy=nowhere.msgpack"]) == 2
    assert "no policy file at nowhere.msgpack" in capsys.readouterr().err
    assert not (tmp_path / "warm" / "config.json").exists()


# --- faults: what survives them (docs/RUNS.md) ----------------------------------------------------
def test_a_resume_logs_every_update_once_and_a_full_disk_keeps_the_last_checkpoint(cli_run, tmp_path, capsys,
                                                                                    monkeypatch):
    import errno

    run_dir = _copy(cli_run, tmp_path)
    metrics = run_dir / "metrics.jsonl"
    inode = metrics.stat().st_ino
    assert train.main(["--resume", str(run_dir)]) == 0  # at its end already: nothing to drop or run
    assert metrics.stat().st_ino == inode and _updates(run_dir) == [1, 2, 3, 4]  # not even rewritten
    # Killed after logging updates 5 and 6 (and half of a line) but before their checkpoint.
    fake = [json.dumps({"update": u, "episode/return": 999.0}) for u in (5, 6)]
    metrics.write_text(metrics.read_text() + "\n".join(fake) + '\n{"update": 7, "episo')
    before = _kept(run_dir)
    before.pop("metrics.jsonl"), before.pop("config.json")

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")
    # Resumed to update 6, whose checkpoint then meets a full disk.
    monkeypatch.setattr(checkpoint.ocp.CheckpointManager, "save", full)
    assert train.main(["--resume", str(run_dir), "--set", "train.num_updates=6"]) == 2
    assert one_error_line(capsys.readouterr().err) == (
        f"error: saving checkpoint 6 of {run_dir} failed (No space left on device); the previous checkpoint, "
        f"update 4, is kept: free some disk space, then continue from it with --resume {run_dir}")
    after = _kept(run_dir)
    assert after.pop("hosts.jsonl").startswith(before.pop("hosts.jsonl"))
    assert after.pop("config.json") != (cli_run / "config.json").read_bytes()  # it keeps the --set value
    records = [json.loads(line) for line in after.pop("metrics.jsonl").decode().splitlines()]
    assert [r["update"] for r in records] == [1, 2, 3, 4, 5, 6] and records[4]["episode/return"] != 999.0
    assert after == before  # checkpoints 2 and 4 and their policies as they were
    monkeypatch.undo()
    assert train.main(["--resume", str(run_dir)]) == 0  # space freed: from update 4 on, to 6
    records = [json.loads(line) for line in metrics.read_text().splitlines()]
    assert [r["update"] for r in records] == [1, 2, 3, 4, 5, 6]
    assert all(r["episode/return"] != 999.0 for r in records)
    assert metrics.read_bytes().startswith((cli_run / "metrics.jsonl").read_bytes())
    assert checkpoint.load_policy(run_dir)[3] == 6


def test_a_second_trainer_on_a_run_is_refused_and_changes_nothing(cli_run, tmp_path, capsys):
    run_dir = _copy(cli_run, tmp_path)
    before = _kept(run_dir)
    with runfiles.RunLock(run_dir):  # another trainer holds the run
        assert train.main(["--resume", str(run_dir), "--set", "train.num_updates=6"]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"{run_dir} is in use by process {os.getpid()}" in line and "wait for it to end" in line
    assert _kept(run_dir) == before


def test_a_run_killed_before_its_first_checkpoint_restarts_with_resume(cli_run, tmp_path, capsys):
    """Killed during its first checkpoint: config.json, two metrics lines and orbax's unfinished
    folder, no policy. Running the command again refuses to train over it; --resume starts it
    again from update 0 and ends where the uninterrupted run did; nothing else is deleted."""
    run_dir = _copy(cli_run, tmp_path)
    shutil.rmtree(run_dir / "checkpoints")
    shutil.rmtree(run_dir / "policies")
    (run_dir / "policy.msgpack").unlink()
    (run_dir / "checkpoints" / "2.orbax-checkpoint-tmp-1700000000").mkdir(parents=True)
    metrics = run_dir / "metrics.jsonl"
    metrics.write_text("".join(line + "\n" for line in metrics.read_text().splitlines()[:2]))
    events = sorted((run_dir / "tb").iterdir())
    assert train.main(CLI_ARGS + ["--run-dir", str(run_dir)]) == 2
    assert f"continue it with --resume {run_dir}" in one_error_line(capsys.readouterr().err)
    assert train.main(["--resume", str(run_dir)]) == 0
    assert "has no checkpoint yet (stopped before its first): starting it again from update 0" in capsys.readouterr().out
    assert _updates(run_dir) == [1, 2, 3, 4]
    assert sorted(checkpoint.CheckpointManager(run_dir)._manager.all_steps()) == [2, 4]
    assert set(events) <= set((run_dir / "tb").iterdir())
    starts = [json.loads(line)["update"] for line in (run_dir / "hosts.jsonl").read_text().splitlines()]
    assert starts == [0, 0]
    _, again, _, update = checkpoint.load_policy(run_dir)
    _, straight, _, _ = checkpoint.load_policy(cli_run)
    assert update == 4
    jax.tree.map(np.testing.assert_array_equal, again, straight)  # as the uninterrupted run ended


def test_corrupt_checkpoints_are_one_line_and_kept(cli_run, tmp_path, capfd):
    run_dir = _copy(cli_run, tmp_path)
    (run_dir / "policies" / "000004.msgpack").unlink()  # eval --step 4 reads the full checkpoint
    for data in (run_dir / "checkpoints").rglob("*"):
        if data.is_file() and data.parent.name == "d":  # the arrays, not orbax's metadata
            data.write_bytes(b"garbage")
    capfd.readouterr()
    assert evaluation.main(["--checkpoint", str(run_dir), "--step", "4", "--episodes", "1"]) == 2
    line = one_error_line(capfd.readouterr().err)
    assert f"checkpoint 4 in {run_dir} is unusable (" in line and "--step one of [2, 4]" in line
    assert "tensorstore_spec" not in line and len(line) < 600
    before = _kept(run_dir)
    assert train.main(["--resume", str(run_dir), "--set", "train.num_updates=6"]) == 2
    line = one_error_line(capfd.readouterr().err)
    assert f"no usable checkpoint in {run_dir}: none of [4, 2] restores" in line
    assert _kept(run_dir) == before  # nothing moved aside, nothing written
