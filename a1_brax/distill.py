"""Policy distillation: the paper's specialists taught to one omni student with DAgger.

The paper's future work is "a single agent which can move with arbitrary linear and angular
velocities". PPO on `omni` from scratch learns slowly (docs/RESULTS.md); the specialists already
walk. Here each world's omni command goes to the specialist whose own task issues it (the first
of `distill.teachers` that does: `serves`), which sees the observation its task would give (the
student's first 49 entries, plus V^ for the speed task). The student, an omni policy, is trained
to output that teacher's mean action (masked mean-squared error over the 12 actions) on the
states it visits itself (DAgger, Ross et al. 2011): at iteration i the executed action is the
teacher's with probability beta = 1 - i / teacher_iterations, else the student's; commands no
teacher issues are executed by the student and not supervised. k_c = 1 throughout (full
randomisation and pushes, the teachers' and the evaluation's setting).

The whole iteration (rollout of `train.rollout_steps` x `env.num_worlds`, then `distill.num_epochs`
x `distill.num_minibatches` Adam steps) is one jitted function, `updates_per_call` of them one
`lax.scan`. A run directory is a training run's (config.json, metrics.jsonl, checkpoints/ with
the whole `DistillState`, policy.msgpack, policies/<n>.msgpack), so `--resume`, `a1_brax.eval`,
`navigate`, `export` and `train.init_policy` (PPO fine-tuning) all take it. The student's log-std
is the teachers' mean log-std, not trained. One device.

    a1-distill --profile distill --run-dir runs/omni-distill    (or python -m a1_brax.distill ...)
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax.envs.base import State
from flax import struct

from a1_brax import __version__, checkpoint, resources, tasks
from a1_brax import networks as nets
from a1_brax.cli_errors import ArgumentParser, cli
from a1_brax.config import Config, ConfigError, TaskConfig, check_minibatches
from a1_brax.env import A1Env, make_env
from a1_brax.logger import MetricsLogger
from a1_brax.runs import (
    add_run_arguments, check_run, config_and_run_dir, end_line, last_values, record_start, resumed_state,
    run_in_chunks, start_line, writing_run)

BASE_OBS = 49  # the observation every task shares; the command's entries follow it
# What teacher and student must agree on for one's actions to mean the same to the other.
INTERFACE_KEYS = ("ctrl_dt", "sim_dt", "kp", "kd", "action_scale")
COMMAND_TOLERANCE = 1e-5  # |command - the teacher's command| below which the teacher serves it


@dataclasses.dataclass(frozen=True)
class Teacher:
    """One specialist: its task (which commands it serves), network and normaliser."""

    task: TaskConfig
    networks: nets.Networks
    params: dict  # {"actor", "log_std"}
    normalizer: nets.Normalizer


@struct.dataclass
class DistillState:
    """Everything a distillation run needs to continue exactly (saved whole in checkpoints)."""

    params: dict  # the student's {"actor", "log_std"}
    opt_state: Any
    normalizer: nets.Normalizer
    env_state: State
    rng: jax.Array
    update: jax.Array  # () int32, iterations done


def load_teachers(cfg: Config) -> tuple[Teacher, ...]:
    """The `distill.teachers` policies, checked against the student's config."""
    if not cfg.distill.teachers:
        raise ConfigError("config key 'distill.teachers' is empty: list the specialists' policy files, e.g. "
                          "--set \"distill.teachers=['policies/forward_speed.msgpack', 'policies/backward.msgpack']\"")
    teachers = []
    for path in cfg.distill.teachers:
        found = resources.policy_path(path)  # the default teachers are the shipped policies/...
        if not found.is_file():
            raise checkpoint.CheckpointError(f"distill.teachers: no policy file at {path}")
        t_cfg, params, normalizer, _ = checkpoint.load_policy(found)
        if t_cfg.task.kind == "omni":
            raise ConfigError(f"distill.teachers: {path} is an omni policy; teachers are paper-task specialists")
        for key in INTERFACE_KEYS:
            mine, theirs = getattr(cfg.env, key), getattr(t_cfg.env, key)
            if mine != theirs:
                raise ConfigError(f"distill.teachers: {path} was trained with env.{key} = {theirs!r}, the "
                                  f"student has {mine!r}; set --set env.{key}={theirs!r}")
        obs_size = BASE_OBS + tasks.command_obs_size(t_cfg.task)
        if np.shape(normalizer.mean) != (obs_size,):
            raise ConfigError(f"distill.teachers: {path} takes {np.shape(normalizer.mean)[0]} observations, "
                              f"its task {t_cfg.task.name} gives {obs_size}")
        teachers.append(Teacher(task=t_cfg.task, networks=nets.make_networks(12, t_cfg.ppo),
                                params=jax.tree.map(jnp.asarray, params),
                                normalizer=jax.tree.map(jnp.asarray, normalizer)))
    return tuple(teachers)


def teacher_command(task: TaskConfig, command: jax.Array) -> jax.Array:
    """(...,) the teacher task's own scalar command for the omni `command` (..., 3): V^ = D V_x^
    for `speed`, else the task's fixed V^ or W^."""
    if task.kind == "speed":
        return task.direction * command[..., 0]
    return jnp.full(command.shape[:-1], task.desired_speed, jnp.float32)


def serves(task: TaskConfig, command: jax.Array) -> jax.Array:
    """(...,) bool: the omni `command` (..., 3) is one the teacher's task issues (its
    `command_vector`), V^ within `speed_range` for the speed task."""
    own = teacher_command(task, command)
    match = jnp.all(jnp.abs(tasks.command_vector(task, own) - command) < COMMAND_TOLERANCE, axis=-1)
    if task.kind == "speed":
        low, high = task.speed_range
        match &= (own >= low - COMMAND_TOLERANCE) & (own <= high + COMMAND_TOLERANCE)
    return match


def teacher_index(teachers: tuple[Teacher, ...], command: jax.Array) -> jax.Array:
    """(...,) int32 index of the first teacher serving each command, -1 where none does."""
    index = jnp.full(command.shape[:-1], -1, jnp.int32)
    for k in reversed(range(len(teachers))):
        index = jnp.where(serves(teachers[k].task, command), k, index)
    return index


def teacher_observation(task: TaskConfig, obs: jax.Array, command: jax.Array) -> jax.Array:
    """(..., 49 + command_obs_size(task)) what the teacher's own task would observe."""
    own = tasks.command_observation(task, teacher_command(task, command))
    return jnp.concatenate([obs[..., :BASE_OBS], own], axis=-1)


def teacher_actions(teachers: tuple[Teacher, ...], obs: jax.Array, command: jax.Array):
    """(mean action (..., 12) of each command's teacher (zeros where none), index (...,))."""
    index = teacher_index(teachers, command)
    action = jnp.zeros(obs.shape[:-1] + (12,))
    for k, t in enumerate(teachers):
        mean, _ = nets.action_distribution(t.networks, t.normalizer, t.params,
                                           teacher_observation(t.task, obs, command))
        action = jnp.where((index == k)[..., None], mean, action)
    return action, index


def imitation_loss(student_mean: jax.Array, teacher_mean: jax.Array, mask: jax.Array) -> jax.Array:
    """() mean over the supervised samples (mask (B,) in {0, 1}) of the mean squared action
    difference (B, 12)."""
    per_sample = jnp.mean(jnp.square(student_mean - teacher_mean), axis=-1)
    return jnp.sum(mask * per_sample) / jnp.maximum(jnp.sum(mask), 1.0)


def teacher_probability(iteration: jax.Array, teacher_iterations: int) -> jax.Array:
    """() beta, DAgger's share of teacher actions: 1 - i / teacher_iterations, floored at 0."""
    if teacher_iterations == 0:
        return jnp.zeros(())
    return jnp.clip(1.0 - iteration / teacher_iterations, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class Distiller:
    """The student's env, networks and optimiser and the teachers; `init`, `update`, `run` are
    pure (jit them), as `trainer.Trainer`'s are."""

    cfg: Config
    env: A1Env
    teachers: tuple[Teacher, ...]
    networks: nets.Networks
    optimizer: optax.GradientTransformation

    def init(self, rng: jax.Array) -> DistillState:
        k_params, k_env, k_next = jax.random.split(rng, 3)
        params = nets.init_params(k_params, self.networks, self.env.observation_size, self.cfg.ppo)
        log_std = jnp.mean(jnp.stack([t.params["log_std"] for t in self.teachers]), axis=0)
        params = {"actor": params["actor"], "log_std": log_std}
        mean, std = self.env.obs_normalizer()
        env_state = jax.vmap(self.env.reset)(jax.random.split(k_env, self.cfg.env.num_worlds))
        return DistillState(params=params, opt_state=self.optimizer.init(params["actor"]),
                            normalizer=nets.Normalizer(mean=mean, std=std), env_state=env_state,
                            rng=k_next, update=jnp.zeros((), jnp.int32))

    def _student_mean(self, actor, normalizer, obs):
        return self.networks.actor.apply(actor, normalizer(obs))

    def _rollout(self, ds: DistillState, rng: jax.Array, beta: jax.Array):
        step_fn = jax.vmap(self.env.step)

        def one_step(env_state, key):
            obs, command = env_state.obs, env_state.info["command"]
            taught, index = teacher_actions(self.teachers, obs, command)
            student = self._student_mean(ds.params["actor"], ds.normalizer, obs)
            use_teacher = (jax.random.uniform(key, index.shape) < beta) & (index >= 0)
            next_state = step_fn(env_state, jnp.where(use_teacher[:, None], taught, student))
            sample = {"obs": obs, "teacher": taught, "mask": (index >= 0).astype(jnp.float32)}
            return next_state, (sample, jax.tree.map(jnp.sum, next_state.metrics))

        keys = jax.random.split(rng, self.cfg.train.rollout_steps)
        env_state, (samples, metrics) = jax.lax.scan(one_step, ds.env_state, keys)
        return env_state, samples, jax.tree.map(jnp.sum, metrics)

    def _learn(self, ds: DistillState, samples: dict, rng: jax.Array):
        d = self.cfg.distill
        flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), samples)
        size = flat["mask"].shape[0]

        def loss_fn(actor, mb):
            return imitation_loss(self._student_mean(actor, ds.normalizer, mb["obs"]), mb["teacher"], mb["mask"])

        def minibatch_step(carry, mb):
            actor, opt_state = carry
            loss, grads = jax.value_and_grad(loss_fn)(actor, mb)
            updates, opt_state = self.optimizer.update(grads, opt_state, actor)
            return (optax.apply_updates(actor, updates), opt_state), loss

        def epoch(carry, key):
            idx = jax.random.permutation(key, size).reshape(d.num_minibatches, -1)
            return jax.lax.scan(minibatch_step, carry, jax.tree.map(lambda x: x[idx], flat))

        (actor, opt_state), losses = jax.lax.scan(
            epoch, (ds.params["actor"], ds.opt_state), jax.random.split(rng, d.num_epochs))
        return actor, opt_state, losses

    def update(self, ds: DistillState) -> tuple[DistillState, dict]:
        """One DAgger iteration: roll out (mixture beta), then the supervised epochs."""
        rng, k_roll, k_learn = jax.random.split(ds.rng, 3)
        beta = teacher_probability(ds.update, self.cfg.distill.teacher_iterations)
        env_state, samples, sums = self._rollout(ds, k_roll, beta)
        actor, opt_state, losses = self._learn(ds, samples, k_learn)
        steps = samples["mask"].size
        episodes = jnp.maximum(sums["episode/done"], 1.0)
        metrics = {k: v / steps for k, v in sums.items() if k.startswith(("reward/", "velocity/"))}
        metrics.update({
            "distill/loss": losses[-1].mean(),  # the last epoch's
            "distill/loss_first_epoch": losses[0].mean(),
            "distill/teacher_probability": beta,
            "distill/supervised_fraction": jnp.mean(samples["mask"]),
            "episode/count": sums["episode/done"],
            "episode/return": sums["episode/return"] / episodes,
            "episode/length": sums["episode/length"] / episodes,
            "episode/fall_rate": sums["episode/fell"] / episodes,
        })
        ds = ds.replace(params={**ds.params, "actor": actor}, opt_state=opt_state,
                        env_state=env_state, rng=rng, update=ds.update + 1)
        return ds, metrics

    def run(self, ds: DistillState, num_iterations: int) -> tuple[DistillState, dict]:
        """`num_iterations` iterations in one `lax.scan`; metrics stacked per iteration."""
        return jax.lax.scan(lambda c, _: self.update(c), ds, None, length=num_iterations)


def make_distiller(cfg: Config) -> Distiller:
    if cfg.task.kind != "omni":
        raise ConfigError(f"distillation trains an omni student: task.kind must be 'omni', got {cfg.task.kind!r}")
    check_minibatches(cfg, "distill.num_minibatches")
    teachers = load_teachers(cfg)  # before the env: a bad teacher is named at once
    optimizer = optax.chain(optax.clip_by_global_norm(cfg.ppo.max_grad_norm), optax.adam(cfg.distill.learning_rate))
    return Distiller(cfg=cfg, env=make_env(cfg), teachers=teachers,
                     networks=nets.make_networks(12, cfg.ppo), optimizer=optimizer)


def run_distillation(cfg: Config, run_dir: Path, resume: bool = False, quiet: bool = False) -> DistillState:
    """Distils into `run_dir` (a training run's layout), resuming from its latest checkpoint (a
    run without one starts again from iteration 0, as `runs.has_checkpoint` says)."""
    run_dir = Path(run_dir)
    check_run(run_dir, resume)
    distiller = make_distiller(cfg)
    with writing_run(run_dir, resume):
        manager = checkpoint.CheckpointManager(run_dir, keep=cfg.train.keep_checkpoints)
        ds = jax.jit(distiller.init)(jax.random.PRNGKey(cfg.train.seed))
        restored = resumed_state(manager, run_dir, cfg, ds, resume, quiet, what="iteration", state_of=lambda c:
                                 jax.eval_shape(make_distiller(c).init, jax.random.PRNGKey(0)))
        if restored is None:
            checkpoint.write_config(run_dir, cfg)
        ds = ds if restored is None else restored
        record_start(run_dir, int(ds.update), resume)

        def fields(metrics):
            m = last_values(metrics)
            return (f"loss {m['distill/loss']:.4f} | beta {m['distill/teacher_probability']:.2f} | "
                    f"len {m['episode/length']:6.1f} | fall {m['episode/fall_rate']:.2f} | "
                    f"err vx {m['velocity/error_vx']:.2f} wz {m['velocity/error_wz']:.2f}")

        run_chunk = jax.jit(distiller.run, static_argnums=1, donate_argnums=0)
        logger = MetricsLogger(run_dir, cfg.steps_per_update)
        try:
            return run_in_chunks(cfg, run_chunk, ds, cfg.distill.iterations, save=lambda state: manager.save(state, cfg),
                                 log=logger.log_chunk, progress=None if quiet else fields)
        finally:
            logger.close()


@cli
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description="Distil the paper-task specialists into one omni policy (DAgger).")
    add_run_arguments(parser, "distill.iterations=200")
    parser.add_argument("--version", action="version", version=f"a1_brax {__version__}")
    args = parser.parse_args(argv)
    cfg, run_dir = config_and_run_dir(args, "omni", "omni-distill")
    print(start_line(run_dir, f"{len(cfg.distill.teachers)} teachers", cfg, cfg.distill.iterations, "iterations"),
          flush=True)
    ds = run_distillation(cfg, run_dir, resume=args.resume is not None)
    print(end_line(int(ds.update), cfg.distill.iterations, run_dir), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
