"""The PPO trainer: exact resume, chunking, the CLI, and learning on an easy signal."""

import json
import os
import shutil
import signal
import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import checkpoint, runfiles, train
from a1_brax import eval as evaluation
from a1_brax import networks as nets
from a1_brax.config import load_config
from conftest import one_error_line

TINY = {
    "env.num_worlds": 8, "train.rollout_steps": 8, "train.num_updates": 4,
    "train.updates_per_call": 2, "train.checkpoint_every": 2, "ppo.hidden_sizes": [32, 32],
    "ppo.num_minibatches": 2, "ppo.num_epochs": 2,
}


@pytest.fixture(scope="module")
def tiny():
    """TINY's trainer, with `init` and `run` jitted as the CLI jits them (train.run_training):
    states placed (committed arrays: a restored checkpoint, placed, is then one more argument of
    the same compiled `run`), `run` donating its state. So the CLI test's first run finds its
    programs in the compilation cache. A state passed to `run` is gone: use what it returns."""
    cfg = load_config("forward", TINY)
    trainer = train.make_train(cfg)
    run = jax.jit(trainer.run, static_argnums=1, donate_argnums=0)
    jit_init = jax.jit(trainer.init)
    init = lambda key: trainer.place(jit_init(key))
    return cfg, trainer, init, run


@pytest.fixture(scope="module")
def tiny_parts(tiny):
    """The pieces of TINY's update, each jitted once for the tests that call them directly."""
    _, trainer, _, _ = tiny
    return types.SimpleNamespace(rollout=jax.jit(trainer._rollout), batch=jax.jit(trainer._batch),
                                 epochs=jax.jit(trainer._epochs), learn=jax.jit(trainer._learn))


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
    assert float(train.learning_rate(straight.opt_state)) == pytest.approx(float(metrics["ppo/learning_rate"][-1]), rel=1e-6)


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
    assert float(train.learning_rate(straight.opt_state)) == pytest.approx(float(train.learning_rate(resumed.opt_state)), rel=1e-6)
    np.testing.assert_array_equal(straight.rng, resumed.rng)


def test_the_lr_rule_acts_before_every_minibatch_step(tiny, tiny_parts):
    """`_epochs`' per-step metrics replayed through eq. (1) in plain Python: the first step's KL
    is 0 (the policy is still the rollout's), each step's LR is the rule applied to the previous
    one and that step's KL, the optimiser keeps the last, and `_learn` logs their mean."""
    cfg, trainer, init, _ = tiny
    ts = init(jax.random.PRNGKey(0))
    k_roll, k_learn = jax.random.split(jax.random.PRNGKey(1))
    env_state, rollout, _ = tiny_parts.rollout(ts, k_roll)
    batch = tiny_parts.batch(ts, env_state, rollout)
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
    assert float(train.learning_rate(opt_state)) == pytest.approx(expected[-1], rel=1e-6)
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
    batch = tiny_parts.batch(ts, env_state, rollout)
    reset = train.make_train(load_config("forward", {**TINY, "ppo.adam_moments": "reset"}))
    fresh = train._set_learning_rate(trainer.optimizer.init(ts.params), train.learning_rate(ts.opt_state))
    got = jax.jit(reset._epochs)(ts, batch, k_learn)
    want = tiny_parts.epochs(trainer.place(ts.replace(opt_state=fresh)), batch, k_learn)  # placed: one compile
    carried = tiny_parts.epochs(ts, batch, k_learn)
    close = lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)
    jax.tree.map(close, got[0], want[0])  # parameters
    jax.tree.map(close, got[1], want[1])  # optimiser states: moments, step counts, rate
    close(got[2]["ppo/kl"], want[2]["ppo/kl"])
    first = lambda out: jax.tree.leaves(out[0]["actor"])[0]
    assert not np.allclose(first(got), first(carried))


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
    return types.SimpleNamespace(train=types.SimpleNamespace(updates_per_call=10, checkpoint_every=checkpoint_every))


def test_a_signal_checkpoints_after_the_chunk_in_flight_and_stops(capsys):
    """SIGTERM mid-chunk: that chunk completes and is saved, no more run, the previous handler
    comes back. A signal during a checkpoint waits for it, then stops the loop there."""
    before = signal.getsignal(signal.SIGTERM)
    run_chunk, calls = _counting_chunks(signal_at_call=2)
    saved = []
    state = train.run_in_chunks(_chunk_cfg(1000), run_chunk, types.SimpleNamespace(update=0), 100,
                                save=lambda s: saved.append(int(s.update)), progress=lambda *a: "")
    assert int(state.update) == 20 and calls == [10, 10] and saved == [20]
    assert "SIGTERM: stopped at update 20 (checkpoint saved)" in capsys.readouterr().out
    assert signal.getsignal(signal.SIGTERM) is before

    def save_signalled(s):  # the signal comes during the save, which still completes
        os.kill(os.getpid(), signal.SIGTERM)
        saved.append(int(s.update))
    run_chunk, calls = _counting_chunks()
    state = train.run_in_chunks(_chunk_cfg(10), run_chunk, types.SimpleNamespace(update=0), 100, save=save_signalled)
    assert int(state.update) == 10 and calls == [10] and saved == [20, 10]
    assert signal.getsignal(signal.SIGTERM) is before



def test_a_run_resumed_off_the_chunk_grid_gets_back_onto_it_and_its_checkpoints():
    """A run that ended at update 25 (num_updates 25, chunks of 10) and is resumed to 95 first
    runs 5 updates, so that its chunks end, and it checkpoints, at 30, 40, ... as a new run would."""
    run_chunk, calls = _counting_chunks()
    saved = []
    train.run_in_chunks(_chunk_cfg(20), run_chunk, types.SimpleNamespace(update=25), 95,
                        save=lambda s: saved.append(int(s.update)))
    assert calls == [5, 10, 10, 10, 10, 10, 10, 5] and saved == [40, 60, 80, 95]

SECOND_SIGNAL = """
import os, signal, sys, time, types
import numpy as np
from a1_brax import train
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
train.run_in_chunks(cfg, run_chunk, types.SimpleNamespace(update=0), 100, save=save)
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
    trainer = train.make_train(cfg)
    ts, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    v = np.asarray(metrics["velocity/forward"])
    r = np.asarray(metrics["reward/velocity"])
    assert v[-5:].mean() > v[:5].mean() + 0.08, v
    assert r[-5:].mean() > r[:5].mean(), r


# --- warm start (train.init_policy) ----------------------------------------------------------
def _fresh_state(trainer, seed: int = 0) -> train.TrainingState:
    """A training state without env worlds: all that `warm_start` reads or writes."""
    key = jax.random.PRNGKey(seed)
    params = nets.init_params(key, trainer.networks, trainer.env.observation_size, trainer.cfg.ppo)
    mean, std = trainer.env.obs_normalizer()
    return train.TrainingState(params=params, opt_state=trainer.optimizer.init(params),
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
    trainer = train.make_train(load_config("omni", TINY))
    fresh = _fresh_state(trainer, seed=5)
    ts = train.warm_start(trainer, fresh, path)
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
    ts = train.warm_start(trainer, _fresh_state(trainer, seed=6), path)
    obs = jnp.asarray(mean + std * 0.5 * rng.normal(size=(16, mean.shape[0])), jnp.float32)
    got, _ = nets.action_distribution(trainer.networks, ts.normalizer, ts.params, obs)
    want, _ = nets.action_distribution(trainer.networks, other, loaded, obs)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-4, atol=1e-5)


def test_warm_start_rejects_a_policy_that_does_not_fit(forward_policy_file, tiny):
    path, _ = forward_policy_file
    wider = train.make_train(load_config("omni", {**TINY, "ppo.hidden_sizes": [64, 64]}))
    with pytest.raises(checkpoint.CheckpointError, match=r"ppo\.hidden_sizes"):
        train.warm_start(wider, _fresh_state(wider), path)
    omni = train.make_train(load_config("omni", TINY))  # 52 observations into forward's 49: no
    omni_path = path.parent / "omni.msgpack"
    state = _fresh_state(omni)
    checkpoint.save_policy(omni_path, omni.cfg, state.params, state.normalizer, update=1)
    _, forward_trainer, _, _ = tiny
    with pytest.raises(checkpoint.CheckpointError, match="not a prefix"):
        train.warm_start(forward_trainer, _fresh_state(forward_trainer), omni_path)
    with pytest.raises(checkpoint.CheckpointError, match="no policy at"):
        train.warm_start(forward_trainer, _fresh_state(forward_trainer), path.parent / "missing.msgpack")


def test_critic_learning_rate_splits_the_optimiser():
    """ppo.critic_learning_rate > 0: the critic takes Adam steps at its fixed rate while the KL
    rule's rate (set with _set_learning_rate) moves only the actor and the log-std. Adam's
    first step is -rate * sign(gradient) per parameter, so the rates are read off directly."""
    params = {"actor": {"w": jnp.ones(3)}, "critic": {"w": jnp.ones(2)}, "log_std": jnp.zeros(2)}
    grads = {"actor": {"w": jnp.array([1.0, -2.0, 3.0])}, "critic": {"w": jnp.array([50.0, -0.1])},
             "log_std": jnp.array([0.5, -0.5])}
    shared = train.make_optimizer(load_config("forward").ppo)
    updates, _ = shared.update(grads, shared.init(params), params)
    np.testing.assert_allclose(updates["critic"]["w"], [-5e-4, 5e-4], rtol=1e-4)  # one rate: 5e-4
    split = train.make_optimizer(load_config("forward", {"ppo.critic_learning_rate": 1e-3}).ppo)
    state = split.init(params)
    assert float(train.learning_rate(state)) == pytest.approx(5e-4)
    state = train._set_learning_rate(state, jnp.asarray(2e-5))
    assert float(train.learning_rate(state)) == pytest.approx(2e-5)
    updates, _ = split.update(grads, state, params)
    np.testing.assert_allclose(updates["actor"]["w"], [-2e-5, 2e-5, -2e-5], rtol=1e-4)
    np.testing.assert_allclose(updates["log_std"], [-2e-5, 2e-5], rtol=1e-4)
    np.testing.assert_allclose(updates["critic"]["w"], [-1e-3, 1e-3], rtol=1e-4)


def test_critic_warmup_freezes_the_policy_and_the_lr_rule():
    """train.critic_warmup_updates = 1: the first update changes the critic only (actor and
    log-std bit for bit, the LR as configured); the second trains the policy again."""
    cfg = load_config("forward", {**TINY, "train.critic_warmup_updates": 1, "ppo.critic_learning_rate": 1e-3})
    trainer = train.make_train(cfg)
    run = jax.jit(trainer.run, static_argnums=1)
    ts0 = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    ts1, _ = run(ts0, 1)
    for part in ("actor", "log_std"):
        jax.tree.map(np.testing.assert_array_equal, ts1.params[part], ts0.params[part])
    assert float(train.learning_rate(ts1.opt_state)) == pytest.approx(cfg.ppo.learning_rate)
    moved = jax.tree.leaves(jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()), ts1.params["critic"], ts0.params["critic"]))
    assert max(moved) > 0
    ts2, _ = run(ts1, 1)
    moved = jax.tree.leaves(jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()), ts2.params["actor"], ts1.params["actor"]))
    assert max(moved) > 0


def test_advantages_bootstrap_truncations_from_the_final_observation_and_not_falls(tiny):
    """Trainer._advantages against a per-world loop written out by hand: a time-out bootstraps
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
    rollout = train.Rollout(
        obs=obs, action=zeros, log_prob=zeros[..., 0], mean=zeros, reward=reward,
        value=jnp.asarray(value_of(obs)), done=done, truncation=truncation, final_obs=final_obs,
    )
    advantages, targets = trainer._advantages(ts, types.SimpleNamespace(obs=last_obs), rollout)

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
