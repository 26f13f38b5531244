"""Evaluate every policy snapshot of a run (RUN_DIR/policies/<update>.msgpack) and pick one.

    python experiments/select_snapshot.py RUN_DIR [--episodes 20] [--seed 1] [--engine mujoco]
        [--task TASK] [--out FILE.json]

Each snapshot runs `--episodes` episodes at full randomisation (k_c = 1) in the chosen engine;
the pick is the snapshot with the most mean steps, ties broken by discounted return. Select with
a seed other than the one you report (eval's default is 0), so that the published row is not
the best draw of the selection. `--task` evaluates an omni run's snapshots on a paper task.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from a1_brax import checkpoint, evaluation, native


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--engine", choices=("mjx", "mujoco"), default="mujoco")
    p.add_argument("--task", default=None)
    p.add_argument("--min-update", type=int, default=0, help="skip snapshots before this update")
    p.add_argument("--out", type=Path, default=None, help="default: RUN_DIR/snapshots.json")
    args = p.parse_args(argv)
    paths = sorted((args.run_dir / checkpoint.SNAPSHOT_DIR).glob("*.msgpack"))
    paths = [q for q in paths if int(q.stem) >= args.min_update]
    if not paths:
        print(f"error: no policy snapshots under {args.run_dir / checkpoint.SNAPSHOT_DIR}", file=sys.stderr)
        return 2
    rollout = native.rollout_episodes if args.engine == "mujoco" else evaluation.rollout_episodes
    rows = []
    for path in paths:
        cfg, env, policy, update = evaluation.load_for_eval(path, args.task)
        row = evaluation.summarize(cfg, rollout(env, policy, args.episodes, args.seed), args.engine)
        row["update"] = update
        rows.append(row)
        print(f"update {update:5d}: steps {row['steps']['mean']:7.1f} ± {row['steps']['std']:6.1f} | "
              f"disc. return {row['discounted_return']['mean']:7.1f} | falls {row['falls']:3d} | "
              f"arena exits {row['arena_exits']:3d} | "
              f"tracked {row['tracked_velocity']['mean']:+.2f}", flush=True)
    best = max(rows, key=lambda r: (r["steps"]["mean"], r["discounted_return"]["mean"]))
    out = args.out or args.run_dir / "snapshots.json"
    out.write_text(json.dumps({"engine": args.engine, "episodes": args.episodes, "seed": args.seed,
                               "task": rows[0]["task"], "best_update": best["update"], "rows": rows},
                              indent=2) + "\n")
    print(f"best: update {best['update']} -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
