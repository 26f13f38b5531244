"""Headless videos of a policy with MuJoCo's renderer, the camera following the robot.

Needs an OpenGL backend: `MUJOCO_GL=egl` (GPU machines, or Mesa's EGL on a CPU machine:
Debian/Ubuntu `libegl1 libgl1-mesa-dri`) or `MUJOCO_GL=osmesa` (`libosmesa6`). EGL is the
default (set in `a1_brax/__init__.py`) when MUJOCO_GL is unset.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import jax
import mujoco
import numpy as np

from a1_brax import runfiles
from a1_brax.env import A1Env


def rollout_qpos(env: A1Env, policy, steps: int, seed: int = 0) -> np.ndarray:
    """(steps, nq) joint positions of one world at k_c = 1 (resets included)."""
    def run(rng):
        state = env.with_curriculum(env.reset(rng), 1.0)

        def body(state, _):
            action, _ = policy(state.obs, jax.random.PRNGKey(0))
            state = env.step(state, action)
            return state, state.pipeline_state.qpos

        return jax.lax.scan(body, state, None, length=steps)[1]

    return np.asarray(jax.jit(run)(jax.random.PRNGKey(seed)))


def render_frames(env: A1Env, qpos: np.ndarray, width: int = 480, height: int = 360,
                  every: int = 2) -> list[np.ndarray]:
    """RGB frames (height, width, 3) of a qpos trajectory from the `track` camera."""
    model = env.robot.mj_model
    data = mujoco.MjData(model)
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for q in qpos[::every]:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="track")
            frames.append(renderer.render().copy())
    return frames


def write_video(frames: list[np.ndarray], path: Path, fps: float) -> None:
    """Writes `frames` to `path` (.gif, else through ffmpeg), whole or not at all (`runfiles.replacing`)."""
    import imageio.v2 as imageio

    path = Path(path)
    with runfiles.replacing(path) as tmp:
        if path.suffix.lower() == ".gif":
            imageio.mimsave(tmp, frames, duration=1.0 / fps, loop=0)
            return
        with warnings.catch_warnings():
            # imageio-ffmpeg starts ffmpeg with fork + exec; JAX warns on any fork, but the child
            # execs at once and never touches JAX's threads.
            warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
            imageio.mimsave(tmp, frames, fps=fps, macro_block_size=8)


def render_policy_video(env: A1Env, policy, path: Path, steps: int = 500, seed: int = 0,
                        every: int = 2) -> Path:
    """Rolls out `policy` for `steps` control steps and writes a video (.mp4 or .gif)."""
    qpos = rollout_qpos(env, policy, steps, seed)
    frames = render_frames(env, qpos, every=every)
    write_video(frames, path, fps=1.0 / (env.cfg.env.ctrl_dt * every))
    return Path(path)
