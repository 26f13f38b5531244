"""a1_brax: the Unitree A1 learning locomotion from scratch, MuJoCo MJX + our own optax PPO.

Public entry points: `load_config(task, overrides, profile)` and `make_env(cfg)`.
"""

__version__ = "0.2.0"  # the one source of the version (pyproject.toml reads it)

import contextlib
import ctypes.util
import io
import os

# Headless rendering: MuJoCo picks its OpenGL backend when first imported. EGL where the system
# has it (a machine without libEGL can still simulate and train; only videos need GL).
if "MUJOCO_GL" not in os.environ and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"

with contextlib.redirect_stdout(io.StringIO()):  # mjx prints a note when its optional warp backend is absent
    from mujoco import mjx  # noqa: F401

from a1_brax.config import ConfigError, available_tasks, load_config
from a1_brax.env import A1Env, make_env

__all__ = ["__version__", "A1Env", "ConfigError", "available_tasks", "load_config", "make_env"]
