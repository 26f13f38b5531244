"""Shared, session-scoped fixtures for the environment tests.

Compiling `A1Env.step` takes ~12 s on a 2-core CPU, so every environment is built once per
session and its `reset` / `step` are jitted once and shared by all tests that use it.

- `forward_env`:       "forward", randomisation disabled, the default physics (2 substeps).
- `forward_env_rand`:  "forward", randomisation enabled, with ctrl_dt = sim_dt (1 substep) so that
                       the applied torque is the PD law evaluated on the previous control step's
                       data, which the tests recompute independently.
- `forward_env_batch`: `forward_env`'s reset/step vmapped over worlds (jitted once).
- `omni_env`:          "omni", randomisation disabled, the command redrawn every 3 steps.
"""

from __future__ import annotations

import testenv  # noqa: E402,F401  (the process settings, before JAX is imported)

import jax  # noqa: E402
import pytest  # noqa: E402

from a1_brax.config import load_config  # noqa: E402
from support import TINY, EnvBundle, bundle_of  # noqa: E402


@pytest.fixture(scope="session")
def forward_env() -> EnvBundle:
    return bundle_of(load_config("forward", {"randomization.enabled": False}))


@pytest.fixture(scope="session")
def forward_env_rand() -> EnvBundle:
    return bundle_of(load_config("forward", {"randomization.enabled": True, "env.ctrl_dt": 0.005}))


@pytest.fixture(scope="session")
def omni_env() -> EnvBundle:
    return bundle_of(load_config("omni", {"randomization.enabled": False, "task.resample_every": 3}))


@pytest.fixture(scope="session")
def forward_env_batch(forward_env) -> EnvBundle:
    env = forward_env.env
    return EnvBundle(
        cfg=forward_env.cfg, env=env, reset=jax.jit(jax.vmap(env.reset)), step=jax.jit(jax.vmap(env.step))
    )


@pytest.fixture(scope="module")
def tiny():
    """TINY's trainer, with `init` and `run` jitted as the CLI jits them (train.run_training):
    states placed (committed arrays: a restored checkpoint, placed, is then one more argument of
    the same compiled `run`), `run` donating its state. So the CLI test's first run finds its
    programs in the compilation cache. A state passed to `run` is gone: use what it returns."""
    from a1_brax.trainer import make_train

    cfg = load_config("forward", TINY)
    trainer = make_train(cfg)
    run = jax.jit(trainer.run, static_argnums=1, donate_argnums=0)
    jit_init = jax.jit(trainer.init)
    init = lambda key: trainer.place(jit_init(key))
    return cfg, trainer, init, run
