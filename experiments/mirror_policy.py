"""Writes a policy file's left-right mirror image as a policy of the mirror task (turn_ccw ->
turn_cw and back; the others onto themselves): the weights of `symmetry.mirror_params`, the
config with `symmetry.mirror_task`, the same normaliser and update.

    python experiments/mirror_policy.py IN.msgpack OUT.msgpack

`a1-eval --checkpoint OUT` then scores what `a1-eval --checkpoint IN --mirror` scores."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from a1_brax import checkpoint, symmetry


def mirror_policy_file(source: Path, target: Path) -> str:
    """Writes the mirror image of the policy at `source` to `target`; returns its task's name."""
    cfg, params, normalizer, update = checkpoint.load_policy(source)
    mirrored_cfg = dataclasses.replace(cfg, task=symmetry.mirror_task(cfg.task))
    checkpoint.save_policy(target, mirrored_cfg, symmetry.mirror_params(cfg.task, params, normalizer),
                           normalizer, update)
    return mirrored_cfg.task.name


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("target", type=Path)
    args = parser.parse_args(argv)
    task = mirror_policy_file(args.source, args.target)
    print(f"wrote {args.target}: the mirror image of {args.source}, a policy for {task}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
