"""Several training runs in lockstep in one compiled program: tasks and seeds as lanes.

At the paper's 100 worlds a GPU is latency-bound: one MJX control step costs about 2 ms whatever
the batch, and a program of 500 worlds costs 1.08x one of 100 (docs/PERF.md). Separate
processes time-slice the GPU instead. So L runs of the paper's configuration take about the time
of one when they are the L lanes of one program: the trainer of their shared config, vmapped
over the lanes' `TrainingState`s.

Lane i is an ordinary run of its task and seed: its own parameters, optimiser, normaliser, rng
and worlds; its worlds play its task (the env's task set, `A1Env(cfg, task_set)`), so it computes
what the run of that task and seed alone computes (to float tolerance:
experiments/batch_equivalence.py). It is also written as one: `<run_dir>/<lane>/` holds its
config, metrics, checkpoints and policy, for eval, select_snapshot and `train --resume` alike;
`<run_dir>/lanes.json` names the lanes, and `--resume <run_dir>` continues them together.

The lanes must share everything but the task and the seed (ConfigError otherwise), and their
tasks must observe alike (`env.check_task_set`): the four 49-dim paper tasks batch together,
forward_speed with its own seeds. One device (the lanes are the batch).

    a1-batch --tasks forward backward turn_cw turn_ccw --profile paper    (or python -m a1_brax.batch ...)
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from a1_brax import __version__, checkpoint, runfiles
from a1_brax.cli_errors import ArgumentParser, cli, short_reason
from a1_brax.config import Config, ConfigError, available_tasks, load_config, parse_overrides, with_overrides
from a1_brax.logger import MetricsLogger
from a1_brax.runs import (
    add_run_arguments, check_run, end_line, new_run_dir, record_start, restore_for_resume, run_in_chunks,
    start_line, writing_run)
from a1_brax.trainer import Trainer, TrainingState, make_train

LANES_FILE = "lanes.json"


@dataclasses.dataclass(frozen=True)
class Lane:
    name: str  # its directory under the batch's run dir
    cfg: Config  # its task and train.seed; the rest shared by every lane


def lane_configs(task_names: list[str], seeds: list[int], overrides: dict[str, str],
                 profile: str | None) -> list[Lane]:
    """One lane per (task, seed), named `<task>` (one seed) or `<task>-s<seed>`."""
    if not task_names or not seeds:
        raise ConfigError("a batch needs at least one task and one seed")
    lanes = []
    for task in task_names:
        base = load_config(task, overrides, profile)
        for seed in seeds:
            cfg = dataclasses.replace(base, train=dataclasses.replace(base.train, seed=seed))
            lanes.append(Lane(task if len(seeds) == 1 else f"{task}-s{seed}", cfg))
    check_lanes(lanes)
    return lanes


def check_lanes(lanes: list[Lane]) -> None:
    """ConfigError unless the lanes have distinct names and differ only in task and seed."""
    names = [lane.name for lane in lanes]
    if len(set(names)) != len(names):
        raise ConfigError(f"lanes repeat a task and seed: {names}")
    first = lanes[0].cfg
    for lane in lanes[1:]:
        cfg = lane.cfg
        for section in (f.name for f in dataclasses.fields(cfg) if f.name != "task"):
            mine, theirs = getattr(cfg, section), getattr(first, section)
            if section == "train":
                mine = dataclasses.replace(mine, seed=theirs.seed)
            if mine != theirs:
                diff = [f.name for f in dataclasses.fields(mine) if getattr(mine, f.name) != getattr(theirs, f.name)]
                raise ConfigError(
                    f"lane '{lane.name}' differs from lane '{lanes[0].name}' in {section}."
                    f"{', '.join(diff)}: the lanes of a batch share everything but task and train.seed")


def make_batch_trainer(lanes: list[Lane]) -> tuple[Trainer, jax.Array]:
    """The shared trainer, on one device (its env holds the lanes' distinct tasks), and each
    lane's task index (L,). ConfigError for what a batch does not do: several devices
    (`train.devices` > 1) and warm starts (`train.init_policy`)."""
    cfg = lanes[0].cfg
    if cfg.train.devices > 1:
        raise ConfigError(f"config key 'train.devices' = {cfg.train.devices}: a batch runs on one "
                          "device (its lanes are the batch): set train.devices = 1 (or 0)")
    if cfg.train.init_policy:
        raise ConfigError("config key 'train.init_policy': a batch does not warm-start; train the "
                          "lanes from scratch, or warm-start each with python -m a1_brax.train")
    task_set = tuple(dict.fromkeys(lane.cfg.task for lane in lanes))
    one_device = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, devices=1))
    trainer = make_train(one_device, task_set)
    return trainer, jnp.asarray([task_set.index(lane.cfg.task) for lane in lanes], jnp.int32)


def init_lanes(trainer: Trainer, lanes: list[Lane], task_index: jax.Array) -> TrainingState:
    """The lanes' fresh states stacked on a leading (L,) axis; lane i is `trainer.init` of its
    seed and task. One lane at a time (one compile, L calls), not vmapped: on jax 0.10's CPU
    backend a vmapped init of the orthogonally initialised networks never finished (several of
    its QR decompositions at once; one layer's alone did), while the GPU ran it."""
    init = jax.jit(trainer.init)
    return stack_states([init(jax.random.PRNGKey(lane.cfg.train.seed), task_index[i])
                         for i, lane in enumerate(lanes)])


def lane_state(states: TrainingState, i: int) -> TrainingState:
    """Lane i of stacked states, as host (numpy) arrays: one transfer and no compiles (slicing
    each device array would compile a small program per leaf shape, minutes on a CPU)."""
    return jax.tree.map(lambda x: np.asarray(x)[i, ...], states)  # [i, ...]: 0-d arrays, not numpy scalars


def stack_states(states: list[TrainingState]) -> TrainingState:
    """The lanes' states stacked on a new leading axis, on the default device."""
    return jax.tree.map(lambda *xs: jnp.asarray(np.stack([np.asarray(x) for x in xs])), *states)


def restore_lanes(lanes: list[Lane], run_dir: Path, fresh: TrainingState) -> TrainingState:
    """Every lane's latest checkpoint, stacked; `fresh` (init_lanes') gives the structure and
    each lane's task index (a lane may have been trained alone, as task 0 of its own env).
    CheckpointError where a lane has none, or the lanes stand at different updates."""
    managers = [checkpoint.CheckpointManager(run_dir / lane.name, resume_dir=run_dir) for lane in lanes]
    missing = [lane.name for lane, manager in zip(lanes, managers) if manager.latest_step() is None]
    if missing:
        raise checkpoint.CheckpointError(
            f"lanes {', '.join(missing)} of {run_dir} have no checkpoint while the others have: continue "
            "each alone (python -m a1_brax.train --resume <run_dir>/<lane>)")
    restored = []
    fresh = jax.device_get(fresh)
    for i, (lane, manager) in enumerate(zip(lanes, managers)):
        template = lane_state(fresh, i)
        ts = restore_for_resume(manager, template, run_dir / lane.name, lane.cfg)
        info = {**ts.env_state.info, "task": template.env_state.info["task"]}
        restored.append(ts.replace(env_state=ts.env_state.replace(info=info)))
    updates = {lane.name: int(ts.update) for lane, ts in zip(lanes, restored)}
    if len(set(updates.values())) > 1:
        raise checkpoint.CheckpointError(
            f"the lanes of {run_dir} stand at different updates {updates}: continue each alone "
            "(python -m a1_brax.train --resume <run_dir>/<lane>)")
    return stack_states(restored)


def _fields(lanes: list[Lane], metrics: dict) -> str:
    """A batch's progress fields: each lane's at the chunk's last update (metrics (L, n))."""
    parts = [f"{len(lanes)} lanes"]
    for i, lane in enumerate(lanes):
        last = lambda key: float(metrics[key][i][-1])
        parts.append(f"{lane.name}: len {last('episode/length'):6.0f} ret {last('episode/return'):7.1f} "
                     f"v {last('velocity/tracked'):+.2f}")
    return " | ".join(parts)


def run_batch(lanes: list[Lane], run_dir: Path, resume: bool = False, time_limit: float = 0.0,
              quiet: bool = False) -> TrainingState:
    """Trains the lanes to `train.num_updates` in `run_dir`, in chunks of `train.updates_per_call`:
    metrics per lane, checkpoints of every lane every `train.checkpoint_every` updates, at the
    end, and when `time_limit` (s since the call, 0: none) would be passed by one more chunk and
    its checkpoints (as long as the last), where it stops (continue with `resume`). Returns the
    stacked states."""
    if time_limit < 0:
        raise ConfigError(f"--time-limit {time_limit}: give seconds > 0, or 0 for none")
    start = time.time()
    run_dir = Path(run_dir)
    for lane in lanes:
        check_run(run_dir / lane.name, resume)
    trainer, task_index = make_batch_trainer(lanes)
    with _writing_lanes(run_dir, lanes, resume):
        states = init_lanes(trainer, lanes, task_index)
        managers = [checkpoint.CheckpointManager(run_dir / lane.name, keep=lane.cfg.train.keep_checkpoints,
                                                 resume_dir=run_dir) for lane in lanes]
        restore = resume and any(manager.latest_step() is not None for manager in managers)
        if resume and not restore and not quiet:  # as runs.has_checkpoint
            print(f"{run_dir} has no checkpoint yet (stopped before its first): starting its lanes again "
                  f"from update 0 with their {checkpoint.CONFIG_FILE}", flush=True)
        if restore:
            states = restore_lanes(lanes, run_dir, states)
            for lane in lanes:  # the --set values: a later --resume keeps them
                if lane.cfg != checkpoint.read_config(run_dir / lane.name):
                    checkpoint.write_config(run_dir / lane.name, lane.cfg)
            if not quiet:
                print(f"resumed {len(lanes)} lanes of {run_dir} at update {int(states.update[0])}", flush=True)
        else:
            lanes_doc = [{"name": lane.name, "task": lane.cfg.task.name, "seed": lane.cfg.train.seed} for lane in lanes]
            runfiles.atomic_write(run_dir / LANES_FILE, json.dumps(lanes_doc, indent=2) + "\n")
            for lane in lanes:
                checkpoint.write_config(run_dir / lane.name, lane.cfg)
        for lane in lanes:
            record_start(run_dir / lane.name, int(states.update[0]), resume)

        cfg = lanes[0].cfg
        loggers = [MetricsLogger(run_dir / lane.name, cfg.steps_per_update) for lane in lanes]

        def log(first_update, metrics, **times):  # metrics (L, n): each lane's to its own run
            for i, logger in enumerate(loggers):
                logger.log_chunk(first_update, {k: v[i] for k, v in metrics.items()}, **times)

        def save(states):
            host = jax.device_get(states)  # one transfer for every lane
            for i, (lane, manager) in enumerate(zip(lanes, managers)):
                try:
                    manager.save(lane_state(host, i), lane.cfg)
                except checkpoint.CheckpointError as err:
                    if i == 0:  # no lane has saved this update: the message says how to continue
                        raise
                    raise checkpoint.CheckpointError(
                        f"saving checkpoint {int(host.update[i])} of lane {lane.name} failed "
                        f"({short_reason(err.__cause__ or err)}) after lanes {', '.join(l.name for l in lanes[:i])} "
                        "had saved theirs: the lanes now stand at different updates, each with its previous "
                        f"checkpoints kept; fix that, then continue each lane alone (python -m a1_brax.train "
                        f"--resume {run_dir}/<lane>)") from err

        run_chunk = jax.jit(lambda s, n: jax.vmap(lambda ts: trainer.run(ts, n))(s),
                            static_argnums=1, donate_argnums=0)
        left = max(time_limit - (time.time() - start), 1e-3) if time_limit > 0 else 0.0  # setup counts
        try:
            return run_in_chunks(cfg, run_chunk, states, cfg.train.num_updates, save, log,
                                 None if quiet else lambda metrics: _fields(lanes, metrics), left,
                                 steps_per_update=len(lanes) * cfg.steps_per_update)
        finally:
            for logger in loggers:
                logger.close()


@contextlib.contextmanager
def _writing_lanes(run_dir: Path, lanes: list[Lane], resume: bool):
    """The block run with the batch's directory and every lane's (a run of its own) locked
    (`runs.writing_run`)."""
    with contextlib.ExitStack() as locks:
        locks.enter_context(runfiles.RunLock(run_dir))
        for lane in lanes:
            locks.enter_context(writing_run(run_dir / lane.name, resume))
        yield


def read_lanes(run_dir: Path, overrides: dict[str, str]) -> list[Lane]:
    """The lanes of the batch in `run_dir`, each with its saved config and the overrides."""
    path = Path(run_dir) / LANES_FILE
    if not path.is_file():
        raise checkpoint.CheckpointError(checkpoint.missing_start_file(run_dir, LANES_FILE, "a batch run"))
    try:
        names = [entry["name"] for entry in json.loads(path.read_text())]
    except (ValueError, KeyError, TypeError) as err:
        raise checkpoint.CheckpointError(f"{path} is unreadable: {err}") from err
    lanes = [Lane(name, with_overrides(checkpoint.read_config(Path(run_dir) / name), overrides)) for name in names]
    check_lanes(lanes)
    return lanes


@cli
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description="Train several tasks and seeds as the lanes of one program.")
    parser.add_argument("--tasks", nargs="+", default=None,
                        help=f"of: {', '.join(available_tasks())} (default: forward)")
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="default: 0")
    parser.add_argument("--time-limit", type=float, default=0.0, metavar="SECONDS",
                        help="checkpoint and stop before this many seconds have passed (0: none)")
    add_run_arguments(parser, "env.num_worlds=100")
    parser.add_argument("--version", action="version", version=f"a1_brax {__version__}")
    args = parser.parse_args(argv)
    overrides = parse_overrides(args.overrides)
    if args.resume is not None:
        given = [flag for flag, value in (("--tasks", args.tasks), ("--seeds", args.seeds),
                 ("--profile", args.profile), ("--run-dir", args.run_dir)) if value is not None]
        if given:
            raise ConfigError(f"{', '.join(given)} with --resume: a resumed batch keeps its lanes, "
                              "configs and directory (change values with --set)")
        run_dir, lanes = args.resume, read_lanes(args.resume, overrides)
    else:
        lanes = lane_configs(args.tasks or ["forward"], args.seeds or [0], overrides, args.profile)
        run_dir = args.run_dir or new_run_dir("batch")
    cfg = lanes[0].cfg
    print(start_line(run_dir, f"lanes {', '.join(lane.name for lane in lanes)}", cfg, cfg.train.num_updates,
                     "updates each"), flush=True)
    states = run_batch(lanes, Path(run_dir), resume=args.resume is not None, time_limit=args.time_limit)
    print(end_line(int(states.update[0]), cfg.train.num_updates, run_dir), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
