"""A fingerprint of the installed engine: per-episode returns of a shipped policy over a short
MJX rollout, to compare two installs (say two mujoco-mjx versions) exactly.

    python experiments/engine_fingerprint.py --out experiments/results/<folder>/fingerprint-$(python -c "import mujoco; print(mujoco.__version__)").json

and compare the two JSONs' "return" lists (and "return_sum_hex", the sum's exact bits).

Full randomisation and pushes at k_c = 1 (eval's rollout), deterministic policy, seed 0.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import jax
import mujoco
import numpy as np

from a1_brax import evaluation


def fingerprint(policy: Path, task: str, episodes: int, steps: int) -> dict:
    _, env, act, update = evaluation.load_for_eval(policy, task, overrides={"env.episode_length": steps})
    eps = evaluation.rollout_episodes(env, act, episodes, seed=0)
    return {
        "policy": str(policy), "task": task, "update": update, "episodes": episodes, "steps": steps,
        "mujoco": mujoco.__version__, "jax": jax.__version__, "device": str(jax.devices()[0]),
        "machine": platform.machine(),
        "return": [float(r) for r in eps["return"]], "steps_run": [int(s) for s in eps["steps"]],
        "return_sum_hex": float(np.sum(eps["return"], dtype=np.float64)).hex(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, default=Path("policies/turn_ccw.msgpack"))
    parser.add_argument("--task", default="turn_ccw")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    result = fingerprint(args.policy, args.task, args.episodes, args.steps)
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
