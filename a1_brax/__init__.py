"""a1_brax: the Unitree A1 learning locomotion from scratch, MuJoCo MJX + our own optax PPO.

Public entry points: `load_config(task, overrides, profile)` and `make_env(cfg)`.
"""

import os

# Headless rendering: MuJoCo picks its OpenGL backend when first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from a1_brax.config import ConfigError, available_tasks, load_config
from a1_brax.env import A1Env, make_env

__all__ = ["A1Env", "ConfigError", "available_tasks", "load_config", "make_env"]
