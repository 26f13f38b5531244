"""Evaluate a trained policy as in the paper (a1_brax.evaluation does the work).

    a1-eval --task forward [--checkpoint runs/forward-...] [--episodes 100]
        [--out DIR] [--engine mjx|mujoco|both] [--sweep-speeds] [--video FILE.mp4]
        [--compare-paper]        (or python -m a1_brax.eval ...)

Without --checkpoint it evaluates the task's shipped policy (policies/<task>.msgpack); a
checkpoint path resolves as `a1_brax.resources.policy_path` says. Every episode runs with the
paper's full randomisation and pushes (k_c = 1) and the default fall rule, whatever the policy was
trained with (`--set randomization.KEY=...` or `--set env.fall_on_knee_contact=...` change them).
An omni policy runs on any task (`--task forward`: forward's reward and metrics, its command
observed as the 3-vector (V^, 0, 0)); a specialist is refused on another task.
"""

from __future__ import annotations

import argparse
import sys

from a1_brax import __version__
from a1_brax.cli_errors import ArgumentParser, cli, path_argument, policy_argument
from a1_brax.config import ROBOTS, available_tasks, parse_overrides
from a1_brax.evaluation import ENGINES, evaluate


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got '{text}'")
    return int(text)


@cli
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(description="Evaluate a trained A1 policy as in the paper.")
    parser.add_argument("--task", default=None, help=f"one of: {', '.join(available_tasks())} "
                        "(checked against the policy; an omni policy runs on any)")
    parser.add_argument("--checkpoint", type=policy_argument, default=None,
                        help="run directory or policy.msgpack (default: the task's shipped policy)")
    parser.add_argument("--step", type=int, default=None,
                        help="evaluate the run's checkpoint of this update (default: its latest policy)")
    parser.add_argument("--episodes", type=_positive_int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=path_argument, default=None,
                        help="default: <checkpoint dir>/eval, or ./eval for a shipped policy "
                        "(eval-mirrored with --mirror)")
    parser.add_argument("--engine", choices=ENGINES, default="mjx")
    parser.add_argument("--sweep-speeds", action="store_true", help="Fig. 4 (forward_speed only)")
    parser.add_argument("--video", type=path_argument, default=None, help="render one episode to FILE (.mp4 or .gif)")
    parser.add_argument("--video-steps", type=int, default=500)
    parser.add_argument("--compare-paper", action="store_true")
    parser.add_argument("--robot", choices=ROBOTS, default=None,
                        help="evaluate on this robot model instead of the one the policy was trained on "
                        "(the same as --set env.robot=ROBOT)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override the saved config, e.g. --set env.episode_length=1000")
    parser.add_argument("--mirror", action="store_true",
                        help="evaluate the policy's left-right mirror image on its mirror task "
                        "(turn_cw <-> turn_ccw; the others on their own)")
    parser.add_argument("--version", action="version", version=f"a1_brax {__version__}")
    args = parser.parse_args(argv)

    overrides = parse_overrides(args.overrides)
    if args.robot is not None:
        overrides["env.robot"] = args.robot
    evaluate(args.checkpoint, args.task, episodes=args.episodes, seed=args.seed, out_dir=args.out,
             engine=args.engine, sweep_speeds=args.sweep_speeds, video=args.video,
             video_steps=args.video_steps, compare_paper=args.compare_paper, overrides=overrides,
             step=args.step, mirror=args.mirror)
    return 0


if __name__ == "__main__":
    sys.exit(main())
