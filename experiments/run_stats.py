"""Statistics of runs from their metrics and config: the median env steps/s and seconds an update,
each device call's training-loop time (a resumed call restarts `wall_time` at its first chunk),
how the KL-adaptive learning rate behaved (the share of updates at its floor `ppo.lr_min`), the
rollouts' tracked velocity (m/s or rad/s: its peak in magnitude, where, and at the end), and over
the last tenth of the updates the share of steps with a thigh or calf on the floor
(`contact/knee`), the mean deepest non-foot point below the floor (m) and the fall rate.

    python experiments/run_stats.py runs/device/paper_fs/forward_speed-s* --out stats.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from a1_brax.checkpoint import read_config
from a1_brax.logger import read_metrics


def run_stats(run_dir: Path) -> dict:
    """Of one run (one lane): `stats_of` its metrics, under its path."""
    return {"run": str(run_dir), **stats_of(read_metrics(run_dir), read_config(run_dir).ppo.lr_min)}


def stats_of(records: list[dict], lr_min: float) -> dict:
    """Median steps/s and s an update, the calls' update ranges, training-loop and first-chunk
    seconds, the env steps reached, learning-rate and KL stats, and the tracked velocity."""
    rate = float(np.median([r["steps_per_second"] for r in records]))
    steps_per_update = records[-1]["env_steps"] / records[-1]["update"]
    calls, first = [], records[0]
    for previous, record in zip(records, records[1:] + [None]):
        if record is None or record["wall_time"] < previous["wall_time"]:  # a call ended here
            calls.append({"updates": [first["update"], previous["update"]], "seconds": previous["wall_time"],
                          "first_chunk_seconds": first["wall_time"]})  # restore and compile included
            first = record
    lr = np.array([r["ppo/learning_rate"] for r in records])
    tracked = np.array([r["velocity/tracked"] for r in records])
    peak = int(np.argmax(np.abs(tracked)))
    return {"updates": records[-1]["update"], "env_steps": records[-1]["env_steps"],
            "median_steps_per_second": rate, "median_seconds_per_update": steps_per_update / rate,
            "calls": calls,
            "learning_rate": {"lr_min": lr_min, "at_floor_fraction": float(np.mean(lr <= lr_min * 1.001)),
                              "mean": float(lr.mean()), "median": float(np.median(lr))},
            "median_kl": float(np.median([r["ppo/kl"] for r in records])),
            "tracked_velocity": {"peak": float(tracked[peak]), "peak_update": records[peak]["update"],
                                 "last": float(tracked[-1])},
            "last_tenth": last_tenth(records)}


def last_tenth(records: list[dict]) -> dict:
    """Means over the last tenth of the updates (at least one) of the contact metrics, fall rate
    and tracked velocity; keys a run did not log are left out."""
    tail = records[-max(1, len(records) // 10):]
    keys = ("contact/knee", "contact/penetration", "episode/fall_rate", "episode/length", "velocity/tracked")
    return {k: float(np.mean([r[k] for r in tail])) for k in keys if all(k in r for r in tail)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", type=Path, nargs="+")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    text = json.dumps([run_stats(run_dir) for run_dir in args.run_dirs], indent=2) + "\n"
    print(text, end="")
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
