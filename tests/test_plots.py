"""a1_brax/plots.py: learning curves of a PPO run and of a distillation run, and the CLI's errors."""

import json

from a1_brax import plots, rewards


def records(extra):
    base = {"env_steps": 0, "episode/return": 1.0, "episode/length": 10.0, "episode/count": 1.0,
            "velocity/tracked": 0.5, "episode/fall_rate": 0.0, **{f"reward/{t}": 0.1 for t in rewards.TERMS}}
    return [{**base, **extra, "env_steps": 1000 * (i + 1), "update": i + 1} for i in range(5)]


def test_ppo_and_distillation_runs_plot(tmp_path):
    ppo = plots.learning_curves(records({"curriculum/k_c": 0.5, "ppo/learning_rate": 1e-4}), tmp_path / "ppo.png")
    dagger = plots.learning_curves(records({"distill/loss": 0.01, "distill/teacher_probability": 0.5}),
                                   tmp_path / "distill.png")
    assert ppo.stat().st_size > 20000 and dagger.stat().st_size > 20000


def test_cli(tmp_path, capsys):
    assert plots.main([str(tmp_path)]) == 2
    assert "no metrics.jsonl" in capsys.readouterr().err
    (tmp_path / "metrics.jsonl").write_text("")  # a run before its first chunk has ended
    assert plots.main([str(tmp_path)]) == 2
    assert "no metrics yet" in capsys.readouterr().err
    (tmp_path / "metrics.jsonl").write_text(
        "\n".join(json.dumps(r) for r in records({"curriculum/k_c": 1.0, "ppo/learning_rate": 1e-4})))
    assert plots.main([str(tmp_path)]) == 0
    assert (tmp_path / "curves.png").is_file()
