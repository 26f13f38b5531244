"""a1_brax/evaluation.py and its CLI (eval.py): Table 3 schema, Fig. 4 sweep, videos, native MuJoCo vs
MJX, bad checkpoints."""

import contextlib
import dataclasses
import json
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from a1_brax import checkpoint, evaluation, native, networks as nets, render, rewards, symmetry, tasks
from a1_brax import eval as eval_cli
from a1_brax.config import load_config
from a1_brax.env import make_env

SHORT = {"env.episode_length": 40, "ppo.hidden_sizes": [16, 16]}


def _save_tiny_policy(path, task, overrides=SHORT):
    cfg = load_config(task, overrides)
    env = make_env(cfg)
    networks = nets.make_networks(12, cfg.ppo)
    params = nets.init_params(jax.random.PRNGKey(0), networks, env.observation_size, cfg.ppo)
    mean, std = env.obs_normalizer()
    checkpoint.save_policy(path, cfg, params, nets.Normalizer(mean, std), update=3)
    return path


@pytest.fixture(scope="module")
def tiny_forward(tmp_path_factory):
    path = _save_tiny_policy(tmp_path_factory.mktemp("pol") / "policy.msgpack", "forward")
    cfg, env, policy, update = evaluation.load_for_eval(path, "forward")
    return path, cfg, env, policy


@pytest.fixture(scope="module")
def forward_episodes(tiny_forward):
    """tiny_forward's 6 episodes of seed 0 (gamma 0.998), rolled out once for the tests that
    read them (the CLI test below runs the same program, from the compilation cache)."""
    _, _, env, policy = tiny_forward
    return evaluation.rollout_episodes(env, policy, 6, seed=0, gamma=0.998)


def test_table3_row_is_consistent_with_the_episodes(tiny_forward, forward_episodes):
    _, cfg, env, policy = tiny_forward
    eps = forward_episodes
    assert np.all(eps["steps"] <= cfg.env.episode_length) and np.all(eps["steps"] >= 1)
    # An episode that ran to the limit did not fall; a short one did.
    assert np.all((eps["steps"] < cfg.env.episode_length) == (eps["fell"] > 0))
    row = evaluation.summarize(cfg, eps, "mjx")
    assert row["episodes"] == 6 and row["falls"] == int(eps["fell"].sum())
    assert row["steps"]["mean"] == pytest.approx(eps["steps"].mean())
    assert set(row["reward_terms_per_step"]) == {"velocity", "transverse_rotation", "torso_height", "torque",
                                                 "joint_speed", "slip", "work", "ground_impact", "z_acceleration"}
    terms_total = sum(np.sum(eps[f"reward/{k}"]) for k in row["reward_terms_per_step"])
    assert terms_total == pytest.approx(np.sum(eps["return"]), rel=1e-4, abs=1e-3)
    one = evaluation.summarize(cfg, {k: v[:1] for k, v in eps.items()}, "mjx")
    assert one["return"]["std"] == 0.0 and one["steps"]["std"] == 0.0
    assert row["arena_exits"] == 0  # every short episode here is a fall
    # An episode cut short without a fall left the arena; one that ran to the limit did not.
    walled = {**eps, "fell": np.zeros_like(eps["fell"]), "steps": np.full_like(eps["steps"], cfg.env.episode_length)}
    walled["steps"][:2] = 10
    assert evaluation.summarize(cfg, walled, "mjx")["arena_exits"] == 2
    # Straightness: 1000 steps (10 s) at 1 m/s end 10 m away when straight, and 2 r = 2 x 10 / pi m
    # away after half a circle of 10 m of path.
    walks = {"steps": np.full(2, 1000), "mean_tracked_velocity": np.ones(2),
             "distance_x": np.array([6.0, 0.0]), "distance_y": np.array([8.0, 20.0 / np.pi])}
    walked = evaluation.summarize(cfg, {k: v[:2] for k, v in eps.items()} | walks, "mjx")
    assert walked["displacement"]["mean"] == pytest.approx((10.0 + 20.0 / np.pi) / 2)
    assert walked["straightness"]["mean"] == pytest.approx((1.0 + 2.0 / np.pi) / 2)
    # a walk shorter than 1 m (an early fall) has no straightness; it would divide by ~0
    walks["steps"] = np.array([1000, 50])
    walked = evaluation.summarize(cfg, {k: v[:2] for k, v in eps.items()} | walks, "mjx")
    assert walked["straightness"]["mean"] == pytest.approx(1.0) and walked["straightness"]["std"] == 0.0
    md = evaluation.markdown_rows([row], compare_paper=True)
    assert "paper (Raisim)" in md and "529 ± 124" in md
    assert all(line.count("|") == md.splitlines()[0].count("|") for line in md.splitlines())


def test_returns_match_a_step_by_step_loop(tiny_forward, forward_episodes):
    """rollout_episodes' return, discounted return and steps against the episodes stepped one
    at a time on the host, each summed up to its first end: sum_t r_t and sum_t gamma^t r_t."""
    _, cfg, env, policy = tiny_forward
    num_episodes, gamma = 6, 0.998  # forward_episodes' seed 0 and gamma
    eps = forward_episodes
    assert np.any(eps["steps"] > 20)  # long enough for the discount to count (0.998^20 = 0.96)
    k_reset, _ = jax.random.split(jax.random.PRNGKey(0))
    state = env.with_curriculum(jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes)), 1.0)
    # Committed, as the step's outputs are: else the second call compiles the step again.
    state = jax.device_put(state, jax.devices()[0])
    step = jax.jit(jax.vmap(env.step))
    rewards, dones = [], []
    for _ in range(cfg.env.episode_length):
        state = step(state, policy(state.obs, jax.random.PRNGKey(0))[0])
        rewards.append(np.asarray(state.metrics["reward/total"]))
        dones.append(np.asarray(state.done))
    rewards, dones = np.stack(rewards), np.stack(dones)
    for w in range(num_episodes):
        ends = np.flatnonzero(dones[:, w])
        length = ends[0] + 1 if ends.size else cfg.env.episode_length
        r = rewards[:length, w].astype(np.float64)
        assert eps["steps"][w] == length
        assert eps["return"][w] == pytest.approx(r.sum(), rel=1e-5, abs=1e-4)
        assert eps["discounted_return"][w] == pytest.approx(np.sum(gamma ** np.arange(length) * r), rel=1e-5, abs=1e-4)

def test_cli_writes_json_markdown_and_video(tiny_forward, tmp_path):
    path = tiny_forward[0]
    video = tmp_path / "v.gif"
    # 6 episodes and a 20-step video: forward_episodes' and test_rendered_frames' programs
    rc = eval_cli.main(["--task", "forward", "--checkpoint", str(path), "--episodes", "6", "--out", str(tmp_path),
                          "--video", str(video), "--video-steps", "20", "--compare-paper"])
    assert rc == 0
    result = json.loads((tmp_path / "forward.json").read_text())
    assert result["rows"][0]["episodes"] == 6 and result["rows"][0]["steps"]["mean"] <= 40
    assert (tmp_path / "forward.md").read_text().count("|") > 10
    assert video.stat().st_size > 1000


def test_rendered_frames_are_not_blank(tiny_forward):
    _, cfg, env, policy = tiny_forward
    # 20 steps: the CLI test's video rollout, compiled once
    frames = render.render_frames(env, render.rollout_qpos(env, policy, 20), width=64, height=48, every=10)
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3) and frames[0].std() > 5


def test_mp4_is_written_without_jaxs_fork_warning(tmp_path):
    jnp.zeros(3).block_until_ready()  # JAX's threads are up: ffmpeg's fork would warn
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        render.write_video([np.full((48, 64, 3), 40 * i, np.uint8) for i in range(5)], tmp_path / "v.mp4", fps=10)
    assert (tmp_path / "v.mp4").stat().st_size > 0
    assert not [w for w in caught if "os.fork()" in str(w.message)]


def test_speed_sweep_writes_fig4(tmp_path):
    path = _save_tiny_policy(tmp_path / "p.msgpack", "forward_speed", {"env.episode_length": 15, "ppo.hidden_sizes": [8]})
    _, env, policy, _ = evaluation.load_for_eval(path, "forward_speed")
    out = evaluation.speed_sweep(env, policy, 1, 0, tmp_path)
    assert [r["target_speed"] for r in out["sweep"]] == list(evaluation.SWEEP_SPEEDS)
    for name in ("fig4a_speed.png", "fig4b_distance.png"):
        assert (tmp_path / name).stat().st_size > 5000


def test_bad_checkpoints_fail_clearly(tiny_forward, tmp_path, capsys):
    path = tiny_forward[0]
    with pytest.raises(checkpoint.CheckpointError, match="holds a policy for task 'forward'"):
        evaluation.load_for_eval(path, "turn_cw")
    assert eval_cli.main(["--task", "forward", "--checkpoint", str(tmp_path / "missing")]) == 2
    assert "no policy" in capsys.readouterr().err
    assert eval_cli.main(["--task", "nope", "--checkpoint", str(path)]) == 2
    assert "valid tasks" in capsys.readouterr().err
    # bad requests fail before any rollout, and write nothing
    out = tmp_path / "out"
    for extra, words in ((["--episodes", "0"], "must be a whole number >= 1"),
                         (["--sweep-speeds"], "--sweep-speeds needs the forward_speed task")):
        with pytest.raises(SystemExit) if extra[0] == "--episodes" else contextlib.nullcontext():
            assert eval_cli.main(["--task", "forward", "--checkpoint", str(path), "--out", str(out)] + extra) == 2
        assert words in capsys.readouterr().err
    assert not out.exists()


def test_native_mujoco_agrees_with_mjx_over_the_first_steps():
    """The same fixed target sequence, randomisation off: MJX and the C engine stay close."""
    cfg = load_config("forward", {"randomization.enabled": False, "env.init_joint_noise": 0.0})
    env = make_env(cfg)
    steps = 25
    actions = 0.5 * np.sin(np.arange(steps)[:, None] * 0.3 + np.arange(12)[None])
    state = env.reset(jax.random.PRNGKey(0))

    def body(s, a):
        s = env.step(s, a)
        return s, s.pipeline_state.qpos
    _, mjx_qpos = jax.jit(lambda s, a: jax.lax.scan(body, s, a))(state, jnp.asarray(actions, jnp.float32))

    model = env.robot.mj_model
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(state.pipeline_state.qpos)
    mujoco.mj_forward(model, data)
    targets = np.asarray(jax.vmap(env._action_to_target)(jnp.asarray(actions, jnp.float32)))
    native_qpos = []
    for t in range(steps):
        native.physics_step(env, model, data, targets[t], np.ones(12), np.zeros(6))
        native_qpos.append(data.qpos.copy())
    native_qpos = np.array(native_qpos)
    mjx_qpos = np.asarray(mjx_qpos)
    joint_err = np.abs(native_qpos[:, 7:] - mjx_qpos[:, 7:]).max()
    height_err = np.abs(native_qpos[:, 2] - mjx_qpos[:, 2]).max()
    assert joint_err < 0.02, joint_err
    assert height_err < 0.005, height_err
    # The joints really moved, so the agreement is not trivial.
    assert np.abs(native_qpos[:, 7:] - native_qpos[0, 7:]).max() > 0.05


# --- an omni policy on the paper tasks ------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_omni(tmp_path_factory):
    return _save_tiny_policy(tmp_path_factory.mktemp("omni") / "policy.msgpack", "omni")


def test_omni_policy_runs_on_a_paper_task(tiny_omni, tmp_path):
    """forward's reward, command and metrics; the observation carries (0.8, 0, 0)."""
    cfg, env, policy, _ = evaluation.load_for_eval(tiny_omni, "forward")
    assert cfg.task == dataclasses.replace(load_config("forward").task, command_obs="vector")
    assert env.observation_size == 52 and cfg.env.episode_length == 40  # the policy's env settings
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert float(state.info["command"]) == pytest.approx(0.8)
    np.testing.assert_allclose(np.asarray(state.obs[49:]), [0.8, 0.0, 0.0], rtol=1e-6)
    eps = evaluation.rollout_episodes(env, policy, 3, seed=0)
    row = evaluation.summarize(cfg, eps, "mjx")
    assert row["task"] == "forward" and row["command_obs"] == "vector" and np.all(eps["steps"] <= 40)
    assert 0.0 <= row["reward_terms_per_step"]["velocity"] <= cfg.reward.velocity  # forward's clipped term
    assert set(row["tracking_error"]) == {"vx", "vy", "wz"}
    # The mean |V_x - 0.8| of an episode is at least |mean V_x - 0.8| (the tracked velocity).
    assert np.all(eps["tracking_error_vx"] >= np.abs(eps["mean_tracked_velocity"] - 0.8) - 1e-5)
    assert "forward (3-vector command)" in evaluation.markdown_rows([row], compare_paper=True)
    rc = eval_cli.main(["--task", "forward", "--checkpoint", str(tiny_omni), "--episodes", "3",
                          "--out", str(tmp_path)])
    assert rc == 0
    cli_row = json.loads((tmp_path / "forward.json").read_text())["rows"][0]
    assert cli_row["tracking_error"]["vx"]["mean"] == pytest.approx(row["tracking_error"]["vx"]["mean"], rel=1e-4)


@pytest.mark.parametrize("task, vector", [("backward", (-0.6, 0.0, 0.0)), ("turn_cw", (0.0, 0.0, -1.0)),
                                          ("turn_ccw", (0.0, 0.0, 1.0)), ("forward_speed", (0.42, 0.0, 0.0))])
def test_omni_policy_sees_each_paper_command(tiny_omni, task, vector):
    cfg = evaluation.omni_on_task(checkpoint.load_policy(tiny_omni)[0], task)
    assert cfg.task.name == task and tasks.command_obs_size(cfg.task) == 3
    command = 0.42 if task == "forward_speed" else cfg.task.desired_speed
    np.testing.assert_allclose(np.asarray(tasks.command_observation(cfg.task, command)), vector, rtol=1e-6)


def test_omni_policy_sweeps_speeds(tiny_omni, tmp_path):
    cfg, env, policy, _ = evaluation.load_for_eval(tiny_omni, "forward_speed", {"env.episode_length": 10})
    state = env.with_command(jax.jit(env.reset)(jax.random.PRNGKey(0)), 0.3)
    np.testing.assert_allclose(np.asarray(state.obs[49:]), [0.3, 0.0, 0.0], rtol=1e-6)
    out = evaluation.speed_sweep(env, policy, 1, 0, tmp_path)
    assert [r["target_speed"] for r in out["sweep"]] == list(evaluation.SWEEP_SPEEDS)
    assert all(r["steps"]["mean"] <= 10 for r in out["sweep"])
    assert (tmp_path / "fig4a_speed.png").stat().st_size > 5000


def test_only_an_omni_policy_changes_task(tiny_forward, tiny_omni):
    with pytest.raises(checkpoint.CheckpointError, match="only an omni policy runs on another task"):
        evaluation.load_for_eval(tiny_forward[0], "omni")
    cfg, env, _, _ = evaluation.load_for_eval(tiny_omni, "omni")
    assert cfg.task == load_config("omni").task and env.observation_size == 52


def test_native_mujoco_follows_the_omni_command_redraws(tiny_omni):
    cfg, env, policy, _ = evaluation.load_for_eval(tiny_omni, None,
                                                   {"env.episode_length": 4, "task.resample_every": 2})
    eps = native.rollout_episodes(env, policy, 2, seed=0)
    assert eps["command"].shape == (2, 3) and np.all(eps["steps"] <= 4)
    assert np.all(np.isfinite(eps["tracking_error_wz"])) and np.all(eps["tracking_error_vx"] >= 0)
    # The episodes' first commands, drawn as native.rollout_episodes draws its resets: redrawn since.
    k_reset, _ = jax.random.split(jax.random.PRNGKey(0))
    first = jax.vmap(env.reset)(jax.random.split(k_reset, 2)).info["command"]
    assert not np.allclose(np.asarray(first), eps["command"])
    assert evaluation.summarize(cfg, eps, "mujoco")["tracking_error"]["vy"]["mean"] >= 0


def test_a_mirrored_policy_runs_on_the_mirror_task(tmp_path):
    path = _save_tiny_policy(tmp_path / "cw.msgpack", "turn_cw", {**SHORT, "task.velocity_shape": "peaked"})
    cfg, env, policy, _ = evaluation.load_for_eval(path, None, mirror=True)
    assert cfg.task == dataclasses.replace(load_config("turn_ccw").task, velocity_shape="peaked")
    assert cfg.env.episode_length == 40  # the rest of the config is the policy's
    obs = jax.random.normal(jax.random.PRNGKey(0), (3, env.observation_size))
    _, _, plain, _ = evaluation.load_for_eval(path, "turn_cw")
    np.testing.assert_allclose(policy(obs, jax.random.PRNGKey(0))[0], symmetry.mirror_joints(
        plain(symmetry.mirror_observation(cfg.task, obs), jax.random.PRNGKey(0))[0]), atol=1e-6)
    with pytest.raises(checkpoint.CheckpointError, match="whose mirror image performs 'turn_ccw', not 'turn_cw'"):
        evaluation.load_for_eval(path, "turn_cw", mirror=True)
    assert eval_cli.main(["--checkpoint", str(path), "--mirror", "--episodes", "2"]) == 0
    out = tmp_path / "eval-mirrored"  # not the policy's own eval/ folder
    assert json.loads((out / "turn_ccw.json").read_text())["rows"][0]["mirrored"] is True
    assert "| turn_ccw (mirror image) | a1 | mjx |" in (out / "turn_ccw.md").read_text()


def test_forward_and_omni_mirror_onto_themselves(tiny_forward, tiny_omni):
    cfg, _, _, _ = evaluation.load_for_eval(tiny_forward[0], "forward", mirror=True)
    assert cfg.task == tiny_forward[1].task
    cfg, _, policy, _ = evaluation.load_for_eval(tiny_omni, "turn_ccw", mirror=True)
    assert cfg.task.name == "turn_ccw" and cfg.task.command_obs == "vector"  # omni_on_task, then the mirror
    obs = jax.random.normal(jax.random.PRNGKey(1), (2, 52))
    _, _, plain, _ = evaluation.load_for_eval(tiny_omni, "turn_ccw")
    np.testing.assert_allclose(policy(obs, jax.random.PRNGKey(0))[0], symmetry.mirror_joints(
        plain(symmetry.mirror_observation(cfg.task, obs), jax.random.PRNGKey(0))[0]), atol=1e-6)


def test_fit_batch_raises_the_worlds_to_a_multiple_that_holds_the_episodes():
    from a1_brax.config import with_overrides
    cfg = with_overrides(load_config("forward"), {"env.num_worlds": 100})
    assert evaluation.fit_batch(cfg, 100) is cfg and evaluation.fit_batch(cfg, 7) is cfg
    assert evaluation.fit_batch(cfg, 101).env.num_worlds == 200
    assert evaluation.fit_batch(cfg, 1000).env.num_worlds == 1000


def test_an_mjx_warp_rollout_past_its_contact_pool_is_refused(tiny_forward, monkeypatch):
    from a1_brax import backend
    from a1_brax.config import ConfigError
    _, _, env, policy = tiny_forward
    monkeypatch.setattr(backend, "resolve_impl", lambda impl: "warp")
    with pytest.raises(ConfigError, match=r"episodes in one MJX-Warp rollout need env\.num_worlds"):
        evaluation.rollout_episodes(env, policy, env.cfg.env.num_worlds + 1)
