"""a1_brax/backend.py: the collision filter and the contact / constraint capacities against native
MuJoCo, the choice of implementation, and (where warp-lang is installed) MJX-Warp's physics and
environment step against MJX-JAX's."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from a1_brax import backend, randomization
from a1_brax.config import ConfigError, load_config, with_overrides
from a1_brax.env import make_env
from a1_brax.robot import load_mj_model, load_robot

needs_warp = pytest.mark.skipif(not backend.warp_installed(), reason=(
    "warp-lang does not import (install it with pip install -e \".[warp]\"): no MJX-Warp test"))

# Every geom at the origin, so that each pair the collision filter lets through is in contact.
# a (free) > b (hinge) > c (hinge); w has no joint: welded to a. d holds two geoms. f's geom
# collides with nothing by its bits, only through the explicit <pair> with the floor.
FILTER_XML = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="a"><freejoint/><geom name="a" type="sphere" size="0.05"/>
      <body name="b"><joint type="hinge"/><geom name="b" type="capsule" size="0.02 0.05"/>
        <body name="c"><joint type="hinge"/><geom name="c" type="box" size="0.03 0.03 0.03"/></body>
      </body>
      <body name="w"><geom name="w" type="sphere" size="0.04"/></body>
    </body>
    <body name="d"><freejoint/><geom name="d1" type="box" size="0.05 0.05 0.05"/>
      <geom name="d2" type="sphere" size="0.02"/></body>
    <body name="f"><freejoint/><geom name="f" type="cylinder" size="0.03 0.03" contype="2" conaffinity="2"/></body>
  </worldbody>
  <contact>
    <exclude body1="d" body2="c"/>
    <pair geom1="floor" geom2="f"/>
  </contact>
</mujoco>"""


def _native_pairs(m: mujoco.MjModel) -> set[tuple[int, int]]:
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return {tuple(sorted(map(int, g))) for g in d.contact.geom[:d.ncon]}


@pytest.mark.parametrize("filterparent", [True, False])
def test_collision_pairs_are_the_pairs_native_mujoco_collides(filterparent):
    m = mujoco.MjModel.from_xml_string(FILTER_XML)
    if not filterparent:
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    ours = {tuple(sorted(p[:2])) for p in backend.collision_pairs(m)}
    assert ours == _native_pairs(m)
    names = {tuple(sorted(m.geom(i).name for i in p)) for p in ours}
    assert ("f", "floor") in names and ("a", "w") not in names and ("c", "d1") not in names
    assert (("a", "b") in names) == (not filterparent) and (("b", "w") in names) == (not filterparent)
    assert ("a", "c") in names  # a grandchild is not filtered


def _sunk_a1(m: mujoco.MjModel) -> mujoco.MjData:
    """The A1 flat with its trunk box in the floor and every leg joint past a limit (thighs past
    the lower, hips and calves past the upper): every collision pair touching, every contact
    point and every limit row active."""
    d = mujoco.MjData(m)
    d.qpos[2] = -0.1
    low, high = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    d.qpos[7:] = np.where(np.arange(12) % 3 == 1, low - 0.05, high + 0.05)
    mujoco.mj_forward(m, d)
    return d


@pytest.mark.parametrize("cone, foot_condim, frictionloss", [
    ("pyramidal", 3, 0.0), ("elliptic", 3, 0.0), ("pyramidal", 6, 0.1), ("elliptic", 6, 0.0)])
def test_capacities_of_the_a1_are_what_native_mujoco_fills(cone, foot_condim, frictionloss):
    m = load_mj_model(load_config("forward").env)
    m.opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{cone.upper()}")
    feet = [m.geom(f"{leg}_foot").id for leg in ("FR", "FL", "RR", "RL")]
    m.geom_condim[feet] = foot_condim
    m.dof_frictionloss[6:] = frictionloss
    d = _sunk_a1(m)
    # Every robot geom collides with the floor: the trunk box (4 corners), and on each leg the hip
    # cylinder (4 rim points), the thigh and calf boxes (4 corners each) and the foot sphere (1).
    assert backend.contact_capacity(m) == d.ncon == 4 + 4 * (4 + 4 + 4 + 1) == 56
    rows = lambda dim: dim if cone == "elliptic" else 2 * (dim - 1)
    expected = 52 * rows(3) + 4 * rows(foot_condim) + 12 + 12 * (frictionloss > 0)
    assert backend.constraint_capacity(m) == d.nefc == expected


def test_capacities_bound_the_filter_models_contacts():
    m = mujoco.MjModel.from_xml_string(FILTER_XML)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert 0 < d.ncon <= backend.contact_capacity(m)
    assert 0 < d.nefc <= backend.constraint_capacity(m)


def test_the_jax_path_is_mjx_jax_unchanged():
    m = load_mj_model(load_config("forward").env)
    model = backend.put_model(m, "jax")
    assert model.impl == mjx.Impl.JAX
    ours, theirs = backend.make_data(m, "jax", 100), mjx.make_data(model, impl="jax")
    assert jax.tree.structure(ours) == jax.tree.structure(theirs)
    for a, b in zip(jax.tree.leaves(ours), jax.tree.leaves(theirs)):
        assert a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b)


@pytest.mark.parametrize("platform, installed, expected", [
    ("gpu", True, "warp"), ("gpu", False, "jax"), ("cpu", True, "jax"), ("cpu", False, "jax")])
def test_auto_picks_warp_on_a_gpu_with_warp_lang_else_jax(monkeypatch, platform, installed, expected):
    monkeypatch.setattr(backend.jax, "default_backend", lambda: platform)
    monkeypatch.setattr(backend, "warp_installed", lambda: installed)
    assert backend.resolve_impl("auto") == expected
    assert backend.resolve_impl("jax") == "jax" and backend.resolve_impl("warp") == "warp"
    assert backend.impl_name("auto") == {"warp": "MJX-Warp", "jax": "MJX-JAX"}[expected]


def test_the_default_is_auto_and_runs_mjx_jax_on_this_cpu():
    cfg = load_config("forward")
    assert cfg.env.impl == "auto"
    if jax.default_backend() == "cpu":
        assert make_env(with_overrides(cfg, {"env.num_worlds": 4})).robot.mjx_model.impl == mjx.Impl.JAX


def test_warp_without_warp_lang_is_a_config_error(monkeypatch):
    monkeypatch.setattr(backend, "warp_installed", lambda: False)
    m = load_mj_model(load_config("forward").env)
    for make in (lambda: backend.put_model(m, "warp"), lambda: backend.make_data(m, "warp", 4)):
        with pytest.raises(ConfigError, match=r"env\.impl.*warp-lang.*pip install"):
            make()


def _substeps(robot, model, data0, n: int):
    """One world: `n` physics substeps from `data0` under the PD law towards a bent pose, a push
    on the trunk during the first, the world's COM offset (3,) and friction () applied."""
    target = jnp.asarray(robot.standing_pose) + 0.2

    def world(com, friction, push):
        m = randomization.randomized_model(model, robot, {"com_offset": com, "friction": friction})

        def body(d, i):
            tau = robot.pd_torque(target, d.qpos, d.qvel)
            wrench = jnp.where(i == 0, push, 0.0)
            xfrc = jnp.zeros_like(d.xfrc_applied).at[robot.trunk_body].set(wrench)
            return mjx.step(m, d.replace(ctrl=tau, xfrc_applied=xfrc)), None

        return jax.lax.scan(body, data0, jnp.arange(n))[0]

    return world


@needs_warp
def test_warp_substeps_match_jax_per_world():
    robot = load_robot(load_config("forward").env)
    worlds = 3
    com = jnp.array([[0.0015, 0.0, 0.0], [0.0, -0.0015, 0.0], [0.0, 0.0, 0.0015]])
    friction = jnp.array([0.5, 0.9, 1.25])
    push = jnp.array([[200.0, 0, 0, 0, 0, 0], [0.0] * 6, [0, 100.0, 0, 0, 0, 5.0]])
    out = {}
    for impl in ("jax", "warp"):
        model = backend.put_model(robot.mj_model, impl)
        data = backend.make_data(robot.mj_model, impl, worlds)
        data = data.replace(qpos=jnp.asarray(robot.settled_qpos, jnp.float32))
        out[impl] = jax.jit(jax.vmap(_substeps(robot, model, data, 10)))(com, friction, push)
    a, b = out["jax"], out["warp"]
    assert a.qpos.shape == b.qpos.shape == (worlds, robot.mj_model.nq)
    for field, atol in (("qpos", 1e-4), ("qvel", 2e-3), ("xpos", 1e-4), ("xquat", 1e-4),
                        ("site_xpos", 1e-4), ("subtree_com", 1e-4), ("cvel", 2e-3)):
        np.testing.assert_allclose(getattr(b, field), getattr(a, field), atol=atol, err_msg=field)
    assert np.ptp(np.asarray(a.qpos[:, 0])) > 1e-3  # the worlds differ: the pushes took


@needs_warp
def test_warp_env_steps_match_jax(forward_env):
    """Five control steps of the env with MJX-Warp against MJX-JAX from the same resets and
    actions, three worlds: the physics, the measurements read off the foot contact sensors (the
    foot forces and the contact bits in the observation) and the rewards agree."""
    worlds, steps = 3, 5
    env = make_env(with_overrides(forward_env.cfg, {"env.impl": "warp", "env.num_worlds": worlds}))
    assert env.robot.mjx_model.impl == mjx.Impl.WARP
    keys = jax.random.split(jax.random.PRNGKey(3), worlds)
    actions = 0.3 * jax.random.normal(jax.random.PRNGKey(4), (steps, worlds, env.action_size))

    def rollout(env):
        def body(state, action):
            state = jax.vmap(env.step)(state, action)
            return state, (state.obs, state.reward, state.pipeline_state.qpos, state.info["prev_foot_force"])
        return jax.jit(lambda k, a: jax.lax.scan(body, jax.vmap(env.reset)(k), a)[1])(keys, actions)

    warp, ref = rollout(env), rollout(forward_env.env)
    for name, got, want, atol in zip(("obs", "reward", "qpos", "foot force"), warp, ref, (0.05, 1e-3, 1e-3, 1.0)):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=atol, err_msg=name)
    force = np.asarray(ref[3])
    assert force[..., 2].max() > 20.0  # the feet bear weight: the forces compared are not all zero
