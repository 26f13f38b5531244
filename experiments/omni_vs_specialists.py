"""An omni policy on each of the five paper tasks, next to that task's specialist.

Both policies run the same episodes (same seed, so the same randomisation draws, pushes and, for
forward_speed, the same target speeds) with `a1_brax.evaluation`'s metrics; the omni policy observes the
task's command as the 3-vector (`eval.omni_on_task`).

    python experiments/omni_vs_specialists.py --omni runs/omni-distill --episodes 100 --engine mujoco \
        --out experiments/results/omni/distill/vs-specialists
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax

from a1_brax import evaluation
from a1_brax.config import PAPER_TASKS


def evaluate(path: Path, task: str, episodes: int, seed: int, engine: str) -> dict:
    cfg, env, policy, update = evaluation.load_for_eval(path, task)
    if engine == "mujoco":
        from a1_brax import native

        rollout = native.rollout_episodes(env, policy, episodes, seed)
    else:
        rollout = evaluation.rollout_episodes(env, policy, episodes, seed)
    return {**evaluation.summarize(cfg, rollout, engine), "policy": str(path), "update": update}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--omni", type=Path, required=True, help="omni run directory or policy file")
    parser.add_argument("--specialists", type=Path, default=Path("policies"), help="folder of <task>.msgpack")
    parser.add_argument("--tasks", nargs="+", default=list(PAPER_TASKS), choices=PAPER_TASKS)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--engine", choices=("mjx", "mujoco"), default="mujoco")
    parser.add_argument("--skip-specialists", action="store_true", help="the omni rows alone")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    rows = []
    for task in args.tasks:
        specialist = [] if args.skip_specialists else [args.specialists / f"{task}.msgpack"]
        for path in specialist + [args.omni]:
            rows.append(evaluate(path, task, args.episodes, args.seed, args.engine))
            r = rows[-1]
            print(f"{task:14s} {r['command_obs']:6s} steps {r['steps']['mean']:7.1f} return {r['return']['mean']:7.1f} "
                  f"falls {r['falls']:3d} tracked {r['tracked_velocity']['mean']:.2f}", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    result = {"omni": str(args.omni), "episodes": args.episodes, "seed": args.seed, "engine": args.engine,
              "device": str(jax.devices()[0]), "rows": rows}
    (args.out / "omni_vs_specialists.json").write_text(json.dumps(result, indent=2) + "\n")
    table = evaluation.markdown_rows(rows, compare_paper=True)
    (args.out / "omni_vs_specialists.md").write_text(table)
    print(table)


if __name__ == "__main__":
    main()
