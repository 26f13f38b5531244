"""a1_brax/robot.py: the model, ids by name, the settled pose, the PD law, and the MJX
measurements against native MuJoCo."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from a1_brax import robot as R
from a1_brax.config import load_config
from support import native_data, native_foot_forces

LEGS = ("FR", "FL", "RR", "RL")
G = 9.81
_forward = jax.jit(mjx.forward)  # one compiled MJX forward pass for the module


def _mjx_forward(robot, qpos, qvel, ctrl):
    """MJX data of (qpos, qvel, ctrl) after a forward pass (always the same avals: one compile)."""
    data = mjx.make_data(robot.mjx_model, impl="jax").replace(
        qpos=jnp.asarray(qpos, jnp.float32), qvel=jnp.asarray(qvel, jnp.float32),
        ctrl=jnp.asarray(ctrl, jnp.float32))
    return _forward(robot.mjx_model, data)


@pytest.fixture(scope="module")
def robot():
    return R.load_robot(load_config("forward").env)


@pytest.fixture(scope="module")
def settled(robot, forward_env):
    """The env's settled standing mjx.Data (PD torques, one forward pass) and the same state in
    native MuJoCo after mj_forward."""
    data = forward_env.env._init_data
    m = robot.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.settled_qpos
    d.qvel[:] = 0.0
    d.ctrl[:] = np.asarray(data.ctrl)
    mujoco.mj_forward(m, d)
    return data, d


def test_total_mass(robot):
    # Unitree A1: ~12 kg; the paper says "12.5 kg robot"; the published figures sum to 12.45 kg.
    assert robot.mj_model.body_mass.sum() == pytest.approx(12.45, abs=0.05)


def test_ids_found_by_name(robot):
    m = robot.mj_model
    assert m.body(robot.trunk_body).name == "trunk"
    assert m.geom(robot.floor_geom).name == "floor"
    # Every colliding geom but the feet and the floor, the trunk's and the hips' marked as the body.
    names = {m.geom(g).name: bool(f) for g, f in zip(robot.body_geoms, robot.fall_geoms)}
    assert names == {"trunk": True, **{f"{leg}_{part}": part == "hip" for leg in LEGS
                                        for part in ("hip", "thigh", "calf")}}
    for i, leg in enumerate(LEGS):
        assert m.geom(robot.foot_geoms[i]).name == f"{leg}_foot"
        assert m.site(robot.foot_sites[i]).name == f"{leg}_foot"
        assert m.body(robot.foot_bodies[i]).name == f"{leg}_calf"
        # The foot geom and site belong to the calf body.
        assert m.geom_bodyid[robot.foot_geoms[i]] == robot.foot_bodies[i]
        assert m.site_bodyid[robot.foot_sites[i]] == robot.foot_bodies[i]
    for i, name in enumerate(R.JOINTS):
        joint = m.joint(name)
        assert robot.qpos_adr[i] == joint.qposadr[0]
        assert robot.qvel_adr[i] == joint.dofadr[0]
        np.testing.assert_allclose([robot.joint_lower[i], robot.joint_upper[i]], joint.range)
        # Actuator i drives joint i.
        assert m.actuator_trnid[i, 0] == joint.id
    # Free joint first: the leg joints are qpos 7..18, qvel 6..17, FR, FL, RR, RL x hip/thigh/calf.
    np.testing.assert_array_equal(robot.qpos_adr, np.arange(7, 19))
    np.testing.assert_array_equal(robot.qvel_adr, np.arange(6, 18))
    assert R.JOINTS[0] == "FR_hip_joint" and R.JOINTS[-1] == "RL_calf_joint"


def test_standing_pose_is_within_joint_ranges(robot):
    assert np.all(robot.standing_pose > robot.joint_lower)
    assert np.all(robot.standing_pose < robot.joint_upper)


def test_settled_pose(robot):
    q = robot.settled_qpos
    assert 0.22 < robot.stand_height < 0.30
    assert robot.stand_height == q[2]
    np.testing.assert_array_equal(q[:2], 0.0)
    # Upright: the torso's z axis within ~3 degrees of vertical.
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, q[3:7] / np.linalg.norm(q[3:7]))
    assert rot.reshape(3, 3)[2, 2] > np.cos(np.deg2rad(3.0))
    # Joints close to the standing pose (the PD law holds it against gravity).
    np.testing.assert_allclose(q[robot.qpos_adr], robot.standing_pose, atol=0.15)


def test_settled_pose_is_at_rest(robot):
    """Half a second more of native simulation under the PD law barely moves it."""
    m = robot.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.settled_qpos
    for _ in range(int(0.5 / m.opt.timestep)):
        tau = robot.kp * (robot.standing_pose - d.qpos[robot.qpos_adr]) - robot.kd * d.qvel[robot.qvel_adr]
        d.ctrl[:] = np.clip(tau, -R.TORQUE_LIMIT, R.TORQUE_LIMIT)
        mujoco.mj_step(m, d)
    assert abs(d.qpos[2] - robot.stand_height) < 0.005
    assert np.abs(d.qvel).max() < 0.05


def test_foot_contact_forces_match_native(robot, settled):
    data, d = settled
    got_world, got_normal = jax.jit(lambda x: R.foot_contact_forces(robot, x))(data)
    want_world, want_normal = native_foot_forces(robot, d)
    assert d.ncon == 4  # the four feet, nothing else touches the floor
    np.testing.assert_allclose(np.asarray(got_world), want_world, atol=0.05)
    np.testing.assert_allclose(np.asarray(got_normal), want_normal, atol=0.05)
    # Standing still: the floor carries the weight, pushing up on every foot.
    weight = robot.mj_model.body_mass.sum() * G
    assert np.asarray(got_world)[:, 2].sum() == pytest.approx(weight, rel=0.02)
    assert np.all(np.asarray(got_world)[:, 2] > 0.1 * weight / 4)
    np.testing.assert_allclose(np.asarray(got_world).sum(0)[:2], 0.0, atol=0.02 * weight)


def _touching_states(robot, n: int, seed: int):
    """`n` native states after mj_forward with some feet (and often other geoms) pressed into the
    floor: the settled pose lowered by up to 2 cm, tilted, legs bent at random, moving, random
    torques."""
    rng = np.random.default_rng(seed)
    m = robot.mj_model
    out = []
    for _ in range(n):
        d = mujoco.MjData(m)
        q = robot.settled_qpos.copy()
        q[:2] += rng.normal(0, 0.1, 2)
        q[2] -= rng.uniform(0.0, 0.02)
        quat = q[3:7] + rng.normal(0, 0.1, 4)
        q[3:7] = quat / np.linalg.norm(quat)
        q[robot.qpos_adr] += rng.uniform(-0.3, 0.3, 12)
        d.qpos[:] = q
        d.qvel[:] = rng.normal(0, 0.5, m.nv)
        d.ctrl[:] = rng.uniform(-20, 20, 12)
        mujoco.mj_forward(m, d)
        out.append(d)
    return out


@pytest.mark.parametrize("name", ["a1", "menagerie_a1"])
def test_foot_contact_sensors_are_the_mj_contactForce_sums(name):
    """The sensor readings give what mj_contactForce gives over every floor-foot contact: on native
    MuJoCo data (robot.measure's native path), and on MJX data (after its own forward pass, read
    back with get_data), where some feet touch and some do not."""
    robot = R.load_robot(load_config("forward", {"env.robot": name}).env)
    m = robot.mj_model
    names = [m.sensor(i).name for i in range(m.nsensor)]
    assert names == [f"{leg}_foot_contact" for leg in LEGS]
    assert all(m.sensor(i).objid[0] == robot.floor_geom and m.sensor(i).refid[0] == robot.foot_geoms[i]
               for i in range(4))
    forward = jax.jit(mjx.forward)
    touched = []
    for d in _touching_states(robot, 4, seed=1):
        got_world, got_normal = R.foot_contact_forces(robot, d, np)
        want_world, want_normal = native_foot_forces(robot, d)
        np.testing.assert_allclose(got_world, want_world, atol=1e-6)
        np.testing.assert_allclose(got_normal, want_normal, atol=1e-6)
        data = forward(robot.mjx_model, mjx.make_data(robot.mjx_model, impl="jax").replace(
            qpos=jnp.asarray(d.qpos, jnp.float32), qvel=jnp.asarray(d.qvel, jnp.float32),
            ctrl=jnp.asarray(d.ctrl, jnp.float32)))
        got_world, got_normal = (np.asarray(x) for x in R.foot_contact_forces(robot, data))
        want_world, want_normal = native_foot_forces(robot, native_data(robot, data))
        np.testing.assert_allclose(got_world, want_world, atol=1e-3, rtol=1e-5)
        np.testing.assert_allclose(got_normal, want_normal, atol=1e-3, rtol=1e-5)
        touched.append(want_normal > 0)
    touched = np.array(touched)
    assert touched.any() and not touched.all()  # feet on and off the floor


@pytest.mark.parametrize("name", ["a1", "menagerie_a1"])
def test_native_measure_is_mujocos_functions(name):
    """robot.measure on native data (numpy) against MuJoCo's own functions: mj_contactForce for
    the feet, mj_objectVelocity for the torso and feet, mju_quat2Mat for the orientation."""
    robot = R.load_robot(load_config("forward", {"env.robot": name}).env)
    m = robot.mj_model
    res, rot = np.zeros(6), np.zeros(9)
    for d in _touching_states(robot, 2, seed=2):
        meas = R.measure(robot, d, xp=np)
        force, normal = native_foot_forces(robot, d)
        np.testing.assert_allclose(meas.foot_force, force, atol=1e-6)
        np.testing.assert_array_equal(meas.foot_contact, (normal > R.CONTACT_FORCE_THRESHOLD).astype(np.float32))
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, robot.trunk_body, res, 1)
        np.testing.assert_allclose(meas.lin_vel, res[3:], atol=1e-9)
        np.testing.assert_allclose(meas.ang_vel, res[:3], atol=1e-9)
        mujoco.mju_quat2Mat(rot, d.qpos[3:7] / np.linalg.norm(d.qpos[3:7]))
        np.testing.assert_allclose(meas.torso_rotmat, rot.reshape(3, 3), atol=1e-12)
        for k, site in enumerate(robot.foot_sites):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, int(site), res, 0)
            np.testing.assert_allclose(meas.foot_vel[k], res[3:], atol=1e-9)
            np.testing.assert_allclose(meas.foot_ang_vel[k], res[:3], atol=1e-9)


def test_measure_on_settled(robot, settled):
    data, _ = settled
    m = jax.jit(lambda x: R.measure(robot, x))(data)
    np.testing.assert_array_equal(np.asarray(m.foot_contact), 1.0)
    assert float(m.fall_contact) == 0.0 and float(m.knee_contact) == 0.0
    assert float(m.penetration) == 0.0
    assert float(m.torso_height) == pytest.approx(robot.stand_height, abs=1e-6)
    np.testing.assert_allclose(np.asarray(m.torso_rotmat) @ np.asarray(m.torso_rotmat).T, np.eye(3), atol=1e-5)


def _moving_state(robot, seed=0):
    """A random moving state: native MjData after mj_forward, and the same in MJX."""
    rng = np.random.default_rng(seed)
    m = robot.mj_model
    d = mujoco.MjData(m)
    q = robot.settled_qpos.copy()
    q[:3] += rng.normal(0, 0.02, 3)
    quat = q[3:7] + rng.normal(0, 0.2, 4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[robot.qpos_adr] += rng.uniform(-0.3, 0.3, 12)
    d.qpos[:] = q
    d.qvel[:] = rng.normal(0, 1.0, m.nv)
    mujoco.mj_forward(m, d)
    return d, _mjx_forward(robot, d.qpos, d.qvel, d.ctrl)


@pytest.mark.parametrize("seed", [0, 1])
def test_body_point_velocity_matches_native(robot, seed):
    d, mx = _moving_state(robot, seed)
    lin, ang = jax.jit(lambda x: R.body_point_velocity(
        x, robot.mjx_model, robot.foot_bodies, x.site_xpos[robot.foot_sites]))(mx)
    res = np.zeros(6)
    for k, site in enumerate(robot.foot_sites):
        mujoco.mj_objectVelocity(robot.mj_model, d, mujoco.mjtObj.mjOBJ_SITE, int(site), res, 0)
        # mj_objectVelocity returns [angular, linear].
        np.testing.assert_allclose(np.asarray(lin[k]), res[3:], atol=2e-4, rtol=1e-3)
        np.testing.assert_allclose(np.asarray(ang[k]), res[:3], atol=2e-4, rtol=1e-3)
    assert np.abs(np.asarray(lin)).max() > 0.1  # the state does move


def test_measure_velocities_match_native(robot):
    """Torso-frame velocities against mj_objectVelocity of the trunk body frame (mjOBJ_XBODY:
    mjOBJ_BODY would be the inertial frame, whose axes are the principal axes), in its local frame,
    and foot velocities against the sites'."""
    d, mx = _moving_state(robot, seed=3)
    meas = jax.jit(lambda x: R.measure(robot, x))(mx)
    res = np.zeros(6)
    mujoco.mj_objectVelocity(robot.mj_model, d, mujoco.mjtObj.mjOBJ_XBODY, robot.trunk_body, res, 1)
    np.testing.assert_allclose(np.asarray(meas.lin_vel), res[3:], atol=2e-4, rtol=1e-3)
    np.testing.assert_allclose(np.asarray(meas.ang_vel), res[:3], atol=2e-4, rtol=1e-3)
    mujoco.mj_objectVelocity(robot.mj_model, d, mujoco.mjtObj.mjOBJ_XBODY, robot.trunk_body, res, 0)
    np.testing.assert_allclose(np.asarray(meas.world_lin_vel), res[3:], atol=2e-4, rtol=1e-3)
    np.testing.assert_allclose(np.asarray(meas.joint_pos), d.qpos[7:19], atol=1e-6)
    np.testing.assert_allclose(np.asarray(meas.joint_vel), d.qvel[6:18], atol=1e-6)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, d.qpos[3:7])
    np.testing.assert_allclose(np.asarray(meas.torso_rotmat), rot.reshape(3, 3), atol=1e-5)
    for k, site in enumerate(robot.foot_sites):
        mujoco.mj_objectVelocity(robot.mj_model, d, mujoco.mjtObj.mjOBJ_SITE, int(site), res, 0)
        np.testing.assert_allclose(np.asarray(meas.foot_vel[k]), res[3:], atol=2e-4, rtol=1e-3)
        np.testing.assert_allclose(np.asarray(meas.foot_ang_vel[k]), res[:3], atol=2e-4, rtol=1e-3)


def test_roll_pitch_matches_euler():
    rng = np.random.default_rng(0)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)
        # ZYX: q = q_z(yaw) * q_y(pitch) * q_x(roll).
        qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
        qy = np.array([np.cos(pitch / 2), 0, np.sin(pitch / 2), 0])
        qx = np.array([np.cos(roll / 2), np.sin(roll / 2), 0, 0])
        tmp, q = np.zeros(4), np.zeros(4)
        mujoco.mju_mulQuat(tmp, qz, qy)
        mujoco.mju_mulQuat(q, tmp, qx)
        np.testing.assert_allclose(np.asarray(R.roll_pitch(jnp.asarray(q))), [roll, pitch], atol=1e-5)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, q)
        np.testing.assert_allclose(np.asarray(R.quat_to_rotmat(jnp.asarray(q))), rot.reshape(3, 3), atol=1e-5)


def test_pd_torque(robot):
    rng = np.random.default_rng(0)
    nq, nv = robot.mj_model.nq, robot.mj_model.nv
    qpos = rng.normal(0, 0.3, nq)
    qvel = rng.normal(0, 3.0, nv)
    target = robot.standing_pose + rng.normal(0, 0.2, 12)
    q, qd = qpos[7:19], qvel[6:18]
    raw = robot.kp * (target - q) - robot.kd * qd
    want = np.clip(raw, -33.5, 33.5)
    got = np.asarray(robot.pd_torque(jnp.asarray(target), jnp.asarray(qpos), jnp.asarray(qvel)))
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)
    assert robot.kp == 60.0 and robot.kd == 1.5  # configs/base.toml
    # The same law in numpy (native MuJoCo's MjData), exactly: pd_law with xp = numpy.
    host = robot.pd_torque(target, qpos, qvel, xp=np)
    assert isinstance(host, np.ndarray) and host.dtype == np.float64
    np.testing.assert_array_equal(host, np.clip(raw, -33.5, 33.5))


def test_pd_torque_clips_to_limit(robot):
    qpos = np.zeros(robot.mj_model.nq)
    qvel = np.zeros(robot.mj_model.nv)
    target = np.array([3.0, -3.0, 0.1] * 4)  # 60 * 3 = 180 N*m, clipped; 60 * 0.1 = 6 N*m, not
    got = np.asarray(robot.pd_torque(jnp.asarray(target), jnp.asarray(qpos), jnp.asarray(qvel)))
    np.testing.assert_allclose(got, [33.5, -33.5, 6.0] * 4, rtol=1e-6)
    # A big joint velocity alone saturates too (damping).
    qvel[6:18] = 100.0
    got = np.asarray(robot.pd_torque(jnp.zeros(12), jnp.asarray(qpos), jnp.asarray(qvel)))
    np.testing.assert_allclose(got, -33.5, rtol=1e-6)
    # Motor strength scales the clipped torque and so the limit.
    got = np.asarray(robot.pd_torque(jnp.asarray(target), jnp.zeros(robot.mj_model.nq),
                                     jnp.zeros(robot.mj_model.nv), jnp.full(12, 1.1)))
    np.testing.assert_allclose(got, np.array([33.5, -33.5, 6.0] * 4) * 1.1, rtol=1e-6)


def test_mujoco_applies_the_pd_torque_unclipped(robot):
    """MuJoCo applies exactly the torque the PD law returns (clipping is the PD law's job), so a
    motor strength above 1 really gives more than 33.5 N*m and the torque reward sees what is
    applied."""
    m = robot.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.settled_qpos
    d.ctrl[:] = np.full(12, 1.1 * R.TORQUE_LIMIT)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, d.ctrl, rtol=1e-9)
    np.testing.assert_allclose(d.qfrc_actuator[robot.qvel_adr], d.ctrl, rtol=1e-9)
    mx = _mjx_forward(robot, d.qpos, d.qvel, d.ctrl)
    np.testing.assert_allclose(np.asarray(mx.actuator_force), 1.1 * R.TORQUE_LIMIT, rtol=1e-6)


def test_load_robot_is_cached():
    env_cfg = load_config("forward").env
    assert R.load_robot(env_cfg) is R.load_robot(load_config("turn_cw").env)


def test_physics_options_from_config():
    env_cfg = load_config("forward", {"env.solver_iterations": 3, "env.ls_iterations": 5,
                                      "env.sim_dt": 0.0025}).env
    m = R.load_mj_model(env_cfg)
    assert m.opt.timestep == 0.0025
    assert m.opt.iterations == 3
    assert m.opt.ls_iterations == 5
