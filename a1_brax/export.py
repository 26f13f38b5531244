"""Export the deterministic policy to ONNX (the one format) for a robot-side runtime.

    a1-export --checkpoint RUN_DIR_OR_POLICY_FILE [--out FILE.onnx]
        [--check-samples 1024] [--atol 1e-4] [--seed 0]        (or python -m a1_brax.export ...)

The exported graph is the policy's action *mean* (what evaluation runs), with the observation
normalisation baked in, built node by node with `onnx.helper` from the saved numpy weights
(opset 17, no JAX/TF converter):

    x = Clip((obs - mean) / std, -OBS_CLIP, OBS_CLIP)          # Sub, Div, Clip (OBS_CLIP = 10)
    x = act(x @ W_i + b_i)   for each hidden layer             # Gemm + Elu | Relu | Tanh | x*Sigmoid(x)
    action = x @ W_out + b_out                                 # Gemm

Input ``obs``: float32 [batch, obs_size] (batch is dynamic), *raw* sensor values in SI units,
laid out as `a1_brax.env.OBS_GROUPS` (49 values; `forward_speed` appends the target speed, 50;
`omni` the command (V_x^, V_y^, W_z^), 52):

    torso_height (1)     m, torso (trunk frame origin) height above the floor
    roll_pitch (2)       rad, torso roll and pitch (ZYX Euler angles)
    joint_pos (12)       rad, joint angles in `robot.JOINTS` order (FR, FL, RR, RL x hip, thigh, calf)
    joint_vel (12)       rad/s, same order
    previous_joints (12) rad, the joint targets sent at the previous control step (the standing
                         pose at the first step)
    lin_vel (3)          m/s, torso linear velocity in the torso frame
    ang_vel (3)          rad/s, torso angular velocity in the torso frame
    contacts (4)         1.0 where a foot's normal force exceeds 1 N, else 0.0 (FR, FL, RR, RL)
    command (1)          m/s, desired forward speed (forward_speed only)
    command (3)          m/s, m/s, rad/s, commanded torso velocity V_x^, V_y^, W_z^ (omni only)

Output ``action``: float32 [batch, 12], raw action units (not radians). The robot-side runtime
turns it into joint-position targets exactly as the environment does (`A1Env._action_to_target`):

    target = clip(standing_pose + env.action_scale * action, joint_lower, joint_upper)

with standing_pose = `robot.STANDING_POSE` (hip 0, thigh 0.9, calf -1.8 rad per leg),
env.action_scale from the policy's config (0.25 rad per unit in configs/base.toml) and the joint
ranges of the A1 MJCF; the targets are tracked by a PD law (env.kp, env.kd, torque limit 33.5 N*m)
at the control period env.ctrl_dt. All of these, for the exported policy, are written to the JSON
sidecar `FILE.json` next to `FILE.onnx`, together with the observation names and sizes, the
task and the measured ONNX-vs-JAX max abs difference. docs/EXPORT.md has a usage snippet.

After writing the model, the export runs it with onnxruntime and the JAX policy
(`networks.make_policy` on the loaded parameters) on random observations and reports the max abs
difference of the actions; above `--atol` the export fails (exit 1). A missing or corrupt
checkpoint exits with 2.
"""

from __future__ import annotations

import dataclasses
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from a1_brax import __version__, checkpoint, networks as nets, resources, runfiles, tasks
from a1_brax.cli_errors import ArgumentParser, UserError, cli, path_argument, policy_argument
from a1_brax.config import Config
from a1_brax.env import OBS_GROUPS
from a1_brax.robot import JOINTS, LEGS, STANDING_POSE, TORQUE_LIMIT, load_mj_model

OPSET = 17
INPUT_NAME = "obs"
OUTPUT_NAME = "action"
ACTION_SIZE = 12

OBS_UNITS = {
    "torso_height": ("m", "torso (trunk frame origin) height above the floor"),
    "roll_pitch": ("rad", "torso roll and pitch, ZYX Euler angles"),
    "joint_pos": ("rad", "joint angles"),
    "joint_vel": ("rad/s", "joint velocities"),
    "previous_joints": ("rad", "joint targets sent at the previous control step (after clipping; "
                        "the standing pose at the episode's first step)"),
    "lin_vel": ("m/s", "torso linear velocity in the torso frame (x forward, y left, z up)"),
    "ang_vel": ("rad/s", "torso angular velocity in the torso frame"),
    "contacts": ("1", "1.0 where the foot's normal force exceeds 1 N, else 0.0"),
}
COMMAND_UNITS = {  # by the command's size (tasks.command_obs_size): units, meaning, element names
    1: ("m/s", "desired forward speed of the episode", ["v_x"]),
    3: ("m/s, m/s, rad/s", "commanded torso velocity (V_x^, V_y^, W_z^), torso frame", ["v_x", "v_y", "w_z"]),
}


class ExportError(UserError, RuntimeError):
    """The export cannot run: bad arguments, onnx/onnxruntime missing, an unsupported network."""


class CheckFailed(ExportError):
    """The exported model's actions differ from the JAX policy's by more than the tolerance."""


# --- what the graph computes ------------------------------------------------------------------
def actor_layers(cfg: Config, params: dict, obs_size: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(kernel (in, out), bias (out,))] of the actor's Dense layers in order, float32, checked
    against the config's network (hidden sizes, 12 actions) and the observation size."""
    try:
        dense = params["actor"]["params"]
        names = sorted(dense, key=lambda n: int(re.fullmatch(r"Dense_(\d+)", n).group(1)))
        layers = [(np.asarray(dense[n]["kernel"], np.float32), np.asarray(dense[n]["bias"], np.float32))
                  for n in names]
    except (KeyError, TypeError, AttributeError) as err:
        raise checkpoint.CheckpointError(f"actor parameters are not an MLP of Dense layers ({err!r})") from err
    sizes = [obs_size, *cfg.ppo.hidden_sizes, ACTION_SIZE]
    expected = [(sizes[i], sizes[i + 1]) for i in range(len(sizes) - 1)]
    got = [tuple(k.shape) for k, _ in layers]
    if got != expected or any(b.shape != (k.shape[1],) for k, b in layers):
        raise checkpoint.CheckpointError(
            f"actor parameters do not fit the config's network: kernels {got}, expected {expected} "
            f"(obs {obs_size}, hidden {list(cfg.ppo.hidden_sizes)}, {ACTION_SIZE} actions)")
    return layers


def obs_layout(cfg: Config) -> list[dict[str, Any]]:
    """The observation groups in order: name, start, size, units, meaning, element names."""
    command_size = tasks.command_obs_size(cfg.task)
    groups = list(OBS_GROUPS) + ([("command", command_size)] if command_size else [])
    per_joint = [j.removesuffix("_joint") for j in JOINTS]
    elements = {
        "torso_height": ["z"], "roll_pitch": ["roll", "pitch"], "joint_pos": per_joint,
        "joint_vel": per_joint, "previous_joints": per_joint, "lin_vel": ["x", "y", "z"],
        "ang_vel": ["x", "y", "z"], "contacts": list(LEGS),
    }
    out, start = [], 0
    for name, size in groups:
        if name == "command":
            units, meaning, names = COMMAND_UNITS[size]
        else:
            (units, meaning), names = OBS_UNITS[name], elements[name]
        assert len(names) == size, (name, size)
        out.append({"name": name, "start": start, "size": size, "units": units,
                    "meaning": meaning, "elements": [f"{name}/{e}" for e in names]})
        start += size
    return out


def action_semantics(cfg: Config) -> dict[str, Any]:
    """How the runtime turns an action into joint targets, with the A1's numbers."""
    import mujoco

    model = load_mj_model(cfg.env)
    joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINTS]
    return {
        "size": ACTION_SIZE,
        "units": "raw action units (not rad)",
        "joints": list(JOINTS),
        "target": "clip(standing_pose + action_scale * action, joint_lower, joint_upper)",
        "target_units": "rad",
        "standing_pose": [float(x) for x in STANDING_POSE],
        "action_scale": float(cfg.env.action_scale),
        "joint_lower": [float(x) for x in model.jnt_range[joints, 0]],
        "joint_upper": [float(x) for x in model.jnt_range[joints, 1]],
        "pd": {"law": "tau = clip(kp * (target - q) - kd * dq, -torque_limit, torque_limit)",
               "kp": float(cfg.env.kp), "kd": float(cfg.env.kd), "torque_limit": TORQUE_LIMIT},
        "control_dt": float(cfg.env.ctrl_dt),
    }


# --- the ONNX graph ---------------------------------------------------------------------------
def _onnx():
    try:
        import onnx
        from onnx import helper, numpy_helper
    except ImportError as err:
        raise ExportError("the onnx package is missing: pip install -e '.[export]'") from err
    return onnx, helper, numpy_helper


def build_onnx_model(cfg: Config, params: dict, normalizer: nets.Normalizer,
                     metadata: dict[str, str] | None = None):
    """The `onnx.ModelProto` of obs -> deterministic action, normalisation baked in."""
    onnx, helper, numpy_helper = _onnx()
    from onnx import TensorProto

    mean = np.asarray(normalizer.mean, np.float32).reshape(-1)
    std = np.asarray(normalizer.std, np.float32).reshape(-1)
    obs_size = mean.shape[0]
    if std.shape != (obs_size,):
        raise checkpoint.CheckpointError(f"normaliser mean {mean.shape} and std {std.shape} differ in size")
    layers = actor_layers(cfg, params, obs_size)
    activation = cfg.ppo.activation
    if activation not in nets.ACTIVATIONS:
        raise ExportError(f"activation '{activation}' has no ONNX mapping (known: {list(nets.ACTIVATIONS)})")

    inits = [numpy_helper.from_array(mean, "obs_mean"), numpy_helper.from_array(std, "obs_std"),
             numpy_helper.from_array(np.array(-nets.OBS_CLIP, np.float32), "obs_clip_min"),
             numpy_helper.from_array(np.array(nets.OBS_CLIP, np.float32), "obs_clip_max")]
    nodes = [
        helper.make_node("Sub", [INPUT_NAME, "obs_mean"], ["obs_centered"], name="normalize_sub"),
        helper.make_node("Div", ["obs_centered", "obs_std"], ["obs_scaled"], name="normalize_div"),
        helper.make_node("Clip", ["obs_scaled", "obs_clip_min", "obs_clip_max"], ["x0"], name="normalize_clip"),
    ]
    x = "x0"
    for i, (kernel, bias) in enumerate(layers):
        last = i == len(layers) - 1
        inits += [numpy_helper.from_array(kernel, f"dense{i}_kernel"),
                  numpy_helper.from_array(bias, f"dense{i}_bias")]
        y = OUTPUT_NAME if last else f"dense{i}_out"
        nodes.append(helper.make_node("Gemm", [x, f"dense{i}_kernel", f"dense{i}_bias"], [y], name=f"dense{i}"))
        if last:
            break
        h = f"hidden{i}"
        if activation == "elu":
            nodes.append(helper.make_node("Elu", [y], [h], alpha=1.0, name=f"elu{i}"))
        elif activation == "relu":
            nodes.append(helper.make_node("Relu", [y], [h], name=f"relu{i}"))
        elif activation == "tanh":
            nodes.append(helper.make_node("Tanh", [y], [h], name=f"tanh{i}"))
        else:  # swish = x * sigmoid(x) (flax nn.swish); opset 17 has no Swish op
            nodes.append(helper.make_node("Sigmoid", [y], [f"{y}_sigmoid"], name=f"sigmoid{i}"))
            nodes.append(helper.make_node("Mul", [y, f"{y}_sigmoid"], [h], name=f"swish{i}"))
        x = h

    graph = helper.make_graph(
        nodes, "a1_brax_policy",
        inputs=[helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", obs_size])],
        outputs=[helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["batch", ACTION_SIZE])],
        initializer=inits,
        doc_string="a1_brax deterministic policy: raw observations -> action mean (raw action units)",
    )
    model = helper.make_model(graph, producer_name="a1_brax",
                              opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = min(model.ir_version, 8)  # IR 8 is what opset 17 shipped with; older runtimes load it
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model, full_check=True)
    return model


# --- checking against JAX ---------------------------------------------------------------------
def random_observations(normalizer: nets.Normalizer, num: int, seed: int = 0) -> np.ndarray:
    """(num, obs) float32 raw observations around the normaliser's mean, 4 std wide, so that
    about 1% of the entries fall outside +-OBS_CLIP after normalisation (the clip is exercised)."""
    mean = np.asarray(normalizer.mean, np.float32)
    std = np.asarray(normalizer.std, np.float32)
    z = np.random.default_rng(seed).normal(0.0, 4.0, (num, mean.shape[0]))
    return (mean + std * z).astype(np.float32)


def jax_actions(cfg: Config, params: dict, normalizer: nets.Normalizer, obs: np.ndarray) -> np.ndarray:
    """The JAX policy's deterministic actions (networks.make_policy) at `obs`."""
    import jax
    import jax.numpy as jnp

    # The float32 network whatever ppo.network_dtype trained it: the ONNX graph is float32.
    networks = nets.make_networks(ACTION_SIZE, dataclasses.replace(cfg.ppo, network_dtype="float32"))
    policy = nets.make_policy(networks, jax.tree.map(jnp.asarray, normalizer),
                              jax.tree.map(jnp.asarray, params), deterministic=True)
    # Full float32 matmuls: on a GPU, JAX's default precision may use TF32 (errors ~1e-3).
    with jax.default_matmul_precision("highest"):
        action, _ = jax.jit(policy)(jnp.asarray(obs), jax.random.PRNGKey(0))
    return np.asarray(action)


def onnx_actions(model_path: Path, obs: np.ndarray) -> np.ndarray:
    """The ONNX model's actions at `obs`, run with onnxruntime on the CPU."""
    try:
        import onnxruntime as ort
    except ImportError as err:
        raise ExportError("the onnxruntime package is missing: pip install -e '.[export]'") from err
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(str(model_path), options, providers=["CPUExecutionProvider"])
    return session.run([OUTPUT_NAME], {INPUT_NAME: np.asarray(obs, np.float32)})[0]


def max_abs_diff(model_path: Path, cfg: Config, params: dict, normalizer: nets.Normalizer,
                 num: int = 1024, seed: int = 0) -> float:
    """Max |ONNX - JAX| over the actions of `num` random observations."""
    obs = random_observations(normalizer, num, seed)
    ref = jax_actions(cfg, params, normalizer, obs)
    got = onnx_actions(model_path, obs)
    if got.shape != ref.shape:
        raise ExportError(f"ONNX output shape {got.shape} differs from JAX's {ref.shape}")
    return float(np.max(np.abs(got.astype(np.float64) - ref.astype(np.float64))))


# --- export -----------------------------------------------------------------------------------
def default_out(checkpoint_path: Path) -> Path:
    """RUN_DIR/policy.onnx for a run directory, X.onnx beside a policy file X.msgpack, and
    ./X.onnx in the working directory for a shipped policy (package data)."""
    checkpoint_path = Path(checkpoint_path)
    if checkpoint_path.is_dir():
        return checkpoint_path / "policy.onnx"
    if resources.is_shipped(checkpoint_path):
        return Path(checkpoint_path.with_suffix(".onnx").name)
    return checkpoint_path.with_suffix(".onnx")


def sidecar_path(out: Path) -> Path:
    return Path(out).with_suffix(".json")


def export_onnx(checkpoint_path: Path, out: Path | None = None, check_samples: int = 1024,
                atol: float = 1e-4, seed: int = 0) -> dict[str, Any]:
    """Writes FILE.onnx and FILE.json from a run directory or policy file; returns the sidecar
    dict (its "check" holds the max abs difference). Raises CheckpointError for a missing or
    corrupt checkpoint, CheckFailed when the check exceeds `atol` (the files are kept, with
    "passed": false in the sidecar), ExportError for bad arguments."""
    checkpoint_path = Path(checkpoint_path)
    out = Path(out) if out is not None else default_out(checkpoint_path)
    if out.suffix != ".onnx":
        raise ExportError(f"--out must end in .onnx, got {out}")
    if check_samples < 1:
        raise ExportError(f"--check-samples must be >= 1, got {check_samples}")
    cfg, params, normalizer, update = checkpoint.load_policy(checkpoint_path)
    runfiles.ensure_writable_dir(out.parent, "--out")
    obs_size = int(np.asarray(normalizer.mean).shape[0])
    expected_obs = sum(size for _, size in OBS_GROUPS) + tasks.command_obs_size(cfg.task)
    if obs_size != expected_obs:
        raise checkpoint.CheckpointError(
            f"{checkpoint_path}: policy takes {obs_size} observations, task '{cfg.task.name}' gives {expected_obs}")

    layout = obs_layout(cfg)
    action = action_semantics(cfg)
    task = {k: v for k, v in cfg.to_dict()["task"].items()}
    metadata = {
        "task": cfg.task.name,
        "update": str(update),
        "obs_layout": json.dumps([{k: g[k] for k in ("name", "start", "size", "units")} for g in layout]),
        "action_target": action["target"],
        "standing_pose": json.dumps(action["standing_pose"]),
        "action_scale": repr(action["action_scale"]),
        "joints": json.dumps(action["joints"]),
    }
    model = build_onnx_model(cfg, params, normalizer, metadata)
    runfiles.atomic_write(out, model.SerializeToString())

    diff = max_abs_diff(out, cfg, params, normalizer, check_samples, seed)
    passed = bool(diff <= atol)
    info = {
        "format": "onnx",
        "file": out.name,
        "opset": OPSET,
        "source": {"checkpoint": str(checkpoint_path), "update": update},
        "task": task,
        "network": {"hidden_sizes": list(cfg.ppo.hidden_sizes), "activation": cfg.ppo.activation,
                    "trained_in": cfg.ppo.network_dtype, "computes_in": "float32",
                    "output": "deterministic action mean (the policy's log-std is not exported)"},
        "input": {
            "name": INPUT_NAME, "shape": ["batch", obs_size], "dtype": "float32",
            "values": "raw sensor values in SI units (no normalisation on the robot side)",
            "normalisation": f"baked in: clip((obs - mean) / std, -{nets.OBS_CLIP}, {nets.OBS_CLIP})",
            "groups": layout,
        },
        "output": {"name": OUTPUT_NAME, "shape": ["batch", ACTION_SIZE], "dtype": "float32", **action},
        "check": {"max_abs_diff": diff, "samples": check_samples, "seed": seed, "atol": atol,
                  "passed": passed, "reference": "a1_brax.networks.make_policy (JAX), onnxruntime CPU"},
    }
    runfiles.atomic_write(sidecar_path(out), json.dumps(info, indent=2) + "\n")
    if not passed:
        raise CheckFailed(f"ONNX and JAX actions differ by up to {diff:.3g} (> atol {atol:g}); "
                          f"{out} is kept for inspection")
    return info


@cli
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        description="Export the deterministic A1 policy (observation normalisation baked in) to ONNX.")
    parser.add_argument("--checkpoint", type=policy_argument, required=True,
                        help="run directory or policy.msgpack (policies/<task>.msgpack: the shipped one)")
    parser.add_argument("--out", type=path_argument, default=None,
                        help="FILE.onnx (default: RUN_DIR/policy.onnx, or X.onnx beside X.msgpack, ./X.onnx "
                             "for a shipped policy); FILE.json is written beside it")
    parser.add_argument("--check-samples", type=int, default=1024,
                        help="random observations to compare ONNX and JAX on")
    parser.add_argument("--atol", type=float, default=1e-4, help="largest accepted ONNX-vs-JAX difference")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--version", action="version", version=f"a1_brax {__version__}")
    args = parser.parse_args(argv)
    out = args.out or default_out(args.checkpoint)
    try:
        info = export_onnx(args.checkpoint, out, args.check_samples, args.atol, args.seed)
    except CheckFailed as err:  # the model is written, but does not act as the policy does
        print(f"error: {err}", file=sys.stderr)
        return 1
    check = info["check"]
    print(f"exported {info['task']['name']} policy (update {info['source']['update']}, "
          f"obs {info['input']['shape'][1]} -> action 12) to {out}")
    print(f"wrote {sidecar_path(out)}")
    print(f"max abs diff ONNX vs JAX over {check['samples']} random observations: {check['max_abs_diff']:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
