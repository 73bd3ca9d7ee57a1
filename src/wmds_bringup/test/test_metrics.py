"""Requirement figures from time series (wmds_bringup.core.metrics)."""

import math

import numpy as np
import pytest
from wmds_bringup.core import metrics


def test_cdf_and_quantile_circles() -> None:
    x, p = metrics.cdf([3.0, np.nan, 1.0, 2.0])
    assert x.tolist() == [1.0, 2.0, 3.0] and p.tolist() == pytest.approx([1 / 3, 2 / 3, 1.0])
    r = np.linspace(0, 10, 1001)
    circles = metrics.quantile_circles(r * np.cos(r), r * np.sin(r))
    assert circles[0.8] == pytest.approx(8.0) and circles[0.95] == pytest.approx(9.5)


def test_displacement_velocity_accel_keys() -> None:
    t = np.linspace(0, 1, 11)
    d = metrics.displacement_stats(3 * t, 4 * t)
    assert d['displacement_max_m'] == pytest.approx(5.0)
    assert d['displacement_mean_m'] == pytest.approx(2.5)
    assert d['displacement_q90_m'] == pytest.approx(4.5)
    v = metrics.velocity_stats(np.full(5, 3.0), np.full(5, -4.0))
    assert v == {'velocity_max_mps': 5.0, 'velocity_mean_mps': 5.0, 'velocity_q90_mps': 5.0}
    a = metrics.accel_stats([0.0, 1.0], [0.0, 0.0])
    assert set(a) == {'accel_max_mps2', 'accel_mean_mps2', 'accel_q90_mps2'}
    assert metrics.displacement_stats([], []) == {}


def test_wheel_power_is_the_largest_wheel_of_abs_power() -> None:
    traction = np.array([[1000.0, -5000.0, 0.0], [3000.0, 1000.0, 0.0]])
    s = metrics.wheel_power_stats(traction, None)
    assert s['traction_power_wheel_max_kw'] == pytest.approx(5.0)
    assert s['traction_power_wheel_mean_kw'] == pytest.approx(3.0)  # wheel 2: (5 + 1) / 2
    assert 'steer_power_wheel_max_kw' not in s


def test_energy_with_hold_weighting() -> None:
    t = np.array([0.0, 1.0, 3.0, 4.0])
    p = np.array([1000.0, 2000.0, -500.0, 1000.0])
    e = metrics.energy_stats(t, p)
    # holds 1, 2, 1, and the median interval 1 s for the last sample
    assert e['energy_kwh'] == pytest.approx((1000 + 4000 - 500 + 1000) / 3.6e6)
    assert e['mean_input_power_kw'] == pytest.approx(5500 / 5 * 1e-3)
    assert metrics.duration_stats(t) == {'duration_s': 5.0}


def test_friction_figures_and_plateau() -> None:
    mu = np.zeros((100, 3))
    mu[10:12, 0] = 0.9        # a 40 ms peak
    mu[50:80, 2] = 0.4        # a 0.6 s plateau
    s = metrics.friction_stats(mu)
    assert s['mu_max'] == pytest.approx(0.9)
    assert metrics.friction_plateau(mu, 0.02, 0.5) == pytest.approx(0.4)


def test_error_and_latency_keys() -> None:
    x = np.linspace(-1, 1, 101)
    e = metrics.accel_error_stats(x, np.zeros(5), [0.5])
    assert e['accel_error_x_q99_mps2'] == pytest.approx(np.quantile(np.abs(x), 0.99))
    assert e['accel_error_x_mean_mps2'] == pytest.approx(np.mean(np.abs(x)))
    assert e['yaw_accel_error_q90_radps2'] == 0.5
    assert set(e) >= {'accel_error_y_mean_mps2', 'accel_error_y_q90_mps2'}
    lat = metrics.latency_stats(np.arange(1, 101, dtype=float))
    assert lat['latency_input_to_can_max_ms'] == 100.0
    assert lat['latency_input_to_can_p50_ms'] == pytest.approx(50.5)


def test_finite_figures_drops_what_does_not_apply() -> None:
    assert metrics.finite_figures({'a': 1.0, 'b': math.nan, 'c': math.inf, 'd': 2}) == {
        'a': 1.0, 'd': 2.0}
