"""The margin of tests/test_trainer.py's learning test over seeds: how far the mean forward
velocity of its tiny run rises, per seed, at several update counts.

    python experiments/learning_test_margin.py --seeds 0 1 2 --updates 30

Runs the test's configuration (64 worlds x 32 steps, 64x64 networks, k_c fixed at 0) once
compiled for `--updates` updates and prints, per seed and at every 5th update n, the mean
velocity of updates n-4..n minus that of updates 1..5 (the test's statistic at n updates) and
the same for the velocity reward. With the test's XLA flags, as in the suite.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                           + " --xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false").strip()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from a1_brax import trainer  # noqa: E402
from a1_brax.config import load_config  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--updates", type=int, default=30)
    args = parser.parse_args()
    cfg = load_config("forward", {
        "env.num_worlds": 64, "train.rollout_steps": 32, "train.num_updates": args.updates,
        "ppo.hidden_sizes": [64, 64], "ppo.num_minibatches": 4, "ppo.num_epochs": 4,
        "curriculum.schedule": "constant", "curriculum.constant": 0.0,
    })
    start = time.perf_counter()
    run = jax.jit(trainer.make_train(cfg).train).lower(jax.random.PRNGKey(0)).compile()
    print(f"compile {time.perf_counter() - start:.1f} s; {jax.devices()[0].device_kind}", flush=True)
    for seed in args.seeds:
        start = time.perf_counter()
        _, metrics = run(jax.random.PRNGKey(seed))
        v, r = np.asarray(metrics["velocity/forward"]), np.asarray(metrics["reward/velocity"])
        print(f"seed {seed}: {time.perf_counter() - start:.1f} s; velocity per update (m/s) "
              f"{np.round(v, 3).tolist()}")
        for n in range(10, args.updates + 1, 5):
            print(f"  at update {n}: velocity +{v[n - 5:n].mean() - v[:5].mean():.3f} m/s, "
                  f"velocity reward +{r[n - 5:n].mean() - r[:5].mean():.4f}", flush=True)


if __name__ == "__main__":
    main()
