"""ONNX export: the graph reproduces the JAX policy, the CLI writes model and sidecar, bad
checkpoints fail clearly with exit code 2."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from a1_brax import checkpoint, export, networks as nets  # noqa: E402
from a1_brax.config import load_config  # noqa: E402
from a1_brax.robot import STANDING_POSE  # noqa: E402


def _tiny_policy(tmp_path, task="forward", activation="elu", seed=0):
    """A [16, 16] policy saved with checkpoint.save_policy, with a non-trivial normaliser and an
    output layer scaled up so that actions are O(1), as a trained policy's (the init's out_gain
    0.01 makes them ~0.01)."""
    cfg = load_config(task, {"ppo.hidden_sizes": [16, 16], "ppo.activation": activation})
    obs_size = {"forward_speed": 50, "omni": 52}.get(task, 49)
    networks = nets.make_networks(12, cfg.ppo)
    params = nets.init_params(jax.random.PRNGKey(seed), networks, obs_size, cfg.ppo)
    out = params["actor"]["params"]["Dense_2"]
    out["kernel"] = out["kernel"] * 30.0
    out["bias"] = jnp.linspace(-0.5, 0.5, 12)
    rng = np.random.default_rng(seed)
    normalizer = nets.Normalizer(mean=jnp.asarray(rng.normal(0, 1, obs_size), jnp.float32),
                                 std=jnp.asarray(rng.uniform(0.05, 5.0, obs_size), jnp.float32))
    path = tmp_path / "policy.msgpack"
    checkpoint.save_policy(path, cfg, params, normalizer, update=11)
    return cfg, networks, params, normalizer, path


def _run_onnx(path, obs):
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(["action"], {"obs": np.asarray(obs, np.float32)})[0]


@pytest.mark.parametrize("task,activation", [
    ("forward", "elu"), ("turn_cw", "tanh"), ("backward", "relu"), ("forward_speed", "swish"), ("omni", "elu")])
def test_onnx_matches_jax_policy(tmp_path, task, activation):
    cfg, networks, params, normalizer, path = _tiny_policy(tmp_path, task, activation)
    out = tmp_path / "export" / "policy.onnx"
    info = export.export_onnx(path, out, check_samples=256)
    assert info["check"]["passed"] and info["check"]["max_abs_diff"] < 1e-5

    model = onnx.load(str(out))
    onnx.checker.check_model(model)
    assert model.opset_import[0].version == 17
    (inp,), (outp,) = model.graph.input, model.graph.output
    assert inp.name == "obs" and outp.name == "action"
    assert inp.type.tensor_type.elem_type == onnx.TensorProto.FLOAT
    in_dims = inp.type.tensor_type.shape.dim
    out_dims = outp.type.tensor_type.shape.dim
    assert in_dims[0].dim_param == "batch" and in_dims[1].dim_value == normalizer.mean.shape[0]
    assert out_dims[0].dim_param == "batch" and out_dims[1].dim_value == 12

    # Independent reference: the in-memory policy, before saving; raw observations some of which
    # normalise far outside +-OBS_CLIP, and several batch sizes (the batch is dynamic).
    policy = nets.make_policy(networks, normalizer, params, deterministic=True)
    rng = np.random.default_rng(1)
    mean, std = np.asarray(normalizer.mean), np.asarray(normalizer.std)
    for batch in (1, 7, 300):
        z = rng.normal(0.0, 3.0, (batch, mean.shape[0]))
        z[0, ::2], z[-1, 1::3] = 50.0, -50.0  # clipped entries in every batch
        obs = (mean + std * z).astype(np.float32)
        want, _ = policy(jnp.asarray(obs), jax.random.PRNGKey(0))
        got = _run_onnx(out, obs)
        assert got.shape == (batch, 12) and got.dtype == np.float32
        np.testing.assert_allclose(got, np.asarray(want), rtol=0, atol=1e-5)
    assert np.abs(got).max() > 0.1  # the comparison is not between near-zero actions


def test_cli_writes_model_and_sidecar(tmp_path, capsys):
    cfg, _, _, normalizer, path = _tiny_policy(tmp_path, "forward_speed", "elu")
    # A run directory works, and the default output is RUN_DIR/policy.onnx.
    assert export.main(["--checkpoint", str(tmp_path), "--check-samples", "64"]) == 0
    printed = capsys.readouterr().out
    assert "max abs diff" in printed
    out = tmp_path / "policy.onnx"
    assert out.is_file()
    side = json.loads((tmp_path / "policy.json").read_text())
    assert side["task"]["name"] == "forward_speed" and side["source"]["update"] == 11
    assert side["check"]["max_abs_diff"] < 1e-5 and side["check"]["samples"] == 64
    groups = side["input"]["groups"]
    assert [g["name"] for g in groups][-1] == "command"
    assert sum(g["size"] for g in groups) == side["input"]["shape"][1] == 50
    assert [g["start"] for g in groups] == list(np.cumsum([0] + [g["size"] for g in groups])[:-1])
    act = side["output"]
    assert act["shape"] == ["batch", 12] and act["action_scale"] == cfg.env.action_scale
    np.testing.assert_allclose(act["standing_pose"], STANDING_POSE)
    assert np.all(np.array(act["joint_lower"]) < STANDING_POSE)
    assert np.all(STANDING_POSE < np.array(act["joint_upper"]))
    # --out somewhere else; the sidecar goes beside it.
    other = tmp_path / "deploy" / "a1.onnx"
    assert export.main(["--checkpoint", str(path), "--out", str(other), "--check-samples", "8"]) == 0
    assert other.is_file() and (tmp_path / "deploy" / "a1.json").is_file()
    metadata = {p.key: p.value for p in onnx.load(str(other)).metadata_props}
    assert metadata["task"] == "forward_speed" and json.loads(metadata["standing_pose"]) == list(STANDING_POSE)


def test_omni_observation_ends_with_the_command_vector(tmp_path):
    _, _, _, _, path = _tiny_policy(tmp_path, "omni")
    info = export.export_onnx(path, tmp_path / "omni.onnx", check_samples=16)
    command = info["input"]["groups"][-1]
    assert (command["name"], command["start"], command["size"]) == ("command", 49, 3)
    assert command["elements"] == ["command/v_x", "command/v_y", "command/w_z"]
    assert command["units"] == "m/s, m/s, rad/s" and info["input"]["shape"] == ["batch", 52]


def test_corrupt_or_missing_checkpoint_exits_with_2(tmp_path, capsys):
    _, _, _, _, path = _tiny_policy(tmp_path)
    with pytest.raises(checkpoint.CheckpointError, match="no policy"):
        export.export_onnx(tmp_path / "missing")
    assert export.main(["--checkpoint", str(tmp_path / "missing")]) == 2
    assert "error: no policy" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # ONNX is the one format: no --format to choose it
        export.main(["--checkpoint", str(tmp_path / "missing"), "--format", "onnx"])
    assert "unrecognized arguments: --format" in capsys.readouterr().err

    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(checkpoint.CheckpointError, match="not a readable"):
        export.export_onnx(path)
    assert export.main(["--checkpoint", str(path)]) == 2
    assert "not a readable a1_brax policy" in capsys.readouterr().err
    assert not (tmp_path / "policy.onnx").exists()


def test_parameters_that_do_not_fit_the_config_exit_with_2(tmp_path, capsys):
    cfg, _, params, normalizer, _ = _tiny_policy(tmp_path)
    wide = load_config("forward", {"ppo.hidden_sizes": [32, 32]})  # config disagrees with the weights
    checkpoint.save_policy(tmp_path / "policy.msgpack", wide, params, normalizer, update=1)
    assert export.main(["--checkpoint", str(tmp_path)]) == 2
    assert "do not fit the config's network" in capsys.readouterr().err
    assert export.main(["--checkpoint", str(tmp_path), "--out", str(tmp_path / "x.pt")]) == 2
    assert "must end in .onnx" in capsys.readouterr().err


@pytest.mark.slow  # builds (or shares) the session's forward env
def test_export_with_the_envs_normaliser_acts_like_the_policy_on_env_observations(forward_env, tmp_path):
    env = forward_env.env
    cfg = load_config("forward", {"ppo.hidden_sizes": [16, 16]})
    networks = nets.make_networks(env.action_size, cfg.ppo)
    params = nets.init_params(jax.random.PRNGKey(3), networks, env.observation_size, cfg.ppo)
    normalizer = nets.Normalizer(*env.obs_normalizer())
    checkpoint.save_policy(tmp_path / "policy.msgpack", cfg, params, normalizer, update=5)
    info = export.export_onnx(tmp_path, check_samples=64)
    assert sum(g["size"] for g in info["input"]["groups"]) == env.observation_size
    obs = np.stack([np.asarray(forward_env.reset(jax.random.PRNGKey(i)).obs) for i in range(3)])
    want, _ = nets.make_policy(networks, normalizer, params, True)(jnp.asarray(obs), None)
    np.testing.assert_allclose(_run_onnx(tmp_path / "policy.onnx", obs), np.asarray(want), rtol=0, atol=1e-5)
