"""Checkpoints: the whole `TrainingState` with orbax, and a small standalone policy file.

A run directory holds
  config.json        the resolved config
  checkpoints/<n>/   orbax checkpoints of the full training state after update n (params,
                     optimiser state with the adaptive learning rate, env state, rng, update);
                     orbax writes each to a temporary folder and renames it when complete, so
                     a run killed mid-save keeps its previous checkpoint
  policy.msgpack     the latest policy alone (actor, log-std, normaliser, config), all that
                     evaluation and export need (written atomically)
  policies/<n>.msgpack  the same for every checkpointed update n (about 1 MB each at 512x512),
                     kept for good so that any point of a curve can be evaluated
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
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
from a1_brax.config import Config, ConfigError, config_from_dict

POLICY_FILE = "policy.msgpack"
SNAPSHOT_DIR = "policies"
CONFIG_FILE = "config.json"
FORMAT_VERSION = 1


class CheckpointError(RuntimeError):
    """A missing, corrupt or mismatched checkpoint or policy file."""


def write_config(run_dir: Path, cfg: Config) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    _atomic_write(run_dir / CONFIG_FILE, json.dumps(cfg.to_dict(), indent=2).encode())


def read_config(run_dir: Path) -> Config:
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise CheckpointError(f"{run_dir} is not a run directory: {CONFIG_FILE} is missing")
    try:
        return config_from_dict(json.loads(path.read_text()))
    except (json.JSONDecodeError, ConfigError) as err:
        raise CheckpointError(f"{path} is corrupt or from an incompatible version: {err}") from err


def _atomic_write(path: Path, payload: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(payload)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class CheckpointManager:
    """Saves and restores training states under `run_dir/checkpoints`."""

    def __init__(self, run_dir: Path, keep: int = 3):
        self.run_dir = Path(run_dir).absolute()
        self._manager = ocp.CheckpointManager(
            self.run_dir / "checkpoints",
            options=ocp.CheckpointManagerOptions(max_to_keep=max(keep, 2), create=True),
        )

    def save(self, ts, cfg: Config) -> None:
        step = int(ts.update)
        self._manager.save(step, args=ocp.args.StandardSave(_to_savable(ts)), force=True)
        self._manager.wait_until_finished()
        snapshot = snapshot_path(self.run_dir, step)
        save_policy(snapshot, cfg, ts.params, ts.normalizer, step)
        _atomic_write(self.run_dir / POLICY_FILE, snapshot.read_bytes())  # serialised once

    def latest_step(self) -> int | None:
        return self._manager.latest_step()

    def restore_latest(self, template):
        """The latest training state, restored into `template`'s structure (a fresh init)."""
        step = self.latest_step()
        if step is None:
            raise CheckpointError(f"no checkpoint in {self.run_dir / 'checkpoints'}")
        unusable = []
        for candidate in sorted(self._manager.all_steps(), reverse=True):
            try:
                restored = self.restore_step(candidate, template)
            except Exception as err:  # orbax raises many kinds; all mean "unusable"
                last_error = err
                unusable.append(candidate)
                print(f"warning: checkpoint {candidate} in {self.run_dir} is unusable ({type(err).__name__}); "
                      "trying an older one", flush=True)
                continue
            self._set_aside(unusable)  # else the resumed run cannot save those steps again
            return restored
        raise CheckpointError(
            f"no usable checkpoint in {self.run_dir / 'checkpoints'} (corrupt, or saved with another "
            f"config: worlds, network sizes or task must match): {last_error}")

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
        """The training state of checkpoint `step` in `template`'s structure. The `UNSAVED`
        leaves come from the template, whether or not the checkpoint holds them (early batches'
        checkpoints, saved before the index was left out, do)."""
        first_error = None
        for item in (_to_savable(template), _to_savable(template, keep_unsaved=True)):
            try:
                saved = self._manager.restore(step, args=ocp.args.StandardRestore(item))
            except Exception as err:  # a structure mismatch: try the other layout
                first_error = first_error or err  # the current layout's error says what is wrong
                continue
            return _from_savable(template, {k: v for k, v in saved.items() if k not in UNSAVED})
        raise first_error


# Leaves a checkpoint does not hold: a world's task index (`info["task"]`) is the run's own (0)
# or, in a batch, its lane's, which the restore sets (batch.restore_lanes); leaving it out keeps
# the checkpoints of runs from before it existed restorable.
UNSAVED = (".env_state.info['task']",)


def _to_savable(tree, keep_unsaved: bool = False) -> dict[str, Any]:
    """The non-empty leaves of a pytree keyed by their path (orbax refuses empty arrays), but
    `UNSAVED` (unless `keep_unsaved`); a restore takes those from the template."""
    leaves = jax.tree_util.tree_leaves_with_path(tree)
    return {key: leaf for path, leaf in leaves if math.prod(jnp.shape(leaf)) > 0
            and ((key := jax.tree_util.keystr(path)) not in UNSAVED or keep_unsaved)}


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
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    _atomic_write(Path(path), serialization.msgpack_serialize(state))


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


def policy_from_checkpoint(run_dir: Path, step: int) -> tuple[Config, dict, nets.Normalizer, int]:
    """Like `load_policy`, for update `step` of a run: its policy snapshot, or else its full
    training checkpoint."""
    from a1_brax.train import make_train  # the training state's structure comes from the trainer

    if snapshot_path(run_dir, step).is_file():
        return load_policy(snapshot_path(run_dir, step))
    cfg = read_config(run_dir)
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, devices=1))  # any machine
    manager = CheckpointManager(run_dir)
    steps = list(manager._manager.all_steps())
    if step not in steps:
        snapshots = sorted(int(f.stem) for f in (Path(run_dir) / SNAPSHOT_DIR).glob("*.msgpack"))
        raise CheckpointError(f"{run_dir} has no checkpoint of update {step} (checkpoints: "
                              f"{sorted(steps)}, policy snapshots: {snapshots})")
    template = jax.eval_shape(make_train(cfg).init, jax.random.PRNGKey(0))
    try:
        ts = manager.restore_step(step, template)
    except Exception as err:
        raise CheckpointError(f"checkpoint {step} in {run_dir} is unusable: {err}") from err
    params = {"actor": jax.device_get(ts.params["actor"]), "log_std": np.asarray(ts.params["log_std"])}
    normalizer = nets.Normalizer(mean=np.asarray(ts.normalizer.mean), std=np.asarray(ts.normalizer.std))
    return cfg, params, normalizer, step
