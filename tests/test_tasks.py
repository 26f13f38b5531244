"""a1_brax/tasks.py: the command of each task as a 3-vector, its observation, the omni command
draws (statistics over many draws) and the per-axis tracking errors. No physics here."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import tasks
from a1_brax.config import load_config

N = 20000  # draws per statistic

# The five paper commands as (V_x^, V_y^, W_z^), typed from configs/<task>.toml.
FIXED_PAPER_COMMANDS = {"forward": (0.8, 0.0, 0.0), "backward": (-0.6, 0.0, 0.0),
                        "turn_cw": (0.0, 0.0, -1.0), "turn_ccw": (0.0, 0.0, 1.0)}


def draws(task, n: int = N, seed: int = 0) -> np.ndarray:
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    return np.asarray(jax.jit(jax.vmap(lambda k: tasks.sample_command(task, k)))(keys), np.float64)


def within(x: float, want: float, sigma: float) -> bool:
    return abs(x - want) < 5 * sigma


@pytest.mark.parametrize("name, scalar, vector", [
    ("forward", 0.8, (0.8, 0.0, 0.0)), ("backward", 0.6, (-0.6, 0.0, 0.0)),
    ("forward_speed", 0.37, (0.37, 0.0, 0.0)), ("turn_cw", 1.0, (0.0, 0.0, -1.0)),
    ("turn_ccw", 1.0, (0.0, 0.0, 1.0)),
])
def test_paper_commands_as_vectors(name, scalar, vector):
    task = load_config(name).task
    np.testing.assert_allclose(np.asarray(tasks.command_vector(task, scalar)), vector, atol=1e-7)
    batch = np.asarray(tasks.command_vector(task, jnp.full(4, scalar)))  # batched: (4,) -> (4, 3)
    np.testing.assert_allclose(batch, np.tile(vector, (4, 1)), atol=1e-7)
    assert tasks.command_obs_size(task) == (1 if name == "forward_speed" else 0)
    vector_task = dataclasses.replace(task, command_obs="vector")
    assert tasks.command_obs_size(vector_task) == 3
    np.testing.assert_allclose(np.asarray(tasks.command_observation(vector_task, scalar)), vector, atol=1e-7)


def test_omni_command_is_its_own_vector():
    task = load_config("omni").task
    c = jnp.array([0.3, -0.2, 0.9])
    assert tasks.command_obs_size(task) == 3
    np.testing.assert_array_equal(np.asarray(tasks.command_observation(task, c)), np.asarray(c))
    speed = load_config("forward_speed").task
    assert np.asarray(tasks.command_observation(speed, jnp.asarray(0.4))).tolist() == pytest.approx([0.4])


def test_tracking_errors_per_axis():
    lin, ang = jnp.array([0.5, 0.1, 0.3]), jnp.array([0.2, 0.4, -0.2])
    forward = load_config("forward").task
    np.testing.assert_allclose(np.asarray(tasks.tracking_errors(forward, lin, ang, jnp.asarray(0.8))),
                               [0.3, 0.1, 0.2], atol=1e-6)
    turn_cw = load_config("turn_cw").task
    np.testing.assert_allclose(np.asarray(tasks.tracking_errors(turn_cw, lin, ang, jnp.asarray(1.0))),
                               [0.5, 0.1, 0.8], atol=1e-6)
    omni = load_config("omni").task
    np.testing.assert_allclose(np.asarray(tasks.tracking_errors(omni, lin, ang, jnp.array([-0.5, 0.6, 1.0]))),
                               [1.0, 0.5, 1.2], atol=1e-6)


def test_omni_draws_mix_paper_commands_and_uniform_ranges():
    task = load_config("omni").task
    c = draws(task)
    assert c.shape == (N, 3)
    # A paper command has exactly two zero components; a uniform draw has none (probability 1).
    paper = np.sum(c == 0.0, axis=1) == 2
    assert np.all(np.sum(c == 0.0, axis=1)[~paper] == 0)
    p = task.paper_command_prob
    assert p == 0.5 and within(paper.mean(), p, math.sqrt(p * (1 - p) / N))
    # The paper commands, each a fifth of them.
    share = p / 5
    sigma = math.sqrt(share * (1 - share) / N)
    pc = c[paper]
    for name, vector in FIXED_PAPER_COMMANDS.items():
        exact = np.all(pc == np.float32(vector), axis=1)
        assert within(exact.sum() / N, share, sigma), name
    speed = (pc[:, 0] != np.float32(0.8)) & (pc[:, 0] != np.float32(-0.6)) & (pc[:, 1] == 0) & (pc[:, 2] == 0)
    assert within(speed.sum() / N, share, sigma)
    v = pc[speed, 0]  # forward_speed's V^ ~ U(0.1, 1.0), as that task draws it
    assert v.min() >= 0.1 and v.max() <= 1.0
    assert within(v.mean(), 0.55, 0.9 / math.sqrt(12 * v.size))
    assert v.std() == pytest.approx(0.9 / math.sqrt(12), rel=0.05)
    # The others: uniform in the ranges, per axis (mean and std of U(a, b)).
    u = c[~paper]
    for axis, (low, high) in enumerate([task.command_ranges.vx, task.command_ranges.vy, task.command_ranges.wz]):
        x = u[:, axis]
        assert low <= x.min() < low + 0.01 * (high - low) and high - 0.01 * (high - low) < x.max() <= high
        std = (high - low) / math.sqrt(12)
        assert within(x.mean(), 0.5 * (low + high), std / math.sqrt(x.size))
        assert x.std() == pytest.approx(std, rel=0.03)


def test_omni_draws_at_the_mixture_ends():
    task = load_config("omni", {"task.command_ranges.vy": [0.2, 0.2]}).task
    only_uniform = draws(dataclasses.replace(task, paper_command_prob=0.0), n=2000)
    assert np.all(only_uniform[:, 1] == np.float32(0.2)) and np.all(only_uniform[:, 0] != 0.0)
    only_paper = draws(dataclasses.replace(task, paper_command_prob=1.0), n=2000)
    assert np.all(np.sum(only_paper == 0.0, axis=1) == 2)

