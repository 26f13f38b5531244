"""experiments/lr_within_update.py: its variant syntax and its summary of a replayed update
(the replay itself is `Trainer.epochs`, whose per-step LR test_trainer.py checks against eq. (1))."""

import importlib.util
import types
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "lr_within_update.py"
spec = importlib.util.spec_from_file_location("lr_within_update", SCRIPT)
lr_within_update = importlib.util.module_from_spec(spec)
spec.loader.exec_module(lr_within_update)


def test_a_variant_is_comma_separated_overrides():
    assert lr_within_update.parse_variant("ppo.num_epochs=2, ppo.kl_target=0.02") == {
        "ppo.num_epochs": "2", "ppo.kl_target": "0.02"}
    with pytest.raises(Exception, match="key=value"):
        lr_within_update.parse_variant("ppo.num_epochs")


def test_the_summary_row_counts_the_steps_over_twice_the_target():
    cfg = types.SimpleNamespace(ppo=types.SimpleNamespace(kl_target=0.01))
    result = {"kl": [0.0, 0.015, 0.03, 0.05], "lr_used": [2e-5, 2e-5, 1e-5, 1e-5],
              "lr_after": 1e-5, "kl_after_update": 0.004}
    text = lr_within_update.markdown(Path("runs/x"), 400, 1.0, 1e-5, {"base": result}, {"base": cfg})
    # mean LR (2 + 2 + 1 + 1) / 4 = 1.5e-5; 2 of 4 KLs above 0.02; mean KL 0.095 / 4
    assert "| base | 4 | 0.01 | 1.50e-05 | 2.00e-05 | 1.00e-05 | 50% | 0.0238 | 0.0040 |" in text
    assert "| 3 | 0.0300 | 1.00e-05 |" in text
    assert text.startswith("`runs/x` at update 400 (k_c 1.00)")
