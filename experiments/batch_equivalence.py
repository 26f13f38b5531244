"""Does lane i of a batch (a1_brax/batch.py) compute what the run of its task and seed alone does?

Trains the lanes `--tasks` (seed 0) for `--updates` updates of a small config as one batch, and
each task alone, and writes the largest differences (parameters, per-update metrics) per lane.

    python experiments/batch_equivalence.py --out experiments/results/<card-date>/batch-equivalence.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

from a1_brax import batch
from a1_brax.config import load_config
from a1_brax.trainer import make_train

SMALL = {
    "env.num_worlds": 16, "train.rollout_steps": 16, "train.num_updates": 3,
    "ppo.hidden_sizes": [64, 64], "ppo.num_minibatches": 2, "ppo.num_epochs": 2,
}
COMPARED = ("episode/return", "episode/length", "reward/total", "reward/velocity",
            "reward/transverse_rotation", "velocity/tracked", "ppo/kl", "ppo/learning_rate", "loss/value")


def max_diff(a, b) -> float:
    return max(float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) for x, y in
               zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["forward", "turn_cw"])
    parser.add_argument("--updates", type=int, default=3)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    overrides = {**SMALL, "train.num_updates": args.updates}

    t0 = time.time()
    lanes = batch.lane_configs(args.tasks, [0], overrides, None)
    trainer, task_index = batch.make_batch_trainer(lanes)
    states = batch.init_lanes(trainer, lanes, task_index)
    run = jax.jit(lambda s: jax.vmap(lambda ts: trainer.run(ts, args.updates))(s))
    states, metrics = jax.device_get(run(states))
    result = {"device": str(jax.devices()[0]), "jax": jax.__version__, "config": overrides,
              "batch_seconds": round(time.time() - t0, 1), "lanes": {}}
    for i, lane in enumerate(lanes):
        alone = make_train(load_config(lane.cfg.task.name, overrides))
        ts, m = jax.device_get(jax.jit(lambda key: alone.run(alone.init(key), args.updates))(jax.random.PRNGKey(0)))
        mine = batch.lane_state(states, i)
        result["lanes"][lane.name] = {
            "params_max_abs_diff": max_diff(mine.params, ts.params),
            "params_max_abs": max(float(np.max(np.abs(x))) for x in jax.tree.leaves(ts.params)),
            "rng_equal": bool(np.array_equal(mine.rng, ts.rng)),
            "metrics_max_abs_diff": {k: max_diff(metrics[k][i], m[k]) for k in COMPARED},
            "metrics_alone_last": {k: float(m[k][-1]) for k in COMPARED},
        }
        print(lane.name, json.dumps(result["lanes"][lane.name]["metrics_max_abs_diff"]), flush=True)
    result["total_seconds"] = round(time.time() - t0, 1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
