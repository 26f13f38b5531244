"""experiments/bench_impl.py: the plan run in order for each implementation, the results written
after every measurement, errors and the time limit recorded, and a real (tiny) raw-env run."""

import importlib.util
import itertools
import json
import sys
from pathlib import Path

import pytest

EXPERIMENTS = Path(__file__).resolve().parents[1]


def _load(name: str):
    """experiments/<name>.py as the module `name`, as a script beside it imports it."""
    spec = importlib.util.spec_from_file_location(name, EXPERIMENTS / f"{name}.py")
    module = sys.modules[name] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


bench = _load("bench")  # bench_impl imports experiments/bench.py as `bench`
bench_impl = _load("bench_impl")


def _results(out: Path) -> dict:
    (path,) = out.glob("bench-impl-*.json")
    return json.loads(path.read_text())


def test_plan_items_parse_and_bad_ones_fail():
    assert bench_impl.parse_item("raw:4096") == ("raw", 4096)
    assert bench_impl.parse_item("paper") == ("paper", None)
    for bad in ("raw", "raw:0", "raw:x", "slow"):
        with pytest.raises(ValueError, match="plan item"):
            bench_impl.parse_item(bad)


def test_the_plan_runs_in_order_and_each_measurement_is_written_before_the_next(tmp_path, monkeypatch):
    """Fake measurements: each call sees on disk every row measured before it; the trainer items
    get their profile, world count and rollout length; an error is recorded and the plan goes on."""
    calls = []

    def rows_on_disk():
        files = list(tmp_path.glob("bench-impl-*.json"))
        return len(json.loads(files[0].read_text())["rows"]) if files else 0

    def fake_raw(args, worlds):
        assert rows_on_disk() == len(calls)
        calls.append(("raw", worlds, args.overrides["env.impl"], args.steps))
        return {"steps_per_s": 1000.0 * worlds, "ms_per_control_step": 1.0, "compile_plus_first_run_s": 2.0}

    def fake_ours(args, worlds):
        assert rows_on_disk() == len(calls)
        calls.append((args.profile, worlds, args.overrides["env.impl"], args.rollout_steps))
        if args.profile == "fast":
            raise RuntimeError("out of memory")
        return {"steps_per_s": 500.0, "s_per_update": 0.5, "time_to_first_update_s": 30.0,
                "compile_s": 20.0, "rollout_steps": args.rollout_steps}

    monkeypatch.setattr(bench, "measure_raw", fake_raw)
    monkeypatch.setattr(bench, "measure_ours", fake_ours)
    assert bench_impl.main(["--impls", "jax", "--plan", "raw:4", "paper", "fast", "--steps", "3",
                            "--updates", "2", "--fast-worlds", "8", "--out", str(tmp_path)]) == 0
    assert calls == [("raw", 4, "jax", 3), (None, 100, "jax", 128), ("fast", 8, "jax", 32)]
    result = _results(tmp_path)
    raw, paper, fast = result["rows"]
    assert (raw["item"], raw["ok"], raw["worlds"]) == ("raw:4", True, 4)
    # The paper's 5000 updates: the first call, then 4998 more at 0.5 s.
    assert paper["ok"] and paper["num_updates"] == 5000
    assert paper["projected_wall_s"] == pytest.approx(30.0 + 4998 * 0.5)
    assert not fast["ok"] and "out of memory" in fast["error"]
    md = next(tmp_path.glob("bench-impl-*.md")).read_text()
    assert "| paper | 100 x 128 | jax | 0.5000 |" in md and "fast, jax: **error**" in md
    assert result["capacities"]["contacts_per_world"] > 0 and result["capacities"]["njmax"] > 0


def test_past_the_time_limit_the_rest_is_skipped_and_recorded(tmp_path, monkeypatch):
    clock = itertools.count(0.0, 100.0)  # every reading of the clock 100 s later
    monkeypatch.setattr(bench_impl.time, "perf_counter", lambda: float(next(clock)))
    monkeypatch.setattr(bench, "measure_raw", lambda args, worlds: {"steps_per_s": 1.0})
    assert bench_impl.main(["--impls", "jax", "--plan", "raw:4", "raw:8", "--max-seconds", "150",
                            "--out", str(tmp_path)]) == 0
    first, second = _results(tmp_path)["rows"]
    assert first["ok"] and not second["ok"] and "--max-seconds 150 exceeded" in second["skipped"]


def test_warp_without_warp_lang_is_refused_before_measuring(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench_impl.backend, "warp_installed", lambda: False)
    with pytest.raises(SystemExit):
        bench_impl.main(["--impls", "jax", "warp", "--plan", "raw:4", "--out", str(tmp_path)])
    assert "warp-lang does not import" in capsys.readouterr().err
    assert not list(tmp_path.glob("bench-impl-*"))


@pytest.mark.slow
def test_a_tiny_raw_run_on_the_cpu(tmp_path):
    """The real measurement, 2 worlds x 2 control steps of MJX-JAX: steps/s and compile time."""
    assert bench_impl.main(["--impls", "jax", "--plan", "raw:2", "--steps", "2", "--out", str(tmp_path)]) == 0
    (row,) = _results(tmp_path)["rows"]
    assert row["ok"], row.get("error")
    assert row["steps_per_s"] > 0 and row["compile_plus_first_run_s"] > 0 and row["rewards_finite"]
