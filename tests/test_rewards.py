"""a1_brax/rewards.py (and the task formulas of a1_brax/tasks.py): each of the 9 terms against the
paper's formula (section 4, with docs/DESIGN.md's readings), recomputed in plain numpy."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import rewards, tasks
from a1_brax.config import TASKS, load_config
from a1_brax.rewards import RewardInputs

N = 256  # random samples per check

# Table 1, typed from the paper.
TABLE_1 = dict(
    velocity=1.25, transverse_rotation=-0.9, torso_height=-1.0, torque=-0.0005, joint_speed=-0.0015,
    slip=-0.1, work=-0.125, ground_impact=-0.000015, z_acceleration=-2.0,
)


def random_inputs(seed: int, n: int = N, k_c=None, command=None, omni: bool = False) -> dict[str, np.ndarray]:
    """Random inputs of n steps; the command is (n,) V^ in U(0.1, 1.2), or (n, 3) for omni."""
    rng = np.random.default_rng(seed)
    shape = (n, 3) if omni else (n,)
    x = dict(
        k_c=rng.uniform(0.0, 1.0, n) if k_c is None else np.full(n, k_c),
        command=(rng.uniform(-1.2, 1.2, shape) if omni else rng.uniform(0.1, 1.2, shape)) if command is None
        else np.full(shape, command),
        torso_height=rng.uniform(0.15, 0.35, n),
        initial_height=rng.uniform(0.22, 0.28, n),
        lin_vel=rng.normal(0.0, 1.0, (n, 3)),
        ang_vel=rng.normal(0.0, 1.5, (n, 3)),
        world_lin_vel=rng.normal(0.0, 1.0, (n, 3)),
        torque=rng.uniform(-33.5, 33.5, (n, 12)),
        joint_pos=rng.uniform(-2.0, 2.0, (n, 12)),
        prev_joint_pos=rng.uniform(-2.0, 2.0, (n, 12)),
        joint_vel=rng.normal(0.0, 5.0, (n, 12)),
        foot_contact=rng.integers(0, 2, (n, 4)).astype(float),
        foot_vel=rng.normal(0.0, 0.5, (n, 4, 3)),
        foot_ang_vel=rng.normal(0.0, 2.0, (n, 4, 3)),
        foot_force=rng.normal(0.0, 40.0, (n, 4, 3)),
        prev_foot_force=rng.normal(0.0, 40.0, (n, 4, 3)),
    )
    return {k: v.astype(np.float32) for k, v in x.items()}


def to_inputs(x: dict[str, np.ndarray]) -> RewardInputs:
    return RewardInputs(**{k: jnp.asarray(v) for k, v in x.items()})


def inputs_for(task, seed: int, **kw) -> dict[str, np.ndarray]:
    return random_inputs(seed, omni=task.kind == "omni", **kw)


def omni_velocity_term(task, vx, vy, wz, c) -> np.ndarray:
    """The omni velocity term from its definition (configs/omni.toml), float64, batched."""
    planar, yaw = np.hypot(vx - c[:, 0], vy - c[:, 1]), np.abs(wz - c[:, 2])
    floor_v, floor_w = task.tracking_floor
    k_xy = np.maximum(1 - planar / np.maximum(np.hypot(c[:, 0], c[:, 1]), floor_v), 0)
    k_z = np.maximum(1 - yaw / np.maximum(np.abs(c[:, 2]), floor_w), 0)
    return (k_xy + k_z) / 2


def paper_terms(x: dict[str, np.ndarray], task) -> dict[str, np.ndarray]:
    """The 9 unweighted terms, straight from the paper (omni: docs/DESIGN.md), float64 numpy, batched."""
    kind, direction = task.kind, task.direction
    x = {k: v.astype(np.float64) for k, v in x.items()}
    k_c = x["k_c"]
    vx, vy = x["lin_vel"][:, 0], x["lin_vel"][:, 1]
    wz = x["ang_vel"][:, 2]
    desired = np.maximum(x["command"], tasks.MIN_DESIRED_SPEED)  # the documented division guard
    if kind == "omni":
        vel = omni_velocity_term(task, vx, vy, wz, x["command"])
        c = x["command"]
        transverse = (vx - c[:, 0]) ** 2 + (vy - c[:, 1]) ** 2 + (wz - c[:, 2]) ** 2
    elif kind == "linear":
        vel = np.clip(vx * direction / desired, 0.0, 1.0)
        transverse = vy**2 + wz**2
    elif kind == "speed":
        vel = np.maximum(1.0 - np.abs(vx / desired - 1.0), 0.0)
        transverse = vy**2 + wz**2
    else:
        vel = np.clip(wz * direction / desired, 0.0, 1.0)
        transverse = vx**2 + vy**2
    foot_tangential_sq = np.linalg.norm(x["foot_vel"][:, :, :2], axis=-1) ** 2
    slip = np.sum(x["foot_contact"] * (foot_tangential_sq + x["foot_ang_vel"][:, :, 2] ** 2), axis=-1)
    work = np.abs(np.einsum("nj,nj->n", x["torque"], x["joint_pos"] - x["prev_joint_pos"]))
    impact = np.linalg.norm((x["foot_force"] - x["prev_foot_force"]).reshape(len(k_c), -1), axis=-1) ** 2
    return dict(
        velocity=vel,
        transverse_rotation=k_c * transverse,
        torso_height=k_c * (x["torso_height"] - x["initial_height"]) ** 2,
        torque=k_c * np.linalg.norm(x["torque"], axis=-1) ** 2,
        joint_speed=k_c * np.linalg.norm(x["joint_vel"], axis=-1) ** 2,
        slip=k_c * slip,
        work=k_c * work,
        ground_impact=k_c * impact,
        z_acceleration=k_c * x["world_lin_vel"][:, 2] ** 2,
    )


def batched_terms(x: dict[str, np.ndarray], task) -> dict[str, np.ndarray]:
    fn = jax.jit(jax.vmap(lambda inp: {n: f(inp, task) for n, f in rewards.TERM_FUNCTIONS.items()}))
    return {k: np.asarray(v) for k, v in fn(to_inputs(x)).items()}


def assert_close(got, want, name, rtol=2e-5):
    """float32 against float64: relative, with an absolute floor at the batch's scale."""
    scale = float(np.max(np.abs(want))) if np.size(want) else 0.0
    np.testing.assert_allclose(got, want, rtol=rtol, atol=1e-6 + 2e-5 * scale, err_msg=name)


def test_term_names():
    assert set(rewards.TERMS) == set(TABLE_1)
    assert set(rewards.TERM_FUNCTIONS) == set(TABLE_1)


@pytest.mark.parametrize("task_name", TASKS)
def test_terms_match_paper(task_name):
    task = load_config(task_name).task
    x = inputs_for(task, seed=TASKS.index(task_name))
    got = batched_terms(x, task)
    want = paper_terms(x, task)
    for name in rewards.TERMS:
        assert_close(got[name], want[name], name)
    if task.kind in ("linear", "turn"):
        # The samples exercise both ends of the clip and the inside.
        assert np.any(want["velocity"] == 0.0) and np.any(want["velocity"] == 1.0)
        assert np.any((want["velocity"] > 0.0) & (want["velocity"] < 1.0))
    if task.kind == "omni":  # the samples span good and poor tracking
        assert want["velocity"].max() > 0.5 and want["velocity"].min() < 1e-3


@pytest.mark.parametrize("kind, direction", [("linear", 1.0), ("linear", -1.0), ("speed", 1.0),
                                             ("turn", 1.0), ("turn", -1.0)])
def test_velocity_term_hand_values(kind, direction):
    task = dataclasses.replace(load_config("forward").task, kind=kind, direction=direction)
    v_hat = 0.8
    cases = []  # (tracked velocity, expected r_velocity)
    if kind == "speed":
        cases = [(0.8, 1.0), (0.4, 0.5), (1.2, 0.5), (0.0, 0.0), (1.6, 0.0), (2.0, 0.0), (-0.4, 0.0)]
    else:
        cases = [(0.8 * direction, 1.0), (0.4 * direction, 0.5), (2.0 * direction, 1.0),
                 (-0.4 * direction, 0.0), (0.0, 0.0)]
    for v, expected in cases:
        lin = jnp.array([v, 0.3, 0.0]) if kind != "turn" else jnp.array([0.3, 0.2, 0.0])
        ang = jnp.array([0.1, 0.1, 0.2]) if kind != "turn" else jnp.array([0.0, 0.0, v])
        got = float(tasks.velocity_reward(task, lin, ang, jnp.asarray(v_hat)))
        assert got == pytest.approx(expected, abs=1e-6), (kind, direction, v)


def test_transverse_is_the_unwanted_motion():
    lin = jnp.array([0.5, 0.2, 0.7])  # V_z never enters
    ang = jnp.array([0.4, 0.6, 0.3])  # W_x, W_y never enter
    linear = load_config("forward").task
    turn = load_config("turn_cw").task
    omni = load_config("omni").task
    speed = jnp.asarray(0.8)
    assert float(tasks.transverse_rotation(linear, lin, ang, speed)) == pytest.approx(0.2**2 + 0.3**2)
    assert float(tasks.transverse_rotation(turn, lin, ang, speed)) == pytest.approx(0.5**2 + 0.2**2)
    # omni: the planar velocity off the command (V_x - 0.8)^2 + (V_y - 0)^2 + (W_z - (-0.5))^2
    command = jnp.array([0.8, 0.0, -0.5])
    assert float(tasks.transverse_rotation(omni, lin, ang, command)) == pytest.approx(0.3**2 + 0.2**2 + 0.8**2)
    # on the forward command it is the paper's forward term plus the forward-speed error
    forward_command = jnp.array([0.8, 0.0, 0.0])
    assert float(tasks.transverse_rotation(omni, lin, ang, forward_command)) == pytest.approx(
        float(tasks.transverse_rotation(linear, lin, ang, speed)) + 0.3**2)


def test_omni_linear_velocity_term_hand_values():
    """The default: (max(1 - |dv_xy| / max(|c_xy|, 0.5), 0) + max(1 - |dW_z| / max(|c_z|, 1), 0)) / 2."""
    task = load_config("omni").task
    assert task.tracking_floor == (0.5, 1.0)
    r = lambda lin, ang, c: float(tasks.velocity_reward(task, jnp.array(lin), jnp.array(ang), jnp.array(c)))
    assert r([0.8, 0.0, 0.3], [0.5, -0.5, 0.0], [0.8, 0.0, 0.0]) == pytest.approx(1.0, abs=1e-5)
    assert r([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.8, 0.0, 0.0]) == pytest.approx(0.5, abs=1e-5)  # yaw tracks
    assert r([0.4, 0.0, 0.0], [0.0, 0.0, 0.0], [0.8, 0.0, 0.0]) == pytest.approx(0.75, rel=1e-5)
    assert r([1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]) == pytest.approx(0.0, abs=1e-5)  # off both
    assert r([1.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, 1.0]) == pytest.approx(0.25, rel=1e-4)  # turning pays
    assert r([0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]) == pytest.approx((0.8 + 1.0) / 2, rel=1e-5)  # floor 0.5 m/s
    assert r([0.0, 0.0, 0.0], [0.0, 0.0, 2.5], [0.0, 0.0, 1.2]) == pytest.approx(0.5, rel=1e-5)  # yaw clipped at 0
    grad = jax.grad(lambda v: tasks.velocity_reward(task, v, jnp.zeros(3), jnp.array([0.8, 0.0, 0.0])))
    assert np.all(np.isfinite(np.asarray(grad(jnp.array([0.8, 0.0, 0.0])))))  # finite at zero error


def test_tracked_velocity_sign():
    lin, ang = jnp.array([0.5, 0.1, 0.0]), jnp.array([0.0, 0.0, -0.7])
    assert float(tasks.tracked_velocity(load_config("forward").task, lin, ang)) == pytest.approx(0.5)
    assert float(tasks.tracked_velocity(load_config("backward").task, lin, ang)) == pytest.approx(-0.5)
    assert float(tasks.tracked_velocity(load_config("turn_cw").task, lin, ang)) == pytest.approx(0.7)
    assert float(tasks.tracked_velocity(load_config("turn_ccw").task, lin, ang)) == pytest.approx(-0.7)


@pytest.mark.parametrize("task_name", ["forward", "forward_speed", "turn_ccw"])
def test_near_zero_command_is_guarded(task_name):
    task = load_config(task_name).task
    x = random_inputs(seed=3, n=64, command=0.0)
    got = batched_terms(x, task)
    assert np.all(np.isfinite(got["velocity"]))
    assert np.all((got["velocity"] >= 0.0) & (got["velocity"] <= 1.0))
    want = paper_terms(x, task)  # with V^ = MIN_DESIRED_SPEED
    assert_close(got["velocity"], want["velocity"], "velocity")


@pytest.mark.parametrize("task_name", TASKS)
def test_penalties_vanish_at_zero_k_c(task_name):
    task = load_config(task_name).task
    x = inputs_for(task, seed=11, k_c=0.0)
    got = batched_terms(x, task)
    for name in rewards.TERMS:
        if name == "velocity":
            assert np.any(got[name] != 0.0)  # the velocity term has no k_c factor
        else:
            assert np.all(got[name] == 0.0), name


@pytest.mark.parametrize("task_name", TASKS)
def test_penalties_scale_linearly_with_k_c(task_name):
    task = load_config(task_name).task
    full = batched_terms(inputs_for(task, seed=5, k_c=1.0), task)
    part = batched_terms(inputs_for(task, seed=5, k_c=0.37), task)
    for name in rewards.TERMS:
        factor = 1.0 if name == "velocity" else 0.37
        np.testing.assert_allclose(part[name], factor * full[name], rtol=1e-5, atol=1e-7, err_msg=name)


@pytest.mark.parametrize("task_name", TASKS)
def test_compute_rewards_applies_table_1(task_name):
    cfg = load_config(task_name)
    x = inputs_for(cfg.task, seed=21)
    fn = jax.jit(jax.vmap(lambda inp: rewards.compute_rewards(inp, cfg.task, cfg.reward)))
    got = {k: np.asarray(v) for k, v in fn(to_inputs(x)).items()}
    want = paper_terms(x, cfg.task)
    assert set(got) == set(TABLE_1)
    for name, coef in TABLE_1.items():
        assert_close(got[name], coef * want[name], name)
    # Signs: the velocity term rewards, every other term penalises.
    assert np.all(got["velocity"] >= 0.0)
    for name in TABLE_1:
        if name != "velocity":
            assert np.all(got[name] <= 0.0), name


def test_compute_rewards_uses_the_config_weights():
    cfg = load_config("forward")
    weights = dataclasses.replace(cfg.reward, torque=-1.0, velocity=2.0)
    x = random_inputs(seed=2, n=8)
    got = jax.vmap(lambda inp: rewards.compute_rewards(inp, cfg.task, weights))(to_inputs(x))
    want = paper_terms(x, cfg.task)
    np.testing.assert_allclose(np.asarray(got["torque"]), -want["torque"], rtol=2e-5)
    np.testing.assert_allclose(np.asarray(got["velocity"]), 2.0 * want["velocity"], rtol=2e-5, atol=1e-7)


def test_slip_counts_only_feet_in_contact():
    x = random_inputs(seed=4, n=1, k_c=1.0)
    x["foot_contact"] = np.array([[1.0, 0.0, 0.0, 0.0]], np.float32)
    task = load_config("forward").task
    got = float(rewards.slip(to_inputs({k: v[0] for k, v in x.items()}), task))
    fv, fw = x["foot_vel"][0, 0].astype(np.float64), x["foot_ang_vel"][0, 0].astype(np.float64)
    assert got == pytest.approx(fv[0] ** 2 + fv[1] ** 2 + fw[2] ** 2, rel=1e-5)
    x["foot_contact"][:] = 0.0
    assert float(rewards.slip(to_inputs({k: v[0] for k, v in x.items()}), task)) == 0.0


@pytest.mark.parametrize("task_name", ["forward", "backward", "turn_cw", "turn_ccw"])
def test_peaked_velocity_shape_pays_less_above_the_desired_velocity(task_name):
    """velocity_shape = "peaked": max(1 - |v D / v^ - 1|, 0); "capped" (default) clips at 1."""
    capped = load_config(task_name).task
    peaked = load_config(task_name, {"task.velocity_shape": "peaked"}).task
    assert capped.velocity_shape == "capped"
    v_hat, d = capped.desired_speed, capped.direction
    for ratio, want_capped, want_peaked in [(1.0, 1.0, 1.0), (0.5, 0.5, 0.5), (1.5, 1.0, 0.5),
                                            (2.5, 1.0, 0.0), (0.0, 0.0, 0.0), (-0.5, 0.0, 0.0)]:
        v = ratio * v_hat * d
        lin = jnp.array([v, 0.0, 0.0]) if capped.kind == "linear" else jnp.zeros(3)
        ang = jnp.array([0.0, 0.0, v]) if capped.kind == "turn" else jnp.zeros(3)
        for task, want in ((capped, want_capped), (peaked, want_peaked)):
            got = float(tasks.velocity_reward(task, lin, ang, jnp.asarray(v_hat)))
            assert got == pytest.approx(want, abs=1e-6), (task_name, task.velocity_shape, ratio)
