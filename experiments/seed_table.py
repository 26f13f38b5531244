"""Compare training recipes over seeds from their `a1_brax.eval` JSON files: one row per
evaluated policy (discounted return, steps, falls, penalties a step, torque and joint speed a
step; MJX rows), then per recipe the mean and std over its seeds, so that a recipe's gain can be
set against the seed-to-seed spread.

    python experiments/seed_table.py --out experiments/results/kp/forward/seeds-1300 \\
        control=runs/forward-kp60-s0/eval/forward.json \\
        control=runs/forward-kp60-s1/eval/forward.json \\
        kp80=runs/forward-kp80-s0/eval/forward.json ...
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from a1_brax.rewards import TERMS

PENALTIES = tuple(name for name in TERMS if name != "velocity")  # every term but the tracking reward


def policy_row(recipe: str, path: Path, engine: str = "mjx") -> dict:
    """The figures of one eval JSON's `engine` row; penalties are positive costs a step."""
    rows = [row for row in json.loads(path.read_text())["rows"] if row["engine"] == engine]
    if not rows:
        raise SystemExit(f"{path}: no {engine} row")
    row = rows[0]
    terms = row["reward_terms_per_step"]
    return {"recipe": recipe, "file": str(path), "episodes": row["episodes"],
            "discounted_return": row["discounted_return"]["mean"], "steps": row["steps"]["mean"],
            "falls": row["falls"], "velocity": terms["velocity"],
            "penalties": -sum(terms[name] for name in PENALTIES),
            "torque": -terms["torque"], "joint_speed": -terms["joint_speed"]}


def recipe_summary(rows: list[dict]) -> dict:
    """Mean and sample std (ddof 1; 0 for one seed) of every figure over a recipe's policies."""
    keys = ("discounted_return", "steps", "falls", "velocity", "penalties", "torque", "joint_speed")
    values = {k: np.array([row[k] for row in rows], dtype=float) for k in keys}
    return {"seeds": len(rows), **{k: {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0}
                                   for k, v in values.items()}}


def markdown(rows: list[dict], summary: dict[str, dict]) -> str:
    lines = ["| recipe | file | discounted | steps | falls | velocity | penalties | torque | joint speed |",
             "|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['recipe']} | {r['file']} | {r['discounted_return']:.0f} | {r['steps']:.0f} | {r['falls']} "
              f"| {r['velocity']:.3f} | {r['penalties']:.3f} | {r['torque']:.3f} | {r['joint_speed']:.3f} |" for r in rows]
    lines += ["", "| recipe | seeds | discounted | steps | falls | velocity | penalties | torque |", "|---|---|---|---|---|---|---|---|"]
    for recipe, s in summary.items():
        cell = lambda k, f: f"{s[k]['mean']:{f}} ± {s[k]['std']:{f}}"  # noqa: E731
        lines.append(f"| {recipe} | {s['seeds']} | {cell('discounted_return', '.0f')} | {cell('steps', '.0f')} "
                     f"| {cell('falls', '.1f')} | {cell('velocity', '.3f')} | {cell('penalties', '.3f')} | {cell('torque', '.3f')} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("evals", nargs="+", metavar="RECIPE=EVAL_JSON")
    parser.add_argument("--engine", default="mjx", choices=("mjx", "mujoco"))
    parser.add_argument("--out", type=Path, help="write OUT.json and OUT.md")
    args = parser.parse_args()
    rows = []
    for spec in args.evals:
        recipe, sep, path = spec.partition("=")
        if not sep:
            raise SystemExit(f"{spec!r}: expected RECIPE=EVAL_JSON")
        rows.append(policy_row(recipe, Path(path), args.engine))
    summary = {recipe: recipe_summary([r for r in rows if r["recipe"] == recipe])
               for recipe in dict.fromkeys(r["recipe"] for r in rows)}
    table = markdown(rows, summary)
    print(table)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".json").write_text(json.dumps({"rows": rows, "summary": summary}, indent=2))
        args.out.with_suffix(".md").write_text(table)


if __name__ == "__main__":
    main()
