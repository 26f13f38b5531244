"""experiments/run_stats.py: speed, calls (one per process), learning-rate and tracked-velocity statistics."""

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "run_stats.py"
spec = importlib.util.spec_from_file_location("run_stats", SCRIPT)
run_stats = importlib.util.module_from_spec(spec)
spec.loader.exec_module(run_stats)


def row(update: int, wall_time: float, lr: float, tracked: float) -> dict:
    return {"update": update, "env_steps": 100 * update, "wall_time": wall_time, "steps_per_second": 50.0,
            "ppo/learning_rate": lr, "ppo/kl": 0.01 * update, "velocity/tracked": tracked}


# two calls (the second restarts wall_time), the rate at its 1e-5 floor in 2 of 4 updates
ROWS = [row(1, 10.0, 1e-5, 1.0), row(2, 12.0, 4e-5, -6.5), row(3, 9.0, 1e-5, 3.0), row(4, 11.0, 2e-5, 1.1)]


def test_calls_learning_rate_and_tracked_velocity():
    stats = run_stats.stats_of(ROWS, lr_min=1e-5)
    assert (stats["updates"], stats["env_steps"]) == (4, 400)
    assert stats["median_seconds_per_update"] == pytest.approx(100 / 50)
    assert [c["updates"] for c in stats["calls"]] == [[1, 2], [3, 4]]
    assert [c["seconds"] for c in stats["calls"]] == [12.0, 11.0]
    assert [c["first_chunk_seconds"] for c in stats["calls"]] == [10.0, 9.0]
    assert stats["learning_rate"]["at_floor_fraction"] == pytest.approx(0.5)
    assert stats["learning_rate"]["mean"] == pytest.approx(2e-5)
    assert stats["median_kl"] == pytest.approx(0.025)
    # the peak is the largest magnitude, sign kept (negative: moving against the task's direction)
    assert stats["tracked_velocity"] == {"peak": -6.5, "peak_update": 2, "last": 1.1}


def test_last_tenth_means_the_contact_metrics_of_the_last_updates():
    rows = [dict(row(u, float(u), 1e-5, 0.5), **{"contact/knee": 0.0 if u <= 18 else 0.5,
                                                   "contact/penetration": 0.001 * u})
            for u in range(1, 21)]
    tail = run_stats.last_tenth(rows)  # updates 19 and 20
    assert tail["contact/knee"] == pytest.approx(0.5)
    assert tail["contact/penetration"] == pytest.approx(0.0195)
    assert tail["velocity/tracked"] == pytest.approx(0.5)
    assert "episode/fall_rate" not in tail  # not logged by these rows
