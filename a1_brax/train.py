"""PPO training: the whole update (rollout, GAE, epochs, LR rule, curriculum) in one `lax.scan`.

`make_train(cfg)` returns a `Trainer` whose `init(rng)` builds the `TrainingState` and whose
`run(state, num_updates)` runs that many updates as one compiled scan; `train(rng)` is the whole
run, a pure function that can be jitted (and vmapped over seeds). The CLI (`a1-train`, `python -m
a1_brax.train`, `make train TASK=...`) runs chunks of `train.updates_per_call` updates and logs,
checkpoints and resumes between them.

Data parallelism (`train.devices`): with D > 1 devices the worlds are split over a 1-D mesh
(axis `"worlds"`); `update` / `run` run under `shard_map`, each device rolling out its worlds and
computing their advantages, and the PPO epochs average gradients, advantage statistics, KL and
metrics with `pmean` / `psum`. Parameters, optimiser state, rng and update count are replicated,
the env state is sharded on its world axis. The result equals a one-device run of the same
worlds to float tolerance (the sample ordering is D-independent: `minibatch_indices`). With one
device there is no mesh and no `shard_map`: the plain single-device computation.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import functools
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax.envs.base import State
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from a1_brax import __version__, checkpoint, host, losses, resources, runfiles
from a1_brax import networks as nets
from a1_brax.cli_errors import ArgumentParser, cli, path_argument
from a1_brax.config import (
    Config, ConfigError, available_profiles, available_tasks, load_config, with_overrides)
from a1_brax.config import value as config_value
from a1_brax.curriculum import curriculum_factor
from a1_brax.env import A1Env, make_env
from a1_brax.logger import MetricsLogger, check_metrics, truncate_metrics


WORLD_AXIS = "worlds"  # the mesh axis the worlds are split over


def _shard_map(fn, mesh: Mesh, in_specs, out_specs):
    """`jax.shard_map` (jax >= 0.7), else the older `jax.experimental.shard_map`.

    Replication checking is off (`check_vma` / `check_rep` False): collectives are explicit, as
    under pmap. With it on, `jax.grad` with respect to the replicated parameters of a per-device
    loss would already sum the gradients over devices (and our `pmean` would then be wrong by a
    factor D); that the replicated outputs really are identical is tested instead
    (tests/test_parallel.py).
    """
    if hasattr(jax, "shard_map"):
        return jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)
    from jax.experimental.shard_map import shard_map  # jax < 0.7

    return shard_map(fn, mesh, in_specs, out_specs, check_rep=False)


def minibatch_indices(key: jax.Array, num_steps: int, num_worlds: int, num_minibatches: int,
                      world_offset: jax.Array | int = 0) -> jax.Array:
    """(M, B_local) indices into one device's flattened (T * n) batch, index `t * n + w`.

    The ordering, the same for any number of devices D: the worlds form groups of g consecutive
    worlds, g = M / gcd(M, T) (g = 1, one world a group, when M divides T). Each group's T * g
    samples are shuffled by `jax.random.permutation(fold_in(key, global group index))`, and
    minibatch b takes the b-th of M equal slices of every group's shuffled samples. Minibatch b
    of the run is thus the same set of samples whether the worlds sit on one device or are
    split over D (a device holds whole groups and computes only its own groups' permutations, so
    its shard of minibatch b is its groups' b-th slices); a minibatch holds the same number of
    samples of every group (stratified by world). `world_offset` is the global index of this
    device's first world (a multiple of g). Needs g | n, i.e. M | n * T.
    """
    g = num_minibatches // math.gcd(num_minibatches, num_steps)
    size = num_steps * g  # samples of a group
    groups = num_worlds // g
    group_ids = world_offset // g + jnp.arange(groups)
    perms = jax.vmap(lambda j: jax.random.permutation(jax.random.fold_in(key, j), size))(group_ids)
    t, member = perms // g, perms % g  # (groups, size): time step and world within the group
    flat = t * num_worlds + jnp.arange(groups)[:, None] * g + member
    flat = flat.reshape(groups, num_minibatches, size // num_minibatches)
    return flat.transpose(1, 0, 2).reshape(num_minibatches, -1)


@struct.dataclass
class TrainingState:
    """Everything a run needs to continue exactly: saved whole in every checkpoint."""

    params: dict  # {"actor", "critic", "log_std"}
    opt_state: Any  # optax state; holds the adaptive learning rate
    normalizer: nets.Normalizer
    env_state: State  # batched over worlds (sharded over the mesh's worlds axis)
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
    the KL rule can change it inside jit. With `critic_learning_rate > 0` the policy (actor,
    log-std) and the critic are two such optimisers, each clipped on its own gradient norm, and
    only the policy's rate is injected (the critic's is fixed)."""
    def adam(learning_rate):
        return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(learning_rate))

    policy = optax.inject_hyperparams(adam)(learning_rate=cfg.learning_rate)
    if cfg.critic_learning_rate == 0.0:
        return policy
    return optax.multi_transform({"policy": policy, "critic": adam(cfg.critic_learning_rate)}, _param_groups)


def _param_groups(params: dict) -> dict:
    return {name: jax.tree.map(lambda _: "critic" if name == "critic" else "policy", sub)
            for name, sub in params.items()}


def _policy_state(opt_state):
    """The optimiser state that holds the injected (policy) learning rate."""
    if hasattr(opt_state, "hyperparams"):
        return opt_state
    return opt_state.inner_states["policy"].inner_state  # multi_transform's MaskedState


def learning_rate(opt_state) -> jax.Array:
    """() the policy's learning rate, as the KL rule last set it."""
    return _policy_state(opt_state).hyperparams["learning_rate"]


def _set_learning_rate(opt_state, lr):
    policy = _policy_state(opt_state)
    policy = policy._replace(hyperparams={**policy.hyperparams, "learning_rate": lr})
    if hasattr(opt_state, "hyperparams"):
        return policy
    masked = opt_state.inner_states["policy"]._replace(inner_state=policy)
    return opt_state._replace(inner_states={**opt_state.inner_states, "policy": masked})


@dataclasses.dataclass(frozen=True)
class Trainer:
    cfg: Config
    env: A1Env
    networks: nets.Networks
    optimizer: optax.GradientTransformation
    # The 1-D device mesh (axis WORLD_AXIS) the worlds are split over; None: one device, no
    # shard_map and no collectives.
    mesh: Mesh | None = None

    # --- devices ---------------------------------------------------------------------------
    @property
    def num_devices(self) -> int:
        return 1 if self.mesh is None else self.mesh.size

    def _pmean(self, tree):
        return tree if self.mesh is None else jax.lax.pmean(tree, WORLD_AXIS)

    def _psum(self, tree):
        return tree if self.mesh is None else jax.lax.psum(tree, WORLD_AXIS)

    def _world_offset(self, local_worlds: int):
        """Global index of this device's first world (inside `shard_map`)."""
        return 0 if self.mesh is None else jax.lax.axis_index(WORLD_AXIS) * local_worlds

    def state_specs(self) -> TrainingState:
        """PartitionSpecs (a pytree prefix of `TrainingState`): env state split on its world
        axis, everything else replicated."""
        rep = PartitionSpec()
        return TrainingState(params=rep, opt_state=rep, normalizer=rep,
                             env_state=PartitionSpec(WORLD_AXIS), rng=rep, update=rep)

    def state_shardings(self, ts: TrainingState) -> TrainingState | None:
        """A `NamedSharding` per leaf of `ts` (None without a mesh): `state_specs`, except that
        empty leaves (MJX's unused (N, 0) fields) are replicated, as XLA lays them out anyway;
        init, update and run all return this layout, so a jitted `run` compiles once."""
        if self.mesh is None:
            return None
        replicated = NamedSharding(self.mesh, PartitionSpec())
        return jax.tree.map(
            lambda spec, sub: jax.tree.map(
                lambda x: NamedSharding(self.mesh, spec) if np.size(x) else replicated, sub),
            self.state_specs(), ts, is_leaf=lambda x: isinstance(x, PartitionSpec))

    def place(self, ts: TrainingState) -> TrainingState:
        """`ts` laid out on the mesh (e.g. a state restored or built elsewhere), or committed to
        the default device without one; no copy where it already is. A state of one layout
        throughout (init's, restore's and run's outputs all alike) keeps a jitted `run` to one
        compile: jit's cache tells committed from uncommitted arrays."""
        if self.mesh is None:
            devices = getattr(jax.tree.leaves(ts)[0], "devices", lambda: jax.devices()[:1])()
            return jax.device_put(ts, next(iter(devices)))  # where it is, committed
        return jax.device_put(ts, self.state_shardings(ts))

    def _constrain(self, ts: TrainingState) -> TrainingState:
        return ts if self.mesh is None else jax.lax.with_sharding_constraint(ts, self.state_shardings(ts))

    def _sharded(self, fn):
        """`fn(ts) -> (ts, metrics)` run per device under shard_map; without a mesh, `fn`."""
        if self.mesh is None:
            return fn
        specs = self.state_specs()
        mapped = _shard_map(fn, self.mesh, in_specs=(specs,), out_specs=(specs, PartitionSpec()))

        def run(ts):
            ts, metrics = mapped(ts)
            return self._constrain(ts), metrics

        return run

    # --- setup -----------------------------------------------------------------------------
    def init(self, rng: jax.Array, task=0) -> TrainingState:
        """A fresh run of seed key `rng`; its worlds play `env.tasks[task]` (batch.py)."""
        k_params, k_env, k_next = jax.random.split(rng, 3)
        params = nets.init_params(k_params, self.networks, self.env.observation_size, self.cfg.ppo)
        mean, std = self.env.obs_normalizer()
        env_keys = jax.random.split(k_env, self.cfg.env.num_worlds)
        env_state = jax.vmap(lambda key: self.env.reset(key, task))(env_keys)
        ts = TrainingState(
            params=params,
            opt_state=self.optimizer.init(params),
            normalizer=nets.Normalizer(mean=mean, std=std),
            env_state=env_state,
            rng=k_next,
            update=jnp.zeros((), jnp.int32),
        )
        return self._constrain(ts)  # under jit this also splits the resets over the devices

    # --- one update (per device: the worlds of this device) --------------------------------
    def _rollout(self, ts: TrainingState, rng: jax.Array):
        """T steps of this device's worlds; metrics summed over all worlds (all devices)."""
        step_fn = jax.vmap(self.env.step)
        local_worlds = ts.env_state.obs.shape[0]
        offset = self._world_offset(local_worlds)

        def one_step(carry, key):
            env_state, metric_sums = carry
            obs = env_state.obs
            # make_policy's stochastic policy, with the noise of world w drawn as row w of one
            # (all worlds, A) draw: the same actions whatever the split over devices.
            mean, log_std = nets.action_distribution(self.networks, ts.normalizer, ts.params, obs)
            noise = jax.random.normal(key, (local_worlds * self.num_devices,) + mean.shape[1:])
            if self.mesh is not None:
                noise = jax.lax.dynamic_slice_in_dim(noise, offset, local_worlds, axis=0)
            action = mean + jnp.exp(log_std) * noise
            log_prob = nets.gaussian_log_prob(action, mean, log_std)
            next_state = step_fn(env_state, action)
            transition = Rollout(
                obs=obs, action=action, log_prob=log_prob, mean=mean,
                reward=next_state.reward, value=None, done=next_state.done,
                truncation=next_state.info["truncation"], final_obs=next_state.info["final_obs"],
            )
            # Each world's metrics added into its own running sums (elementwise, fused into the
            # step) and reduced over the worlds once after the scan, not 35 reductions a step.
            metric_sums = jax.tree.map(jnp.add, metric_sums, next_state.metrics)
            return (next_state, metric_sums), transition

        keys = jax.random.split(rng, self.cfg.train.rollout_steps)
        zeros = jax.tree.map(jnp.zeros_like, ts.env_state.metrics)
        (env_state, metrics), rollout = jax.lax.scan(one_step, (ts.env_state, zeros), keys)
        # The critic does not act: its values of all T x N observations in one batched call
        # after the scan (the same numbers as one call a step, fewer and larger matmuls).
        rollout = rollout.replace(value=nets.value(self.networks, ts.normalizer, ts.params, rollout.obs))
        return env_state, rollout, self._psum(jax.tree.map(jnp.sum, metrics))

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

    def _batch(self, ts: TrainingState, env_state: State, rollout: Rollout) -> losses.Batch:
        """The flat (T * n) batch of one rollout, with its advantages and value targets."""
        advantages, targets = self._advantages(ts, env_state, rollout)
        flat = lambda x: x.reshape((-1,) + x.shape[2:])
        return losses.Batch(
            obs=flat(rollout.obs), action=flat(rollout.action), log_prob=flat(rollout.log_prob),
            old_mean=flat(rollout.mean), advantage=flat(advantages), target_value=flat(targets))

    def _learn(self, ts: TrainingState, batch: losses.Batch, rng: jax.Array):
        """`_epochs`, with its metrics averaged over the update's minibatch steps (and the
        devices), and `ppo/learning_rate`: the LR the rule left after the last step."""
        params, opt_state, per_step = self._epochs(ts, batch, rng)
        metrics = self._pmean(jax.tree.map(jnp.mean, per_step))
        metrics["ppo/learning_rate"] = learning_rate(opt_state)
        return params, opt_state, metrics

    def _epochs(self, ts: TrainingState, batch: losses.Batch, rng: jax.Array):
        """PPO epochs on this device's flat (T * n) batch, time-major; minibatches as
        `minibatch_indices` orders them, gradients, advantage statistics and KL averaged over
        the devices; from zeroed Adam moments with `ppo.adam_moments = "reset"`. Returns the
        parameters, the optimiser state and the metrics of every minibatch step,
        `(num_epochs, num_minibatches)` each: among them `ppo/kl` (the KL the
        rule saw before the step) and `ppo/learning_rate_used` (the LR the step's update used)."""
        ppo = self.cfg.ppo
        steps = self.cfg.train.rollout_steps
        local_worlds = batch.advantage.shape[0] // steps
        offset = self._world_offset(local_worlds)
        old_log_std = ts.params["log_std"]
        grad_fn = jax.grad(losses.compute_ppo_loss, has_aux=True)

        # Critic warm-up (train.critic_warmup_updates): the policy's gradient is zeroed, so Adam
        # (whose moments start at zero) leaves it exactly as it is, and the LR rule is paused.
        policy_trains = ts.update >= self.cfg.train.critic_warmup_updates

        def minibatch_step(carry, xs):
            params, opt_state = carry
            mb, adv_stats = xs
            # Eq. (1): the KL between the rollout policy and the current one sets the LR.
            mean, log_std = nets.action_distribution(self.networks, ts.normalizer, params, mb.obs)
            kl = self._pmean(jnp.mean(losses.diagonal_gaussian_kl(mb.old_mean, old_log_std, mean, log_std)))
            lr = learning_rate(opt_state)
            lr = jnp.where(policy_trains, losses.adapt_learning_rate(lr, kl, ppo), lr)
            opt_state = _set_learning_rate(opt_state, lr)
            grads, metrics = grad_fn(params, old_log_std, self.networks, ts.normalizer, mb, ppo,
                                     adv_stats)
            grads = self._pmean(grads)  # every device holds the same share of the minibatch
            keep = policy_trains.astype(jnp.float32)
            grads = {**grads, "actor": jax.tree.map(lambda g: g * keep, grads["actor"]),
                     "log_std": grads["log_std"] * keep}
            updates, opt_state = self.optimizer.update(grads, opt_state, params)
            params = optax.apply_updates(params, updates)
            metrics = {**metrics, "ppo/kl": kl, "ppo/learning_rate_used": lr,
                       "ppo/grad_norm": optax.global_norm(grads)}
            return (params, opt_state), metrics

        def epoch(carry, key):
            idx = minibatch_indices(key, steps, local_worlds, ppo.num_minibatches, offset)
            shaped = jax.tree.map(lambda x: x[idx], batch)  # (M, B_local, ...)
            # Advantage normalisation statistics of each whole minibatch (all devices' shards).
            adv = shaped.advantage
            adv_mean = self._pmean(jnp.mean(adv, axis=1))
            adv_var = self._pmean(jnp.mean(jnp.square(adv - adv_mean[:, None]), axis=1))
            return jax.lax.scan(minibatch_step, carry, (shaped, (adv_mean, jnp.sqrt(adv_var))))

        opt_state = ts.opt_state
        if ppo.adam_moments == "reset":  # fresh moments and step count; the rule's rate goes on
            opt_state = _set_learning_rate(self.optimizer.init(ts.params), learning_rate(opt_state))
        keys = jax.random.split(rng, ppo.num_epochs)
        (params, opt_state), metrics = jax.lax.scan(epoch, (ts.params, opt_state), keys)
        return params, opt_state, metrics

    def _update(self, ts: TrainingState) -> tuple[TrainingState, dict]:
        """One update on this device's worlds (inside shard_map with a mesh)."""
        rng, k_roll, k_learn = jax.random.split(ts.rng, 3)
        k_c = curriculum_factor(ts.update, self.cfg.train.num_updates, self.cfg.curriculum)
        env_state = self.env.with_curriculum(ts.env_state, k_c)
        env_state, rollout, step_metrics = self._rollout(ts.replace(env_state=env_state), k_roll)
        batch = self._batch(ts, env_state, rollout)
        params, opt_state, learn_metrics = self._learn(ts, batch, k_learn)
        metrics = {**learn_metrics, **self._summarize(step_metrics, rollout, k_c)}
        new_ts = ts.replace(params=params, opt_state=opt_state, env_state=env_state, rng=rng,
                            update=ts.update + 1)
        return new_ts, metrics

    def _summarize(self, sums: dict, rollout: Rollout, k_c) -> dict:
        """Per-update metrics from the step metrics `sums` (summed over all devices' worlds)."""
        steps = rollout.reward.size * self.num_devices
        episodes = sums["episode/done"]
        per_episode = lambda key: sums[key] / jnp.maximum(episodes, 1.0)
        out = {k: v / steps for k, v in sums.items()
               if k.startswith(("reward/", "velocity/", "contact/"))}
        out.update({
            "episode/count": episodes,
            "episode/return": per_episode("episode/return"),
            "episode/length": per_episode("episode/length"),
            "episode/fall_rate": per_episode("episode/fell"),
            "rollout/reward": self._pmean(jnp.mean(rollout.reward)),
            "curriculum/k_c": k_c,
        })
        return out

    def update(self, ts: TrainingState) -> tuple[TrainingState, dict]:
        """One PPO update: set k_c, roll out, GAE, epochs of minibatch steps."""
        return self._sharded(self._update)(ts)

    # --- many updates ----------------------------------------------------------------------
    def run(self, ts: TrainingState, num_updates: int) -> tuple[TrainingState, dict]:
        """`num_updates` updates in one `lax.scan`; metrics stacked per update."""
        scan = lambda s: jax.lax.scan(lambda c, _: self._update(c), s, None, length=num_updates)
        return self._sharded(scan)(ts)

    def train(self, rng: jax.Array) -> tuple[TrainingState, dict]:
        """The whole run (`train.num_updates`) as one pure function of the seed."""
        return self.run(self.init(rng), self.cfg.train.num_updates)


def _device_count(cfg: Config) -> tuple[int, int]:
    """(devices per process, devices in all) for `train.devices`; ConfigError where the machine
    or the worlds do not allow it."""
    available = jax.local_device_count()
    requested = cfg.train.devices
    if not 0 <= requested <= available:
        raise ConfigError(
            f"config key 'train.devices' = {requested}: must be 0 (all local devices) or 1 to "
            f"{available}, the number of local {jax.local_devices()[0].platform} devices")
    per_process = requested or available
    total = per_process * jax.process_count()
    worlds, steps, minibatches = cfg.env.num_worlds, cfg.train.rollout_steps, cfg.ppo.num_minibatches
    if worlds % total:
        raise ConfigError(
            f"config key 'env.num_worlds' ({worlds}) must be divisible by the number of devices "
            f"({total}; 'train.devices' = {requested}): set env.num_worlds to a multiple of "
            f"{total} or train.devices to a divisor of {worlds}")
    if (worlds // total * steps) % minibatches:
        raise ConfigError(
            f"config key 'ppo.num_minibatches' ({minibatches}) must divide each device's batch, "
            f"num_worlds / devices * rollout_steps = {worlds // total} * {steps} "
            f"({total} devices; 'train.devices' = {requested})")
    return per_process, total


def make_mesh(cfg: Config) -> Mesh | None:
    """The 1-D mesh (axis WORLD_AXIS) of `train.devices` devices of every process, in process
    order (jax.devices() spans all hosts after jax.distributed.initialize()); None for one."""
    per_process, total = _device_count(cfg)
    if total == 1:
        return None
    devices = [d for p in range(jax.process_count())
               for d in [d for d in jax.devices() if d.process_index == p][:per_process]]
    return Mesh(np.array(devices), (WORLD_AXIS,))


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
    first = actor["params"]["Dense_0"]
    kernel = first["kernel"].astype(np.float64)  # (old, hidden)
    first["bias"] = (first["bias"] + ((mean - mean_loaded) / std_loaded) @ kernel).astype(first["bias"].dtype)
    first["kernel"] = np.concatenate([kernel * (std / std_loaded)[:, None],
                                      np.zeros((new - old, kernel.shape[1]))]).astype(first["kernel"].dtype)
    shapes = lambda tree: jax.tree.map(np.shape, tree)  # shapes only: nothing leaves the device
    if shapes(actor) != shapes(ts.params["actor"]):
        raise checkpoint.CheckpointError(f"{policy_path}: actor parameters {shapes(actor)} do not "
                                         f"fit this run's {shapes(ts.params['actor'])}")
    params = {**ts.params, "actor": jax.tree.map(jnp.asarray, actor),
              "log_std": jnp.asarray(loaded["log_std"], jnp.float32)}
    ts = ts.replace(params=params, opt_state=trainer.optimizer.init(params))
    return trainer.place(ts)


def make_train(cfg: Config, task_set=None) -> Trainer:
    """The trainer of `cfg` (its env: `make_env(cfg, task_set)`)."""
    mesh = make_mesh(cfg)
    env = make_env(cfg, task_set)
    return Trainer(cfg=cfg, env=env, networks=nets.make_networks(env.action_size, cfg.ppo),
                   optimizer=make_optimizer(cfg.ppo), mesh=mesh)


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
            f"lr {m['ppo/learning_rate']:.1e} (steps' mean {m['ppo/learning_rate_used']:.1e}) | "
            f"kl {m['ppo/kl']:.4f}")


def parse_overrides(pairs: list[str]) -> dict[str, str]:
    overrides = {}
    for pair in pairs:
        if "=" not in pair:
            raise ConfigError(f"--set expects key=value, got '{pair}'")
        key, value = pair.split("=", 1)
        overrides[key.strip()] = value.strip()
    return overrides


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


def abstract_state(cfg: Config) -> TrainingState:
    """The shapes and dtypes of a fresh `TrainingState` of `cfg`, on one device (traced, not run)."""
    one_device = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, devices=1))
    return jax.eval_shape(make_train(one_device).init, jax.random.PRNGKey(0))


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


def run_in_chunks(cfg: Config, run_chunk, state, total: int, save, log=None, progress=None,
                  time_limit: float = 0.0):
    """`state` advanced to `total` updates by `run_chunk(state, n)` (jitted, n static) in chunks of
    `train.updates_per_call`. After each chunk: `log(first_update, metrics, wall_time=s,
    chunk_seconds=s)` and `progress(update, elapsed_s, updates_per_s, metrics) -> str`, printed
    (each skipped if None); `save(state)` every `train.checkpoint_every` updates, at `total`, and
    when one more chunk and its save would pass `time_limit` seconds from the call (0: none),
    where it stops. A first SIGINT (Ctrl-C) or SIGTERM also makes it save after the chunk in
    flight and stop (`stop_on_signal`). `state.update` counts the updates (a batch's stacked
    lanes, in lockstep: `(L,)`). `train`, `distill` and `batch` share it."""
    with stop_on_signal() as stop:
        return _run_chunks(cfg, run_chunk, state, total, save, log, progress, time_limit, stop)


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


def _run_chunks(cfg, run_chunk, state, total, save, log, progress, time_limit, stop: _SignalStop):
    start = time.time()
    done = lambda s: int(np.asarray(s.update).flat[0])
    update, save_seconds = done(state), 0.0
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
            print(progress(update, time.time() - start, n / dt, metrics), flush=True)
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


def end_line(update: int, total: int, run_dir: Path) -> str:
    """What a CLI prints when its loop returns: done, or where it stopped and how to go on."""
    if update >= total:
        return f"done: {run_dir}"
    return f"stopped at update {update} of {total}: continue with --resume {run_dir}"


def run_training(cfg: Config, run_dir: Path, resume: bool = False, quiet: bool = False) -> TrainingState:
    """Trains `cfg` in `run_dir`, resuming from its latest checkpoint if `resume`.

    With several processes (jax.distributed) every process runs this; only process 0 writes
    the config and the metrics, holds the run's lock and prints, while all take part in the
    (collective) checkpoints. A resume of a run without a checkpoint starts it again from
    update 0 (`has_checkpoint`).
    """
    run_dir = Path(run_dir)
    check_new_run(run_dir, resume)
    init_policy = resources.policy_path(cfg.train.init_policy) if cfg.train.init_policy else None
    if resume:
        check_metrics(run_dir)  # a bad line is named now, before anything is built or changed
    elif init_policy is not None and not init_policy.is_file():
        raise checkpoint.CheckpointError(f"train.init_policy: no policy file at {cfg.train.init_policy}")
    trainer = make_train(cfg)
    main_process = jax.process_index() == 0
    quiet = quiet or not main_process
    with writing_run(run_dir, resume, hold=main_process):
        manager = checkpoint.CheckpointManager(run_dir, keep=cfg.train.keep_checkpoints)
        restore = has_checkpoint(manager, run_dir, resume, quiet)
        ts = trainer.place(jax.jit(trainer.init)(jax.random.PRNGKey(cfg.train.seed)))
        if not quiet and trainer.num_devices > 1:
            print(f"data parallel: {cfg.env.num_worlds // trainer.num_devices} worlds on each of "
                  f"{trainer.num_devices} devices ({jax.process_count()} process(es))", flush=True)
        if restore:
            # Restored with the template's shardings; place() moves only what orbax did not.
            ts = trainer.place(restore_for_resume(manager, ts, run_dir, cfg))
            if main_process and cfg != checkpoint.read_config(run_dir):
                checkpoint.write_config(run_dir, cfg)  # the --set values: a later --resume keeps them
            if not quiet:
                print(f"resumed {run_dir} at update {int(ts.update)}", flush=True)
        else:
            if init_policy is not None:
                ts = warm_start(trainer, ts, init_policy)
                if not quiet:
                    print(f"warm start: actor and log-std from {init_policy}", flush=True)
            if main_process:
                checkpoint.write_config(run_dir, cfg)
        if main_process:
            if resume:
                truncate_metrics(run_dir, int(ts.update))
            host.record(run_dir, int(ts.update))
        total = cfg.train.num_updates
        done_at_start = int(ts.update)
        steps_per_update = cfg.env.num_worlds * cfg.train.rollout_steps
        progress = None if quiet else (lambda update, elapsed, rate, metrics: _progress_line(
            update, total, elapsed, update - done_at_start, rate * steps_per_update, last_values(metrics)))
        logger = MetricsLogger(run_dir, steps_per_update) if main_process else None
        try:
            ts = run_in_chunks(cfg, jax.jit(trainer.run, static_argnums=1, donate_argnums=0), ts, total,
                               save=lambda state: manager.save(state, cfg),
                               log=None if logger is None else logger.log_chunk, progress=progress)
        finally:
            if logger is not None:
                logger.close()
    return ts


def add_run_arguments(parser: argparse.ArgumentParser, example: str) -> None:
    """--profile, --set, --run-dir, --resume: the options of a run (`train`, `distill`)."""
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
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return cfg, args.run_dir or Path("runs") / f"{name or cfg.task.name}-{stamp}"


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
    print(f"run dir {run_dir} | task {cfg.task.name} | {cfg.env.num_worlds} worlds x "
          f"{cfg.train.rollout_steps} steps x {cfg.train.num_updates} updates | {jax.devices()[0]}",
          flush=True)
    ts = run_training(cfg, run_dir, resume=args.resume is not None)
    print(end_line(int(ts.update), cfg.train.num_updates, run_dir), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
