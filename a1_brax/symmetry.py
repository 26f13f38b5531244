"""Left-right mirror symmetry of the A1: observations, actions and tasks reflected in the
trunk's sagittal (x-z) plane, y -> -y.

The mirror swaps the right and left legs (FR <-> FL, RR <-> RL) and negates the hip
(abduction) angles; thigh and calf angles keep their sign (the standing pose's hips are 0, so
an action mirrors as a joint vector does). Body-frame vectors: linear velocity (v_x, -v_y, v_z);
angular velocity, a pseudo-vector, (-w_x, w_y, -w_z); roll negates, pitch does not. So a
clockwise turn mirrors to a counterclockwise one, and a policy for one task, wrapped by
`mirror_policy`, acts in its mirror task (`mirror_task`); `mirror_params` writes that mirror
image into the actor's weights, a policy of its own.

The model itself is mirror-symmetric but for the trunk's published inertia: its centre of mass
is 4.1 mm to the left (y = +0.0041 m) and its products of inertia I_xy and I_yz are not zero
(assets/a1/a1.xml); a mirrored policy acts on the real, slightly asymmetric robot.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from a1_brax import networks as nets
from a1_brax import tasks
from a1_brax.schema import TaskConfig
from a1_brax.env import OBS_GROUPS

TURN_NAMES = {-1.0: "turn_cw", 1.0: "turn_ccw"}  # a turn task's name by its direction D

_LEG_SWAP = np.array([1, 0, 3, 2])  # FR, FL, RR, RL -> FL, FR, RL, RR
JOINT_PERMUTATION = (3 * _LEG_SWAP[:, None] + np.arange(3)).reshape(-1)  # (12,)
JOINT_SIGNS = np.tile(np.array([-1.0, 1.0, 1.0], np.float32), 4)  # hip, thigh, calf


def mirror_task(task: TaskConfig) -> TaskConfig:
    """The task a mirrored policy of `task` performs: a turn's direction negated (and the name
    of the configured turn of that direction); omni's uniform V_y and W_z ranges mirrored (its
    paper commands are a mirror-symmetric set); forward, backward and forward_speed unchanged
    (the mirror keeps V_x)."""
    if task.kind == "turn":
        direction = -task.direction
        return dataclasses.replace(task, direction=direction, name=TURN_NAMES.get(direction, task.name))
    if task.kind == "omni":
        ranges = task.command_ranges
        flip = lambda low_high: (-low_high[1], -low_high[0])
        return dataclasses.replace(task, command_ranges=dataclasses.replace(
            ranges, vy=flip(ranges.vy), wz=flip(ranges.wz)))
    return task


def mirror_joints(x: jnp.ndarray) -> jnp.ndarray:
    """(..., 12) joint angles, velocities, targets or actions of the mirrored robot."""
    return x[..., JOINT_PERMUTATION] * JOINT_SIGNS


_keep = lambda x: x
_signs = lambda *signs: (lambda x: x * jnp.asarray(signs, jnp.float32))
# The mirror of each group of env.OBS_GROUPS, by name.
GROUP_MIRRORS = {
    "torso_height": _keep,
    "roll_pitch": _signs(-1.0, 1.0),
    "joint_pos": mirror_joints,
    "joint_vel": mirror_joints,
    "previous_joints": mirror_joints,  # the previous joint targets
    "lin_vel": _signs(1.0, -1.0, 1.0),  # body frame
    "ang_vel": _signs(-1.0, 1.0, -1.0),  # body frame, a pseudo-vector
    "contacts": lambda x: x[..., _LEG_SWAP],
}


def _observation_parts(task: TaskConfig) -> list[tuple[int, object]]:
    """(size, mirror of that slice) for each part of the observation (env._observation)."""
    parts = [(size, GROUP_MIRRORS[name]) for name, size in OBS_GROUPS]
    size = tasks.command_obs_size(task)
    if size == 1:
        parts.append((1, _keep))  # the target speed V^
    elif size == 3:
        parts.append((3, _signs(1.0, -1.0, -1.0)))  # (V_x^, V_y^, W_z^)
    return parts


def mirror_observation(task: TaskConfig, obs: jnp.ndarray) -> jnp.ndarray:
    """(..., obs) the observation of the mirrored robot, for an env of task config `task`."""
    parts, start = [], 0
    for size, mirror in _observation_parts(task):
        parts.append(mirror(obs[..., start:start + size]))
        start += size
    if start != obs.shape[-1]:
        raise ValueError(f"observation has {obs.shape[-1]} entries, the layout of task "
                         f"'{task.name}' has {start}")
    return jnp.concatenate(parts, axis=-1)


def mirror_policy(task: TaskConfig, policy):
    """`policy(obs, rng) -> (action, extras)` of one task as a policy of its mirror task: it
    sees the mirrored observation and its action is mirrored back. `task` is the config of the
    env the wrapped policy acts in (its observation layout is the same as the policy's own)."""
    def mirrored(obs, rng):
        action, extras = policy(mirror_observation(task, obs), rng)
        return mirror_joints(action), extras

    return mirrored


def _matrix(mirror, size: int) -> np.ndarray:
    """(size, size) M of a linear mirror: mirror(x) = M x (a signed permutation here)."""
    return np.asarray(mirror(jnp.eye(size, dtype=jnp.float32))).T.astype(np.float64)


def mirror_params(task: TaskConfig, params: dict, normalizer) -> dict:
    """The parameters of `mirror_policy(task, policy)` as a plain policy with the same
    `normalizer`: with M the observation mirror, x = (obs - mean) / std and A = diag(1/std) M
    diag(std), the mirrored policy's normalised input is A x + (M mean - mean) / std, which the
    first layer takes (kernel A^T K, bias b + ((M mean - mean) / std) K); the action mirror J
    goes into the last layer (kernel L J^T, bias c J^T) and permutes the log-std. The critic is
    kept. Exact while no normalised observation reaches the clip (networks.OBS_CLIP): A is a
    signed permutation wherever std is mirror-symmetric, as the env's is."""
    mean, std = (np.asarray(a, np.float64) for a in (normalizer.mean, normalizer.std))
    obs_mirror = _matrix(lambda x: mirror_observation(task, x), mean.shape[0])
    joint_mirror = _matrix(mirror_joints, 12)
    a = obs_mirror * std[None, :] / std[:, None]
    offset = (obs_mirror @ mean - mean) / std
    layers = {k: dict(v) for k, v in params["actor"]["params"].items()}
    first, last = "Dense_0", f"Dense_{len(layers) - 1}"
    layers[first] = nets.fold_input_map(layers[first], a, offset)
    out_kernel, out_bias = (np.asarray(layers[last][k], np.float64) for k in ("kernel", "bias"))
    layers[last] = {"kernel": out_kernel @ joint_mirror.T, "bias": out_bias @ joint_mirror.T}
    cast = lambda new, old: jnp.asarray(new, jnp.asarray(old).dtype)
    actor = {k: {n: cast(v, params["actor"]["params"][k][n]) for n, v in layer.items()}
             for k, layer in layers.items()}
    log_std = np.asarray(params["log_std"])[JOINT_PERMUTATION]
    return {**params, "actor": {"params": actor}, "log_std": jnp.asarray(log_std)}
