"""experiments/seed_table.py: the figures of eval JSON rows, summed and averaged over seeds."""

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "seed_table.py"
spec = importlib.util.spec_from_file_location("seed_table", SCRIPT)
seed_table = importlib.util.module_from_spec(spec)
spec.loader.exec_module(seed_table)


def eval_json(path: Path, discounted: float, torque: float) -> Path:
    terms = {name: -0.01 for name in seed_table.PENALTIES} | {"torque": -torque, "velocity": 1.2}
    row = {"engine": "mjx", "episodes": 100, "discounted_return": {"mean": discounted, "std": 1.0},
           "steps": {"mean": 3400.0, "std": 5.0}, "falls": 3, "reward_terms_per_step": terms}
    path.write_text(json.dumps({"rows": [dict(row, engine="mujoco"), row]}))
    return path


def test_penalties_are_the_costs_of_the_eight_penalty_terms(tmp_path: Path):
    row = seed_table.policy_row("a", eval_json(tmp_path / "a.json", 200.0, torque=0.25))
    assert row["penalties"] == pytest.approx(0.25 + 7 * 0.01)
    assert row["torque"] == pytest.approx(0.25) and row["velocity"] == pytest.approx(1.2)


def test_recipe_summary_is_the_mean_and_sample_std_over_seeds(tmp_path: Path):
    rows = [seed_table.policy_row("a", eval_json(tmp_path / f"{d}.json", d, torque=0.2)) for d in (190.0, 200.0, 240.0)]
    summary = seed_table.recipe_summary(rows)
    assert summary["seeds"] == 3
    assert summary["discounted_return"]["mean"] == pytest.approx(210.0)
    # sample variance: ((-20)^2 + (-10)^2 + 30^2) / 2 = 700
    assert summary["discounted_return"]["std"] == pytest.approx(700 ** 0.5)
    assert seed_table.recipe_summary(rows[:1])["discounted_return"]["std"] == 0.0


def test_a_file_without_the_engine_row_is_named(tmp_path: Path):
    path = tmp_path / "x.json"
    path.write_text(json.dumps({"rows": [{"engine": "mjx"}]}))
    with pytest.raises(SystemExit, match="no mujoco row"):
        seed_table.policy_row("a", path, engine="mujoco")
