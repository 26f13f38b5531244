"""The training CLI (`a1-train`, `python -m a1_brax.train`, `make train TASK=...`): one PPO run.

`run_training(cfg, run_dir)` builds the trainer (trainer.py) and drives it with the run machinery
(runs.py): chunks of `train.updates_per_call` updates, logged, checkpointed and resumable.
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax

from a1_brax import __version__, checkpoint, resources
from a1_brax.cli_errors import ArgumentParser, cli
from a1_brax.config import Config, ConfigError, available_tasks
from a1_brax.logger import MetricsLogger
from a1_brax.runs import (
    add_run_arguments, check_run, config_and_run_dir, end_line, last_values, record_start, resumed_state,
    run_in_chunks, start_line, warm_start, writing_run)
from a1_brax.trainer import TrainingState, make_train


def _fields(m: dict) -> str:
    """A PPO run's progress fields, from the chunk's last update."""
    return (f"return {m['episode/return']:8.2f} | len {m['episode/length']:7.1f} | "
            f"fall {m['episode/fall_rate']:.2f} | v {m['velocity/tracked']:+.2f} | k_c {m['curriculum/k_c']:.2f} | "
            f"lr {m['ppo/learning_rate']:.1e} (steps' mean {m['ppo/learning_rate_used']:.1e}) | "
            f"kl {m['ppo/kl']:.4f}")


def run_training(cfg: Config, run_dir: Path, resume: bool = False, quiet: bool = False) -> TrainingState:
    """Trains `cfg` in `run_dir`, resuming from its latest checkpoint if `resume`.

    With several processes (jax.distributed) every process runs this; only process 0 writes
    the config and the metrics, holds the run's lock and prints, while all take part in the
    (collective) checkpoints. A resume of a run without a checkpoint starts it again from
    update 0 (`runs.has_checkpoint`).
    """
    run_dir = Path(run_dir)
    check_run(run_dir, resume)
    init_policy = resources.policy_path(cfg.train.init_policy) if cfg.train.init_policy else None
    if not resume and init_policy is not None and not init_policy.is_file():
        raise checkpoint.CheckpointError(f"train.init_policy: no policy file at {cfg.train.init_policy}")
    trainer = make_train(cfg)
    main_process = jax.process_index() == 0
    quiet = quiet or not main_process
    with writing_run(run_dir, resume, hold=main_process):
        manager = checkpoint.CheckpointManager(run_dir, keep=cfg.train.keep_checkpoints)
        ts = trainer.place(jax.jit(trainer.init)(jax.random.PRNGKey(cfg.train.seed)))
        if not quiet and trainer.num_devices > 1:
            print(f"data parallel: {cfg.env.num_worlds // trainer.num_devices} worlds on each of "
                  f"{trainer.num_devices} devices ({jax.process_count()} process(es))", flush=True)
        # Restored with the template's shardings; place() moves only what orbax did not.
        restored = resumed_state(manager, run_dir, cfg, ts, resume, quiet, write=main_process)
        if restored is not None:
            ts = trainer.place(restored)
        else:
            if init_policy is not None:
                ts = warm_start(trainer, ts, init_policy)
                if not quiet:
                    print(f"warm start: actor and log-std from {init_policy}", flush=True)
            if main_process:
                checkpoint.write_config(run_dir, cfg)
        if main_process:
            record_start(run_dir, int(ts.update), resume)
        logger = MetricsLogger(run_dir, cfg.steps_per_update) if main_process else None
        try:
            ts = run_in_chunks(cfg, jax.jit(trainer.run, static_argnums=1, donate_argnums=0), ts,
                               cfg.train.num_updates, save=lambda state: manager.save(state, cfg),
                               log=None if logger is None else logger.log_chunk,
                               progress=None if quiet else lambda metrics: _fields(last_values(metrics)))
        finally:
            if logger is not None:
                logger.close()
    return ts


@cli
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description="Train the A1 on one of the paper's tasks with PPO.")
    parser.add_argument("--task", default=None, help=f"one of: {', '.join(available_tasks())} (default: forward)")
    add_run_arguments(parser, "env.num_worlds=4096")
    parser.add_argument("--version", action="version", version=f"a1_brax {__version__}")
    args = parser.parse_args(argv)
    if args.resume is not None and args.task is not None:
        raise ConfigError("--task with --resume: a resumed run keeps its task")
    cfg, run_dir = config_and_run_dir(args, args.task or "forward")
    print(start_line(run_dir, f"task {cfg.task.name}", cfg, cfg.train.num_updates), flush=True)
    ts = run_training(cfg, run_dir, resume=args.resume is not None)
    print(end_line(int(ts.update), cfg.train.num_updates, run_dir), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
