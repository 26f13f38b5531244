"""PPO training: the whole update (rollout, GAE, epochs, LR rule, curriculum) in one `lax.scan`.

`make_train(cfg)` returns a `Trainer` whose `init(rng)` builds the `TrainingState` and whose
`run(state, num_updates)` runs that many updates as one compiled scan; `train(rng)` is the whole
run, a pure function that can be jitted (and vmapped over seeds). The CLI (`python -m
a1_brax.train`, `make train TASK=...`) runs chunks of `train.updates_per_call` updates and logs,
checkpoints and resumes between them.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import json
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import optax
from brax.envs.base import State
from flax import struct

from a1_brax import checkpoint, losses
from a1_brax import networks as nets
from a1_brax.config import (
    Config, ConfigError, available_profiles, available_tasks, load_config, with_overrides)
from a1_brax.curriculum import curriculum_factor
from a1_brax.env import A1Env, make_env


@struct.dataclass
class TrainingState:
    """Everything a run needs to continue exactly: saved whole in every checkpoint."""

    params: dict  # {"actor", "critic", "log_std"}
    opt_state: Any  # optax state; holds the adaptive learning rate
    normalizer: nets.Normalizer
    env_state: State  # batched over worlds
    rng: jax.Array
    update: jax.Array  # () int32, updates done so far


@struct.dataclass
class Rollout:
    """One rollout, (T, N) leading axes."""

    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    mean: jax.Array
    reward: jax.Array
    value: jax.Array
    done: jax.Array
    truncation: jax.Array
    final_obs: jax.Array


def make_optimizer(cfg) -> optax.GradientTransformation:
    """Adam with global-norm clipping; the learning rate is an injected hyperparameter so that
    the KL rule can change it inside jit."""
    return optax.inject_hyperparams(
        lambda learning_rate: optax.chain(
            optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(learning_rate)
        )
    )(learning_rate=cfg.learning_rate)


def learning_rate(opt_state) -> jax.Array:
    return opt_state.hyperparams["learning_rate"]


def _set_learning_rate(opt_state, lr):
    hyper = dict(opt_state.hyperparams)
    hyper["learning_rate"] = lr
    return opt_state._replace(hyperparams=hyper)


@dataclasses.dataclass(frozen=True)
class Trainer:
    cfg: Config
    env: A1Env
    networks: nets.Networks
    optimizer: optax.GradientTransformation

    # --- setup -----------------------------------------------------------------------------
    def init(self, rng: jax.Array) -> TrainingState:
        k_params, k_env, k_next = jax.random.split(rng, 3)
        params = nets.init_params(k_params, self.networks, self.env.observation_size, self.cfg.ppo)
        mean, std = self.env.obs_normalizer()
        env_keys = jax.random.split(k_env, self.cfg.env.num_worlds)
        env_state = jax.vmap(self.env.reset)(env_keys)
        return TrainingState(
            params=params,
            opt_state=self.optimizer.init(params),
            normalizer=nets.Normalizer(mean=mean, std=std),
            env_state=env_state,
            rng=k_next,
            update=jnp.zeros((), jnp.int32),
        )

    # --- one update ------------------------------------------------------------------------
    def _rollout(self, ts: TrainingState, rng: jax.Array):
        policy = nets.make_policy(self.networks, ts.normalizer, ts.params, deterministic=False)
        step_fn = jax.vmap(self.env.step)

        def one_step(env_state, key):
            obs = env_state.obs
            action, extras = policy(obs, key)
            val = nets.value(self.networks, ts.normalizer, ts.params, obs)
            next_state = step_fn(env_state, action)
            transition = Rollout(
                obs=obs, action=action, log_prob=extras["log_prob"], mean=extras["mean"],
                reward=next_state.reward, value=val, done=next_state.done,
                truncation=next_state.info["truncation"], final_obs=next_state.info["final_obs"],
            )
            metrics = jax.tree.map(jnp.sum, next_state.metrics)
            return next_state, (transition, metrics)

        keys = jax.random.split(rng, self.cfg.train.rollout_steps)
        env_state, (rollout, metrics) = jax.lax.scan(one_step, ts.env_state, keys)
        return env_state, rollout, jax.tree.map(jnp.sum, metrics)

    def _advantages(self, ts: TrainingState, env_state: State, rollout: Rollout):
        ppo = self.cfg.ppo
        value_fn = functools.partial(nets.value, self.networks, ts.normalizer, ts.params)
        last_value = value_fn(env_state.obs)
        following = jnp.concatenate([rollout.value[1:], last_value[None]], axis=0)
        next_values = jnp.where(rollout.truncation > 0, value_fn(rollout.final_obs), following)
        terminations = rollout.done * (1.0 - rollout.truncation)
        return losses.compute_gae(
            rollout.reward, rollout.value, next_values, terminations, rollout.done,
            ppo.gamma, ppo.gae_lambda,
        )

    def _learn(self, ts: TrainingState, batch: losses.Batch, rng: jax.Array):
        ppo = self.cfg.ppo
        old_log_std = ts.params["log_std"]
        grad_fn = jax.grad(losses.compute_ppo_loss, has_aux=True)

        def minibatch_step(carry, mb: losses.Batch):
            params, opt_state = carry
            # Eq. (1): the KL between the rollout policy and the current one sets the LR.
            mean, log_std = nets.action_distribution(self.networks, ts.normalizer, params, mb.obs)
            kl = jnp.mean(losses.diagonal_gaussian_kl(mb.old_mean, old_log_std, mean, log_std))
            lr = losses.adapt_learning_rate(learning_rate(opt_state), kl, ppo)
            opt_state = _set_learning_rate(opt_state, lr)
            grads, metrics = grad_fn(params, old_log_std, self.networks, ts.normalizer, mb, ppo)
            updates, opt_state = self.optimizer.update(grads, opt_state, params)
            params = optax.apply_updates(params, updates)
            metrics = {**metrics, "ppo/kl": kl, "ppo/grad_norm": optax.global_norm(grads)}
            return (params, opt_state), metrics

        def epoch(carry, key):
            size = batch.advantage.shape[0]
            perm = jax.random.permutation(key, size)
            shaped = jax.tree.map(
                lambda x: x[perm].reshape((ppo.num_minibatches, -1) + x.shape[1:]), batch)
            return jax.lax.scan(minibatch_step, carry, shaped)

        keys = jax.random.split(rng, ppo.num_epochs)
        (params, opt_state), metrics = jax.lax.scan(epoch, (ts.params, ts.opt_state), keys)
        metrics = jax.tree.map(jnp.mean, metrics)
        metrics["ppo/learning_rate"] = learning_rate(opt_state)  # the LR after the update
        return params, opt_state, metrics

    def update(self, ts: TrainingState) -> tuple[TrainingState, dict]:
        """One PPO update: set k_c, roll out, GAE, epochs of minibatch steps."""
        rng, k_roll, k_learn = jax.random.split(ts.rng, 3)
        k_c = curriculum_factor(ts.update, self.cfg.train.num_updates, self.cfg.curriculum)
        env_state = self.env.with_curriculum(ts.env_state, k_c)
        env_state, rollout, step_metrics = self._rollout(ts.replace(env_state=env_state), k_roll)
        advantages, targets = self._advantages(ts, env_state, rollout)
        flat = lambda x: x.reshape((-1,) + x.shape[2:])
        batch = losses.Batch(
            obs=flat(rollout.obs), action=flat(rollout.action), log_prob=flat(rollout.log_prob),
            old_mean=flat(rollout.mean), advantage=flat(advantages), target_value=flat(targets))
        params, opt_state, learn_metrics = self._learn(ts, batch, k_learn)
        metrics = {**learn_metrics, **self._summarize(step_metrics, rollout, k_c)}
        new_ts = ts.replace(params=params, opt_state=opt_state, env_state=env_state, rng=rng,
                            update=ts.update + 1)
        return new_ts, metrics

    def _summarize(self, sums: dict, rollout: Rollout, k_c) -> dict:
        steps = rollout.reward.size
        episodes = sums["episode/done"]
        per_episode = lambda key: sums[key] / jnp.maximum(episodes, 1.0)
        out = {f"{k}": v / steps for k, v in sums.items() if k.startswith(("reward/", "velocity/"))}
        out.update({
            "episode/count": episodes,
            "episode/return": per_episode("episode/return"),
            "episode/length": per_episode("episode/length"),
            "episode/fall_rate": per_episode("episode/fell"),
            "rollout/reward": jnp.mean(rollout.reward),
            "curriculum/k_c": k_c,
        })
        return out

    # --- many updates ----------------------------------------------------------------------
    def run(self, ts: TrainingState, num_updates: int) -> tuple[TrainingState, dict]:
        """`num_updates` updates in one `lax.scan`; metrics stacked per update."""
        return jax.lax.scan(lambda s, _: self.update(s), ts, None, length=num_updates)

    def train(self, rng: jax.Array) -> tuple[TrainingState, dict]:
        """The whole run (`train.num_updates`) as one pure function of the seed."""
        return self.run(self.init(rng), self.cfg.train.num_updates)


def make_train(cfg: Config) -> Trainer:
    env = make_env(cfg)
    return Trainer(cfg=cfg, env=env, networks=nets.make_networks(env.action_size, cfg.ppo),
                   optimizer=make_optimizer(cfg.ppo))


# --- CLI ------------------------------------------------------------------------------------
def _format_eta(seconds: float) -> str:
    seconds = int(max(seconds, 0))
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else f"{seconds // 60}m{seconds % 60:02d}s"


def _progress_line(update: int, total: int, elapsed: float, done_here: int, rate: float, m: dict) -> str:
    eta = (total - update) * elapsed / max(done_here, 1)
    return (f"[{update:>5}/{total}] {100 * update / total:5.1f}% eta {_format_eta(eta)} | "
            f"{rate / 1e3:7.1f}k steps/s | return {m['episode/return']:8.2f} | "
            f"len {m['episode/length']:7.1f} | fall {m['episode/fall_rate']:.2f} | "
            f"v {m['velocity/tracked']:+.2f} | k_c {m['curriculum/k_c']:.2f} | "
            f"lr {m['ppo/learning_rate']:.1e} | kl {m['ppo/kl']:.4f}")


def parse_overrides(pairs: list[str]) -> dict[str, str]:
    overrides = {}
    for pair in pairs:
        if "=" not in pair:
            raise ConfigError(f"--set expects key=value, got '{pair}'")
        key, value = pair.split("=", 1)
        overrides[key.strip()] = value.strip()
    return overrides


def run_training(cfg: Config, run_dir: Path, resume: bool = False, quiet: bool = False) -> TrainingState:
    """Trains `cfg` in `run_dir`, resuming from its latest checkpoint if `resume`."""
    from a1_brax.logger import MetricsLogger

    trainer = make_train(cfg)
    manager = checkpoint.CheckpointManager(run_dir, keep=cfg.train.keep_checkpoints)
    ts = jax.jit(trainer.init)(jax.random.PRNGKey(cfg.train.seed))
    if resume:
        ts = manager.restore_latest(ts)
        print(f"resumed {run_dir} at update {int(ts.update)}", flush=True)
    else:
        checkpoint.write_config(run_dir, cfg)
    total = cfg.train.num_updates
    chunk = cfg.train.updates_per_call
    run_chunk = jax.jit(trainer.run, static_argnums=1, donate_argnums=0)
    logger = MetricsLogger(run_dir)
    steps_per_update = cfg.env.num_worlds * cfg.train.rollout_steps
    start = time.time()
    done_at_start = int(ts.update)
    while int(ts.update) < total:
        n = min(chunk, total - int(ts.update))
        t0 = time.time()
        ts, metrics = run_chunk(ts, n)
        metrics = jax.device_get(metrics)
        dt = time.time() - t0
        update = int(ts.update)
        logger.log_chunk(update - n, metrics, wall_time=time.time() - start,
                         steps_per_update=steps_per_update, chunk_seconds=dt)
        last = {k: float(v[-1]) for k, v in metrics.items()}
        if not quiet:
            print(_progress_line(update, total, time.time() - start, update - done_at_start,
                                 n * steps_per_update / dt, last), flush=True)
        if update % cfg.train.checkpoint_every == 0 or update == total:
            manager.save(ts, cfg)
    logger.close()
    return ts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Train the A1 on one of the paper's tasks with PPO.")
    parser.add_argument("--task", default="forward", help=f"one of: {', '.join(available_tasks())}")
    parser.add_argument("--profile", default=None, help=f"one of: {', '.join(available_profiles())}")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set env.num_worlds=4096")
    parser.add_argument("--run-dir", type=Path, default=None, help="default: runs/<task>-<time>")
    parser.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                        help="continue the run in RUN_DIR from its latest checkpoint")
    args = parser.parse_args(argv)
    try:
        if args.resume is not None:
            cfg = with_overrides(checkpoint.read_config(args.resume), parse_overrides(args.overrides))
            run_dir = args.resume
        else:
            cfg = load_config(args.task, parse_overrides(args.overrides), args.profile)
            stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
            run_dir = args.run_dir or Path("runs") / f"{cfg.task.name}-{stamp}"
    except (ConfigError, checkpoint.CheckpointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"run dir {run_dir} | task {cfg.task.name} | {cfg.env.num_worlds} worlds x "
          f"{cfg.train.rollout_steps} steps x {cfg.train.num_updates} updates | {jax.devices()[0]}",
          flush=True)
    try:
        run_training(cfg, run_dir, resume=args.resume is not None)
    except checkpoint.CheckpointError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"done: {run_dir}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
