"""a1_brax/curriculum.py: the k_c schedules against hand-computed numbers."""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np
import pytest

from a1_brax.config import CurriculumConfig, load_config
from a1_brax.curriculum import curriculum_factor


def _cfg(**kw) -> CurriculumConfig:
    return dataclasses.replace(load_config("forward").curriculum, **kw)


def _k(update, num_updates, cfg) -> float:
    return float(curriculum_factor(update, num_updates, cfg))


def test_linear_hand_computed():
    cfg = _cfg(schedule="linear", ramp_fraction=0.5)
    # 100 updates, ramp over the first 50: k_c = u / 50, then 1.
    assert _k(0, 100, cfg) == 0.0
    assert _k(10, 100, cfg) == pytest.approx(0.2)
    assert _k(25, 100, cfg) == pytest.approx(0.5)
    assert _k(49, 100, cfg) == pytest.approx(0.98)
    assert _k(50, 100, cfg) == pytest.approx(1.0)
    assert _k(99, 100, cfg) == 1.0
    assert _k(500, 100, cfg) == 1.0


def test_linear_full_ramp():
    cfg = _cfg(schedule="linear", ramp_fraction=1.0)
    # 5000 updates (the paper), ramp over all of them.
    assert _k(1250, 5000, cfg) == pytest.approx(0.25)
    assert _k(4999, 5000, cfg) == pytest.approx(0.9998)


def test_linear_degenerate_ramp_is_guarded():
    cfg = _cfg(schedule="linear", ramp_fraction=0.0)
    assert np.isfinite(_k(0, 10, cfg))
    assert _k(1, 10, cfg) == 1.0


def test_power_hand_computed():
    cfg = _cfg(schedule="power", k_c0=0.3, k_d=0.997)
    assert _k(0, 5000, cfg) == pytest.approx(0.3)
    assert _k(1, 5000, cfg) == pytest.approx(0.3**0.997, rel=1e-6)
    assert _k(1000, 5000, cfg) == pytest.approx(0.3 ** (0.997**1000), rel=1e-5)
    # k_c <- k_c ** k_d, applied n times from k_c0 (Hwangbo et al.'s recursion).
    k = 0.3
    for n in range(1, 301):
        k = k**0.997
        if n % 50 == 0:
            assert _k(n, 5000, cfg) == pytest.approx(k, rel=1e-5)
    # Close to 1 after the paper's 5000 updates: 0.3 ** (0.997 ** 5000) = exp(ln 0.3 * 3e-7-ish).
    assert _k(5000, 5000, cfg) == pytest.approx(math.exp(math.log(0.3) * math.exp(5000 * math.log(0.997))), rel=1e-5)
    assert _k(5000, 5000, cfg) > 0.999


def test_constant():
    cfg = _cfg(schedule="constant", constant=0.7)
    for u in (0, 1, 100, 4999):
        assert _k(u, 5000, cfg) == pytest.approx(0.7)


@pytest.mark.parametrize("schedule", ["linear", "power", "constant"])
def test_values_in_unit_interval_and_monotone(schedule):
    cfg = _cfg(schedule=schedule, ramp_fraction=0.3, k_c0=0.2, k_d=0.99, constant=0.4)
    num_updates = 400
    values = np.array(jax.vmap(lambda u: curriculum_factor(u, num_updates, cfg))(np.arange(num_updates + 1)))
    assert np.all((values >= 0.0) & (values <= 1.0))
    assert np.all(np.diff(values) >= -1e-7)
    if schedule != "constant":
        assert values[-1] > values[0]


def test_traced_update_matches_python_int():
    cfg = _cfg(schedule="power")
    traced = jax.jit(lambda u: curriculum_factor(u, 5000, cfg))
    for u in (0, 7, 321):
        assert float(traced(u)) == pytest.approx(_k(u, 5000, cfg), rel=1e-6)
