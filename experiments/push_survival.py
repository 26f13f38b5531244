"""How long a robot holding its standing pose (zero action) survives the pushes, at k_c = 1.

    python experiments/push_survival.py --durations 0.005 0.0025 --out experiments/results/push/survival.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp

from a1_brax import load_config, make_env


def survival(overrides: dict, worlds: int, steps: int) -> dict:
    env = make_env(load_config("forward", overrides))
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), worlds))

    def body(s, _):
        s = jax.vmap(env.step)(s, jnp.zeros((worlds, 12)))
        return s, s.done

    _, done = jax.jit(lambda s: jax.lax.scan(body, s, None, length=steps))(state)
    first = jnp.where(done.any(0), jnp.argmax(done, axis=0) + 1, steps)
    return {"overrides": overrides, "worlds": worlds, "steps": steps,
            "mean_steps_to_first_end": float(first.mean()), "fraction_ended": float(done.any(0).mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", type=float, nargs="+", default=[0.005, 0.0025])
    parser.add_argument("--worlds", type=int, default=32)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    rows = []
    for d in args.durations:
        for extra in ({"randomization.push_torque_prob": 0.0}, {"randomization.push_force_prob": 0.0}, {}):
            row = survival({"randomization.push_duration": d, **extra}, args.worlds, args.steps)
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.out:
        args.out.write_text(json.dumps({"device": str(jax.devices()[0]), "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
