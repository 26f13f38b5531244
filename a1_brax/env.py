"""The A1 locomotion environment: one world, pure and jittable, brax `Env` interface.

`reset(rng) -> State` and `step(state, action) -> State` act on a single world; callers vmap
them over worlds. `State.pipeline_state` is the world's `mjx.Data`; everything that varies per
world lives in `state.info`:

  rng            PRNG key
  task           () int32, the world's task: its index in the env's `tasks` (0 for one task)
  k_c            () curriculum factor, set by the trainer (evaluation: 1)
  step           () control steps into the episode
  command        () desired speed V^ (m/s) or W^ (rad/s) of the episode; omni: (3,) the command
                 (V_x^, V_y^, W_z^) (m/s, m/s, rad/s), redrawn every `task.resample_every` steps
  initial_height () h0, torso height at the episode's start (m)
  last_target    (12,) the joint-position targets of the last action (rad); with an action
                 latency (randomization.latency_range), the PD law's target for the first
                 `latency` substeps of the next step
  prev_joint_pos (12,) joint positions one control step ago (rad)
  prev_foot_force (4, 3) foot contact forces one control step ago (N)
  rand_*         unit variates of the world's domain randomisation (randomization.py)
  episode_return () undiscounted return so far
  truncation     () 1.0 where this step ended the episode by time limit or bounding box
  final_obs      (obs,) the observation that ended the episode (before the automatic reset),
                 which the trainer bootstraps from on truncation

Observations are raw (SI units, plus the configured noise): the 49 values of `OBS_GROUPS`, then
the command as `tasks.command_observation` writes it (forward_speed: V^, 50 in all; omni, or
`task.command_obs = "vector"`: (V_x^, V_y^, W_z^), 52). Their constant normalisation
(`obs_normalizer()`) belongs to the policy, so that a deployed policy takes sensor values.
Besides the weighted reward terms, the metrics hold `velocity/error_vx`, `_vy`, `_wz`: the
absolute tracking error of each axis of the command (`tasks.tracking_errors`), for every task.

The step resets a world whose episode ended, inside the jitted step: `state.done` marks the
transition that ended an episode, and `state.obs` is already the new episode's first observation.

One env can hold a set of tasks (`A1Env(cfg, task_set)`, used by batch.py to train several
tasks in one program): the physics is shared, and what depends on the task (command, reward,
tracked velocity) is computed for every task of the set and each world takes its own
(`info["task"]`). The tasks of a set must observe alike (`check_task_set`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct
from mujoco import mjx

from a1_brax import backend, randomization, rewards, tasks
from a1_brax.config import Config, ConfigError, TaskConfig
from a1_brax.robot import Measurements, Robot, load_robot, measure, roll_pitch

OBS_GROUPS = (  # name, size
    ("torso_height", 1),
    ("roll_pitch", 2),
    ("joint_pos", 12),
    ("joint_vel", 12),
    ("previous_joints", 12),
    ("lin_vel", 3),
    ("ang_vel", 3),
    ("contacts", 4),
)


@struct.dataclass
class Transition:
    """What `A1Env.transition` gives for one world (or a batch, under vmap) after its physics
    step; a pytree, so it passes through jit, vmap and `jax.device_get`."""

    obs: jax.Array  # (obs,) the observation (zero where not finite)
    reward: jax.Array  # () the summed reward terms, never clipped
    terms: dict  # rewards.TERMS -> () each weighted reward term
    finite: jax.Array  # () bool, False where the state, observation or reward is not finite
    terminated: jax.Array  # () bool, the episode ends by a fall (or a non-finite state)
    truncated: jax.Array  # () bool, the episode ends by the time limit or the arena's bounds
    command: jax.Array  # the next step's command (redrawn every `task.resample_every` steps)


class A1Env(Env):
    """The paper's environment for one task (section 4), on MuJoCo MJX; or for a set of tasks
    (`task_set`, default `(cfg.task,)`), a world's task being `tasks[info["task"]]`."""

    def __init__(self, cfg: Config, task_set: tuple[TaskConfig, ...] | None = None):
        self.cfg = cfg
        self.tasks = tuple(task_set) if task_set else (cfg.task,)
        self.robot: Robot = load_robot(cfg.env)
        randomization.check_model(self.robot, cfg.randomization)
        constants = [self._obs_constants(t) for t in self.tasks]
        check_task_set(self.tasks, constants)
        self._obs_mean, self._obs_std, self._obs_noise = constants[0]
        self._init_data = self._settled_data()

    # --- brax Env interface -------------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return 49 + tasks.command_obs_size(self.tasks[0])

    @property
    def action_size(self) -> int:
        return 12

    @property
    def backend(self) -> str:
        return "mjx"

    def obs_normalizer(self) -> tuple[jax.Array, jax.Array]:
        """(obs,) constant mean and std; the policy normalises with them (networks.py)."""
        return self._obs_mean, self._obs_std

    def reset(self, rng: jax.Array, task=0) -> State:
        """A new episode of task `tasks[task]` in the settled standing pose, with fresh
        randomisation draws; k_c = 1 (set another with `with_curriculum`)."""
        if isinstance(task, int) and not 0 <= task < len(self.tasks):
            raise ValueError(f"task {task}: this env has {len(self.tasks)} task(s), "
                             f"{[t.name for t in self.tasks]}")
        return self._reset(rng, jnp.ones(()), jnp.asarray(task, jnp.int32))

    @staticmethod
    def with_curriculum(state: State, k_c) -> State:
        """`state` (one world or a batch) with every world's curriculum factor set to `k_c`."""
        k_c = jnp.broadcast_to(jnp.asarray(k_c, jnp.float32), state.info["k_c"].shape)
        return state.replace(info={**state.info, "k_c": k_c})

    def with_command(self, state: State, command) -> State:
        """`state` (one world or a batch) with every world's command set to `command` (() per
        world, (3,) for omni), in `info` and in the observation (the command's entries carry no
        noise), so that the next action already sees it."""
        command = jnp.broadcast_to(jnp.asarray(command, jnp.float32), state.info["command"].shape)
        size = tasks.command_obs_size(self.tasks[0])
        obs = state.obs
        if size:
            seen = self._per_task(tasks.command_observation, state.info["task"], command)
            obs = obs.at[..., -size:].set(seen)
        return state.replace(obs=obs, info={**state.info, "command": command})

    def step(self, state: State, action: jax.Array) -> State:
        cfg, robot = self.cfg, self.robot
        info = state.info
        k_c = info["k_c"]
        rng, push_rng, noise_rng, reset_rng = jax.random.split(info["rng"], 4)
        phys = randomization.physical_values(info, k_c, cfg.randomization, robot)
        model = randomization.randomized_model(robot.mjx_model, robot, phys)
        target = self._action_to_target(action)
        push = randomization.sample_push(push_rng, k_c, cfg.randomization)

        data = state.pipeline_state
        # Read from the physics state, not info["prev_joint_pos"]: wrappers that swap in a reset
        # pipeline_state (brax's AutoResetWrapper) leave info as it was.
        prev_joint_pos = data.qpos[robot.qpos_adr]
        torque = jnp.zeros(12)
        push_substeps, push_scale = randomization.push_profile(cfg.randomization, cfg.env.sim_dt)
        for substep in range(cfg.env.substeps):
            # With a latency of L substeps, the previous action's target acts for the first L.
            acting = (target if "latency" not in phys
                      else jnp.where(substep < phys["latency"], info["last_target"], target))
            torque = robot.pd_torque(acting, data.qpos, data.qvel, phys["motor_strength"],
                                     phys.get("kp"), phys.get("kd"))
            wrench = push_scale * push if substep < push_substeps else jnp.zeros(6)
            xfrc = jnp.zeros_like(data.xfrc_applied).at[robot.trunk_body].set(wrench)
            data = mjx.step(model, data.replace(ctrl=torque, xfrc_applied=xfrc))

        m = measure(robot, data)
        finite_state = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        t = self.transition(info, m, target, prev_joint_pos, torque, finite_state, noise_rng)
        obs, reward, terms, finite = t.obs, t.reward, t.terms, t.finite
        terminated, truncated = t.terminated, t.truncated
        done = terminated | truncated
        step_count = info["step"] + 1
        episode_return = info["episode_return"] + reward

        stepped_info = {
            **info,
            "rng": rng,
            "step": step_count,
            "last_target": target,
            "prev_joint_pos": m.joint_pos,
            "prev_foot_force": jnp.where(finite, m.foot_force, 0.0),
            "episode_return": episode_return,
            "command": t.command,
        }
        fresh = self._reset(reset_rng, k_c, info["task"])
        new_info = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh.info, stepped_info)
        new_info["truncation"] = truncated.astype(jnp.float32)
        new_info["final_obs"] = obs
        new_data = data.where(done, fresh.pipeline_state)  # fresh where done

        metrics = {f"reward/{k}": v for k, v in terms.items()}
        task = info["task"]
        errors = self._per_task(tasks.tracking_errors, task, m.lin_vel, m.ang_vel, info["command"])
        metrics.update({f"velocity/error_{axis}": e for axis, e in zip(tasks.COMMAND_AXES, errors)})
        metrics.update({
            "reward/total": reward,
            "episode/done": done.astype(jnp.float32),
            "episode/fell": terminated.astype(jnp.float32),
            "episode/return": jnp.where(done, episode_return, 0.0),
            "episode/length": jnp.where(done, step_count, 0).astype(jnp.float32),
            "velocity/tracked": self._per_task(tasks.tracked_velocity, task, m.lin_vel, m.ang_vel),
            "velocity/forward": m.lin_vel[0],
            "velocity/yaw_rate": m.ang_vel[2],
            "torso/x": m.torso_xy[0],
            "torso/y": m.torso_xy[1],
            "contact/knee": m.knee_contact,
            "contact/penetration": m.penetration,
        })
        metrics = {k: jnp.where(finite, v, 0.0) if k.startswith(("velocity", "torso", "contact")) else v
                   for k, v in metrics.items()}
        return State(
            pipeline_state=new_data,
            obs=jnp.where(done, fresh.obs, obs),
            reward=jnp.maximum(reward, 0.0) if cfg.reward.only_positive else reward,
            done=done.astype(jnp.float32),
            metrics=metrics,
            info=new_info,
        )

    def transition(self, info: dict, m: Measurements, target, prev_joint_pos, torque,
                   finite_state, rng) -> Transition:
        """Observation, reward terms and episode end of one world after its physics step.

        Shared by the MJX step and the native-MuJoCo evaluation (native.py). Non-finite values
        are zeroed here and flagged (`finite` False), which terminates the episode. The reward
        uses `info["command"]`; `Transition.command` is the next step's (redrawn after every
        `task.resample_every` steps), which the observation carries.
        """
        cfg, task = self.cfg, info["task"]
        command = info["command"]
        every = self.tasks[0].resample_every  # (the same for a set: check_task_set)
        if every > 0:  # (the split only then: the paper tasks' noise stays as it was)
            rng, k_cmd = jax.random.split(rng)
            resample = (info["step"] + 1) % every == 0
            command = jnp.where(resample, self._per_task(tasks.sample_command, task, k_cmd), command)
        reward_inputs = rewards.RewardInputs(
            k_c=info["k_c"], command=info["command"], initial_height=info["initial_height"],
            prev_foot_force=info["prev_foot_force"], prev_joint_pos=prev_joint_pos, torque=torque,
            torso_height=m.torso_height, lin_vel=m.lin_vel, ang_vel=m.ang_vel, world_lin_vel=m.world_lin_vel,
            joint_pos=m.joint_pos, joint_vel=m.joint_vel, foot_contact=m.foot_contact,
            foot_vel=m.foot_vel, foot_ang_vel=m.foot_ang_vel, foot_force=m.foot_force)
        terms = self._per_task(lambda t, x: rewards.compute_rewards(x, t, cfg.reward), task, reward_inputs)
        reward = sum(terms.values())
        obs = self._observation(m, target, command, task, rng)
        finite = finite_state & jnp.all(jnp.isfinite(obs)) & jnp.isfinite(reward)
        terminated = self._fell(m) | ~finite
        truncated = ~terminated & (
            (info["step"] + 1 >= cfg.env.episode_length)
            | jnp.any(jnp.abs(m.torso_xy) > cfg.env.arena_half_size)
        )
        # A non-finite world must leak nothing: zero what it produced before it is reset.
        zeroed = lambda x: jnp.where(finite, x, 0.0)
        return Transition(obs=zeroed(obs), reward=zeroed(reward), terms={k: zeroed(v) for k, v in terms.items()},
                          finite=finite, terminated=terminated, truncated=truncated, command=command)

    # --- helpers ------------------------------------------------------------------------------
    def _settled_data(self) -> mjx.Data:
        """The settled standing robot, PD torques applied, after one MJX forward pass, so that
        every derived quantity (contacts, forces) is consistent and laid out as MJX lays it."""
        robot = self.robot
        qpos = jnp.asarray(robot.settled_qpos)
        data = backend.make_data(robot.mj_model, self.cfg.env.impl, self.cfg.env.num_worlds)
        target = jnp.asarray(robot.standing_pose)
        data = data.replace(qpos=qpos, ctrl=robot.pd_torque(target, qpos, data.qvel))
        return jax.jit(mjx.forward)(robot.mjx_model, data)

    def _per_task(self, fn, task: jax.Array, *args):
        """`fn(tasks[task], *args)`. With one task, just that; with a set, `fn` of every task,
        each world (the leading axes of `task`, () in a step) taking its own: a few vector ops
        a task (the physics is shared), where `lax.switch` under vmap would do the same."""
        if len(self.tasks) == 1:
            return fn(self.tasks[0], *args)
        options = [fn(t, *args) for t in self.tasks]

        def pick(*values):
            out = values[0]
            for i, value in enumerate(values[1:], 1):
                mine = (task == i).reshape(task.shape + (1,) * (jnp.ndim(value) - task.ndim))
                out = jnp.where(mine, value, out)
            return out

        return jax.tree.map(pick, *options)

    def _obs_constants(self, task: TaskConfig):
        env = self.cfg.env
        robot = self.robot
        mean = {
            "torso_height": [robot.stand_height],
            "roll_pitch": [0.0, 0.0],
            "joint_pos": robot.standing_pose,
            "joint_vel": np.zeros(12),
            "previous_joints": robot.standing_pose,
            "lin_vel": np.zeros(3),
            "ang_vel": np.zeros(3),
            "contacts": np.full(4, 0.5),
        }
        means, stds, noises = [], [], []
        for name, size in OBS_GROUPS:
            means.append(np.asarray(mean[name], np.float32).reshape(size))
            stds.append(np.full(size, getattr(env.obs_scale, name), np.float32))
            noises.append(np.full(size, getattr(env.obs_noise, name), np.float32))
        size = tasks.command_obs_size(task)
        if size:  # the speed task's V^: centred on its range; the 3-vector: on zero
            centre = 0.5 * sum(task.speed_range) if size == 1 else 0.0
            means.append(np.full(size, centre, np.float32))
            stds.append(np.full(size, env.obs_scale.command, np.float32))
            noises.append(np.zeros(size, np.float32))
        return (jnp.asarray(np.concatenate(means)), jnp.asarray(np.concatenate(stds)),
                jnp.asarray(np.concatenate(noises)))

    def _action_to_target(self, action: jax.Array) -> jax.Array:
        """(12,) joint targets, rad: standing pose + action_scale * action, within joint ranges."""
        robot = self.robot
        target = robot.standing_pose + self.cfg.env.action_scale * action
        return jnp.clip(target, robot.joint_lower, robot.joint_upper)

    def _observation(self, m: Measurements, target, command, task, rng) -> jax.Array:
        parts = [
            m.torso_height[None],  # 1
            roll_pitch(m.torso_quat),  # 2
            m.joint_pos,  # 12
            m.joint_vel,  # 12
            target,  # 12: the previous positions of joints are the targets just sent
            m.lin_vel,  # 3
            m.ang_vel,  # 3
            m.foot_contact,  # 4
        ]
        parts.append(self._per_task(tasks.command_observation, task, command))  # 0, 1 or 3
        raw = jnp.concatenate(parts)
        return raw + self._obs_noise * jax.random.normal(rng, raw.shape)

    def _fell(self, m: Measurements) -> jax.Array:
        up_z = m.torso_rotmat[2, 2]  # cosine of the torso's tilt
        env = self.cfg.env
        fell = ((m.torso_height < env.min_torso_height) | (up_z < jnp.cos(env.max_tilt))
                | (m.fall_contact > 0))
        return fell | (m.knee_contact > 0) if env.fall_on_knee_contact else fell

    def _reset(self, rng: jax.Array, k_c: jax.Array, task: jax.Array) -> State:
        robot = self.robot
        k_noise, k_cmd, k_rand, k_obs, k_next = jax.random.split(rng, 5)
        noise = self.cfg.env.init_joint_noise
        joint_pos = jnp.asarray(robot.settled_qpos[robot.qpos_adr]) + jax.random.uniform(
            k_noise, (12,), minval=-noise, maxval=noise)
        qpos = jnp.asarray(robot.settled_qpos).at[robot.qpos_adr].set(joint_pos)
        data = self._init_data.replace(qpos=qpos, qvel=jnp.zeros_like(self._init_data.qvel))
        command = self._per_task(tasks.sample_command, task, k_cmd)
        m = measure(robot, data)
        target = jnp.asarray(robot.standing_pose, jnp.float32)
        obs = self._observation(m, target, command, task, k_obs)
        info = {
            "rng": k_next,
            "task": task,
            "k_c": jnp.asarray(k_c, jnp.float32),
            "step": jnp.zeros((), jnp.int32),
            "command": command,
            "initial_height": m.torso_height,
            "last_target": target,
            "prev_joint_pos": m.joint_pos,
            "prev_foot_force": m.foot_force,
            "episode_return": jnp.zeros(()),
            "truncation": jnp.zeros(()),
            "final_obs": obs,
            **randomization.sample_draws(k_rand, self.cfg.randomization, robot.mj_model.nbody),
        }
        metrics = {f"reward/{k}": jnp.zeros(()) for k in rewards.TERMS}
        metrics.update({k: jnp.zeros(()) for k in ("reward/total",
            "episode/done", "episode/fell", "episode/return", "episode/length",
            "velocity/tracked", "velocity/forward", "velocity/yaw_rate", "torso/x", "torso/y",
            "contact/knee", "contact/penetration",
            *(f"velocity/error_{axis}" for axis in tasks.COMMAND_AXES))})
        return State(data, obs, jnp.zeros(()), jnp.zeros(()), metrics, info)


def check_task_set(task_set: tuple[TaskConfig, ...], obs_constants: list) -> None:
    """ConfigError unless the tasks of one env observe alike: the same command shape, command
    observation, observation normalisation and `resample_every`, so that one policy network
    shape and one observation layout serve every world (e.g. the four 49-dim paper tasks)."""
    first = task_set[0]
    for task, constants in zip(task_set[1:], obs_constants[1:]):
        same = ((task.kind == "omni") == (first.kind == "omni")
                and tasks.command_obs_size(task) == tasks.command_obs_size(first)
                and task.resample_every == first.resample_every
                and all(np.array_equal(a, b) for a, b in zip(constants, obs_constants[0])))
        if not same:
            raise ConfigError(
                f"tasks '{first.name}' and '{task.name}' cannot share one env: their commands or "
                f"observations differ (task.kind, task.command_obs, task.speed_range or "
                f"task.resample_every); batch only tasks that observe alike, e.g. forward, "
                f"backward, turn_cw and turn_ccw")


def make_env(cfg: Config, task_set: tuple[TaskConfig, ...] | None = None) -> A1Env:
    """The environment of `cfg.task`, or of the tasks `task_set` (one world; vmap over
    `cfg.env.num_worlds`)."""
    return A1Env(cfg, task_set)
