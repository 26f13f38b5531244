"""a1_brax/env.py: observation sizes, the reward terms recomputed from the raw mjx.Data, episodes
(time limit, falls, arena, NaN), and the automatic reset.

The environments are built and their reset/step jitted once per session (conftest.py)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from a1_brax import rewards
from a1_brax.config import TASKS, ConfigError, load_config
from a1_brax.env import Transition, make_env
from a1_brax.robot import CONTACT_FORCE_THRESHOLD, JOINTS, TORQUE_LIMIT
from support import native_data, native_foot_forces, random_rollout, set_info

PENALTIES = [t for t in rewards.TERMS if t != "velocity"]


def _qadr(m):
    return np.array([m.joint(n).qposadr[0] for n in JOINTS]), np.array([m.joint(n).dofadr[0] for n in JOINTS])


def _quat2mat(quat):
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, np.float64) / np.linalg.norm(quat))
    return rot.reshape(3, 3)


def _with_qpos(state, qpos):
    return state.replace(pipeline_state=state.pipeline_state.replace(qpos=jnp.asarray(qpos, jnp.float32)))


# --- observation ------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASKS)
def test_observation_size(task):
    cfg = load_config(task, {"randomization.enabled": False})
    env = make_env(cfg)
    expected = {"forward_speed": 50, "omni": 52}.get(task, 49)  # docs/DESIGN.md: 49, plus the command
    assert env.observation_size == expected
    assert env.action_size == 12
    shapes = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    assert shapes.obs.shape == (expected,)
    assert shapes.info["final_obs"].shape == (expected,)
    assert shapes.info["last_target"].shape == (12,)


def test_step_observation_size(forward_env):
    (_, _, new), *_ = random_rollout(forward_env)
    assert new.obs.shape == (49,)
    assert np.all(np.isfinite(np.asarray(new.obs)))


def test_speed_task_command_is_sampled_and_observed():
    cfg = load_config("forward_speed", {"randomization.enabled": False})
    env = make_env(cfg)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), 64))
    command = np.asarray(states.info["command"])
    low, high = cfg.task.speed_range
    assert np.all((command >= low) & (command <= high))
    assert command.std() > 0.1 * (high - low)  # sampled per episode, not fixed
    # The 50th observation is the command itself (raw observations, no noise on the command).
    np.testing.assert_array_equal(np.asarray(states.obs[:, 49]), command)
    mean, std = (np.asarray(a) for a in env.obs_normalizer())
    assert mean.shape == std.shape == (50,)
    assert low <= mean[49] <= high and std[49] == cfg.env.obs_scale.command


def test_obs_normalizer(forward_env):
    cfg, env = forward_env.cfg, forward_env.env
    robot = env.robot
    mean, std = (np.asarray(a) for a in env.obs_normalizer())
    assert mean.shape == std.shape == (49,)
    assert np.all(std > 0)
    # Means: the standing robot (stand height, level, standing pose, at rest, contacts 0.5).
    assert mean[0] == pytest.approx(robot.stand_height)
    np.testing.assert_array_equal(mean[1:3], 0.0)
    np.testing.assert_allclose(mean[3:15], robot.standing_pose, atol=1e-6)
    np.testing.assert_array_equal(mean[15:27], 0.0)
    np.testing.assert_allclose(mean[27:39], robot.standing_pose, atol=1e-6)
    np.testing.assert_array_equal(mean[39:45], 0.0)
    np.testing.assert_array_equal(mean[45:49], 0.5)
    sc = cfg.env.obs_scale
    np.testing.assert_allclose(std, [sc.torso_height] + [sc.roll_pitch] * 2 + [sc.joint_pos] * 12
                               + [sc.joint_vel] * 12 + [sc.previous_joints] * 12 + [sc.lin_vel] * 3
                               + [sc.ang_vel] * 3 + [sc.contacts] * 4, rtol=1e-6)


def _raw_obs(bundle, new, target):
    """The 49 observations recomputed from the raw mjx.Data of `new` (native MuJoCo)."""
    robot = bundle.env.robot
    m = robot.mj_model
    qadr, vadr = _qadr(m)
    d = native_data(robot, new.pipeline_state)
    q = d.qpos[3:7] / np.linalg.norm(d.qpos[3:7])
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(np.clip(2 * (w * y - z * x), -1, 1))
    rot = _quat2mat(q)
    _, normals = native_foot_forces(robot, d)
    return np.concatenate([
        [d.qpos[2]], [roll, pitch], d.qpos[qadr], d.qvel[vadr], target, rot.T @ d.qvel[:3],
        d.qvel[3:6], (normals > CONTACT_FORCE_THRESHOLD).astype(float),
    ])


def test_observation_is_the_measurements_plus_noise(forward_env):
    cfg, robot = forward_env.cfg, forward_env.env.robot
    n = cfg.env.obs_noise
    noise = np.array([n.torso_height] + [n.roll_pitch] * 2 + [n.joint_pos] * 12 + [n.joint_vel] * 12
                     + [n.previous_joints] * 12 + [n.lin_vel] * 3 + [n.ang_vel] * 3 + [n.contacts] * 4)
    errors = []
    for _, action, new in random_rollout(forward_env):
        if float(new.done):
            continue
        target = np.clip(robot.standing_pose + cfg.env.action_scale * np.asarray(action, np.float64),
                         robot.joint_lower, robot.joint_upper)
        err = np.asarray(new.obs, np.float64) - _raw_obs(forward_env, new, target)
        # Noise-free groups are exact; the others stay within 5 standard deviations.
        np.testing.assert_allclose(err[noise == 0], 0.0, atol=1e-4)
        assert np.all(np.abs(err[noise > 0]) < 5 * noise[noise > 0] + 1e-4)
        errors.append(err[noise > 0] / noise[noise > 0])
    # The noise is there, with about the configured std.
    z = np.concatenate(errors)
    assert 0.7 < z.std() < 1.3


def test_reset_state(forward_env):
    cfg, env = forward_env.cfg, forward_env.env
    state = forward_env.reset(jax.random.PRNGKey(3))
    robot = env.robot
    q = np.asarray(state.pipeline_state.qpos)
    np.testing.assert_allclose(q[:7], robot.settled_qpos[:7], atol=1e-6)
    noise = q[robot.qpos_adr] - robot.settled_qpos[robot.qpos_adr]
    assert np.all(np.abs(noise) <= cfg.env.init_joint_noise + 1e-6)
    assert np.any(noise != 0.0)
    np.testing.assert_array_equal(np.asarray(state.pipeline_state.qvel), 0.0)
    assert int(state.info["step"]) == 0
    assert float(state.info["k_c"]) == 1.0
    assert float(state.info["initial_height"]) == pytest.approx(q[2])
    assert float(state.info["command"]) == pytest.approx(cfg.task.desired_speed)
    np.testing.assert_allclose(np.asarray(state.info["last_target"]), robot.standing_pose, atol=1e-6)
    assert float(state.reward) == 0.0 and float(state.done) == 0.0
    # Different keys give different episodes.
    other = forward_env.reset(jax.random.PRNGKey(4))
    assert not np.allclose(np.asarray(other.pipeline_state.qpos), q)


# --- rewards ----------------------------------------------------------------------------------
def test_metrics_sum_to_reward(forward_env, forward_env_rand):
    for bundle in (forward_env, forward_env_rand):
        for _, _, new in random_rollout(bundle):
            total = sum(float(new.metrics[f"reward/{t}"]) for t in rewards.TERMS)
            trained_on = max(total, 0.0) if bundle.cfg.reward.only_positive else total
            assert float(new.reward) == pytest.approx(trained_on, rel=1e-5, abs=1e-6)
            assert float(new.metrics["reward/total"]) == pytest.approx(total, rel=1e-5, abs=1e-6)
            assert set(k for k in new.metrics if k.startswith("reward/")) == {f"reward/{t}" for t in rewards.TERMS} | {"reward/total"}


def paper_reward_terms(bundle, prev, action, new):
    """The 9 weighted terms of the step prev -> new, recomputed from the raw mjx.Data of both
    states (through native MuJoCo) and prev's info, with the paper's formulas."""
    cfg, robot = bundle.cfg, bundle.env.robot
    m = robot.mj_model
    qadr, vadr = _qadr(m)
    d0 = native_data(robot, prev.pipeline_state)
    d1 = native_data(robot, new.pipeline_state)
    info = prev.info
    k_c = float(info["k_c"])

    # Torso velocity in the torso frame: the free joint's linear velocity is in the world frame,
    # its angular velocity in the body frame.
    rot = _quat2mat(d1.qpos[3:7])
    v = rot.T @ d1.qvel[0:3]
    w = d1.qvel[3:6]
    # Cross-check against native MuJoCo's velocity of the trunk frame, freshly computed.
    fresh = mujoco.MjData(m)
    fresh.qpos[:], fresh.qvel[:] = d1.qpos, d1.qvel
    mujoco.mj_forward(m, fresh)
    res = np.zeros(6)
    mujoco.mj_objectVelocity(m, fresh, mujoco.mjtObj.mjOBJ_XBODY, robot.trunk_body, res, 1)
    np.testing.assert_allclose(res[3:], v, atol=1e-4)
    np.testing.assert_allclose(res[:3], w, atol=1e-4)

    desired = float(info["command"])
    assert cfg.task.kind == "linear"
    r_vel = np.clip(v[0] * cfg.task.direction / desired, 0.0, 1.0)
    r_trans = k_c * (v[1] ** 2 + w[2] ** 2)

    tau = np.array(d1.actuator_force)  # the torque actually applied at the last substep
    q0, q1 = d0.qpos[qadr], d1.qpos[qadr]

    # Feet: contact forces from mj_contactForce, foot-centre velocities from mj_objectVelocity,
    # both read off the last substep's forward pass as stored in the data.
    f1, n1 = native_foot_forces(robot, d1)
    f0, _ = native_foot_forces(robot, d0)
    contact = n1 > CONTACT_FORCE_THRESHOLD
    slip = 0.0
    for k, site in enumerate(robot.foot_sites):
        mujoco.mj_objectVelocity(m, d1, mujoco.mjtObj.mjOBJ_SITE, int(site), res, 0)
        if contact[k]:
            slip += res[3] ** 2 + res[4] ** 2 + res[2] ** 2

    terms = dict(
        velocity=r_vel,
        transverse_rotation=r_trans,
        torso_height=k_c * (d1.qpos[2] - float(info["initial_height"])) ** 2,
        torque=k_c * np.sum(tau**2),
        joint_speed=k_c * np.sum(d1.qvel[vadr] ** 2),
        slip=k_c * slip,
        work=k_c * abs(np.dot(tau, q1 - q0)),
        ground_impact=k_c * np.sum((f1 - f0) ** 2),
        z_acceleration=k_c * d1.qvel[2] ** 2,
    )
    return {name: getattr(cfg.reward, name) * value for name, value in terms.items()}, tau, d0


def _check_reward_terms(bundle, rollout):
    checked = 0
    first = rollout[0][0]
    for prev, action, new in rollout:
        if float(new.done):
            continue
        want, _, _ = paper_reward_terms(bundle, prev, action, new)
        for name, value in want.items():
            got = float(new.metrics[f"reward/{name}"])
            assert got == pytest.approx(value, rel=2e-3, abs=1e-6), (name, got, value)
        # h0 is the episode's first torso height, carried unchanged.
        assert float(prev.info["initial_height"]) == pytest.approx(float(first.pipeline_state.qpos[2]))
        checked += 1
    assert checked >= 3
    # The rollout moves: the recomputed terms are not trivially zero.
    assert any(abs(float(new.metrics["reward/velocity"])) > 0 for _, _, new in rollout)
    assert any(abs(float(new.metrics["reward/slip"])) > 0 for _, _, new in rollout)
    assert any(abs(float(new.metrics["reward/ground_impact"])) > 0 for _, _, new in rollout)


def test_reward_terms_match_paper_formulas(forward_env):
    _check_reward_terms(forward_env, random_rollout(forward_env, k_c=1.0))


def test_reward_terms_match_paper_formulas_randomized(forward_env_rand):
    _check_reward_terms(forward_env_rand, random_rollout(forward_env_rand, k_c=1.0))


def test_reward_terms_at_partial_k_c(forward_env):
    _check_reward_terms(forward_env, random_rollout(forward_env, k_c=0.4, seed=2))


def test_applied_torque_is_the_pd_law(forward_env, forward_env_rand):
    """With one substep per control step (the randomised fixture), the applied torque is the PD
    law on the previous control step's data and the action's target, times the motor strength."""
    bundle = forward_env_rand
    assert bundle.cfg.env.substeps == 1
    cfg, robot = bundle.cfg, bundle.env.robot
    m = robot.mj_model
    qadr, vadr = _qadr(m)
    for prev, action, new in random_rollout(bundle):
        if float(new.done):
            continue
        d0 = native_data(robot, prev.pipeline_state)
        d1 = native_data(robot, new.pipeline_state)
        k_c = float(prev.info["k_c"])
        target = np.clip(robot.standing_pose + cfg.env.action_scale * np.asarray(action, np.float64),
                         m.jnt_range[1:, 0], m.jnt_range[1:, 1])
        low, high = cfg.randomization.motor_strength_range
        centre = 0.5 * (low + high)
        strength = centre + k_c * (low + np.asarray(prev.info["rand_motor"]) * (high - low) - centre)
        pd = cfg.env.kp * (target - d0.qpos[qadr]) - cfg.env.kd * d0.qvel[vadr]
        want = strength * np.clip(pd, -TORQUE_LIMIT, TORQUE_LIMIT)
        np.testing.assert_allclose(d1.actuator_force, want, rtol=1e-4, atol=1e-3)
        np.testing.assert_allclose(d1.actuator_force, d1.ctrl, rtol=1e-6)
        np.testing.assert_allclose(np.asarray(new.info["last_target"]), target, atol=1e-5)
    # Default physics (2 substeps): what MuJoCo applied is what the env commanded.
    for _, _, new in random_rollout(forward_env):
        np.testing.assert_allclose(np.asarray(new.pipeline_state.actuator_force),
                                   np.asarray(new.pipeline_state.ctrl), rtol=1e-6)


def test_strong_motor_is_not_capped(forward_env_rand):
    """Motor strength 1.1 and a saturating target: the applied torque is 1.1 * 33.5 N*m, the
    torque the reward sees (not MuJoCo's ctrlrange cap of 33.5)."""
    bundle = forward_env_rand
    state = set_info(bundle.reset(jax.random.PRNGKey(8)), k_c=1.0, rand_motor=jnp.ones(12))
    action = jnp.array([3.0, 4.0, -4.0] * 4)  # far from the standing pose: |PD| >> 33.5
    new = bundle.step(state, action)
    applied = np.asarray(new.pipeline_state.actuator_force, np.float64)
    assert np.max(np.abs(applied)) == pytest.approx(1.1 * TORQUE_LIMIT, rel=1e-5)
    weight = bundle.cfg.reward.torque
    assert float(new.metrics["reward/torque"]) == pytest.approx(weight * np.sum(applied**2), rel=1e-4)


def test_penalties_vanish_at_zero_k_c(forward_env, forward_env_rand):
    for bundle in (forward_env, forward_env_rand):
        rollout = random_rollout(bundle, k_c=0.0, seed=1)
        for _, _, new in rollout:
            assert float(new.info["k_c"]) == 0.0  # carried through the step (and a reset)
            for name in PENALTIES:
                assert float(new.metrics[f"reward/{name}"]) == 0.0, name
            assert float(new.reward) == pytest.approx(float(new.metrics["reward/velocity"]))
        # And they do not vanish at k_c = 1 on the same actions.
        full = random_rollout(bundle, k_c=1.0, seed=1)
        assert any(float(new.metrics["reward/torque"]) < 0.0 for _, _, new in full)


# --- randomisation in the step ------------------------------------------------------------------
def test_randomization_reaches_the_physics(forward_env_rand):
    bundle = forward_env_rand
    cfg, robot = bundle.cfg, bundle.env.robot
    m = robot.mj_model
    k_c = 0.8
    state = set_info(bundle.reset(jax.random.PRNGKey(11)), k_c=k_c)
    new = bundle.step(state, jnp.zeros(12))
    d1 = native_data(robot, new.pipeline_state)
    # Friction of every floor-foot contact: the world's draw at this k_c.
    low, high = cfg.randomization.friction_range
    centre = 0.5 * (low + high)
    friction = centre + k_c * (low + float(state.info["rand_friction"]) * (high - low) - centre)
    assert d1.ncon > 0
    for i in range(d1.ncon):
        assert d1.contact.friction[i][0] == pytest.approx(friction, rel=1e-5)
    # The torso's COM, in the torso frame: the XML's plus k_c * r * draw.
    b = robot.trunk_body
    com_local = d1.xmat[b].reshape(3, 3).T @ (d1.xipos[b] - d1.xpos[b])
    want = m.body_ipos[b] + k_c * cfg.randomization.com_range * np.asarray(state.info["rand_com"])
    np.testing.assert_allclose(com_local, want, atol=2e-6)
    assert np.abs(com_local - m.body_ipos[b]).max() > 1e-4


def test_pushes_reach_the_torso(forward_env_rand):
    """The push of one substep is the last substep's xfrc_applied (one substep per step here)."""
    bundle = forward_env_rand
    rcfg = bundle.cfg.randomization
    assert rcfg.push_duration <= bundle.cfg.env.sim_dt and bundle.cfg.env.substeps == 1
    base = bundle.reset(jax.random.PRNGKey(12))
    trunk = bundle.env.robot.trunk_body
    for k_c in (1.0, 0.5):
        forces, torques = [], []
        for i in range(40):
            state = set_info(base, k_c=k_c, rng=jax.random.PRNGKey(100 + i))
            xfrc = np.asarray(bundle.step(state, jnp.zeros(12)).pipeline_state.xfrc_applied, np.float64)
            others = np.arange(len(xfrc)) != trunk
            assert np.all(xfrc[others] == 0.0)
            forces.append(np.linalg.norm(xfrc[trunk, :3]))
            torques.append(np.linalg.norm(xfrc[trunk, 3:]))
        forces, torques = np.array(forces), np.array(torques)
        on = forces > 0
        # A push shorter than the 5 ms substep is applied for one substep at the same impulse.
        impulse_scale = rcfg.push_duration / bundle.cfg.env.sim_dt
        np.testing.assert_allclose(forces[on], k_c * rcfg.push_force * impulse_scale, rtol=1e-5)
        np.testing.assert_allclose(torques[torques > 0], k_c * rcfg.push_torque * impulse_scale, rtol=1e-5)
        assert 8 <= on.sum() <= 32  # p = 0.5 over 40 steps (|z| < 3.8)


def test_no_pushes_when_disabled(forward_env):
    for _, _, new in random_rollout(forward_env):
        assert np.all(np.asarray(new.pipeline_state.xfrc_applied) == 0.0)


# --- episodes ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def standing_episode(forward_env):
    """Zero actions for episode_length + 2 steps, one jitted lax.scan."""
    env, cfg = forward_env.env, forward_env.cfg
    length = cfg.env.episode_length

    def body(state, _):
        new = env.step(state, jnp.zeros(12))
        out = dict(
            done=new.done, truncation=new.info["truncation"], fell=new.metrics["episode/fell"],
            step=new.info["step"], total=new.metrics["reward/total"], ep_return=new.metrics["episode/return"],
            ep_length=new.metrics["episode/length"], qpos=new.pipeline_state.qpos[:7],
            final_obs=new.info["final_obs"], obs=new.obs,
        )
        return new, out

    state = forward_env.reset(jax.random.PRNGKey(0))
    final, out = jax.jit(lambda s: jax.lax.scan(body, s, None, length=length + 2))(state)
    return state, final, jax.tree.map(np.asarray, out)


def test_standing_robot_stays_up_for_the_episode(forward_env, standing_episode):
    cfg = forward_env.cfg
    length = cfg.env.episode_length
    assert length == 3500
    first, _, out = standing_episode
    done = out["done"]
    # No done before the time limit; a truncation exactly at step 3500; not a fall.
    assert np.all(done[: length - 1] == 0.0)
    assert done[length - 1] == 1.0
    assert out["truncation"][length - 1] == 1.0
    assert out["fell"][length - 1] == 0.0
    assert np.all(out["fell"] == 0.0)
    assert np.all(out["truncation"][: length - 1] == 0.0)
    assert out["ep_length"][length - 1] == length
    # The robot stood: torso height and position barely changed over the 35 s.
    h0 = float(first.pipeline_state.qpos[2])
    assert np.abs(out["qpos"][: length - 1, 2] - h0).max() < 0.03
    assert np.abs(out["qpos"][: length - 1, :2]).max() < 0.2
    # The episode's return is the sum of its rewards (the paper's, unclipped: reward/total).
    assert out["ep_return"][length - 1] == pytest.approx(out["total"][:length].astype(np.float64).sum(),
                                                       rel=1e-3, abs=1e-3)
    assert np.all(out["ep_return"][: length - 1] == 0.0)  # only reported when done


def test_time_limit_auto_reset(forward_env, standing_episode):
    cfg, robot = forward_env.cfg, forward_env.env.robot
    length = cfg.env.episode_length
    _, _, out = standing_episode
    # The step counter counts 1..3500, then restarts: 0 on the reset transition, then 1, 2.
    np.testing.assert_array_equal(out["step"][: length - 1], np.arange(1, length))
    np.testing.assert_array_equal(out["step"][length - 1:], [0, 1, 2])
    assert out["done"][length] == 0.0 and out["done"][length + 1] == 0.0
    # final_obs carries the last observation of the old episode: its torso height is the
    # pre-reset one, not the new episode's obs.
    pre_reset_height = out["qpos"][length - 2, 2]
    assert out["final_obs"][length - 1][0] == pytest.approx(pre_reset_height, abs=0.02)
    assert not np.allclose(out["final_obs"][length - 1], out["obs"][length - 1])
    # Elsewhere final_obs is the observation itself.
    np.testing.assert_array_equal(out["final_obs"][: length - 1], out["obs"][: length - 1])
    # The new episode starts from the settled pose.
    np.testing.assert_allclose(out["qpos"][length - 1], robot.settled_qpos[:7], atol=1e-6)


@pytest.fixture(scope="module")
def pushed_over(forward_env):
    """A standing robot rolled 90 degrees about its x axis, stepped once."""
    state = forward_env.reset(jax.random.PRNGKey(2))
    qpos = np.asarray(state.pipeline_state.qpos).copy()
    qpos[3:7] = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]
    state = _with_qpos(state, qpos)
    return state, forward_env.step(state, jnp.zeros(12))


def test_pushed_over_robot_terminates(pushed_over):
    _, new = pushed_over
    assert float(new.done) == 1.0
    assert float(new.metrics["episode/fell"]) == 1.0
    assert float(new.metrics["episode/done"]) == 1.0
    assert float(new.info["truncation"]) == 0.0
    assert float(new.metrics["episode/length"]) == 1.0
    assert float(new.metrics["episode/return"]) == pytest.approx(float(new.metrics["reward/total"]))


def test_fall_auto_reset(forward_env, pushed_over):
    robot = forward_env.env.robot
    _, new = pushed_over
    assert int(new.info["step"]) == 0
    assert float(new.info["episode_return"]) == 0.0
    q = np.asarray(new.pipeline_state.qpos)
    np.testing.assert_allclose(q[:7], robot.settled_qpos[:7], atol=1e-6)  # upright again
    np.testing.assert_array_equal(np.asarray(new.pipeline_state.qvel), 0.0)
    np.testing.assert_allclose(np.asarray(new.info["last_target"]), robot.standing_pose, atol=1e-6)
    # final_obs is the fallen robot's observation: roll ~ 90 degrees; obs is the new episode's.
    final_obs, obs = np.asarray(new.info["final_obs"]), np.asarray(new.obs)
    assert final_obs[1] == pytest.approx(math.pi / 2, abs=0.15)
    assert abs(obs[1]) < 0.1
    assert obs[0] == pytest.approx(q[2], abs=0.03)


def test_leaving_the_arena_truncates(forward_env):
    cfg = forward_env.cfg
    state = forward_env.reset(jax.random.PRNGKey(6))
    qpos = np.asarray(state.pipeline_state.qpos).copy()
    qpos[0] = cfg.env.arena_half_size + 0.5
    new = forward_env.step(_with_qpos(state, qpos), jnp.zeros(12))
    assert float(new.done) == 1.0
    assert float(new.info["truncation"]) == 1.0
    assert float(new.metrics["episode/fell"]) == 0.0
    assert int(new.info["step"]) == 0
    assert abs(float(new.pipeline_state.qpos[0])) < 1e-6  # back at the origin
    # And just inside the arena nothing happens.
    qpos[0] = cfg.env.arena_half_size - 0.5
    inside = forward_env.step(_with_qpos(state, qpos), jnp.zeros(12))
    assert float(inside.done) == 0.0 and float(inside.info["truncation"]) == 0.0


def test_nan_world_terminates_alone(forward_env_batch):
    batch = forward_env_batch
    states = batch.reset(jax.random.split(jax.random.PRNGKey(5), 4))
    actions = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (4, 12)), jnp.float32)
    clean = batch.step(states, actions)
    qvel = states.pipeline_state.qvel.at[2, 0].set(jnp.nan)
    bad = batch.step(states.replace(pipeline_state=states.pipeline_state.replace(qvel=qvel)), actions)

    np.testing.assert_array_equal(np.asarray(clean.done), 0.0)
    np.testing.assert_array_equal(np.asarray(bad.done), [0.0, 0.0, 1.0, 0.0])
    assert float(bad.metrics["episode/fell"][2]) == 1.0  # a termination, not bootstrapped
    assert float(bad.info["truncation"][2]) == 0.0
    # Nothing non-finite leaks out of the NaN world.
    assert float(bad.reward[2]) == 0.0
    np.testing.assert_array_equal(np.asarray(bad.info["final_obs"][2]), 0.0)
    for leaf in jax.tree.leaves((bad.obs, bad.reward, bad.metrics, bad.info)):
        leaf = np.asarray(leaf)
        if np.issubdtype(leaf.dtype, np.floating):
            assert np.all(np.isfinite(leaf))
    for name in rewards.TERMS:
        assert float(bad.metrics[f"reward/{name}"][2]) == 0.0
    # The world was reset to a finite state.
    assert np.all(np.isfinite(np.asarray(bad.pipeline_state.qpos[2])))
    assert np.all(np.isfinite(np.asarray(bad.pipeline_state.qvel[2])))
    assert int(bad.info["step"][2]) == 0
    # The other worlds are exactly what they would have been without the NaN.
    keep = np.array([0, 1, 3])
    for a, b in zip(jax.tree.leaves(clean), jax.tree.leaves(bad)):
        a, b = np.asarray(a), np.asarray(b)
        if a.ndim and a.shape[0] == 4:
            np.testing.assert_allclose(b[keep], a[keep], rtol=1e-6, atol=1e-6)


def test_final_obs_is_obs_when_not_done(forward_env):
    for _, _, new in random_rollout(forward_env):
        if not float(new.done):
            np.testing.assert_array_equal(np.asarray(new.info["final_obs"]), np.asarray(new.obs))
            assert float(new.info["truncation"]) == 0.0


def test_step_bookkeeping(forward_env):
    robot = forward_env.env.robot
    rollout = random_rollout(forward_env)
    for i, (prev, action, new) in enumerate(rollout):
        assert int(new.info["step"]) == i + 1
        np.testing.assert_allclose(np.asarray(new.info["prev_joint_pos"]),
                                   np.asarray(new.pipeline_state.qpos)[robot.qpos_adr], atol=1e-7)
        assert float(new.info["episode_return"]) == pytest.approx(
            float(prev.info["episode_return"]) + float(new.metrics["reward/total"]), abs=1e-6)
        # Metrics carry the forward velocity in the torso frame.
        q = np.asarray(new.pipeline_state.qpos, np.float64)
        v = _quat2mat(q[3:7]).T @ np.asarray(new.pipeline_state.qvel, np.float64)[:3]
        assert float(new.metrics["velocity/forward"]) == pytest.approx(v[0], abs=1e-5)
        # And the tracking errors against forward's command (0.8, 0, 0).
        w = np.asarray(new.pipeline_state.qvel, np.float64)[3:6]
        errors = [new.metrics[f"velocity/error_{a}"] for a in ("vx", "vy", "wz")]
        np.testing.assert_allclose(np.asarray(errors), np.abs([v[0] - 0.8, v[1], w[2]]), atol=1e-5)


# --- omni: the command (V_x^, V_y^, W_z^) -------------------------------------------------------
def test_omni_observation_ends_with_the_command(omni_env, forward_env):
    env, cfg = omni_env.env, omni_env.cfg
    state = omni_env.reset(jax.random.PRNGKey(0))
    assert state.obs.shape == (52,) and state.info["command"].shape == (3,)
    np.testing.assert_array_equal(np.asarray(state.obs[49:]), np.asarray(state.info["command"]))
    mean, std = (np.asarray(a) for a in env.obs_normalizer())
    paper_mean, paper_std = (np.asarray(a) for a in forward_env.env.obs_normalizer())
    np.testing.assert_array_equal(mean[:49], paper_mean)
    np.testing.assert_array_equal(std[:49], paper_std)
    np.testing.assert_array_equal(mean[49:], 0.0)
    np.testing.assert_array_equal(std[49:], cfg.env.obs_scale.command)


def test_omni_metrics_have_the_same_keys_everywhere(omni_env, forward_env):
    reset = omni_env.reset(jax.random.PRNGKey(0))
    (_, _, stepped), *_ = random_rollout(omni_env, num_steps=8, action_scale=0.5)
    paper = forward_env.reset(jax.random.PRNGKey(0))
    assert set(reset.metrics) == set(stepped.metrics) == set(paper.metrics)
    assert {"velocity/error_vx", "velocity/error_vy", "velocity/error_wz"} <= set(reset.metrics)


def test_omni_command_is_redrawn_in_the_step_and_rewarded(omni_env):
    """resample_every = 3: the command changes after steps 3 and 6, inside the jitted step; each
    step's velocity term, transverse term and errors use the command the policy acted on."""
    cfg = omni_env.cfg
    assert cfg.task.resample_every == 3
    floor_v, floor_w = cfg.task.tracking_floor
    rollout = random_rollout(omni_env, num_steps=8, action_scale=0.5)
    for i, (prev, _, new) in enumerate(rollout):
        assert not float(new.done)
        step = i + 1
        assert int(new.info["step"]) == step
        before, after = np.asarray(prev.info["command"]), np.asarray(new.info["command"])
        assert np.array_equal(before, after) == (step % 3 != 0), step
        np.testing.assert_array_equal(np.asarray(new.obs[49:]), after)  # the next action sees it
        q = np.asarray(new.pipeline_state.qpos, np.float64)
        qd = np.asarray(new.pipeline_state.qvel, np.float64)
        v, w = _quat2mat(q[3:7]).T @ qd[:3], qd[3:6]
        c = before.astype(np.float64)
        r_vel = (max(1 - math.hypot(v[0] - c[0], v[1] - c[1]) / max(math.hypot(c[0], c[1]), floor_v), 0)
                 + max(1 - abs(w[2] - c[2]) / max(abs(c[2]), floor_w), 0)) / 2  # the two kernels averaged
        assert float(new.metrics["reward/velocity"]) == pytest.approx(cfg.reward.velocity * r_vel,
                                                                    rel=1e-3, abs=1e-6)
        assert float(new.metrics["reward/transverse_rotation"]) == pytest.approx(
            cfg.reward.transverse_rotation * ((v[0] - c[0]) ** 2 + (v[1] - c[1]) ** 2 + (w[2] - c[2]) ** 2),
            rel=1e-3, abs=1e-6)
        errors = [float(new.metrics[f"velocity/error_{a}"]) for a in ("vx", "vy", "wz")]
        np.testing.assert_allclose(errors, np.abs([v[0] - c[0], v[1] - c[1], w[2] - c[2]]), atol=1e-4)
    # The rollout tracks something: the velocity term is not trivially 0 or 1.
    r = [float(new.metrics["reward/velocity"]) for _, _, new in rollout]
    assert 0.0 < min(r) and max(r) < cfg.reward.velocity


def test_with_command_sets_info_and_observation(omni_env):
    env = omni_env.env
    state = env.with_command(omni_env.reset(jax.random.PRNGKey(1)), [0.3, -0.1, 0.7])
    np.testing.assert_allclose(np.asarray(state.info["command"]), [0.3, -0.1, 0.7], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(state.obs[49:]), [0.3, -0.1, 0.7], rtol=1e-6)
    batch = jax.tree.map(lambda x: jnp.stack([x, x]), state)
    commands = jnp.array([[0.1, 0.2, 0.3], [-0.4, 0.0, 1.0]])
    batch = env.with_command(batch, commands)
    np.testing.assert_array_equal(np.asarray(batch.obs[:, 49:]), np.asarray(commands))
    np.testing.assert_array_equal(np.asarray(batch.obs[:, :49]), np.asarray(state.obs[None, :49].repeat(2, 0)))


# --- task sets (batch.py) ---------------------------------------------------------------------
def _moving(state, qvel):
    """`state`'s robot given body velocities (forward, sideways, yaw: what the tasks reward)."""
    return state.replace(pipeline_state=state.pipeline_state.replace(qvel=jnp.asarray(qvel, jnp.float32)))


def test_a_world_of_a_task_set_plays_its_own_task():
    """A world of task 1 in an env of (forward, turn_cw) gets turn_cw's command, observation,
    reward terms and tracked velocity, as turn_cw's own env gives them; task 0 stays forward's.
    (`transition` without the physics step: the same measurements into both envs.)"""
    fwd, cw = load_config("forward"), load_config("turn_cw")
    both = make_env(fwd, (fwd.task, cw.task))
    alone = {0: make_env(fwd), 1: make_env(cw)}
    assert both.observation_size == 49
    from a1_brax.robot import measure
    qvel = np.zeros(18)
    qvel[[0, 1, 5]] = [0.5, 0.1, -0.7]  # forward, sideways (m/s), yaw (rad/s)
    terms = {}
    for task in (0, 1):
        key = jax.random.PRNGKey(task)
        mine, theirs = both.reset(key, task), alone[task].reset(key)
        assert int(mine.info["task"]) == task
        assert float(mine.info["command"]) == float(theirs.info["command"]) == pytest.approx((0.8, 1.0)[task])
        np.testing.assert_array_equal(np.asarray(mine.obs), np.asarray(theirs.obs))
        data = _moving(mine, qvel).pipeline_state
        m = measure(both.robot, data)
        args = (m, mine.info["last_target"], m.joint_pos, jnp.zeros(12), jnp.asarray(True), jax.random.PRNGKey(9))
        got, want = both.transition(mine.info, *args), alone[task].transition(theirs.info, *args)
        assert isinstance(got, Transition) and jax.tree.structure(got) == jax.tree.structure(want)  # a pytree
        for name in rewards.TERMS:
            assert float(got.terms[name]) == pytest.approx(float(want.terms[name]), rel=1e-6, abs=1e-9), name
        np.testing.assert_array_equal(np.asarray(got.obs), np.asarray(want.obs))
        terms[task] = got.terms
    # The two tasks really differ here: forward pays V_x / 0.8, turn_cw pays -W_z / 1.0.
    v, w = float(m.lin_vel[0]), float(m.ang_vel[2])
    assert v > 0.4 and w < -0.6
    assert float(terms[0]["velocity"]) == pytest.approx(fwd.reward.velocity * v / 0.8, rel=1e-5)
    assert float(terms[1]["velocity"]) == pytest.approx(cw.reward.velocity * min(-w / 1.0, 1.0), rel=1e-5)


def test_tasks_that_observe_differently_cannot_share_an_env():
    fwd, speed = load_config("forward"), load_config("forward_speed")
    with pytest.raises(ConfigError, match="cannot share one env"):
        make_env(fwd, (fwd.task, speed.task))
