"""a1_brax/cli_errors.py and the CLIs' edges: every bad input or fault is one `error:` line on
stderr and exit status 2, without a traceback unless --debug, and nothing is written or lost.
These cases fail before any JAX compile; those that need a trained run are in test_train.py."""

import errno
import json
import logging
import os
import shutil
import sys
import threading
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import batch, checkpoint, cli_errors, config, demo, distill, export, navigate, plots, runs, train
from a1_brax import eval as evaluation
from a1_brax import networks as nets
from a1_brax.cli_errors import ArgumentParser, UserError, cli
from a1_brax.config import ConfigError, load_config
from support import one_error_line

TINY = {"env.num_worlds": 8, "train.rollout_steps": 8, "train.num_updates": 4, "train.updates_per_call": 2,
        "train.checkpoint_every": 2, "ppo.hidden_sizes": [32, 32], "ppo.num_minibatches": 2, "ppo.num_epochs": 2}
TINY_ARGS = [a for k, v in TINY.items() for a in ("--set", f"{k}={json.dumps(v)}")]


def _raiser(err):
    @cli
    def main(argv):
        ArgumentParser().parse_args(argv)
        raise err
    return main


def _toml_error():
    try:
        tomllib.loads("a = ")
    except tomllib.TOMLDecodeError as err:
        return err


def _json_error():
    try:
        json.loads("{")
    except json.JSONDecodeError as err:
        return err


@pytest.mark.parametrize("err, words", [
    (UserError("runs/x is in use\nby process 7; wait for it"), "error: runs/x is in use by process 7; wait for it"),
    (ConfigError("config key 'ppo.gamma' must be in [0, 1]"), "error: config key 'ppo.gamma' must be in [0, 1]"),
    (OSError(errno.ENOSPC, "No space left on device", "runs/x/metrics.jsonl"),
     "error: runs/x/metrics.jsonl: No space left on device; free some disk space, then run the command again"),
    (PermissionError(errno.EACCES, "Permission denied", "out/forward.json"),
     "error: out/forward.json: Permission denied; check its permissions, or pick a directory you can write to"),
    (OSError(errno.EROFS, "Read-only file system", "/mnt/ro/run"),
     "error: /mnt/ro/run: Read-only file system; that file system is read-only: pick a directory on a writable one"),
    (FileNotFoundError("runs/x has no metrics.jsonl"), "error: runs/x has no metrics.jsonl"),
    (_toml_error(), "error: a TOML file is malformed (Invalid value (at end of document))"),
    (_json_error(), "error: a JSON file is malformed (Expecting property name"),
])
def test_each_kind_of_failure_is_one_line_and_exit_2(err, words, capsys):
    assert _raiser(err)([]) == 2
    assert one_error_line(capsys.readouterr().err).startswith(words)


def test_debug_shows_the_traceback_and_bugs_are_not_hidden(capsys):
    assert _raiser(UserError("bad; fix it"))(["--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.splitlines()[-1] == "error: bad; fix it"
    with pytest.raises(ZeroDivisionError):  # a bug is not a user's error: its traceback stays
        _raiser(ZeroDivisionError("a bug"))([])
    assert _raiser(KeyboardInterrupt())([]) == 130
    assert one_error_line(capsys.readouterr().err).startswith("error: interrupted (Ctrl-C)")
    assert cli_errors.DEBUG is False


def test_negative_values_empty_paths_and_bad_values():
    parser = ArgumentParser()
    parser.add_argument("--waypoints")
    parser.add_argument("--run-dir", type=cli_errors.path_argument)
    for argv, want in ((["--waypoints", "-1,0"], "-1,0"), (["--waypoints=-1,0"], "-1,0"),
                       (["--waypoints", "-1,0 2,-3"], "-1,0 2,-3"), (["--waypoints", "-.5,1"], "-.5,1")):
        assert parser.parse_args(argv).waypoints == want
    assert parser.parse_args([]).debug is False and parser.parse_args(["--debug"]).debug is True


def _exit_line(main, argv, capsys) -> str:
    with pytest.raises(SystemExit) as caught:
        main(argv)
    assert caught.value.code == 2
    return one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize("main, argv, flag", [
    (train.main, ["--run-dir", ""], "--run-dir"),
    (train.main, ["--resume", ""], "--resume"),
    (batch.main, ["--run-dir", ""], "--run-dir"),
    (distill.main, ["--run-dir", ""], "--run-dir"),
    (evaluation.main, ["--checkpoint", ""], "--checkpoint"),
    (evaluation.main, ["--checkpoint", "p.msgpack", "--out", ""], "--out"),
    (export.main, ["--checkpoint", "p.msgpack", "--out", ""], "--out"),
    (navigate.main, ["--checkpoint", "", "--waypoints", "1,0"], "--checkpoint"),
    (plots.main, [""], "run_dir"),
    (demo.main, ["--out", ""], "--out"),
])
def test_an_empty_path_is_refused_before_anything_runs(main, argv, flag, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # were '' taken as the current directory, it would be written here
    line = _exit_line(main, argv, capsys)
    assert line == f"error: argument {flag}: an empty path; give a directory or file name; see --help"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("main", [train.main, batch.main, distill.main, evaluation.main, export.main,
                                  navigate.main, plots.main, demo.main])
def test_every_cli_has_debug(main, capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "--debug" in capsys.readouterr().out


def test_library_noise_is_silenced(capsys):
    absl = logging.getLogger("absl")
    level = absl.level
    with cli_errors.quiet_library_logs():
        absl.error("an orbax thread's failure")
        logging.getLogger("asyncio").error("Task exception was never retrieved")
    assert absl.level == level
    cli_errors.drop_closed_loop_noise()
    sys.excepthook(RuntimeError, RuntimeError("Event loop is closed"), None)
    thread = threading.Thread(target=lambda: (_ for _ in ()).throw(RuntimeError("Event loop is closed")))
    thread.start()
    thread.join()
    assert capsys.readouterr().err == ""
    reason = cli_errors.short_reason(ValueError('OUT_OF_RANGE: Error reading "d/9b11": byte range '
                                                '[tensorstore_spec=\'{"driver": "zarr"}\']\n  more'))
    assert reason == 'OUT_OF_RANGE: Error reading "d/9b11": byte range'
    assert cli_errors.disk_full(RuntimeError("save failed")) is False
    try:
        try:
            raise OSError(errno.ENOSPC, "No space left on device")
        except OSError as inner:
            raise ValueError("commit failed") from inner
    except ValueError as outer:
        assert cli_errors.disk_full(outer)


# --- the CLIs' inputs, before anything is built ---------------------------------------------------
def test_a_malformed_task_or_profile_toml_is_named(tmp_path, monkeypatch, capsys):
    configs = tmp_path / "configs"
    shutil.copytree(config.CONFIG_DIR, configs)
    (configs / "forward.toml").write_text("[task]\nname = = 'forward'\n")
    (configs / "profiles" / "broken.toml").write_text("[env\n")
    monkeypatch.setattr(config, "CONFIG_DIR", configs)
    run = tmp_path / "run"
    assert train.main(["--task", "forward", "--run-dir", str(run)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"{configs / 'forward.toml'} is not valid TOML (" in line and "line 2" in line
    assert train.main(["--task", "backward", "--profile", "broken", "--run-dir", str(run)]) == 2
    assert f"{configs / 'profiles' / 'broken.toml'} is not valid TOML" in one_error_line(capsys.readouterr().err)
    assert not run.exists()


def test_a_config_json_that_is_not_an_object_is_named(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("[1, 2]\n")
    assert train.main(["--resume", str(run)]) == 2
    assert "config.json is corrupt: a JSON list, not the JSON object of a config" in one_error_line(capsys.readouterr().err)
    (run / "config.json").write_text('{"env": {"num_worlds": 8}')
    assert distill.main(["--resume", str(run)]) == 2
    assert "config.json is corrupt (not JSON:" in one_error_line(capsys.readouterr().err)
    assert sorted(p.name for p in run.iterdir()) == ["config.json"]


def test_a_bad_line_in_the_middle_of_the_metrics_is_named_and_kept(tmp_path, capsys):
    run = tmp_path / "run"
    checkpoint.write_config(run, load_config("forward", TINY))
    records = [json.dumps({"update": u, "episode/return": 0.5}) for u in (1, 2, 3)]
    text = "\n".join([records[0], '{"update": 2, "episode/ret', records[2]]) + "\n"
    (run / "metrics.jsonl").write_text(text)
    assert train.main(["--resume", str(run)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"{run / 'metrics.jsonl'}, line 2: not a JSON record" in line and "fix or delete that line" in line
    assert (run / "metrics.jsonl").read_text() == text
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "metrics.jsonl"]


def test_a_run_stopped_while_being_set_up_is_started_again_by_its_command(tmp_path, capsys):
    """Killed before its config.json (a batch: lanes.json) was written, a run directory holds its
    run.lock and orbax's empty folder: --resume says to run the first command again, which may
    start there."""
    from a1_brax import runfiles

    run, lanes = tmp_path / "run", tmp_path / "batch"
    for directory in (run, lanes, lanes / "forward"):
        (directory / "checkpoints").mkdir(parents=True)  # what a process killed there leaves
        (directory / runfiles.LOCK_FILE).write_text(json.dumps({"pid": 2 ** 22 + 1, "command": "train"}) + "\n")
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    for main, directory in ((train.main, run), (distill.main, run), (batch.main, lanes)):
        assert main(["--resume", str(directory)]) == 2
        line = one_error_line(capsys.readouterr().err)
        assert f"{directory} holds no {'lanes' if directory == lanes else 'config'}.json: the run in it was " \
               "stopped while it was being set up" in line
        assert "start it again with the command that made it (the same --run-dir)" in line
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
    for directory in (run, lanes / "forward"):  # what a new run checks before it starts there
        runs.check_new_run(directory, resume=False)
        with runfiles.RunLock(directory):
            pass


def test_navigate_names_a_non_finite_waypoint_and_takes_negative_ones(tmp_path, capsys):
    nowhere = str(tmp_path / "nowhere")
    for waypoints, bad in (("1,0 nan,0", "waypoint 2 'nan,0'"), ("inf,1", "waypoint 1 'inf,1'")):
        assert navigate.main(["--checkpoint", nowhere, "--waypoints", waypoints]) == 2
        line = one_error_line(capsys.readouterr().err)
        assert f"{bad} is not finite" in line and "arena_half_size" not in line
    # a first waypoint with a minus sign is the option's value: the run gets as far as the policy
    for argv in (["--waypoints", "-1,0"], ["--waypoints=-1,0"], ["--waypoints", "-1,0 -2,1"]):
        assert navigate.main(["--checkpoint", nowhere] + argv) == 2
        assert "no policy at" in one_error_line(capsys.readouterr().err)
    np.testing.assert_array_equal(navigate.parse_waypoints("-1,0 2,-3"), [[-1, 0], [2, -3]])


def test_distill_with_no_teachers_is_named(tmp_path, capsys):
    run = tmp_path / "run"
    assert distill.main(["--set", "distill.teachers=[]", "--run-dir", str(run)]) == 2
    assert "config key 'distill.teachers' is empty" in one_error_line(capsys.readouterr().err)
    assert not run.exists()


# --- unwritable outputs -------------------------------------------------------------------------
@pytest.fixture
def read_only(tmp_path, monkeypatch):
    """A directory on which every write fails as on a read-only file system (EROFS): os.open for
    writing and os.mkdir below it (as root, permissions would not stop a write)."""
    root = tmp_path / "ro"
    root.mkdir()
    real_open, real_mkdir = os.open, os.mkdir

    def below(path):
        return str(os.path.abspath(path)).startswith(str(root) + os.sep)

    def fake_open(path, flags, *args, **kwargs):
        if below(path) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real_open(path, flags, *args, **kwargs)

    def fake_mkdir(path, *args, **kwargs):
        if below(path):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real_mkdir(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", fake_open)
    monkeypatch.setattr(os, "mkdir", fake_mkdir)
    return root


@pytest.fixture(scope="module")
def tiny_policies(tmp_path_factory):
    """Untrained [8] forward (49 observations) and omni (52) policy files."""
    out = {}
    for task, obs_size in (("forward", 49), ("omni", 52)):
        cfg = load_config(task, {"ppo.hidden_sizes": [8]})
        networks = nets.make_networks(12, cfg.ppo)
        params = nets.init_params(jax.random.PRNGKey(0), networks, obs_size, cfg.ppo)
        out[task] = tmp_path_factory.mktemp(task) / "policy.msgpack"
        checkpoint.save_policy(out[task], cfg, params, nets.Normalizer(np.zeros(obs_size), np.ones(obs_size)), 3)
    return out


def test_unwritable_outputs_are_named_before_the_work(read_only, tiny_policies, tmp_path, capsys):
    run = tmp_path / "metrics-run"
    run.mkdir()
    (run / "metrics.jsonl").write_text(json.dumps({"update": 1, "env_steps": 64}) + "\n")
    forward, omni = str(tiny_policies["forward"]), str(tiny_policies["omni"])
    cases = [
        (train.main, ["--task", "forward", *TINY_ARGS, "--run-dir", str(read_only / "run")], "run"),
        (evaluation.main, ["--checkpoint", forward, "--out", str(read_only / "eval")], "eval"),
        (evaluation.main, ["--checkpoint", forward, "--video", str(read_only / "v" / "e.mp4")], "v"),
        (export.main, ["--checkpoint", forward, "--out", str(read_only / "p.onnx")], ""),
        (plots.main, [str(run), "--out", str(read_only / "curves.png")], ""),
        (navigate.main, ["--checkpoint", omni, "--waypoints", "1,0", "--out", str(read_only / "nav")], "nav"),
    ]
    for main, argv, name in cases:
        assert main(argv) == 2
        line = one_error_line(capsys.readouterr().err)
        assert "Read-only file system" in line and str(read_only / name) in line, line
    assert list(read_only.iterdir()) == []


# --- a checkpoint of another config ---------------------------------------------------------------
def test_a_checkpoint_of_another_config_names_the_keys_that_differ(tmp_path):
    cfg = load_config("forward", TINY)
    checkpoint.write_config(tmp_path, cfg)
    manager = checkpoint.CheckpointManager(tmp_path)
    manager._manager.save(2, args=checkpoint.ocp.args.StandardSave({"['w']": jnp.ones(3)}))
    manager._manager.wait_until_finished()
    # the state a config makes: here a second optimiser (critic_learning_rate > 0) makes it larger
    state_of = lambda c: {"w": jnp.zeros(5 if c.ppo.critic_learning_rate else 3)}
    asked = load_config("forward", {**TINY, "ppo.critic_learning_rate": 1e-3, "train.num_updates": 8})
    with pytest.raises(checkpoint.CheckpointError) as caught:
        runs.restore_for_resume(checkpoint.CheckpointManager(tmp_path), state_of(asked), tmp_path, asked, state_of)
    text = str(caught.value)
    assert ("differs from the run's config.json in ppo.critic_learning_rate (0.0 in the run, 0.001 now); "
            "train.num_updates (4 in the run, 8 now): resume without those --set overrides") in text
    assert "\n" not in text and len(text) < 600
    # The same config, or differences that leave the state as it was: the checkpoints are corrupt.
    for same in (cfg, load_config("forward", {**TINY, "train.num_updates": 8})):
        with pytest.raises(checkpoint.UnusableCheckpoints, match="no usable checkpoint"):
            runs.restore_for_resume(checkpoint.CheckpointManager(tmp_path), {"w": jnp.zeros(5)}, tmp_path, same, state_of)
    assert checkpoint.CheckpointManager(tmp_path).latest_step() == 2  # nothing moved aside
