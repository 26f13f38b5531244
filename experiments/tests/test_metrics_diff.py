"""experiments/metrics_diff.py: two runs' per-update metrics compared exactly, timing left out."""

import gzip
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "metrics_diff.py"
spec = importlib.util.spec_from_file_location("metrics_diff", SCRIPT)
metrics_diff = importlib.util.module_from_spec(spec)
spec.loader.exec_module(metrics_diff)


def row(update: int, kl: float, wall_time: float) -> dict:
    return {"update": update, "ppo/kl": kl, "episode/return": 10.0 * update,
            "wall_time": wall_time, "steps_per_second": 1000.0 / wall_time}


def test_only_shared_updates_and_non_timing_values_are_compared():
    a = [row(1, 0.01, 5.0), row(2, 0.02, 6.0), row(3, 0.03, 7.0)]
    b = [row(2, 0.02, 9.0), row(3, 0.0325, 8.0), row(4, 0.04, 9.0)]  # other machine: other timings
    result = metrics_diff.metrics_diff(a, b)
    assert result["updates"] == [2, 3]
    # 2 updates x (update, ppo/kl, episode/return): one differs, by 0.0025
    assert (result["values_compared"], result["values_differing"]) == (6, 1)
    assert result["largest_difference"] == {"ppo/kl": pytest.approx(0.0025)}


def test_cli_reads_plain_and_gzipped_metrics(tmp_path):
    rows = [row(1, 0.01, 5.0), row(2, 0.02, 6.0)]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    with gzip.open(tmp_path / "b" / "metrics.jsonl.gz", "wt") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    out = tmp_path / "diff.json"
    printed = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "a"), str(tmp_path / "b"),
                              "--out", str(out)], check=True, capture_output=True, text=True).stdout
    assert "updates 1-2 in both (2): 0 of 6 values differ" in printed
    assert json.loads(out.read_text())["values_differing"] == 0
