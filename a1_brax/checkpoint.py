"""Checkpoints: the whole `TrainingState` with orbax, and a small standalone policy file.

A run directory holds
  config.json        the resolved config
  checkpoints/<n>/   orbax checkpoints of the full training state after update n (params,
                     optimiser state with the adaptive learning rate, env state, rng, update);
                     orbax writes each to a temporary folder and renames it when complete, so
                     a run killed mid-save keeps its previous checkpoint
  policy.msgpack     the latest policy alone (actor, log-std, normaliser, config), all that
                     evaluation and export need
  policies/<n>.msgpack  the same for every checkpointed update n (about 1 MB each at 512x512),
                     kept for good so that any point of a curve can be evaluated
  run.lock           held by the one trainer writing the run (runfiles.RunLock)

config.json and the policy files are written atomically (runfiles.atomic_write). A save that
fails (a full disk, say) keeps the previous checkpoint and raises a CheckpointError saying so.
docs/RUNS.md says what survives which fault.
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
from flax import serialization

from a1_brax import networks as nets
from a1_brax import runfiles
from a1_brax.cli_errors import UserError, disk_full, quiet_library_logs, short_reason
from a1_brax.config import Config, ConfigError, config_from_dict

POLICY_FILE = "policy.msgpack"
SNAPSHOT_DIR = "policies"
CONFIG_FILE = "config.json"
FORMAT_VERSION = 1


class CheckpointError(UserError, RuntimeError):
    """A missing, corrupt or mismatched checkpoint or policy file, or a checkpoint that could not
    be saved; the message says what to do."""


class UnusableCheckpoints(CheckpointError):
    """A run's checkpoints exist but none restores into the requested state."""


def write_config(run_dir: Path, cfg: Config) -> None:
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    runfiles.atomic_write(Path(run_dir) / CONFIG_FILE, json.dumps(cfg.to_dict(), indent=2))


def read_config(run_dir: Path) -> Config:
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise CheckpointError(missing_start_file(run_dir, CONFIG_FILE, "a run"))
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{path} is corrupt (not JSON: {err}); restore it from a policy file's "
                              "config, or start a new run") from err
    if not isinstance(data, dict):
        raise CheckpointError(f"{path} is corrupt: a JSON {type(data).__name__}, not the JSON object of a "
                              "config; restore it, or start a new run")
    try:
        return config_from_dict(data)
    except ConfigError as err:
        raise CheckpointError(f"{path} is corrupt or from an incompatible version: {err}") from err


def missing_start_file(run_dir: Path, name: str, what: str) -> str:
    """The message for a --resume of `run_dir` without its `name` (config.json, a batch's
    lanes.json), which a run writes once it is set up: a directory with a run.lock is a run
    stopped before that (nothing of it to keep, the same command starts it again); any other is
    not `what`."""
    if (Path(run_dir) / runfiles.LOCK_FILE).is_file():
        return (f"{run_dir} holds no {name}: the run in it was stopped while it was being set up, before "
                "anything worth keeping; start it again with the command that made it (the same --run-dir)")
    return f"{run_dir} is not {what} directory ({name} is missing): give the directory of {what}"


def config_differences(run: Config, requested: Config) -> list[str]:
    """The dotted keys whose values differ between two configs, each with both values:
    `["ppo.critic_learning_rate (0.0 in the run, 0.001 now)", ...]`."""
    def flat(tree: dict, prefix: str = "") -> dict:
        out = {}
        for key, value in tree.items():
            out.update(flat(value, f"{prefix}{key}.") if isinstance(value, dict) else {f"{prefix}{key}": value})
        return out

    mine, theirs = flat(run.to_dict()), flat(requested.to_dict())
    return [f"{key} ({mine.get(key)!r} in the run, {theirs.get(key)!r} now)"
            for key in sorted(set(mine) | set(theirs)) if mine.get(key) != theirs.get(key)]


class CheckpointManager:
    """Saves and restores training states under `run_dir/checkpoints`. `resume_dir`: the
    directory whose --resume continues the run (a batch's, for its lanes; default `run_dir`),
    for the messages."""

    def __init__(self, run_dir: Path, keep: int = 3, resume_dir: Path | None = None):
        self.run_dir = Path(run_dir).absolute()
        self.resume_dir = Path(resume_dir or run_dir)
        self._manager = ocp.CheckpointManager(
            self.run_dir / "checkpoints",
            options=ocp.CheckpointManagerOptions(max_to_keep=max(keep, 2), create=True),
        )

    def save(self, ts, cfg: Config) -> None:
        """The checkpoint of `ts` (after update `ts.update`), then its policy snapshot and
        policy.msgpack. A failure (e.g. a full disk) leaves the previous checkpoint and policy
        files as they were and raises a CheckpointError that says so."""
        step = int(ts.update)
        try:
            with quiet_library_logs():
                self._manager.save(step, args=ocp.args.StandardSave(_to_savable(ts)), force=True)
                self._manager.wait_until_finished()
            snapshot = snapshot_path(self.run_dir, step)
            save_policy(snapshot, cfg, ts.params, ts.normalizer, step)
            runfiles.atomic_write(self.run_dir / POLICY_FILE, snapshot.read_bytes())  # serialised once
        except Exception as err:
            raise self._save_failed(step, err) from err

    def _save_failed(self, step: int, err: Exception) -> CheckpointError:
        with contextlib.suppress(Exception), quiet_library_logs():
            self._manager.reload()  # what is on disk, not what the failed save left in memory
        kept = self.latest_step()
        todo = "free some disk space" if disk_full(err) else "fix that"
        if kept == step:  # the training state is saved; one of its policy files is not
            return CheckpointError(
                f"checkpoint {step} of {self.run_dir} is saved, but writing its policy files failed "
                f"({short_reason(err)}; {POLICY_FILE} still holds the previous checkpoint's policy): "
                f"{todo}, then continue with --resume {self.resume_dir}")
        if kept is None:
            return CheckpointError(
                f"saving checkpoint {step} of {self.run_dir} failed ({short_reason(err)}); the run has no "
                f"complete checkpoint yet: {todo}, then --resume {self.resume_dir} starts it again from update 0")
        return CheckpointError(
            f"saving checkpoint {step} of {self.run_dir} failed ({short_reason(err)}); the previous "
            f"checkpoint, update {kept}, is kept: {todo}, then continue from it with --resume {self.resume_dir}")

    def latest_step(self) -> int | None:
        return self._manager.latest_step()

    def all_steps(self) -> list[int]:
        return sorted(self._manager.all_steps())

    def restore_latest(self, template):
        """The latest training state that restores into `template`'s structure (a fresh init).
        Newer checkpoints that do not restore (corrupt: a disk fault) are moved aside, with a
        warning, once an older one has; UnusableCheckpoints when none restores (corrupt, or
        `template` is another config's or version's), with nothing moved."""
        steps = self.all_steps()[::-1]
        if not steps:
            raise CheckpointError(f"no checkpoint in {self.run_dir / 'checkpoints'}")
        unusable = []
        for candidate in steps:
            try:
                restored = self.restore_step(candidate, template)
            except Exception as err:  # orbax raises many kinds; all mean "unusable"
                unusable.append((candidate, err))
                continue
            for step, err in unusable:
                print(f"warning: checkpoint {step} in {self.run_dir} is unusable ({short_reason(err)}); "
                      f"resuming from checkpoint {candidate}", flush=True)
            self._set_aside([step for step, _ in unusable])  # else the resumed run cannot save those steps again
            return restored
        raise UnusableCheckpoints(
            f"no usable checkpoint in {self.run_dir}: none of {steps} restores (the latest: "
            f"{short_reason(unusable[0][1])}); they are corrupt, or of another config or version: move "
            f"{self.run_dir / 'checkpoints'} aside to start the run again from update 0 with --resume "
            f"{self.resume_dir}, or start a new run")

    def _set_aside(self, steps) -> None:
        """Moves the unusable checkpoints `steps` to run_dir/unusable-checkpoints/ (kept, not deleted)."""
        for step in steps:
            dest = self.run_dir / "unusable-checkpoints" / f"{step}-{int(time.time())}"
            dest.parent.mkdir(exist_ok=True)
            shutil.move(self.run_dir / "checkpoints" / str(step), dest)
            print(f"warning: moved unusable checkpoint {step} to {dest}", flush=True)
        if steps:
            self._manager.reload()

    def restore_step(self, step: int, template):
        """The training state of checkpoint `step` in `template`'s structure, the `UNSAVED`
        leaves taken from the template."""
        with quiet_library_logs():
            saved = self._manager.restore(step, args=ocp.args.StandardRestore(_to_savable(template)))
        return _from_savable(template, saved)


# Leaves a checkpoint does not hold: a world's task index (`info["task"]`) is the run's own (0)
# or, in a batch, its lane's, which the restore sets (batch.restore_lanes).
UNSAVED = (".env_state.info['task']",)


def _to_savable(tree) -> dict[str, Any]:
    """The non-empty leaves of a pytree keyed by their path (orbax refuses empty arrays), but
    `UNSAVED`; a restore takes those from the template."""
    leaves = jax.tree_util.tree_leaves_with_path(tree)
    return {key: leaf for path, leaf in leaves if math.prod(jnp.shape(leaf)) > 0
            and (key := jax.tree_util.keystr(path)) not in UNSAVED}


def saved_layout(tree) -> dict[str, tuple]:
    """(shape, dtype) of each leaf a checkpoint of `tree` holds (`_to_savable`), for arrays or
    their abstract values (jax.eval_shape): equal layouts restore into each other."""
    return {key: (tuple(np.shape(leaf)), str(leaf.dtype)) for key, leaf in _to_savable(tree).items()}


def _from_savable(template, saved: dict[str, Any]):
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    restored = []
    for path, leaf in leaves:
        key = jax.tree_util.keystr(path)
        restored.append(saved[key] if key in saved else leaf)
    return jax.tree_util.tree_unflatten(treedef, restored)


def save_policy(path: Path, cfg: Config, params: dict, normalizer: nets.Normalizer, update: int) -> None:
    """Writes the deterministic-policy parameters (actor, log-std, normaliser) and config."""
    state = {
        "format": FORMAT_VERSION,
        "config": json.dumps(cfg.to_dict()),
        "update": int(update),
        "actor": jax.device_get(params["actor"]),
        "log_std": np.asarray(params["log_std"]),
        "normalizer": {"mean": np.asarray(normalizer.mean), "std": np.asarray(normalizer.std)},
    }
    runfiles.atomic_write(Path(path), serialization.msgpack_serialize(state))


def load_policy(path: Path) -> tuple[Config, dict, nets.Normalizer, int]:
    """(config, params {"actor", "log_std"}, normaliser, update) from a policy file or run dir."""
    path = Path(path)
    if path.is_dir():
        path = path / POLICY_FILE
    if not path.is_file():
        raise CheckpointError(f"no policy at {path} (give a run directory or a {POLICY_FILE} file)")
    try:
        state: Any = serialization.msgpack_restore(path.read_bytes())
        if state.get("format") != FORMAT_VERSION:
            raise ValueError(f"format {state.get('format')!r}, expected {FORMAT_VERSION}")
        cfg = config_from_dict(json.loads(state["config"]))
        params = {"actor": state["actor"], "log_std": np.asarray(state["log_std"])}
        normalizer = nets.Normalizer(mean=np.asarray(state["normalizer"]["mean"]),
                                     std=np.asarray(state["normalizer"]["std"]))
    except Exception as err:
        raise CheckpointError(f"{path} is not a readable a1_brax policy (corrupt or truncated?): {err}") from err
    return cfg, params, normalizer, int(state["update"])


def snapshot_path(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / SNAPSHOT_DIR / f"{step:06d}.msgpack"
