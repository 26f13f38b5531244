"""The per-episode sums of an evaluation rollout, one code for both engines: MJX (jax.numpy,
inside the jitted scan of `evaluation.rollout_episodes`) and native MuJoCo (numpy, on the host,
`native.rollout_episodes`). Only each world's first episode counts."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from a1_brax import rewards, tasks


def start_tally(start_xy, xp=jnp) -> dict:
    """The per-episode sums of a rollout of `len(start_xy)` worlds that start at `start_xy` (n, 2)
    m, before its first step. `xp` is jax.numpy (MJX, inside the jitted scan) or numpy (native
    MuJoCo, on the host); `tally_step` adds a control step, `tally_results` finishes them."""
    zeros = xp.zeros(start_xy.shape[0])
    return {
        "alive": xp.ones(start_xy.shape[0], bool), "return": zeros, "discounted_return": zeros,
        "steps": zeros, "fell": zeros, "tracked_velocity_sum": zeros, "max_penetration": zeros,
        "knee_steps": zeros, "x": start_xy[:, 0], "y": start_xy[:, 1],
        **{f"reward/{k}": zeros for k in rewards.TERMS},
        **{f"error_sum_{axis}": zeros for axis in tasks.COMMAND_AXES},
    }


def tally_step(tally: dict, t, gamma: float, *, reward, fell, ended, tracked, penetration, knee,
               xy, terms: dict, errors, xp=jnp) -> dict:
    """`tally` after control step `t` (0-based) of each world still in its first episode: its
    reward (the paper's, never clipped) and reward `terms`, whether it `fell` and whether the
    episode `ended`, the tracked velocity, the deepest non-foot `penetration` (m), the `knee`
    contact, the torso's `xy` (n, 2) m and the absolute tracking `errors` (one (n,) per
    `tasks.COMMAND_AXES`)."""
    alive = tally["alive"]
    a = alive.astype(tally["steps"].dtype)
    new = dict(tally)
    new["return"] = tally["return"] + a * reward
    new["discounted_return"] = tally["discounted_return"] + a * gamma**t * reward
    new["steps"] = tally["steps"] + a
    new["fell"] = xp.where(alive, fell, tally["fell"])
    new["tracked_velocity_sum"] = tally["tracked_velocity_sum"] + a * tracked
    new["max_penetration"] = xp.maximum(tally["max_penetration"], a * penetration)
    new["knee_steps"] = tally["knee_steps"] + a * knee
    new["x"] = xp.where(alive, xy[:, 0], tally["x"])
    new["y"] = xp.where(alive, xy[:, 1], tally["y"])
    for k in rewards.TERMS:
        new[f"reward/{k}"] = tally[f"reward/{k}"] + a * terms[k]
    for axis, error in zip(tasks.COMMAND_AXES, errors):
        new[f"error_sum_{axis}"] = tally[f"error_sum_{axis}"] + a * error
    new["alive"] = alive & ~ended
    return new


def tally_results(tally: dict, start_xy, command) -> dict:
    """The per-episode numpy arrays of `rollout_episodes` from a finished `tally`."""
    out = {k: np.asarray(v) for k, v in tally.items() if k not in ("alive", "x", "y")}
    steps = np.maximum(out["steps"], 1)
    out["mean_tracked_velocity"] = out.pop("tracked_velocity_sum") / steps
    for axis in tasks.COMMAND_AXES:
        out[f"tracking_error_{axis}"] = out.pop(f"error_sum_{axis}") / steps
    start_xy = np.asarray(start_xy)
    out["distance_x"] = np.asarray(tally["x"]) - start_xy[:, 0]
    out["distance_y"] = np.asarray(tally["y"]) - start_xy[:, 1]
    out["command"] = np.asarray(command)
    return out
