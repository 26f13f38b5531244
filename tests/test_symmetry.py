"""Mirror symmetry: the maps by hand, and the environment itself mirror-symmetric once the trunk's
inertia is made so (the published one is not: symmetry.py)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import networks as nets, symmetry
from a1_brax.config import load_config
from a1_brax.env import make_env

NO_NOISE = {f"env.obs_noise.{g}": 0.0 for g in ("torso_height", "roll_pitch", "joint_pos", "joint_vel",
                                                  "lin_vel", "ang_vel")}


def test_mirror_joints_swaps_the_sides_and_negates_the_hips():
    x = jnp.arange(12.0) + 1.0  # FR 1-3, FL 4-6, RR 7-9, RL 10-12
    expected = [-4, 5, 6, -1, 2, 3, -10, 11, 12, -7, 8, 9]
    np.testing.assert_array_equal(symmetry.mirror_joints(x), expected)


def test_mirror_observation_by_hand():
    task = load_config("forward").task
    obs = jnp.concatenate([
        jnp.array([0.3, 0.1, 0.2]),  # height, roll, pitch
        jnp.arange(36.0),  # joint positions, velocities, previous targets
        jnp.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),  # linear, angular velocity
        jnp.array([1.0, 0.0, 0.0, 1.0]),  # contacts FR, FL, RR, RL
    ])
    mirrored = np.asarray(symmetry.mirror_observation(task, obs))
    np.testing.assert_allclose(mirrored[:3], [0.3, -0.1, 0.2])
    np.testing.assert_allclose(mirrored[3:6], [-3.0, 4.0, 5.0])  # FR <- FL, hip negated
    np.testing.assert_allclose(mirrored[39:45], [1.0, -2.0, 3.0, -4.0, 5.0, -6.0])
    np.testing.assert_allclose(mirrored[45:], [0.0, 1.0, 1.0, 0.0])


@pytest.mark.parametrize("task,size", [("forward", 49), ("forward_speed", 50), ("omni", 52)])
def test_mirror_is_an_involution(task, size):
    cfg = load_config(task).task
    obs = jax.random.normal(jax.random.PRNGKey(0), (5, size))
    once = symmetry.mirror_observation(cfg, obs)
    assert not np.allclose(once, obs)
    np.testing.assert_array_equal(symmetry.mirror_observation(cfg, once), obs)


def test_omni_command_mirrors_lateral_and_yaw():
    cfg = load_config("omni").task
    obs = jnp.zeros(52).at[-3:].set(jnp.array([0.5, 0.2, -1.0]))
    np.testing.assert_allclose(symmetry.mirror_observation(cfg, obs)[-3:], [0.5, -0.2, 1.0])


def test_a_wrong_observation_size_is_named():
    with pytest.raises(ValueError, match="observation has 50 entries, the layout of task 'forward' has 49"):
        symmetry.mirror_observation(load_config("forward").task, jnp.zeros(50))


def test_mirror_task_swaps_the_turns_only():
    cw, ccw = load_config("turn_cw").task, load_config("turn_ccw").task
    assert symmetry.mirror_task(cw) == ccw and symmetry.mirror_task(ccw) == cw
    forward = load_config("forward").task
    assert symmetry.mirror_task(forward) is forward
    peaked = dataclasses.replace(cw, velocity_shape="peaked")  # the rest of the section is kept
    assert symmetry.mirror_task(peaked) == dataclasses.replace(ccw, velocity_shape="peaked")


def test_omni_mirrors_its_lateral_and_yaw_ranges():
    omni = load_config("omni", {"task.command_ranges.vy": [-0.2, 0.5], "task.command_ranges.wz": [0.1, 1.0]}).task
    mirrored = symmetry.mirror_task(omni)
    assert mirrored.command_ranges.vy == (-0.5, 0.2) and mirrored.command_ranges.wz == (-1.0, -0.1)
    assert mirrored.command_ranges.vx == omni.command_ranges.vx and symmetry.mirror_task(mirrored) == omni


def _mirror_qpos(q):  # free joint (x, y, z, quaternion w x y z), then the 12 joints
    return jnp.concatenate([q[:1], -q[1:2], q[2:4], -q[4:5], q[5:6], -q[6:7], symmetry.mirror_joints(q[7:])])


def _mirror_qvel(v):  # linear velocity, angular velocity (a pseudo-vector), the 12 joints
    return jnp.concatenate([v[:1], -v[1:2], v[2:3], -v[3:4], v[4:5], -v[5:6], symmetry.mirror_joints(v[6:])])


def test_the_env_is_mirror_symmetric_with_a_symmetric_trunk():
    """Two worlds, the second the mirror image of the first (state and actions), the first
    turning clockwise and the second counterclockwise, their commands observed as 3-vectors,
    stay mirror images over 40 steps of random actions, observations (commands included) and
    rewards alike: the observation maps, the PD law, the contacts, the reward and the turn's
    direction are all mirror-symmetric. The trunk's centre of mass is moved onto the sagittal
    plane and its principal axes onto the trunk's axes (published: y = 4.1 mm, and I_xy, I_yz)."""
    overrides = {"randomization.enabled": False, "env.init_joint_noise": 0.0, "task.command_obs": "vector", **NO_NOISE}
    cfg = load_config("turn_cw", overrides)
    env = make_env(cfg, (cfg.task, load_config("turn_ccw", overrides).task))
    model, trunk = env.robot.mjx_model, env.robot.trunk_body
    model = model.replace(body_ipos=model.body_ipos.at[trunk, 1].set(0.0),
                          body_iquat=model.body_iquat.at[trunk].set(jnp.array([0.5**0.5, 0.0, 0.5**0.5, 0.0])))
    env.robot = dataclasses.replace(env.robot, mjx_model=model)

    state = jax.vmap(env.reset)(jnp.stack([jax.random.PRNGKey(0)] * 2), jnp.arange(2))
    data = state.pipeline_state
    state = state.replace(pipeline_state=data.replace(
        qpos=data.qpos.at[1].set(_mirror_qpos(data.qpos[0])), qvel=data.qvel.at[1].set(_mirror_qvel(data.qvel[0]))))
    np.testing.assert_allclose(symmetry.mirror_observation(cfg.task, state.obs[0])[-3:], state.obs[1][-3:])

    def step(state, key):
        action = 0.5 * jax.random.normal(key, (12,))
        state = jax.vmap(env.step)(state, jnp.stack([action, symmetry.mirror_joints(action)]))
        return state, (state.obs, state.metrics["reward/total"], state.metrics["reward/velocity"])

    run = jax.jit(lambda s: jax.lax.scan(step, s, jax.random.split(jax.random.PRNGKey(1), 40)))
    _, (obs, reward, velocity) = run(state)
    error = np.abs(symmetry.mirror_observation(cfg.task, obs[:, 0]) - obs[:, 1])
    assert error.max() < 2e-3, f"largest mirror error {error.max()} at step, entry {np.unravel_index(error.argmax(), error.shape)}"
    np.testing.assert_allclose(reward[:, 0], reward[:, 1], atol=1e-3)
    # Not a trivial motion: it rolls, yaws, earns some velocity reward (turn_cw's for yawing
    # clockwise, turn_ccw's for the mirror), and the feet touch down and lift off.
    assert np.abs(obs[:, 0, 1]).max() > 0.01 and np.abs(obs[:, 0, 44]).max() > 0.05
    assert np.abs(velocity[:, 0]).max() > 1e-3
    np.testing.assert_allclose(velocity[:, 0], velocity[:, 1], atol=1e-3)
    assert 0 < obs[:, 0, 45:49].mean() < 1


@pytest.mark.parametrize("task", ["turn_ccw", "omni"])
def test_mirror_params_act_as_the_wrapped_mirror_policy(task):
    """The mirrored weights (symmetry.mirror_params) with the policy's own normaliser give the
    actions of mirror_policy around the original, on observations away from the clip; the
    log-std is the mirrored joints' and the critic is untouched."""
    cfg = load_config(task, {"ppo.hidden_sizes": [32, 16]})
    env = make_env(cfg)
    networks = nets.make_networks(12, cfg.ppo)
    params = nets.init_params(jax.random.PRNGKey(0), networks, env.observation_size, cfg.ppo)
    leaves, treedef = jax.tree.flatten(params)
    keys = jax.random.split(jax.random.PRNGKey(1), len(leaves))
    params = jax.tree.unflatten(treedef, [x + 0.3 * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys)])
    mean, std = env.obs_normalizer()
    normalizer = nets.Normalizer(mean=mean, std=std)
    rng = np.random.default_rng(2)
    obs = jnp.asarray(np.asarray(mean) + np.asarray(std) * rng.normal(size=(32, env.observation_size)), jnp.float32)
    wrapped = symmetry.mirror_policy(cfg.task, nets.make_policy(networks, normalizer, params, deterministic=True))
    mirrored = symmetry.mirror_params(cfg.task, params, normalizer)
    plain = nets.make_policy(networks, normalizer, mirrored, deterministic=True)
    want, _ = wrapped(obs, jax.random.PRNGKey(0))
    got, _ = plain(obs, jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(mirrored["log_std"]),
                                  np.asarray(params["log_std"])[symmetry.JOINT_PERMUTATION])
    jax.tree.map(np.testing.assert_array_equal, mirrored["critic"], params["critic"])
