"""Power and energy (method.md §4, [10])."""

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from wmds_motion_control.core.power import (
    battery_power,
    energy,
    power_series,
    PowerMeter,
    steer_power,
    steer_rates,
    traction_power,
)


@settings(deadline=None)
@given(st.floats(-1e5, 1e5))
def test_battery_power_piecewise(p: float) -> None:
    p_in = float(battery_power(p, 0.8, -29000.0))
    if p > 0:
        assert p_in == pytest.approx(p / 0.8)
    else:
        assert p_in == pytest.approx(max(p * 0.8, -29000.0))
        assert p_in >= -29000.0
    assert p_in >= p  # losses never create energy at the battery


def test_steer_power_of_a_step_scales_with_one_over_dt_cubed() -> None:
    peaks = []
    for dt in (0.02, 0.01):
        n = int(1.0 / dt)
        angle = np.zeros((n, 3))
        angle[n // 2:] = 0.1  # a step of the steer command
        rate, acc = steer_rates(angle, dt)
        peaks.append(np.max(np.abs(steer_power(rate, acc, 2.1))))
    assert peaks[1] / peaks[0] == pytest.approx(8.0)
    assert peaks[0] == pytest.approx(0.1 / 0.02 * 0.1 / 0.02 ** 2 * 2.1)


def test_series_and_meter_agree() -> None:
    rng = np.random.default_rng(2)
    n, dt = 500, 0.01
    torque = rng.normal(0, 300, (n, 3))
    speed = rng.normal(20, 5, (n, 3))
    angle = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    series = power_series(torque, speed, angle, dt, 2.1)
    meter = PowerMeter(2.1)
    rows = [meter.sample(torque[k], speed[k], angle[k], dt) for k in range(n)]
    # One implementation of the powers: the series equals the meter bit for bit.
    for j, name in enumerate(('traction', 'steer', 'total', 'battery')):
        np.testing.assert_array_equal(np.array([r[j] for r in rows]), getattr(series, name),
                                      err_msg=name)
    assert meter.energy == pytest.approx(series.energy, rel=1e-9)
    assert series.mean_input_power == pytest.approx(series.energy / (n * dt))
    np.testing.assert_allclose(series.traction, traction_power(torque, speed))
    assert energy(np.full(100, 1000.0), 0.01) == pytest.approx(1000.0)
