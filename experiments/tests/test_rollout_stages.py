"""experiments/rollout_stages.py: the rollouts' finished episodes by stretch, weighted by count."""

import gzip
import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "rollout_stages.py"
spec = importlib.util.spec_from_file_location("rollout_stages", SCRIPT)
rollout_stages = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rollout_stages)


def row(update: int, count: float, fall_rate: float, length: float, ret: float, k_c: float) -> dict:
    return {"update": update, "episode/count": count, "episode/fall_rate": fall_rate,
            "episode/length": length, "episode/return": ret, "curriculum/k_c": k_c}


ROWS = [row(1, 0.0, 0.0, 0.0, 0.0, 0.0),          # no episode ended: weighs nothing
        row(2, 4.0, 0.5, 1000.0, 100.0, 0.1),
        row(3, 1.0, 0.0, 3500.0, 600.0, 0.2),
        row(4, 2.0, 1.0, 200.0, 10.0, 0.3)]


def test_each_stretch_weighs_its_rows_by_their_episode_counts():
    first, second = rollout_stages.stage_rows(ROWS, [3, 4])
    # updates 1-3: 5 episodes, 2 + 0 falls, length (4 * 1000 + 3500) / 5, return (400 + 600) / 5
    assert (first["updates"], first["episodes"], first["falls"]) == ("1-3", 5, 2)
    assert first["length"] == pytest.approx(1500.0) and first["return"] == pytest.approx(200.0)
    assert first["k_c"] == pytest.approx(0.2)
    assert (second["updates"], second["episodes"], second["falls"]) == ("4-4", 2, 2)
    assert second["length"] == pytest.approx(200.0)


def test_the_table_reads_gzipped_metrics_and_stops_where_they_end(tmp_path: Path):
    (tmp_path / "metrics.jsonl.gz").write_bytes(gzip.compress("\n".join(map(json.dumps, ROWS)).encode()))
    stages = rollout_stages.stage_rows(rollout_stages.read_metrics(tmp_path), [3, 4, 10])
    assert [s["updates"] for s in stages] == ["1-3", "4-4"]
    table = rollout_stages.markdown(stages)
    assert "| 1-3 | 0.2 | 5 | 2 (40 %) | 1500 | 200 |" in table


def test_a_run_without_metrics_is_named(tmp_path: Path):
    with pytest.raises(SystemExit, match="no metrics"):
        rollout_stages.read_metrics(tmp_path)
