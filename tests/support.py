"""What the suite's tests share besides fixtures: environment bundles, rollouts of random
actions, native-MuJoCo views of MJX data, the one-line error check and the tiny PPO run.
Imported as `from support import ...` (tests/ is on the path of every test module)."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import testenv  # noqa: F401  (the process settings, before JAX is imported)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
from mujoco import mjx  # noqa: E402
import numpy as np  # noqa: E402

from a1_brax.config import Config  # noqa: E402
from a1_brax.env import A1Env, make_env  # noqa: E402


@dataclasses.dataclass
class EnvBundle:
    cfg: Config
    env: A1Env
    reset: Callable[[jax.Array], Any]
    step: Callable[[Any, jax.Array], Any]
    _cache: dict = dataclasses.field(default_factory=dict)


def bundle_of(cfg: Config) -> EnvBundle:
    """`cfg`'s env with its `reset` and `step` jitted."""
    env = make_env(cfg)
    return EnvBundle(cfg=cfg, env=env, reset=jax.jit(env.reset), step=jax.jit(env.step))


def set_info(state, **values):
    """A copy of `state` with `state.info[k]` replaced (as float32 arrays where given floats)."""
    info = dict(state.info)
    for k, v in values.items():
        info[k] = jnp.asarray(v, dtype=jnp.asarray(state.info[k]).dtype)
    return state.replace(info=info)


def random_rollout(bundle: EnvBundle, num_steps: int = 6, seed: int = 0, k_c: float = 1.0,
                   action_scale: float = 1.0):
    """[(prev_state, action, new_state)] of random-action steps from one reset, cached per
    bundle and arguments. k_c is written into the reset state's info."""
    key = ("rollout", num_steps, seed, k_c, action_scale)
    if key not in bundle._cache:
        rng = np.random.default_rng(seed)
        state = set_info(bundle.reset(jax.random.PRNGKey(seed)), k_c=k_c)
        out = []
        for _ in range(num_steps):
            action = jnp.asarray(action_scale * rng.uniform(-1.0, 1.0, 12), jnp.float32)
            new = bundle.step(state, action)
            out.append((state, action, new))
            state = new
        bundle._cache[key] = out
    return bundle._cache[key]


def native_data(robot, data) -> mujoco.MjData:
    """Native MjData of one world's mjx.Data (`mjx.get_data`).

    get_data (MuJoCo 4.0.1) reallocates the contacts but fills only the fields MJX has: it leaves
    MjContact's adhesion, exclude and surfacevel uninitialised, and mj_contactForce adds the
    adhesion to the normal force (seen: a random +0.07 N). Zero them, as MJX's contacts are.
    """
    d = mjx.get_data(robot.mj_model, data)
    d.contact.adhesion[:] = 0.0
    d.contact.exclude[:] = 0
    d.contact.surfacevel[:] = 0.0
    return d


def native_foot_forces(robot, d: mujoco.MjData):
    """Native MuJoCo: (4, 3) world-frame force of the floor on each foot (FR, FL, RR, RL) and
    (4,) normal forces, from mj_contactForce over the active contacts of `d`."""
    forces, normals = np.zeros((4, 3)), np.zeros(4)
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom[0]), int(c.geom[1])
        for k, foot in enumerate(robot.foot_geoms):
            if {g1, g2} == {robot.floor_geom, int(foot)}:
                mujoco.mj_contactForce(robot.mj_model, d, i, f6)
                # f6 is in the contact frame (rows of c.frame: normal, tangent, tangent) and is the
                # force geom1 exerts on geom2.
                world = c.frame.reshape(3, 3).T @ f6[:3]
                forces[k] += world if g2 == foot else -world
                normals[k] += f6[0]
    return forces, normals


def one_error_line(stderr: str) -> str:
    """The one line a CLI printed for a failure (a1_brax.cli_errors): asserts that stderr holds
    exactly one non-blank line, `error: ...`, and no traceback; returns it."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr[-3000:]
    assert "Traceback" not in stderr
    return lines[0]


# A PPO run small enough for the CPU: the trainer's, the run loop's and the CLI's tests share it
# (and so its compiled programs, through the compilation cache).
TINY = {
    "env.num_worlds": 8, "train.rollout_steps": 8, "train.num_updates": 4,
    "train.updates_per_call": 2, "train.checkpoint_every": 2, "ppo.hidden_sizes": [32, 32],
    "ppo.num_minibatches": 2, "ppo.num_epochs": 2,
}
