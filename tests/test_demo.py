"""a1_brax/demo.py: the README's first command hands the shipped policy to `evaluation.evaluate`,
on the config's robot and velocity term (the README's Table 3's), whichever the policy last trained with."""

import pytest

from a1_brax import demo, resources


@pytest.mark.parametrize("task, sweep", [("forward", False), ("forward_speed", True)])
def test_demo_evaluates_the_shipped_policy(task, sweep, tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(demo, "evaluate", lambda *args, **kwargs: calls.append((args, kwargs)))
    assert demo.main(["--task", task, "--episodes", "3", "--out", str(tmp_path)]) == 0
    out = tmp_path / task
    assert calls == [((resources.shipped_policy(task), task),
                      {"episodes": 3, "out_dir": out, "compare_paper": True, "video": out / f"{task}.mp4",
                       "sweep_speeds": sweep, "overrides": {"env.robot": "a1", "task.velocity_shape": "capped"}})]
