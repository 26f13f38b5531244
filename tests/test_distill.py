"""Distillation (a1_brax.distill): which teacher serves which command, what it observes, the
imitation loss and the mixture schedule against hand values and the policies called directly,
bad teachers rejected by name, and a tiny run that learns, checkpoints and resumes exactly."""

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a1_brax import checkpoint, distill, tasks
from a1_brax import networks as nets
from a1_brax.config import ConfigError, load_config
from a1_brax.logger import read_metrics

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies"
TEACHERS = [str(POLICY_DIR / f"{t}.msgpack") for t in ("forward_speed", "backward", "turn_cw", "turn_ccw")]


def omni_cfg(**overrides):
    return load_config("omni", {"distill.teachers": TEACHERS, "task.paper_command_prob": 1.0, **overrides})


@pytest.fixture(scope="module")
def teachers():
    return distill.load_teachers(omni_cfg())


def test_each_paper_command_goes_to_its_specialist(teachers):
    commands = jnp.asarray([
        [0.8, 0, 0],    # forward: the speed specialist at V^ = 0.8 (listed first)
        [0.3, 0, 0],    # forward_speed
        [-0.6, 0, 0],   # backward
        [0, 0, -1.0],   # turn_cw
        [0, 0, 1.0],    # turn_ccw
        [-0.3, 0, 0],   # backward at another speed: no specialist issues it
        [1.5, 0, 0],    # above forward_speed's range
        [0.5, 0.2, 0],  # sideways
        [0.5, 0, 0.5],  # walk and turn
    ])
    np.testing.assert_array_equal(distill.teacher_index(teachers, commands), [0, 0, 1, 2, 3, -1, -1, -1, -1])


def test_the_first_listed_teacher_that_serves_a_command_wins():
    forward_first = distill.load_teachers(omni_cfg(**{"distill.teachers": [str(POLICY_DIR / "forward.msgpack")] + TEACHERS}))
    index = distill.teacher_index(forward_first, jnp.asarray([[0.8, 0, 0], [0.3, 0, 0]]))
    np.testing.assert_array_equal(index, [0, 1])  # forward issues only 0.8


def test_every_sampled_paper_command_has_a_teacher(teachers):
    cfg = omni_cfg()
    commands = jax.vmap(lambda k: tasks.sample_command(cfg.task, k))(jax.random.split(jax.random.PRNGKey(0), 2000))
    index = np.asarray(distill.teacher_index(teachers, commands))
    assert np.all(index >= 0)
    assert set(index.tolist()) == {0, 1, 2, 3}


def test_teacher_observation_is_its_own_tasks(teachers):
    obs = jnp.arange(52.0)[None]
    command = jnp.asarray([[0.7, 0.0, 0.0]])
    speed, backward = teachers[0], teachers[1]
    np.testing.assert_allclose(distill.teacher_observation(speed.task, obs, command), np.r_[np.arange(49.0), 0.7][None])
    np.testing.assert_allclose(distill.teacher_observation(backward.task, obs, command), np.arange(49.0)[None])


def test_teacher_actions_are_each_policys_deterministic_action(teachers):
    rng = np.random.default_rng(0)
    commands = np.asarray([[0.4, 0, 0], [-0.6, 0, 0], [0, 0, -1], [0, 0, 1], [0.5, 0.5, 0]], np.float32)
    obs = rng.normal(size=(5, 52)).astype(np.float32)
    obs[:, 49:] = commands
    actions, index = distill.teacher_actions(teachers, jnp.asarray(obs), jnp.asarray(commands))
    for row, path in enumerate(TEACHERS):
        cfg, params, normalizer, _ = checkpoint.load_policy(Path(path))
        policy = nets.make_policy(nets.make_networks(12, cfg.ppo), normalizer, params, deterministic=True)
        own = np.r_[obs[row, :49], [0.4]] if cfg.task.kind == "speed" else obs[row, :49]
        expected, _ = policy(jnp.asarray(own), jax.random.PRNGKey(0))
        np.testing.assert_allclose(actions[row], expected, rtol=1e-5, atol=1e-6)
    assert int(index[4]) == -1
    np.testing.assert_array_equal(actions[4], np.zeros(12))


def test_imitation_loss_against_numpy():
    rng = np.random.default_rng(1)
    student, teacher = rng.normal(size=(6, 12)), rng.normal(size=(6, 12))
    mask = np.asarray([1, 0, 1, 1, 0, 1], np.float32)
    expected = sum(np.mean((student[i] - teacher[i]) ** 2) for i in range(6) if mask[i]) / 4
    np.testing.assert_allclose(distill.imitation_loss(student, teacher, mask), expected, rtol=1e-6)
    assert float(distill.imitation_loss(student, teacher, np.zeros(6))) == 0.0


def test_teacher_probability_decays_linearly_to_zero():
    values = [float(distill.teacher_probability(jnp.asarray(i), 4)) for i in range(7)]
    np.testing.assert_allclose(values, [1.0, 0.75, 0.5, 0.25, 0.0, 0.0, 0.0])
    assert float(distill.teacher_probability(jnp.asarray(0), 0)) == 0.0


def test_bad_teachers_and_configs_are_named():
    with pytest.raises(checkpoint.CheckpointError, match="no policy file at nowhere.msgpack"):
        distill.load_teachers(omni_cfg(**{"distill.teachers": ["nowhere.msgpack"]}))
    with pytest.raises(ConfigError, match="env.action_scale"):
        distill.load_teachers(omni_cfg(**{"env.action_scale": 0.5}))
    with pytest.raises(ConfigError, match="task.kind must be 'omni'"):
        distill.make_distiller(load_config("forward", {"distill.teachers": TEACHERS}))
    with pytest.raises(ConfigError, match="distill.num_minibatches"):
        distill.make_distiller(omni_cfg(**{"distill.num_minibatches": 7}))
    with pytest.raises(ConfigError, match="distill.teacher_iterations"):
        omni_cfg(**{"distill.teacher_iterations": -1})


def test_omni_teacher_is_rejected(tmp_path, teachers):
    cfg = omni_cfg()
    params = {"actor": teachers[0].params["actor"], "log_std": np.zeros(12)}
    omni_file = tmp_path / "omni.msgpack"
    mean, std = (np.zeros(52), np.ones(52))
    checkpoint.save_policy(omni_file, cfg, params, nets.Normalizer(mean=mean, std=std), 1)
    with pytest.raises(ConfigError, match="is an omni policy"):
        distill.load_teachers(omni_cfg(**{"distill.teachers": [str(omni_file)]}))


def test_tiny_run_learns_checkpoints_and_resumes_exactly(tmp_path):
    cfg = omni_cfg(**{"env.num_worlds": 8, "train.rollout_steps": 8, "distill.iterations": 3,
                      "distill.teacher_iterations": 2, "train.updates_per_call": 1,
                      "train.checkpoint_every": 1, "ppo.hidden_sizes": [32, 32]})
    straight = distill.run_distillation(cfg, tmp_path / "straight", quiet=True)
    two = with_iterations(cfg, 2)
    distill.run_distillation(two, tmp_path / "resumed", quiet=True)
    # killed after logging iteration 3 but before its checkpoint: on resume it is logged once
    metrics = tmp_path / "resumed" / "metrics.jsonl"
    metrics.write_text(metrics.read_text() + '{"update": 3, "distill/teacher_probability": 0.25}\n')
    resumed = distill.run_distillation(cfg, tmp_path / "resumed", resume=True, quiet=True)
    for a, b in zip(jax.tree.leaves(straight.params), jax.tree.leaves(resumed.params)):
        np.testing.assert_array_equal(a, b)
    records = read_metrics(tmp_path / "resumed")
    assert [r["update"] for r in records] == [1, 2, 3]
    assert [r["distill/teacher_probability"] for r in records] == [1.0, 0.5, 0.0]
    for r in records:  # the epochs fit the rollout's teacher actions better than they started
        assert r["distill/loss"] < r["distill/loss_first_epoch"]
        assert r["distill/supervised_fraction"] == 1.0
    loaded_cfg, params, normalizer, update = checkpoint.load_policy(tmp_path / "resumed")
    assert (loaded_cfg.task.kind, update, np.shape(normalizer.mean)) == ("omni", 3, (52,))
    teacher_log_std = np.mean([checkpoint.load_policy(Path(p))[1]["log_std"] for p in TEACHERS], axis=0)
    np.testing.assert_allclose(params["log_std"], teacher_log_std, rtol=1e-6)


def with_iterations(cfg, iterations):
    return dataclasses.replace(cfg, distill=dataclasses.replace(cfg.distill, iterations=iterations))


def test_cli_rejects_bad_input(tmp_path, capsys):
    assert distill.main(["--set", "distill.learning_rate=-1", "--run-dir", str(tmp_path / "r")]) == 2
    assert "distill.learning_rate" in capsys.readouterr().err
    assert distill.main(["--set", "distill.teachers=['missing.msgpack']", "--run-dir", str(tmp_path / "r")]) == 2
    assert "no policy file at missing.msgpack" in capsys.readouterr().err
    assert not (tmp_path / "r" / "config.json").exists()
