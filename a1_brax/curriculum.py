"""The curriculum factor k_c in [0, 1] as a function of the update index.

- `linear`:   k_c = min(1, update / (ramp_fraction * num_updates)), from 0 (the paper's wording).
- `power`:    k_c = k_c0 ** (k_d ** update), i.e. k_c <- k_c ** k_d each update (Hwangbo et al.
              2019, the paper's reference [5]).
- `constant`: k_c = constant.
Evaluation always runs at k_c = 1 (full penalties and randomisation).
"""

from __future__ import annotations

import jax.numpy as jnp

from a1_brax.schema import CurriculumConfig


def curriculum_factor(update, num_updates: int, cfg: CurriculumConfig):
    """() k_c at update `update` (int or traced int) of a run of `num_updates`."""
    update = jnp.asarray(update, jnp.float32)
    if cfg.schedule == "linear":
        ramp = max(cfg.ramp_fraction * num_updates, 1.0)
        return jnp.clip(update / ramp, 0.0, 1.0)
    if cfg.schedule == "power":
        return jnp.asarray(cfg.k_c0, jnp.float32) ** (jnp.asarray(cfg.k_d, jnp.float32) ** update)
    return jnp.full((), cfg.constant, jnp.float32)
