"""experiments/mirror_compare.py: differences of means in standard errors, by hand."""

import importlib.util
import json
from pathlib import Path

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "mirror_compare", Path(__file__).resolve().parents[1] / "mirror_compare.py")
mirror_compare = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(mirror_compare)


def _row(engine, ret, steps, vel, falls, episodes=100):
    return {"engine": engine, "episodes": episodes, "falls": falls,
            "discounted_return": {"mean": ret[0], "std": ret[1]},
            "steps": {"mean": steps[0], "std": steps[1]},
            "tracked_velocity": {"mean": vel[0], "std": vel[1]}}


def test_difference_in_standard_errors():
    mirrored = _row("mjx", (310.0, 30.0), (3400.0, 0.0), (1.0, 0.1), 3)
    own = _row("mjx", (300.0, 40.0), (3400.0, 0.0), (1.0, 0.1), 5, episodes=25)
    c = mirror_compare.compare_rows(mirrored, own)
    se = (30.0**2 / 100 + 40.0**2 / 25) ** 0.5  # 8.54
    assert c["discounted_return"] == pytest.approx((10.0, 10.0 / se))
    assert c["steps"] == (0.0, 0.0)  # no spread and no difference
    shifted = mirror_compare.compare_rows(_row("mjx", (1, 0), (3300.0, 0.0), (1, 0), 0), own)
    assert shifted["steps"] == (-100.0, float("-inf"))  # no spread, a difference
    assert c["falls"] == (3, 5)


def test_table_pairs_the_engines_both_files_have(tmp_path):
    paper = {"engine": "paper"}
    mirrored = {"task": "turn_ccw", "rows": [_row("mjx", (1, 1), (1, 1), (1, 1), 0),
                                             _row("mujoco", (2, 1), (1, 1), (1, 1), 0), paper]}
    own = {"task": "turn_cw", "rows": [_row("mjx", (1, 1), (1, 1), (1, 1), 1), paper]}
    (tmp_path / "m").mkdir(), (tmp_path / "o").mkdir()
    (tmp_path / "m" / "a.json").write_text(json.dumps(mirrored))
    (tmp_path / "o" / "b.json").write_text(json.dumps(own))
    out = tmp_path / "t.md"
    mirror_compare.main([f"{tmp_path / 'm' / 'a.json'}={tmp_path / 'o' / 'b.json'}", "--out", str(out)])
    lines = out.read_text().splitlines()
    assert len(lines) == 3  # header, rule, the one engine both have
    assert lines[2].startswith(f"| {tmp_path / 'm'} (turn_ccw) | {tmp_path / 'o'} (turn_cw) | mjx | 1, 1, +0 (+0.00)") and lines[2].endswith("| 0, 1 |")
