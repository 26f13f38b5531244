"""The same episodes in native MuJoCo (the C engine, on the CPU) instead of MJX.

Physics runs in `mujoco.mj_step` at MuJoCo's default, converged solver settings
(`converge_solver`), one `MjData` (and one randomised `MjModel`) per episode; the PD law
(`robot.pd_law`), pushes, observation, reward terms, episode end and command redraws (omni) are
the environment's own (`A1Env.transition`, jitted and vmapped over episodes), fed with
measurements that `robot.measure` reads off the native data as it reads them off `mjx.Data`, and
the episodes are summed by the same tally (tally.py). So a policy that only works through MJX artefacts
shows up as a gap between the two engines' rows.
"""

from __future__ import annotations

import copy
import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from a1_brax import randomization, rewards, tasks
from a1_brax.env import A1Env
from a1_brax.tally import start_tally, tally_results, tally_step
from a1_brax.robot import Measurements, measure


_MUJOCO_DEFAULTS = mujoco.MjModel.from_xml_string("<mujoco/>").opt


def converge_solver(model: mujoco.MjModel) -> None:
    """MuJoCo's default solver settings on `model` (100 Newton iterations, 50 line-search
    iterations, tolerance 1e-8): the converged reference the evaluation runs a policy in, however
    few iterations it was trained with."""
    for field in ("iterations", "ls_iterations", "tolerance", "ls_tolerance"):
        setattr(model.opt, field, getattr(_MUJOCO_DEFAULTS, field))


def measure_native(env: A1Env, data: mujoco.MjData) -> dict:
    """One world's `Measurements` fields as numpy arrays, read off native MuJoCo data by
    `robot.measure`, the code that reads them off `mjx.Data`."""
    m = measure(env.robot, data, xp=np)
    return {f.name: np.array(getattr(m, f.name)) for f in dataclasses.fields(m)}


def physics_step(env: A1Env, model: mujoco.MjModel, data: mujoco.MjData, target: np.ndarray,
                 strength: np.ndarray, push: np.ndarray, kp=None, kd=None, latency: int = 0,
                 previous: np.ndarray | None = None) -> np.ndarray:
    """One control step of native physics (the env's substeps, PD law and push); returns the
    torque (12,) of the last substep. kp, kd: the world's gains (default the robot's); the
    previous action's target acts for the first `latency` substeps, as in `A1Env.step`."""
    robot = env.robot
    tau = np.zeros(12)
    push_substeps, push_scale = randomization.push_profile(env.cfg.randomization, env.cfg.env.sim_dt)
    for sub in range(env.cfg.env.substeps):
        acting = previous if sub < latency else target
        tau = robot.pd_torque(acting, data.qpos, data.qvel, strength, kp, kd, xp=np)
        data.ctrl[:] = tau
        data.xfrc_applied[:] = 0.0
        if sub < push_substeps:
            data.xfrc_applied[robot.trunk_body] = push_scale * push
        mujoco.mj_step(model, data)
    return tau


def _stack(dicts: list[dict]) -> Measurements:
    return Measurements(**{k: jnp.asarray(np.stack([d[k] for d in dicts]), jnp.float32) for k in dicts[0]})


def rollout_episodes(env: A1Env, policy, num_episodes: int, seed: int = 0, gamma: float = 0.998) -> dict:
    """Native-MuJoCo counterpart of `evaluation.rollout_episodes` (same outputs, same randomisation,
    the same tally: `tally.tally_step`)."""
    cfg = env.cfg
    robot = env.robot
    n = num_episodes
    if len(env.tasks) > 1:
        raise ValueError("native evaluation takes an env of one task (not a batch's task set)")
    k_reset, k_run = jax.random.split(jax.random.PRNGKey(seed))
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(k_reset, n))
    info = jax.device_get({**state.info, "k_c": np.ones(n, np.float32)})
    phys = jax.device_get(jax.vmap(
        lambda i: randomization.physical_values(i, jnp.ones(()), cfg.randomization, robot))(info))
    models, datas = [], []
    for w in range(n):
        model = copy.deepcopy(robot.mj_model)
        converge_solver(model)
        model = randomization.randomized_model(model, robot, {k: v[w] for k, v in phys.items()})
        data = mujoco.MjData(model)
        data.qpos[:] = np.asarray(state.pipeline_state.qpos[w])
        mujoco.mj_forward(model, data)
        models.append(model)
        datas.append(data)

    policy_fn = jax.jit(lambda obs: policy(obs, jax.random.PRNGKey(0))[0])
    to_target = jax.jit(jax.vmap(env._action_to_target))
    push_fn = jax.jit(jax.vmap(lambda key: randomization.sample_push(key, jnp.ones(()), cfg.randomization)))
    transition = jax.jit(jax.vmap(env.transition))

    obs = np.asarray(state.obs)
    start_xy = np.stack([d.qpos[:2].copy() for d in datas])
    tally = start_tally(start_xy, xp=np)
    rng = k_run
    strength = phys["motor_strength"]
    gains = [{k: phys[k][w] for k in ("kp", "kd", "latency") if k in phys} for w in range(n)]
    previous = np.asarray(info["last_target"])
    for t in range(cfg.env.episode_length):
        rng, k_push, k_noise = jax.random.split(rng, 3)
        target = np.asarray(to_target(policy_fn(jnp.asarray(obs))))
        push = np.asarray(push_fn(jax.random.split(k_push, n)))
        alive = tally["alive"]
        prev_q, torques = [], []
        for w in range(n):
            prev_q.append(datas[w].qpos[robot.qpos_adr].copy())
            tau = (physics_step(env, models[w], datas[w], target[w], strength[w], push[w],
                                previous=previous[w], **gains[w]) if alive[w] else np.zeros(12))
            torques.append(tau)
        previous = target
        m = _stack([measure_native(env, datas[w]) for w in range(n)])
        finite = jnp.asarray([np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all() for d in datas])
        out = jax.device_get(transition(
            info, m, jnp.asarray(target, jnp.float32), jnp.asarray(np.stack(prev_q), jnp.float32),
            jnp.asarray(np.stack(torques), jnp.float32), finite, jax.random.split(k_noise, n)))
        tally = tally_step(
            tally, t, gamma, reward=out.reward, fell=out.terminated, ended=out.terminated | out.truncated,
            tracked=np.asarray(_tracked(env, m)), penetration=np.asarray(m.penetration),
            knee=np.asarray(m.knee_contact), xy=np.asarray(m.torso_xy), terms=out.terms,
            errors=np.asarray(_errors(env, m, info["command"])).T, xp=np)
        info = {**info, "step": info["step"] + 1, "prev_foot_force": np.asarray(m.foot_force, np.float32),
                "command": out.command}
        obs = out.obs
        if not tally["alive"].any():
            break
    return tally_results(tally, start_xy, info["command"])


def _tracked(env: A1Env, m: Measurements):
    return jax.vmap(lambda lv, av: tasks.tracked_velocity(env.cfg.task, lv, av))(m.lin_vel, m.ang_vel)


def _errors(env: A1Env, m: Measurements, command):
    """(n, 3) absolute tracking errors of the step (`tasks.tracking_errors`)."""
    errors = lambda lv, av, c: tasks.tracking_errors(env.cfg.task, lv, av, c)
    return jax.vmap(errors)(m.lin_vel, m.ang_vel, command)
