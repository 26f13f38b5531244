"""The run machinery that train, batch and distill share: a run directory, resume and warm start,
the chunked loop with its checkpoints and signals, the lines a run prints.

A run lives in its directory (checkpoint.py's layout): `check_new_run` and `writing_run` keep one
writer on it, `resumed_state` continues it from its latest checkpoint, `warm_start` starts it from a
policy file. `run_in_chunks` drives a jitted `run_chunk(state, n)` (a trainer's or distiller's
`run`) in chunks of `train.updates_per_call`, logging, printing and checkpointing between them;
a signal or a time limit stops it after a checkpoint. docs/RUNS.md says what survives which fault.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import os
import signal
import sys
import threading
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from a1_brax import backend, checkpoint, host, runfiles
from a1_brax import networks as nets
from a1_brax.cli_errors import path_argument, short_reason
from a1_brax.config import Config, ConfigError, available_profiles, load_config, parse_overrides, with_overrides
from a1_brax.config import value as config_value
from a1_brax.logger import check_metrics, truncate_metrics
from a1_brax.trainer import Trainer, TrainingState, abstract_state

def check_new_run(run_dir: Path, resume: bool) -> None:
    """CheckpointError if a new run (not `resume`) would start in a directory that holds one."""
    if Path(run_dir).exists() and not Path(run_dir).is_dir():
        raise checkpoint.CheckpointError(f"{run_dir} is a file, not a run directory: pick another --run-dir")
    if not resume and (Path(run_dir) / checkpoint.CONFIG_FILE).exists():
        raise checkpoint.CheckpointError(
            f"{run_dir} already holds a run: continue it with --resume {run_dir}, or pick another --run-dir")


@contextlib.contextmanager
def writing_run(run_dir: Path, resume: bool, hold: bool = True):
    """The block run with `run_dir`'s one-writer lock held (runfiles.RunLock: a second trainer on
    it fails naming this one), and `check_new_run` passed again under it (two new runs started
    at once in one directory: the second fails here). `hold` False: neither (the processes > 0
    of jax.distributed, whose process 0 holds the lock and writes the config)."""
    if not hold:
        yield
        return
    with runfiles.RunLock(run_dir):
        check_new_run(run_dir, resume)
        yield


def has_checkpoint(manager: checkpoint.CheckpointManager, run_dir: Path, resume: bool, quiet: bool) -> bool:
    """Whether a run restores a checkpoint: when `resume`d and it has one. A run resumed before its
    first checkpoint (stopped while compiling or in its first chunks) starts again from update 0
    with its saved config, which says so; the resume drops the metrics lines it had logged."""
    if not resume:
        return False
    if manager.latest_step() is not None:
        return True
    if not quiet:
        print(f"{run_dir} has no checkpoint yet (stopped before its first): starting it again from "
              f"update 0 with its {checkpoint.CONFIG_FILE}", flush=True)
    return False


def check_run(run_dir: Path, resume: bool) -> None:
    """`check_new_run`, and on a resume its metrics (a bad line named before anything is built
    or changed)."""
    check_new_run(run_dir, resume)
    if resume:
        check_metrics(run_dir)


def resumed_state(manager: checkpoint.CheckpointManager, run_dir: Path, cfg: Config, fresh, resume: bool,
                  quiet: bool, state_of=abstract_state, write: bool = True, what: str = "update"):
    """The state a resumed run continues from (`restore_for_resume` into `fresh`'s structure),
    its config.json rewritten where the --set values changed it (`write`: this process writes),
    so that a later --resume keeps them; None where the run starts from update 0
    (`has_checkpoint`)."""
    if not has_checkpoint(manager, run_dir, resume, quiet):
        return None
    state = restore_for_resume(manager, fresh, run_dir, cfg, state_of)
    if write and cfg != checkpoint.read_config(run_dir):
        checkpoint.write_config(run_dir, cfg)
    if not quiet:
        print(f"resumed {run_dir} at {what} {int(state.update)}", flush=True)
    return state


def record_start(run_dir: Path, update: int, resume: bool) -> None:
    """On a resume the metrics lines after `update` dropped (those updates run, and are logged,
    again); then the run's host line (host.record)."""
    if resume:
        truncate_metrics(run_dir, update)
    host.record(run_dir, update)


def restore_for_resume(manager: checkpoint.CheckpointManager, template, run_dir: Path, cfg: Config,
                       state_of=abstract_state):
    """`manager.restore_latest(template)`. Where no checkpoint restores and `cfg` differs from the
    run's config.json in a way that changes the saved state (`state_of(config)`: its abstract
    state, compared by `checkpoint.saved_layout`), a CheckpointError naming the keys that differ;
    where the differences leave the state as it was, the checkpoints' own error (corrupt)."""
    try:
        return manager.restore_latest(template)
    except checkpoint.UnusableCheckpoints as err:
        saved = checkpoint.read_config(run_dir)
        differ = checkpoint.config_differences(saved, cfg)
        if not differ or checkpoint.saved_layout(state_of(saved)) == checkpoint.saved_layout(state_of(cfg)):
            raise
        raise checkpoint.CheckpointError(
            f"the checkpoints of {run_dir} do not fit the config asked for, which differs from the run's "
            f"{checkpoint.CONFIG_FILE} in {'; '.join(differ)}: resume without those --set overrides, or "
            "start a new run (train.init_policy warm-starts one from this run's policy.msgpack)") from err


def last_values(metrics: dict) -> dict[str, float]:
    """Each metric's value at the chunk's last update (metrics: (n,) arrays)."""
    return {k: float(v[-1]) for k, v in metrics.items()}


def warm_start(trainer: Trainer, ts: TrainingState, policy_path: Path) -> TrainingState:
    """`ts` with the actor and log-std of the saved policy at `policy_path`; the critic and the
    rest stay as `init` made them, and the optimiser restarts at the new parameters.

    The loaded policy must have this run's hidden sizes and activation, and its observations
    must be the first ones of this run's (the 49 of every task come first; a task's command is
    appended after them): the inputs it lacks (e.g. omni's 3-vector command after a `forward`
    policy's 49) get zero weights. Where this run normalises an observation with another mean
    or std (another robot model stands at another height), the first layer takes the change:
    with x = (obs - mean) / std, its kernel rows scale by std / std_loaded and its bias gains
    ((mean - mean_loaded) / std_loaded) @ kernel. So the warm-started policy acts exactly as the
    loaded one until training changes it (unless a normalised observation reaches the clip,
    networks.OBS_CLIP). Raises `CheckpointError` naming what does not match.
    """
    loaded_cfg, loaded, normalizer, _ = checkpoint.load_policy(policy_path)
    old = np.asarray(normalizer.mean).shape[0]
    new = trainer.env.observation_size
    for key in ("hidden_sizes", "activation"):
        if getattr(loaded_cfg.ppo, key) != getattr(trainer.cfg.ppo, key):
            raise checkpoint.CheckpointError(
                f"{policy_path} has ppo.{key} = {getattr(loaded_cfg.ppo, key)!r}, this run "
                f"{getattr(trainer.cfg.ppo, key)!r}: set ppo.{key} to match to warm-start from it")
    if old > new:
        raise checkpoint.CheckpointError(
            f"{policy_path} observes {old} values, more than this run's {new}: its observations "
            "are not a prefix of this task's")
    mean, std = (np.asarray(a, np.float64)[:old] for a in trainer.env.obs_normalizer())
    mean_loaded, std_loaded = np.asarray(normalizer.mean, np.float64), np.asarray(normalizer.std, np.float64)
    actor = jax.tree.map(np.asarray, loaded["actor"])
    # the loaded policy's normalised input is x * std / std_loaded + (mean - mean_loaded) / std_loaded
    first = nets.fold_input_map(actor["params"]["Dense_0"], np.diag(std / std_loaded),
                                (mean - mean_loaded) / std_loaded)
    first["kernel"] = np.concatenate([first["kernel"], np.zeros((new - old, first["kernel"].shape[1]),
                                                                first["kernel"].dtype)])
    actor["params"]["Dense_0"] = first
    shapes = lambda tree: jax.tree.map(np.shape, tree)  # shapes only: nothing leaves the device
    if shapes(actor) != shapes(ts.params["actor"]):
        raise checkpoint.CheckpointError(f"{policy_path}: actor parameters {shapes(actor)} do not "
                                         f"fit this run's {shapes(ts.params['actor'])}")
    params = {**ts.params, "actor": jax.tree.map(jnp.asarray, actor),
              "log_std": jnp.asarray(loaded["log_std"], jnp.float32)}
    ts = ts.replace(params=params, opt_state=trainer.optimizer.init(params))
    return trainer.place(ts)


def policy_from_checkpoint(run_dir: Path, step: int) -> tuple[Config, dict, nets.Normalizer, int]:
    """Like `checkpoint.load_policy`, for update `step` of a run: its policy snapshot, or else its full
    training checkpoint."""
    if checkpoint.snapshot_path(run_dir, step).is_file():
        return checkpoint.load_policy(checkpoint.snapshot_path(run_dir, step))
    cfg = checkpoint.read_config(run_dir)
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, devices=1))  # any machine
    manager = checkpoint.CheckpointManager(run_dir)
    steps = manager.all_steps()
    if step not in steps:
        snapshots = sorted(int(f.stem) for f in (Path(run_dir) / checkpoint.SNAPSHOT_DIR).glob("*.msgpack"))
        raise checkpoint.CheckpointError(f"{run_dir} has no checkpoint of update {step} (checkpoints: "
                                         f"{steps}, policy snapshots: {snapshots})")
    template = abstract_state(cfg)
    try:
        ts = manager.restore_step(step, template)
    except Exception as err:
        raise checkpoint.CheckpointError(
            f"checkpoint {step} in {run_dir} is unusable ({short_reason(err)}): it is corrupt, or of "
            f"another version; evaluate another update (--step one of {steps}), or the latest "
            "policy without --step") from err
    params = {"actor": jax.device_get(ts.params["actor"]), "log_std": np.asarray(ts.params["log_std"])}
    normalizer = nets.Normalizer(mean=np.asarray(ts.normalizer.mean), std=np.asarray(ts.normalizer.std))
    return cfg, params, normalizer, step


def _format_eta(seconds: float) -> str:
    seconds = int(max(seconds, 0))
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else f"{seconds // 60}m{seconds % 60:02d}s"


def progress_line(update: int, total: int, elapsed: float, done_here: int, steps_per_s: float, fields: str) -> str:
    """The line a run prints after each chunk: where it stands, its eta (from the `done_here`
    updates of this call), its speed, then the run's own `fields`."""
    eta = (total - update) * elapsed / max(done_here, 1)
    return (f"[{update:>5}/{total}] {100 * update / total:5.1f}% eta {_format_eta(eta)} | "
            f"{steps_per_s / 1e3:7.1f}k steps/s | {fields}")


def run_in_chunks(cfg: Config, run_chunk, state, total: int, save, log=None, progress=None,
                  time_limit: float = 0.0, steps_per_update: int | None = None):
    """`state` advanced to `total` updates by `run_chunk(state, n)` (jitted, n static) in chunks of
    `train.updates_per_call`. After each chunk: `log(first_update, metrics, wall_time=s,
    chunk_seconds=s)`, and the `progress_line` with the fields `progress(metrics) -> str`, printed
    (each skipped if None; `steps_per_update`, default `cfg.steps_per_update`, gives the speed); `save(state)` every `train.checkpoint_every` updates, at `total`, and
    when one more chunk and its save would pass `time_limit` seconds from the call (0: none),
    where it stops. A first SIGINT (Ctrl-C) or SIGTERM also makes it save after the chunk in
    flight and stop (`stop_on_signal`). `state.update` counts the updates (a batch's stacked
    lanes, in lockstep: `(L,)`). `train`, `distill` and `batch` share it."""
    with stop_on_signal() as stop:
        return _run_chunks(cfg, run_chunk, state, total, save, log, progress, time_limit, stop, steps_per_update)


class _SignalStop:
    """What `stop_on_signal` yields: `requested`, the first signal's number (None before it),
    and `shielded()`, a context in which the signals wait until it ends."""

    def __init__(self, signals, active: bool):
        self.signals, self.active, self.requested = tuple(signals), active, None

    def on_signal(self, signum, frame=None):
        if self.requested is not None:  # the second: its default action, now
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        self.requested = signum
        for sig in self.signals:  # a second one ends the process even inside a compiled chunk
            signal.signal(sig, signal.SIG_DFL)
        print(f"{signal.Signals(signum).name}: checkpointing after this chunk, then stopping "
              "(send it again to end the process at once, losing the chunk)", file=sys.stderr, flush=True)

    @contextlib.contextmanager
    def shielded(self):
        """Signals that come in the block are taken when it ends (Python runs handlers in the main
        thread between bytecodes, so the block's Python code is never cut short by them)."""
        if not self.active:
            yield
            return
        pending = []
        outside = {sig: signal.signal(sig, lambda signum, frame: pending.append(signum)) for sig in self.signals}
        try:
            yield
        finally:
            for sig, handler in outside.items():
                signal.signal(sig, handler)
            for signum in pending:
                self.on_signal(signum)


@contextlib.contextmanager
def stop_on_signal(signals=(signal.SIGINT, signal.SIGTERM)):
    """While active, the first of `signals` sets `.requested`: the loop checkpoints after the
    chunk in flight and stops, so nothing trained is lost. It also gives the signals back their
    default action, so a second one ends the process at once, even inside a compiled chunk
    (whose end a Python handler would have to wait for), losing only that chunk; during a
    checkpoint (`shielded`) it waits for the checkpoint to be written. The previous handlers
    are restored on exit. Inactive (nothing installed) outside the main thread, where Python
    cannot take signals, and with several processes (`jax.distributed`), which would have to
    agree on the update to stop at."""
    active = threading.current_thread() is threading.main_thread() and jax.process_count() == 1
    stop = _SignalStop(signals, active)
    if not active:
        yield stop
        return
    previous = {sig: signal.signal(sig, stop.on_signal) for sig in signals}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            if old is not None:  # None: a handler installed outside Python, which cannot be put back
                signal.signal(sig, old)


def _run_chunks(cfg, run_chunk, state, total, save, log, progress, time_limit, stop: _SignalStop,
                steps_per_update: int | None):
    start = time.time()
    done = lambda s: int(np.asarray(s.update).flat[0])
    update, save_seconds = done(state), 0.0
    done_at_start = update
    while update < total:
        # up to the next multiple of updates_per_call: a run resumed off that grid (it ended at
        # a num_updates that is not a multiple) gets back onto it, and to its checkpoints
        n = min(cfg.train.updates_per_call - update % cfg.train.updates_per_call, total - update)
        t0 = time.time()
        state, metrics = run_chunk(state, n)
        metrics = jax.device_get(metrics)
        dt = time.time() - t0
        update = done(state)
        if log is not None:
            log(update - n, metrics, wall_time=time.time() - start, chunk_seconds=dt)
        if progress is not None:
            steps = cfg.steps_per_update if steps_per_update is None else steps_per_update
            print(progress_line(update, total, time.time() - start, update - done_at_start, n / dt * steps,
                                progress(metrics)), flush=True)
        out_of_time = time_limit > 0 and time.time() - start + dt + 2 * save_seconds > time_limit
        if update % cfg.train.checkpoint_every == 0 or update == total or out_of_time or stop.requested:
            t0 = time.time()
            with stop.shielded():  # a signal now waits for the whole checkpoint (every lane's)
                save(state)
            save_seconds = time.time() - t0
            if (out_of_time or stop.requested) and update < total:  # a signal in the save counts too
                if progress is not None:
                    why = "time limit" if out_of_time else signal.Signals(stop.requested).name
                    print(f"{why}: stopped at update {update} (checkpoint saved)", flush=True)
                break
    return state


def start_line(run_dir: Path, what: str, cfg: Config, total: int, unit: str = "updates") -> str:
    """What a CLI prints before its run: the directory, what runs, its size and the device."""
    return (f"run dir {run_dir} | {what} | {cfg.env.num_worlds} worlds x {cfg.train.rollout_steps} steps x "
            f"{total} {unit} | {jax.devices()[0]}, {backend.impl_name(cfg.env.impl)}")


def end_line(update: int, total: int, run_dir: Path) -> str:
    """What a CLI prints when its loop returns: done, or where it stopped and how to go on."""
    if update >= total:
        return f"done: {run_dir}"
    return f"stopped at update {update} of {total}: continue with --resume {run_dir}"


def add_run_arguments(parser: argparse.ArgumentParser, example: str) -> None:
    """--profile, --set, --run-dir, --resume: the options of a run (`train`, `batch`, `distill`)."""
    parser.add_argument("--profile", default=None, help=f"one of: {', '.join(available_profiles())}")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help=f"override a config value, e.g. --set {example}")
    parser.add_argument("--run-dir", type=path_argument, default=None, help="default: runs/<name>-<time>")
    parser.add_argument("--resume", type=path_argument, default=None, metavar="RUN_DIR",
                        help="continue the run in RUN_DIR from its latest checkpoint (one that has "
                             "none yet starts again from update 0) with its saved config; --set values "
                             "given with it are saved in that config")


# What a checkpoint's state or meaning is built from: a resume cannot change it.
RESUME_FIXED = ("env.num_worlds", "ppo.hidden_sizes", "ppo.activation", "task.name", "task.kind", "task.command_obs")


def config_and_run_dir(args: argparse.Namespace, task: str, name: str | None = None) -> tuple[Config, Path]:
    """The config and directory of a run from `add_run_arguments`' options: a resumed run's saved
    config with the --set overrides, else `load_config(task, --set, --profile)` in --run-dir or
    runs/<name>-<time> (name: the task's). Raises ConfigError / CheckpointError."""
    overrides = parse_overrides(args.overrides)
    if args.resume is not None:
        given = [flag for flag, value in (("--profile", args.profile), ("--run-dir", args.run_dir)) if value is not None]
        if given:
            raise ConfigError(f"{', '.join(given)} with --resume: a resumed run keeps its saved config and "
                              "directory (change values with --set)")
        saved = checkpoint.read_config(args.resume)
        cfg = with_overrides(saved, overrides)
        for key in RESUME_FIXED:
            if config_value(cfg, key) != config_value(saved, key):
                raise ConfigError(f"config key '{key}' cannot change on --resume (the checkpoints hold "
                                  f"{config_value(saved, key)!r}): start a new run, or warm-start one with train.init_policy")
        old, new = saved.ppo.critic_learning_rate, cfg.ppo.critic_learning_rate
        if (old == 0) != (new == 0):  # 0: one optimiser; > 0: a second one, for the critic
            raise ConfigError(
                f"config key 'ppo.critic_learning_rate' cannot change from {old!r} to {new!r} on --resume: "
                "0 and > 0 make different optimiser states (one optimiser, or a second one for the critic); "
                f"keep it {'0' if old == 0 else '> 0'}, or start a new run")
        return cfg, args.resume
    cfg = load_config(task, overrides, args.profile)
    return cfg, args.run_dir or new_run_dir(name or cfg.task.name)


def new_run_dir(name: str) -> Path:
    """runs/<name>-<time>: a new run's directory where none is given."""
    return Path("runs") / f"{name}-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}"
