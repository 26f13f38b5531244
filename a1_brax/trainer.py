"""PPO: the whole update (rollout, GAE, epochs, the KL rule, curriculum) in one `lax.scan`.

`make_train(cfg)` returns a `Trainer` whose `init(rng)` builds the `TrainingState` and whose
`run(state, num_updates)` runs that many updates as one compiled scan; `train(rng)` is the whole
run, a pure function that can be jitted (and vmapped over seeds). The parts of one update are
public (`at_curriculum`, `rollout`, `samples`, `learn`, `epochs`) for the experiments that time
or replay them. The trainer knows nothing of run directories: runs.py drives it in chunks and
checkpoints between them (train.py, batch.py, distill.py).

Data parallelism (`train.devices`): with D > 1 devices the worlds are split over a 1-D mesh
(axis `"worlds"`); `update` / `run` run under `shard_map`, each device rolling out its worlds and
computing their advantages, and the PPO epochs average gradients, advantage statistics, KL and
metrics with `pmean` / `psum`. Parameters, optimiser state, rng and update count are replicated,
the env state is sharded on its world axis. The result equals a one-device run of the same
worlds to float tolerance (the sample ordering is D-independent: `minibatch_indices`). With one
device there is no mesh and no `shard_map`: the plain single-device computation.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax.envs.base import State
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from a1_brax import losses
from a1_brax import networks as nets
from a1_brax.curriculum import curriculum_factor
from a1_brax.env import A1Env, make_env
from a1_brax.mesh import WORLD_AXIS, make_mesh, minibatch_indices, shard_map
from a1_brax.schema import Config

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


def set_learning_rate(opt_state, lr):
    """`opt_state` with the policy's learning rate `lr` (the KL rule's)."""
    policy = _policy_state(opt_state)
    policy = policy._replace(hyperparams={**policy.hyperparams, "learning_rate": lr})
    if hasattr(opt_state, "hyperparams"):
        return policy
    masked = opt_state.inner_states["policy"]._replace(inner_state=policy)
    return opt_state._replace(inner_states={**opt_state.inner_states, "policy": masked})


@dataclasses.dataclass(frozen=True)
class Trainer:
    """The env, networks and optimiser of one config; `init`, `update`, `run` and `train` are
    pure (jit them), and so are the parts of an update."""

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
        mapped = shard_map(fn, self.mesh, in_specs=(specs,), out_specs=(specs, PartitionSpec()))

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

    # --- one update's parts (per device: its worlds, inside shard_map with a mesh) -----------
    def at_curriculum(self, ts: TrainingState) -> tuple[TrainingState, jax.Array]:
        """`ts` with its worlds at the update's curriculum factor, and that k_c."""
        k_c = curriculum_factor(ts.update, self.cfg.train.num_updates, self.cfg.curriculum)
        return ts.replace(env_state=self.env.with_curriculum(ts.env_state, k_c)), k_c

    def rollout(self, ts: TrainingState, rng: jax.Array):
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

    def advantages(self, ts: TrainingState, env_state: State, rollout: Rollout):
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

    def samples(self, ts: TrainingState, env_state: State, rollout: Rollout) -> losses.Samples:
        """The flat (T * n) samples of one rollout, with their advantages and value targets."""
        advantages, targets = self.advantages(ts, env_state, rollout)
        flat = lambda x: x.reshape((-1,) + x.shape[2:])
        return losses.Samples(
            obs=flat(rollout.obs), action=flat(rollout.action), log_prob=flat(rollout.log_prob),
            old_mean=flat(rollout.mean), advantage=flat(advantages), target_value=flat(targets))

    def learn(self, ts: TrainingState, samples: losses.Samples, rng: jax.Array):
        """`epochs`, with its metrics averaged over the update's minibatch steps (and the
        devices), and `ppo/learning_rate`: the LR the rule left after the last step."""
        params, opt_state, per_step = self.epochs(ts, samples, rng)
        metrics = self._pmean(jax.tree.map(jnp.mean, per_step))
        metrics["ppo/learning_rate"] = learning_rate(opt_state)
        return params, opt_state, metrics

    def epochs(self, ts: TrainingState, samples: losses.Samples, rng: jax.Array):
        """PPO epochs on this device's flat (T * n) samples, time-major; minibatches as
        `minibatch_indices` orders them, gradients, advantage statistics and KL averaged over
        the devices; from zeroed Adam moments with `ppo.adam_moments = "reset"`. Returns the
        parameters, the optimiser state and the metrics of every minibatch step,
        `(num_epochs, num_minibatches)` each: among them `ppo/kl` (the KL the
        rule saw before the step) and `ppo/learning_rate_used` (the LR the step's update used)."""
        ppo = self.cfg.ppo
        steps = self.cfg.train.rollout_steps
        local_worlds = samples.advantage.shape[0] // steps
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
            opt_state = set_learning_rate(opt_state, lr)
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
            shaped = jax.tree.map(lambda x: x[idx], samples)  # (M, B_local, ...)
            # Advantage normalisation statistics of each whole minibatch (all devices' shards).
            adv = shaped.advantage
            adv_mean = self._pmean(jnp.mean(adv, axis=1))
            adv_var = self._pmean(jnp.mean(jnp.square(adv - adv_mean[:, None]), axis=1))
            return jax.lax.scan(minibatch_step, carry, (shaped, (adv_mean, jnp.sqrt(adv_var))))

        opt_state = ts.opt_state
        if ppo.adam_moments == "reset":  # fresh moments and step count; the rule's rate goes on
            opt_state = set_learning_rate(self.optimizer.init(ts.params), learning_rate(opt_state))
        keys = jax.random.split(rng, ppo.num_epochs)
        (params, opt_state), metrics = jax.lax.scan(epoch, (ts.params, opt_state), keys)
        return params, opt_state, metrics

    def _update(self, ts: TrainingState) -> tuple[TrainingState, dict]:
        """One update on this device's worlds (inside shard_map with a mesh)."""
        rng, k_roll, k_learn = jax.random.split(ts.rng, 3)
        at_k_c, k_c = self.at_curriculum(ts)
        env_state, rollout, step_metrics = self.rollout(at_k_c, k_roll)
        samples = self.samples(ts, env_state, rollout)
        params, opt_state, learn_metrics = self.learn(ts, samples, k_learn)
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


def make_train(cfg: Config, task_set=None) -> Trainer:
    """The trainer of `cfg` (its env: `make_env(cfg, task_set)`)."""
    mesh = make_mesh(cfg)
    env = make_env(cfg, task_set)
    return Trainer(cfg=cfg, env=env, networks=nets.make_networks(env.action_size, cfg.ppo),
                   optimizer=make_optimizer(cfg.ppo), mesh=mesh)


def abstract_state(cfg: Config) -> TrainingState:
    """The shapes and dtypes of a fresh `TrainingState` of `cfg`, on one device (traced, not run)."""
    one_device = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, devices=1))
    return jax.eval_shape(make_train(one_device).init, jax.random.PRNGKey(0))

