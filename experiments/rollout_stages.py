"""The rollouts' finished episodes of a run, by stretch of updates: how many ended, how many
fell, their mean length (control steps) and mean return (the training reward, per episode).

Each metrics row holds the episodes that ended during that update's rollout
(`episode/count`) and their means (`episode/fall_rate`, `episode/length`,
`episode/return`); a stretch's figures are those means weighted by the counts.
Usage: python experiments/rollout_stages.py RUN_DIR --bounds 250 500 1000 ... [--out FILE.md]
"""

from __future__ import annotations

import argparse
import pathlib

from a1_brax import logger


def read_metrics(run_dir: pathlib.Path) -> list[dict]:
    """The run's metrics rows (metrics.jsonl or .gz); a run without them ends the script, named."""
    try:
        return logger.read_metrics(run_dir)
    except FileNotFoundError as err:
        raise SystemExit(f"{run_dir}: no metrics ({err})") from None


def stage_rows(rows: list[dict], bounds: list[int]) -> list[dict]:
    """One dict per stretch (first, last]: updates, k_c at its end, episodes, falls, means."""
    stages, first = [], 1
    for last in bounds:
        part = [r for r in rows if first <= r["update"] <= last]
        if not part:
            break
        count = sum(r["episode/count"] for r in part)

        def weighted(key: str) -> float:
            return sum(r["episode/count"] * r[key] for r in part) / max(count, 1)

        stages.append({"updates": f"{first}-{last}", "k_c": part[-1]["curriculum/k_c"],
                       "episodes": round(count), "falls": round(weighted("episode/fall_rate") * count),
                       "length": weighted("episode/length"), "return": weighted("episode/return")})
        first = last + 1
    return stages


def markdown(stages: list[dict]) -> str:
    lines = ["| updates | k_c at the end | episodes | falls | mean length | mean return (per episode) |",
             "|---|---|---|---|---|---|"]
    for s in stages:
        share = 100 * s["falls"] / max(s["episodes"], 1)
        lines.append(f"| {s['updates']} | {s['k_c']:.1f} | {s['episodes']} | {s['falls']} ({share:.0f} %) "
                     f"| {s['length']:.0f} | {s['return']:.0f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--bounds", type=int, nargs="+", required=True, help="last update of each stretch")
    parser.add_argument("--out", type=pathlib.Path, help="also write the table here")
    args = parser.parse_args()
    table = markdown(stage_rows(read_metrics(args.run_dir), args.bounds))
    print(table, end="")
    if args.out:
        args.out.write_text(table)


if __name__ == "__main__":
    main()
