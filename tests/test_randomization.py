"""a1_brax/randomization.py: ranges of the physical values, the randomised model, pushes; the
robust profile's ranges, its models in MJX and native MuJoCo, its PD gains and latency."""

from __future__ import annotations

import copy
import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from support import EnvBundle, native_data, set_info
from mujoco import mjx

from a1_brax import native, randomization
from a1_brax.config import ConfigError, load_config
from a1_brax.env import make_env
from a1_brax.robot import TORQUE_LIMIT, load_robot

NUM_DRAWS = 10_000
PAPER_DRAWS = {"rand_com", "rand_friction", "rand_motor"}


@pytest.fixture(scope="module")
def rcfg():
    return load_config("forward").randomization


@pytest.fixture(scope="module")
def robot():
    return load_robot(load_config("forward").env)


@pytest.fixture(scope="module")
def draws(rcfg, robot):
    keys = jax.random.split(jax.random.PRNGKey(123), NUM_DRAWS)
    return jax.vmap(lambda k: randomization.sample_draws(k, rcfg, robot.mj_model.nbody))(keys)


def _physical(draws, k_c, cfg, robot):
    fn = jax.jit(jax.vmap(lambda d: randomization.physical_values(d, jnp.asarray(k_c, jnp.float32), cfg, robot)))
    return {k: np.asarray(v) for k, v in fn(draws).items()}


def test_documented_ranges(rcfg):
    # The paper (docs/DESIGN.md's reading): COM +-1.5 mm, friction U(0.5, 1.25), motor strength U(0.9, 1.1).
    assert rcfg.enabled
    assert rcfg.com_range == 0.0015
    assert rcfg.friction_range == (0.5, 1.25)
    assert rcfg.motor_strength_range == (0.9, 1.1)
    assert (rcfg.push_force, rcfg.push_force_prob) == (1000.0, 0.5)
    assert (rcfg.push_torque, rcfg.push_torque_prob) == (100.0, 0.05)


def test_draw_shapes(draws):
    assert draws["rand_com"].shape == (NUM_DRAWS, 3)
    assert draws["rand_friction"].shape == (NUM_DRAWS,)
    assert draws["rand_motor"].shape == (NUM_DRAWS, 12)


def test_full_curriculum_spans_the_ranges(draws, rcfg, robot):
    p = _physical(draws, 1.0, rcfg, robot)
    com, fric, motor = p["com_offset"], p["friction"], p["motor_strength"]
    assert com.shape == (NUM_DRAWS, 3) and fric.shape == (NUM_DRAWS,) and motor.shape == (NUM_DRAWS, 12)
    r = 0.0015
    tol = 1e-6
    assert np.all(np.abs(com) <= r + tol)
    assert np.all((fric >= 0.5 - tol) & (fric <= 1.25 + tol))
    assert np.all((motor >= 0.9 - tol) & (motor <= 1.1 + tol))
    # 10k uniform draws come within 1% of each bound (a miss has probability 0.99 ** 10000).
    for axis in range(3):
        assert com[:, axis].min() < -0.99 * r and com[:, axis].max() > 0.99 * r
    span = 0.01 * 0.75
    assert fric.min() < 0.5 + span and fric.max() > 1.25 - span
    assert motor.min() < 0.9 + 0.002 and motor.max() > 1.1 - 0.002
    # Uniform: mean at the centre, std (b - a) / sqrt(12), each per axis / joint.
    np.testing.assert_allclose(com.mean(0), 0.0, atol=0.05 * r)
    np.testing.assert_allclose(com.std(0), 2 * r / np.sqrt(12), rtol=0.05)
    assert fric.mean() == pytest.approx(0.875, abs=0.01)
    assert fric.std() == pytest.approx(0.75 / np.sqrt(12), rel=0.05)
    np.testing.assert_allclose(motor.mean(0), 1.0, atol=0.003)
    np.testing.assert_allclose(motor.std(0), 0.2 / np.sqrt(12), rtol=0.05)
    # Motors are randomised per joint, independently.
    corr = np.corrcoef(motor.T)[np.triu_indices(12, 1)]
    assert np.all(np.abs(corr) < 0.05)


def test_zero_curriculum_gives_the_centre(draws, rcfg, robot):
    p = _physical(draws, 0.0, rcfg, robot)
    assert np.all(p["com_offset"] == 0.0)
    np.testing.assert_allclose(p["friction"], 0.875, atol=1e-6)
    np.testing.assert_allclose(p["motor_strength"], 1.0, atol=1e-6)


def test_half_curriculum_halves_the_spread(draws, rcfg, robot):
    full = _physical(draws, 1.0, rcfg, robot)
    half = _physical(draws, 0.5, rcfg, robot)
    centre = {"com_offset": 0.0, "friction": 0.875, "motor_strength": 1.0}
    for k, c in centre.items():
        np.testing.assert_allclose(half[k] - c, 0.5 * (full[k] - c), atol=1e-6, err_msg=k)


def test_disabled_gives_nominal_values(draws, rcfg, robot):
    off = dataclasses.replace(rcfg, enabled=False)
    p = _physical(draws, 1.0, off, robot)
    assert np.all(p["com_offset"] == 0.0)
    np.testing.assert_allclose(p["friction"], 0.875, atol=1e-6)
    np.testing.assert_allclose(p["motor_strength"], 1.0, atol=1e-6)


def test_randomized_model(robot):
    model = robot.mjx_model
    offset = jnp.array([0.001, -0.0007, 0.0012])
    phys = {"com_offset": offset, "friction": jnp.asarray(1.1), "motor_strength": jnp.ones(12)}
    new = randomization.randomized_model(model, robot, phys)
    ipos0, ipos1 = np.asarray(model.body_ipos), np.asarray(new.body_ipos)
    # The trunk's COM moves by the offset (from the XML's inertial pos), nothing else moves.
    np.testing.assert_allclose(ipos0[robot.trunk_body], [0.0, 0.0041, -0.0005], atol=1e-7)
    np.testing.assert_allclose(ipos1[robot.trunk_body] - ipos0[robot.trunk_body], offset, atol=1e-7)
    others = np.arange(len(ipos0)) != robot.trunk_body
    np.testing.assert_array_equal(ipos1[others], ipos0[others])
    # Every geom's sliding friction is the draw; torsional and rolling friction stay.
    f0, f1 = np.asarray(model.geom_friction), np.asarray(new.geom_friction)
    np.testing.assert_allclose(f1[:, 0], 1.1, rtol=1e-6)
    np.testing.assert_array_equal(f1[:, 1:], f0[:, 1:])
    for g in (robot.floor_geom, *robot.foot_geoms):
        assert f0[g, 0] == pytest.approx(0.875)  # the nominal value is the range's centre


def _pushes(rcfg, k_c, n=NUM_DRAWS, seed=7):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    fn = jax.jit(jax.vmap(lambda k: randomization.sample_push(k, jnp.asarray(k_c, jnp.float32), rcfg)))
    out = np.asarray(fn(keys), np.float64)
    assert out.shape == (n, 6)
    return out[:, :3], out[:, 3:]


def _check_pushes(force, torque, f_mag, t_mag, p_f, p_t):
    n = len(force)
    fn, tn = np.linalg.norm(force, axis=1), np.linalg.norm(torque, axis=1)
    f_on, t_on = fn > 0, tn > 0
    # Bernoulli frequencies within 5 standard deviations.
    assert f_on.mean() == pytest.approx(p_f, abs=5 * np.sqrt(p_f * (1 - p_f) / n))
    assert t_on.mean() == pytest.approx(p_t, abs=5 * np.sqrt(p_t * (1 - p_t) / n))
    np.testing.assert_allclose(fn[f_on], f_mag, rtol=1e-5)
    np.testing.assert_allclose(tn[t_on], t_mag, rtol=1e-5)
    # Uniform directions on the sphere: mean ~ 0, each component's second moment 1/3.
    for vec, on, mag in ((force, f_on, f_mag), (torque, t_on, t_mag)):
        unit = vec[on] / mag
        m = len(unit)
        np.testing.assert_allclose(unit.mean(0), 0.0, atol=5 * np.sqrt(1 / 3 / m))
        np.testing.assert_allclose((unit**2).mean(0), 1 / 3, atol=5 * np.sqrt(4 / 45 / m))
    # Force and torque are drawn independently.
    both = (f_on & t_on).mean()
    assert both == pytest.approx(p_f * p_t, abs=5 * np.sqrt(p_f * p_t / n))


def test_push_frequencies_and_magnitudes(rcfg):
    force, torque = _pushes(rcfg, 1.0)
    _check_pushes(force, torque, 1000.0, 100.0, 0.5, 0.05)


def test_push_follows_curriculum(rcfg):
    assert rcfg.push_follows_curriculum
    force, torque = _pushes(rcfg, 0.3)
    _check_pushes(force, torque, 300.0, 30.0, 0.5, 0.05)
    force, torque = _pushes(rcfg, 0.0, n=200)
    assert np.all(force == 0.0) and np.all(torque == 0.0)


def test_push_ignores_curriculum_when_switched_off(rcfg):
    cfg = dataclasses.replace(rcfg, push_follows_curriculum=False)
    force, torque = _pushes(cfg, 0.3)
    _check_pushes(force, torque, 1000.0, 100.0, 0.5, 0.05)


def test_push_config_values_are_used(rcfg):
    cfg = dataclasses.replace(rcfg, push_force=200.0, push_force_prob=0.2, push_torque=7.0,
                              push_torque_prob=0.3)
    force, torque = _pushes(cfg, 1.0)
    _check_pushes(force, torque, 200.0, 7.0, 0.2, 0.3)


def test_disabled_gives_no_push(rcfg):
    off = dataclasses.replace(rcfg, enabled=False)
    force, torque = _pushes(off, 1.0, n=500)
    assert np.all(force == 0.0) and np.all(torque == 0.0)


# --- beyond the paper: the robust profile --------------------------------------------------------
@pytest.fixture(scope="module")
def robust():
    return load_config("forward", profile="robust").randomization


@pytest.fixture(scope="module")
def robot_fl(robot):
    """The robot with a frictionloss on every leg joint (0.2 N*m, both A1 models'), which MJX needs
    to randomise it (`check_model`); the robot itself where its model has one already."""
    if np.all(robot.mj_model.dof_frictionloss[robot.qvel_adr] > 0.0):
        return robot
    model = copy.deepcopy(robot.mj_model)
    model.dof_frictionloss[robot.qvel_adr] = 0.2
    return dataclasses.replace(robot, mj_model=model, mjx_model=mjx.put_model(model, impl="jax"))


@pytest.fixture(scope="module")
def robust_draws(robust, robot_fl):
    keys = jax.random.split(jax.random.PRNGKey(321), NUM_DRAWS)
    return jax.vmap(lambda k: randomization.sample_draws(k, robust, robot_fl.mj_model.nbody))(keys)


@pytest.fixture(scope="module")
def robust_full(robust_draws, robust, robot_fl):
    return _physical(robust_draws, 1.0, robust, robot_fl)


def _spans(x, low, high, frac=0.01):
    """Inside [low, high] (float32 rounding) and within `frac` of the width of each bound."""
    tol = 1e-6 * max(1.0, abs(high))
    assert x.min() >= low - tol and x.max() <= high + tol, (x.min(), x.max(), low, high)
    assert x.min() < low + frac * (high - low) and x.max() > high - frac * (high - low), (x.min(), x.max())


def test_paper_configuration_draws_nothing_new(rcfg, robust, robot):
    """The paper's configuration draws its three variates from the same keys as ever, gets the
    same three physical values, and its model differs from the XML's only in the torso COM and
    the friction; the robust ranges leave those three draws as they were."""
    key = jax.random.PRNGKey(5)
    paper = randomization.sample_draws(key, rcfg, robot.mj_model.nbody)
    assert set(paper) == PAPER_DRAWS
    k_com, k_fric, k_motor = jax.random.split(key, 3)
    np.testing.assert_array_equal(paper["rand_com"], jax.random.uniform(k_com, (3,), minval=-1.0, maxval=1.0))
    np.testing.assert_array_equal(paper["rand_friction"], jax.random.uniform(k_fric, ()))
    np.testing.assert_array_equal(paper["rand_motor"], jax.random.uniform(k_motor, (12,)))
    more = randomization.sample_draws(key, robust, robot.mj_model.nbody)
    assert set(more) > PAPER_DRAWS
    for k in PAPER_DRAWS:
        np.testing.assert_array_equal(more[k], paper[k])

    phys = randomization.physical_values(paper, jnp.asarray(0.8), rcfg, robot)
    assert set(phys) == {"com_offset", "friction", "motor_strength"}
    model = robot.mjx_model
    new = randomization.randomized_model(model, robot, phys)
    changed = set()
    for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(model), jax.tree_util.tree_leaves(new)):
        if not np.array_equal(np.asarray(a), np.asarray(b)):
            changed.add(jax.tree_util.keystr(path))
    assert changed == {".body_ipos", ".geom_friction"}
    # Bit for bit the paper's model: the torso row moved by the offset, column 0 set.
    np.testing.assert_array_equal(new.body_ipos, model.body_ipos.at[robot.trunk_body].add(phys["com_offset"]))
    np.testing.assert_array_equal(new.geom_friction, model.geom_friction.at[:, 0].set(phys["friction"]))


def test_robust_values_stay_inside_and_span_their_ranges(robust_full, robust, robot_fl):
    p, r = robust_full, robust
    m = robot_fl.mj_model
    n, nbody = NUM_DRAWS, m.nbody
    assert p["mass_scale"].shape == (n, nbody) and p["link_com_offset"].shape == (n, nbody, 3)
    _spans(p["mass_scale"][:, 1:], *r.mass_scale_range)
    for b in range(1, nbody):  # every body, each axis
        _spans(p["mass_scale"][:, b], *r.mass_scale_range)
        for axis in range(3):
            _spans(p["link_com_offset"][:, b, axis], -r.link_com_range, r.link_com_range)
    leg = robot_fl.qvel_adr
    free = np.setdiff1d(np.arange(m.nv), leg)
    for field, bounds in (("dof_damping", r.joint_damping_range), ("dof_frictionloss", r.joint_frictionloss_range),
                          ("dof_armature", r.joint_armature_range)):
        v = p[field]
        assert v.shape == (n, m.nv)
        np.testing.assert_array_equal(v[:, free], np.broadcast_to(getattr(m, field)[free].astype(np.float32), (n, free.size)))
        np.testing.assert_array_equal(v[:, leg], np.repeat(v[:, leg[:1]], 12, axis=1))  # one draw a world
        _spans(v[:, leg[0]], *bounds)
    for gain, nominal, bounds in (("kp", robot_fl.kp, r.kp_scale_range), ("kd", robot_fl.kd, r.kd_scale_range)):
        assert p[gain].shape == (n, 12)
        for j in range(12):
            _spans(p[gain][:, j], nominal * bounds[0], nominal * bounds[1])
        corr = np.corrcoef(p[gain].T)[np.triu_indices(12, 1)]  # per joint, independently
        assert np.all(np.abs(corr) < 0.05)
    # Latency: 0, 1 or 2 substeps of 5 ms (0 to 1 control step), each a third of the worlds.
    lat = p["latency"]
    assert lat.dtype == np.int32 and set(np.unique(lat)) == {0, 1, 2}
    for value in (0, 1, 2):
        assert (lat == value).mean() == pytest.approx(1 / 3, abs=5 * np.sqrt(2 / 9 / n))
    # Contacts: every geom the world's time constant and solimp, the rest of both as the model's.
    solref, solimp = p["geom_solref"], p["geom_solimp"]
    assert solref.shape == (n, m.ngeom, 2) and solimp.shape == (n, m.ngeom, 5)
    np.testing.assert_array_equal(solref, np.repeat(solref[:, :1], m.ngeom, axis=1))
    np.testing.assert_array_equal(solimp, np.repeat(solimp[:, :1], m.ngeom, axis=1))
    np.testing.assert_array_equal(solref[:, 0, 1], np.float32(m.geom_solref[0, 1]))
    np.testing.assert_array_equal(solimp[:, 0, 3:], np.broadcast_to(m.geom_solimp[0, 3:].astype(np.float32), (n, 2)))
    _spans(solref[:, 0, 0], *r.contact_timeconst_range)
    hard, soft = (np.array(e) for e in r.contact_solimp_range)
    t = (solimp[:, 0, :3] - hard) / (soft - hard)  # on the segment: one position for all three
    np.testing.assert_allclose(t, np.repeat(t[:, :1], 3, axis=1), atol=1e-4)
    _spans(t[:, 0], 0.0, 1.0)
    for i in range(3):
        _spans(solimp[:, 0, i], min(hard[i], soft[i]), max(hard[i], soft[i]))


def test_robust_values_follow_the_curriculum(robust_draws, robust_full, robust, robot_fl):
    """value = nominal + k_c (draw - nominal): half the spread about the model's value at 0.5."""
    half = _physical(robust_draws, 0.5, robust, robot_fl)
    m = robot_fl.mj_model
    nominal = {"mass_scale": 1.0, "link_com_offset": 0.0, "kp": robot_fl.kp, "kd": robot_fl.kd,
               "dof_damping": m.dof_damping, "dof_frictionloss": m.dof_frictionloss,
               "dof_armature": m.dof_armature, "geom_solref": m.geom_solref, "geom_solimp": m.geom_solimp}
    for key, c in nominal.items():
        c = np.asarray(c, np.float32)
        np.testing.assert_allclose(half[key] - c, 0.5 * (robust_full[key] - c),
                                   atol=1e-6 * max(1.0, np.abs(c).max()), err_msg=key)
    # latency: floor(k_c * U(0, 3)) = floor(0.5 * U(0, 3)) in {0, 1}
    u = 3.0 * np.asarray(robust_draws["rand_latency"])
    np.testing.assert_array_equal(half["latency"], np.floor(0.5 * u).astype(np.int32))
    assert set(np.unique(half["latency"])) == {0, 1}


def _world(phys, w):
    return {k: np.asarray(v)[w] for k, v in phys.items()}


def test_zero_curriculum_is_the_model(robust_draws, robust, robot_fl):
    """At k_c = 0 the MJX model is the robot's, bit for bit, with its own gains and no latency;
    the native model likewise, its joint and contact values the model's in float32."""
    draws = jax.tree.map(lambda x: x[:4], robust_draws)
    zero = _physical(draws, 0.0, robust, robot_fl)
    np.testing.assert_array_equal(zero["latency"], 0)
    np.testing.assert_array_equal(zero["kp"], np.float32(robot_fl.kp))
    np.testing.assert_array_equal(zero["kd"], np.float32(robot_fl.kd))
    np.testing.assert_array_equal(zero["mass_scale"], 1.0)
    model = robot_fl.mjx_model
    fields = ("body_mass", "body_inertia", "body_subtreemass", "dof_damping", "dof_frictionloss",
              "dof_armature", "geom_solref", "geom_solimp")
    for w in range(4):
        new = randomization.randomized_model(model, robot_fl, _world(zero, w))
        for field in fields:
            np.testing.assert_array_equal(getattr(new, field), getattr(model, field), err_msg=field)
        mj = randomization.randomized_model(copy.deepcopy(robot_fl.mj_model), robot_fl, _world(zero, w))
        for field in ("body_mass", "body_inertia", "body_subtreemass"):
            np.testing.assert_array_equal(getattr(mj, field), getattr(robot_fl.mj_model, field), err_msg=field)
        for field in fields[3:]:
            np.testing.assert_array_equal(getattr(mj, field), getattr(robot_fl.mj_model, field).astype(np.float32),
                                          err_msg=field)


def test_native_and_mjx_models_get_the_same_values(robust_draws, robust, robot_fl):
    """One world's values written into the MJX model and into a native copy give the same model,
    each field as the hand formula says; the subtree masses as MuJoCo's mj_setConst sums them."""
    draws = jax.tree.map(lambda x: x[:3], robust_draws)
    phys = _physical(draws, 0.7, robust, robot_fl)
    m0 = robot_fl.mj_model
    batched = jax.jit(jax.vmap(lambda p: randomization.randomized_model(robot_fl.mjx_model, robot_fl, p)))(
        {k: jnp.asarray(v) for k, v in phys.items()})
    fields = ("body_ipos", "body_mass", "body_inertia", "body_subtreemass", "dof_damping",
              "dof_frictionloss", "dof_armature", "geom_friction", "geom_solref", "geom_solimp")
    for w in range(3):
        p = _world(phys, w)
        mj = randomization.randomized_model(copy.deepcopy(m0), robot_fl, p)
        for field in fields:
            np.testing.assert_allclose(np.asarray(getattr(batched, field))[w], getattr(mj, field),
                                       rtol=1e-6, atol=1e-9, err_msg=field)
        ipos = m0.body_ipos + p["link_com_offset"]
        ipos[robot_fl.trunk_body] += p["com_offset"]
        np.testing.assert_allclose(mj.body_ipos, ipos, atol=1e-12)
        np.testing.assert_allclose(mj.body_mass, m0.body_mass * p["mass_scale"], rtol=1e-12)
        np.testing.assert_allclose(mj.body_inertia, m0.body_inertia * p["mass_scale"][:, None], rtol=1e-12)
        np.testing.assert_array_equal(mj.geom_friction[:, 0], p["friction"])
        np.testing.assert_array_equal(mj.geom_friction[:, 1:], m0.geom_friction[:, 1:])
        np.testing.assert_array_equal(mj.dof_damping, p["dof_damping"])
        assert not np.allclose(mj.body_mass[1:], m0.body_mass[1:])  # the world really changed
        summed = copy.deepcopy(mj)
        mujoco.mj_setConst(summed, mujoco.MjData(summed))
        np.testing.assert_allclose(mj.body_subtreemass, summed.body_subtreemass, rtol=1e-12)


def test_frictionloss_needs_a_model_with_frictionloss(robust, robot, robot_fl):
    randomization.check_model(robot_fl, robust)  # > 0 on every leg joint: fine
    model = copy.deepcopy(robot.mj_model)
    model.dof_frictionloss[robot.qvel_adr[4]] = 0.0
    without = dataclasses.replace(robot, mj_model=model)
    with pytest.raises(ConfigError, match=r"randomization\.joint_frictionloss_range"):
        randomization.check_model(without, robust)
    randomization.check_model(without, dataclasses.replace(robust, joint_frictionloss_range=()))


# --- the robust env: PD gains and latency in the step, checked by hand in native MuJoCo ----------
@pytest.fixture(scope="module")
def robust_env(robot):
    """The robust profile's env with pushes off (so that a step can be replayed), two substeps a
    control step; frictionloss only where the robot model has one (`check_model`)."""
    overrides = {"randomization.push_force_prob": 0.0, "randomization.push_torque_prob": 0.0}
    if not np.all(robot.mj_model.dof_frictionloss[robot.qvel_adr] > 0.0):
        overrides["randomization.joint_frictionloss_range"] = []
    env = make_env(load_config("forward", overrides, profile="robust"))
    assert env.cfg.env.substeps == 2
    return EnvBundle(cfg=env.cfg, env=env, reset=jax.jit(env.reset), step=jax.jit(env.step))


def _replay(env, phys, start, target, previous, latency):
    """Native MuJoCo replay of one control step on the world's model: the PD law by hand, the
    previous target for the first `latency` substeps. Returns (torques (substeps, 12), data)."""
    robot = env.robot
    model = randomization.randomized_model(copy.deepcopy(robot.mj_model), robot, phys)
    d = copy.copy(start)
    qadr, vadr = robot.qpos_adr, robot.qvel_adr
    torques = []
    for sub in range(env.cfg.env.substeps):
        acting = previous if sub < latency else target
        pd = phys["kp"] * (acting - d.qpos[qadr]) - phys["kd"] * d.qvel[vadr]
        torques.append(phys["motor_strength"] * np.clip(pd, -TORQUE_LIMIT, TORQUE_LIMIT))
        d.ctrl[:] = torques[-1]
        mujoco.mj_step(model, d)
    return np.array(torques), d, model


@pytest.fixture(scope="module")
def latency_steps(robust_env):
    """For each latency L of 0, 1, 2 substeps: (state, action, next state) of the second step
    of an episode (so that the previous target is an action's, not the standing pose)."""
    b = robust_env
    rng = np.random.default_rng(3)
    first = b.step(b.reset(jax.random.PRNGKey(21)), jnp.asarray(rng.uniform(-1, 1, 12), jnp.float32))
    action = jnp.asarray(rng.uniform(-1, 1, 12), jnp.float32)
    out = {}
    for latency, unit in ((0, 0.1), (1, 0.5), (2, 0.9)):  # L = floor(3 u) at k_c = 1
        state = set_info(first, rand_latency=unit)
        out[latency] = (state, action, b.step(state, action))
    return out


def test_latency_and_gains_follow_the_pd_law(robust_env, latency_steps):
    """The torque of the step's last substep, and the state it ends in, are the PD law by hand
    with the world's kp, kd and motor strength, the previous target acting for exactly L
    substeps; a replay with another L misses by far more. native.physics_step agrees."""
    b = robust_env
    env, robot = b.env, b.env.robot
    for latency, (state, action, new) in latency_steps.items():
        assert float(new.done) == 0.0 and float(state.info["k_c"]) == 1.0
        phys = {k: np.asarray(v) for k, v in
                randomization.physical_values(state.info, state.info["k_c"], b.cfg.randomization, robot).items()}
        assert int(phys["latency"]) == latency
        assert np.abs(phys["kp"] / robot.kp - 1.0).max() > 0.05  # the gains really are another world's
        previous = np.asarray(state.info["last_target"], np.float64)
        target = np.asarray(new.info["last_target"], np.float64)
        np.testing.assert_allclose(target, np.clip(robot.standing_pose + b.cfg.env.action_scale * np.asarray(action),
                                                   robot.joint_lower, robot.joint_upper), atol=1e-6)
        assert np.abs(target - previous).max() > 0.1
        start = native_data(robot, state.pipeline_state)
        applied = np.asarray(new.pipeline_state.actuator_force, np.float64)
        qvel = np.asarray(new.pipeline_state.qvel, np.float64)
        misses = {}
        for tried in (0, 1, 2):
            torques, d, _ = _replay(env, phys, start, target, previous, tried)
            misses[tried] = (np.abs(torques[-1] - applied).max(), np.abs(d.qvel - qvel).max())
        torque_miss, qvel_miss = misses[latency]
        # MJX (float32) and the C engine agree to about 3e-5 N*m and rad/s; one substep of the
        # wrong target misses by 10 N*m and 0.7 rad/s or more.
        assert torque_miss < 5e-3 and qvel_miss < 5e-3, misses
        for tried, (t_miss, v_miss) in misses.items():
            if tried != latency:
                assert t_miss > 1.0 and v_miss > 0.2, misses
        # The native evaluation's physics step: the same as the replay by hand.
        torques, d, model = _replay(env, phys, start, target, previous, latency)
        d_native = copy.copy(start)
        tau = native.physics_step(env, model, d_native, target, phys["motor_strength"], np.zeros(6),
                                  kp=phys["kp"], kd=phys["kd"], latency=phys["latency"], previous=previous)
        np.testing.assert_allclose(tau, torques[-1], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(d_native.qpos, d.qpos, rtol=1e-12, atol=1e-12)


def test_robust_contacts_reach_the_physics(robust_env, latency_steps):
    """Every floor contact of the step has the world's friction, time constant and solimp."""
    b = robust_env
    state, _, new = latency_steps[0]
    phys = randomization.physical_values(state.info, state.info["k_c"], b.cfg.randomization, b.env.robot)
    d = native_data(b.env.robot, new.pipeline_state)
    assert d.ncon > 0
    for i in range(d.ncon):
        assert d.contact.friction[i][0] == pytest.approx(float(phys["friction"]), rel=1e-6)
        np.testing.assert_allclose(d.contact.solref[i], np.asarray(phys["geom_solref"])[0], rtol=1e-6)
        np.testing.assert_allclose(d.contact.solimp[i], np.asarray(phys["geom_solimp"])[0], rtol=1e-6)
    nominal = b.env.robot.mj_model
    assert abs(float(phys["geom_solref"][0, 0]) - nominal.geom_solref[0, 0]) > 1e-4
