"""The README's first command: a trained A1 policy evaluated with the paper's metrics, a video
and plots, on whatever machine this is (CPU included).

    a1-demo --task forward [--episodes 20] [--out demo/]    (or python -m a1_brax.demo ...)

Uses the shipped policy `policies/<task>.msgpack` when there is one; otherwise it first trains
a short run with the `cpu` profile (a few minutes on a CPU; that robot does not walk yet).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from a1_brax import __version__, resources, runfiles
from a1_brax.cli_errors import ArgumentParser, cli, path_argument
from a1_brax.config import ConfigError, available_tasks, load_config
from a1_brax.evaluation import evaluate
from a1_brax.logger import read_jsonl


@cli
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="forward", help=f"one of: {', '.join(available_tasks())}")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", type=path_argument, default=Path("demo"))
    parser.add_argument("--version", action="version", version=f"a1_brax {__version__}")
    args = parser.parse_args(argv)
    if args.task not in available_tasks():
        raise ConfigError(f"unknown task '{args.task}'; valid tasks: {', '.join(available_tasks())}")
    out = runfiles.ensure_writable_dir(args.out / args.task, "--out")
    policy = resources.shipped_policy(args.task)
    if policy.is_file():
        print(f"using the shipped policy {policy}", flush=True)
        curves = policy.with_name(f"{args.task}.metrics.jsonl.gz")
    else:
        from a1_brax import train

        print(f"no shipped policy for {args.task}: training a short CPU run first", flush=True)
        run_dir = out / "run"
        shutil.rmtree(run_dir, ignore_errors=True)
        train.run_training(load_config(args.task, profile="cpu"), run_dir)
        policy, curves = run_dir, run_dir / "metrics.jsonl"
    if curves.is_file():
        from a1_brax.plots import learning_curves

        try:  # policies/forward.metrics.jsonl.gz links into experiments/results
            records = read_jsonl(curves)
        except (OSError, ValueError) as err:  # gzip.BadGzipFile is an OSError
            print(f"no learning curves: {curves} does not read ({err})", file=sys.stderr)
        else:
            print(f"wrote {learning_curves(records, out / 'curves.png', f'{args.task} training')}")
    # scored as the README's Table 3: on the config's robot with the config's (the paper's)
    # velocity term, whichever robot and term the policy last trained with
    task_cfg = load_config(args.task)
    evaluate(policy, args.task, episodes=args.episodes, out_dir=out, compare_paper=True,
             video=out / f"{args.task}.mp4", sweep_speeds=args.task == "forward_speed",
             overrides={"env.robot": task_cfg.env.robot, "task.velocity_shape": task_cfg.task.velocity_shape})
    return 0


if __name__ == "__main__":
    sys.exit(main())
