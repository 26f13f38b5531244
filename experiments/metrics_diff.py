"""Do two runs compute the same numbers, update for update? (the same command on two machines, or
a run against its resume)

    python experiments/metrics_diff.py RUN_A RUN_B --out diff.json

Compares every numeric metric the two runs' records share (`a1_brax.logger.read_metrics`: their
`metrics.jsonl` or `.jsonl.gz`), on the updates both hold, except the timing ones (`wall_time`,
`steps_per_second`). Prints and writes the updates compared, the count of differing values, and
the largest absolute difference of each metric that differs anywhere.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from a1_brax.logger import read_metrics

TIMING = ("wall_time", "steps_per_second")


def metrics_diff(records_a: list[dict], records_b: list[dict]) -> dict:
    """Of two runs' per-update records: the updates both hold, how many values were compared and
    differ, and {metric: largest |a - b|} over the metrics that differ (exact comparison)."""
    by_update = {r["update"]: r for r in records_b}
    shared = [(a, by_update[a["update"]]) for a in records_a if a["update"] in by_update]
    compared, differing, largest = 0, 0, {}
    for a, b in shared:
        for key in sorted(set(a) & set(b) - set(TIMING)):
            if not isinstance(a[key], (int, float)):
                continue
            compared += 1
            if a[key] != b[key]:
                differing += 1
                largest[key] = max(largest.get(key, 0.0), abs(a[key] - b[key]))
    return {"updates": [a["update"] for a, _ in shared], "values_compared": compared,
            "values_differing": differing, "largest_difference": largest}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_a", type=Path)
    parser.add_argument("run_b", type=Path)
    parser.add_argument("--out", type=Path, help="write the result as JSON here too")
    args = parser.parse_args()
    result = {"run_a": str(args.run_a), "run_b": str(args.run_b),
              **metrics_diff(read_metrics(args.run_a), read_metrics(args.run_b))}
    updates = result["updates"]
    span = f"updates {updates[0]}-{updates[-1]}" if updates else "no update"
    print(f"{span} in both ({len(updates)}): {result['values_differing']} of "
          f"{result['values_compared']} values differ")
    for key, value in sorted(result["largest_difference"].items()):
        print(f"  {key}: up to {value:.3g}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
