"""experiments/flatness_extrapolation/flatness_extrapolation.py: prefix ratios and the power-law budget on curves with a known answer."""

import pytest
from experiment_loader import load_experiment

fx = load_experiment("flatness_extrapolation")


def power_law_curve(l_inf: float, c: float, a: float, steps: int = 8000, every: int = 25) -> list[list[float]]:
    return [[t, l_inf + c * t ** (-a)] for t in range(every, steps + 1, every)]


def test_prefix_ratio_of_a_flat_and_a_falling_curve():
    flat = [[t, 0.1] for t in range(25, 8001, 25)]
    assert fx.prefix_ratio(flat, 0.5) == pytest.approx(1.0)
    falling = power_law_curve(0.0, 10.0, 1.0)
    # a pure power law has the same ratio at every budget, below 1
    assert fx.prefix_ratio(falling, 0.5) == pytest.approx(fx.prefix_ratio(falling, 1.0), abs=0.01)
    assert fx.prefix_ratio(falling, 1.0) < 0.95


def test_fit_recovers_a_power_law_and_the_budget_reaches_the_target():
    truth = (0.05, 2000.0, 1.2)  # ratio ≈ 0.94 at 8000 steps
    l_inf, c, a = fx.fit_power_law(power_law_curve(*truth))
    assert l_inf == pytest.approx(truth[0], rel=0.02)
    assert a == pytest.approx(truth[2], rel=0.05)
    n = fx.steps_to_ratio(l_inf, c, a, 0.98, 8000.0)
    assert n is not None and n > 8000
    assert fx.model_ratio(*truth, n) >= 0.98 - 1e-3  # the fitted budget is right for the true curve
    assert fx.model_ratio(*truth, n * 0.8) < 0.98


def test_no_floor_means_no_budget():
    assert fx.steps_to_ratio(0.0, 10.0, 1.0, 0.95, 8000.0) is None
    assert fx.model_ratio(0.0, 10.0, 1.0, 8000.0) == pytest.approx(fx.model_ratio(0.0, 10.0, 1.0, 80000.0))
    assert fx.model_ratio(0.05, 2000.0, 1.2, 8000.0) < 0.95
