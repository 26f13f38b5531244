"""a1_brax/randomization.py: ranges of the physical values, the randomised model, pushes."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import randomization
from a1_brax.config import load_config
from a1_brax.robot import load_robot

NUM_DRAWS = 10_000


@pytest.fixture(scope="module")
def rcfg():
    return load_config("forward").randomization


@pytest.fixture(scope="module")
def draws():
    keys = jax.random.split(jax.random.PRNGKey(123), NUM_DRAWS)
    return jax.vmap(randomization.sample_draws)(keys)


def _physical(draws, k_c, cfg):
    fn = jax.jit(jax.vmap(lambda d: randomization.physical_values(d, jnp.asarray(k_c, jnp.float32), cfg)))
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


def test_full_curriculum_spans_the_ranges(draws, rcfg):
    p = _physical(draws, 1.0, rcfg)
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


def test_zero_curriculum_gives_the_centre(draws, rcfg):
    p = _physical(draws, 0.0, rcfg)
    assert np.all(p["com_offset"] == 0.0)
    np.testing.assert_allclose(p["friction"], 0.875, atol=1e-6)
    np.testing.assert_allclose(p["motor_strength"], 1.0, atol=1e-6)


def test_half_curriculum_halves_the_spread(draws, rcfg):
    full = _physical(draws, 1.0, rcfg)
    half = _physical(draws, 0.5, rcfg)
    centre = {"com_offset": 0.0, "friction": 0.875, "motor_strength": 1.0}
    for k, c in centre.items():
        np.testing.assert_allclose(half[k] - c, 0.5 * (full[k] - c), atol=1e-6, err_msg=k)


def test_disabled_gives_nominal_values(draws, rcfg):
    off = dataclasses.replace(rcfg, enabled=False)
    p = _physical(draws, 1.0, off)
    assert np.all(p["com_offset"] == 0.0)
    np.testing.assert_allclose(p["friction"], 0.875, atol=1e-6)
    np.testing.assert_allclose(p["motor_strength"], 1.0, atol=1e-6)


def test_randomized_model(rcfg):
    robot = load_robot(load_config("forward").env)
    model = robot.mjx_model
    offset = jnp.array([0.001, -0.0007, 0.0012])
    new = randomization.randomized_model(model, robot.trunk_body, offset, jnp.asarray(1.1))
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
