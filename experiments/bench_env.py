"""Raw environment throughput: control steps/s of `env.step` under vmap + lax.scan.

    python experiments/bench_env.py --task forward --worlds 1 100 1024 4096 --steps 200 \
        --out experiments/results/env_speed.json

Zero actions plus small Gaussian noise, randomisation and pushes on (k_c = 1), auto-reset
included. The compile time and the timed run (after one warm-up call) are reported separately.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax

from a1_brax import load_config, make_env


def device_name() -> str:
    d = jax.devices()[0]
    return getattr(d, "device_kind", d.platform)


def measure(task: str, num_worlds: int, steps: int, overrides: dict) -> dict:
    cfg = load_config(task, {**overrides, "env.num_worlds": num_worlds})
    env = make_env(cfg)

    def rollout(state, rng):
        def body(s, key):
            action = 0.1 * jax.random.normal(key, (num_worlds, env.action_size))
            s = jax.vmap(env.step)(s, action)
            return s, s.reward.mean()

        return jax.lax.scan(body, state, jax.random.split(rng, steps))

    reset = jax.jit(jax.vmap(env.reset))
    run = jax.jit(rollout)
    state = reset(jax.random.split(jax.random.PRNGKey(0), num_worlds))
    t0 = time.perf_counter()
    state, _ = run(state, jax.random.PRNGKey(1))
    jax.block_until_ready(state.obs)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, rewards = run(state, jax.random.PRNGKey(2))
    jax.block_until_ready(rewards)
    run_s = time.perf_counter() - t0
    return {
        "worlds": num_worlds, "steps": steps, "compile_plus_first_run_s": round(compile_s, 2),
        "run_s": round(run_s, 4), "steps_per_s": round(num_worlds * steps / run_s, 1),
        "ms_per_control_step": round(1e3 * run_s / steps, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="forward")
    parser.add_argument("--worlds", type=int, nargs="+", default=[1, 16, 100])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    overrides = dict(kv.split("=", 1) for kv in args.overrides)
    rows = []
    for n in args.worlds:
        row = measure(args.task, n, args.steps, overrides)
        rows.append(row)
        print(json.dumps(row), flush=True)
    result = {
        "device": device_name(), "jax": jax.__version__, "python": platform.python_version(),
        "task": args.task, "overrides": overrides, "rows": rows,
    }
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"{'worlds':>8} {'steps/s':>12} {'ms/step':>9}  ({result['device']})")
    for r in rows:
        print(f"{r['worlds']:>8} {r['steps_per_s']:>12.0f} {r['ms_per_control_step']:>9.3f}")


if __name__ == "__main__":
    main()
