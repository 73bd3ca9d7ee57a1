"""Pure parts of ``wmds compare-setups`` and ``wmds estop``, against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from wmds_bringup.core import compare, estop


def test_quantile_rows_are_numpy_quantiles_of_the_absolute_errors() -> None:
    rng = np.random.default_rng(3)
    err = {'x': rng.normal(0, 0.2, 501), 'y': rng.normal(0.1, 0.3, 501),
           'yaw': rng.normal(0, 0.05, 501)}
    rows = compare.quantile_rows(err)
    for axis, e in err.items():
        s = np.sort(np.abs(e))
        # the 501 samples: Q50 is the 251st, Q90 the 451st (linear quantiles at exact ranks)
        assert rows[f'{axis}_q50'] == pytest.approx(s[250])
        assert rows[f'{axis}_q90'] == pytest.approx(s[450])
        assert rows[f'{axis}_q99'] == pytest.approx(np.quantile(np.abs(e), 0.99))


def test_quantile_rows_refuse_non_finite_errors() -> None:
    with pytest.raises(ValueError, match='non-finite'):
        compare.quantile_rows({'x': [0.1, math.nan]})


def test_speed_selects_the_study_manoeuvre_and_refuses_others() -> None:
    assert compare.maneuver_for_speed(12.2) == 'eight_track'
    assert compare.maneuver_for_speed(7.1) == 'eight_track_slow'
    with pytest.raises(ValueError, match='12.2 or 7.1'):
        compare.maneuver_for_speed(10.0)


def test_markdown_table_has_a_row_per_setup_and_the_trip() -> None:
    rows = {'kinOLC': compare.quantile_rows({'x': [1.0, 2.0], 'y': [0.0, 1.0], 'yaw': [0.5]}),
            'dynCLC': {}}
    text = compare.render_markdown(12.2, 'eight_track', rows,
                                   {'dynCLC': {'trip_cause': 'odom_timeout'}}, ['f.png'])
    lines = [x for x in text.splitlines() if x.startswith('| kinOLC') or x.startswith('| dynCLC')]
    assert len(lines) == 2
    assert '1.500' in lines[0] and 'odom_timeout' in lines[1]


def test_stop_figures_of_a_constant_deceleration() -> None:
    # v0 = 2.4 m/s, a = 6 m/s² from t_open = 1.0 s: stop after 0.4 s over v0²/(2a) = 0.48 m.
    t = np.arange(0.0, 3.0, 0.001)
    v0, a, t_open = 2.4, 6.0, 1.0
    v = np.where(t < t_open, v0, np.maximum(v0 - a * (t - t_open), 0.0))
    f = estop.stop_figures(t, v, t_open)
    assert f['speed_at_trip_mps'] == pytest.approx(v0)
    assert f['stop_time_s'] == pytest.approx(v0 / a, abs=0.002)
    assert f['stop_distance_m'] == pytest.approx(v0 ** 2 / (2 * a), rel=0.01)
    assert f['decel_mean_mps2'] == pytest.approx(a, rel=0.01)
    assert f['decel_peak_mps2'] == pytest.approx(a, rel=0.01)


def test_stop_figures_refuse_a_base_that_does_not_stop() -> None:
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(ValueError, match='standstill'):
        estop.stop_figures(t, np.ones_like(t), 0.5)
    with pytest.raises(ValueError, match='outside'):
        estop.stop_figures(t, np.zeros_like(t), 2.0)


def test_ramp_csv_reaches_the_speed() -> None:
    text = estop.ramp_csv(2.4, 1.0, hold=1.0)
    rows = np.array([[float(c) for c in x.split(',')] for x in text.splitlines()[1:]])
    dt = np.diff(rows[:, 0])
    assert np.allclose(dt, 0.01)
    assert rows[:-1, 1] @ dt == pytest.approx(2.4, abs=0.011)
    assert rows[-1, 0] >= 3.4 and not rows[:, 2:].any()
    with pytest.raises(ValueError):
        estop.ramp_csv(0.0, 1.0, 1.0)


def _status(airborne: str, settled_at: str, state: str) -> dict[str, str]:
    return {'drop_airborne_s': airborne, 'drop_airborne_phases': '3',
            'drop_pad_load_peak_n': '21504', 'drop_pad_overload': 'True',
            'drop_settled_at_s': settled_at, 'brake_state': state}


def test_the_plants_drop_figures_are_its_last_status_after_the_opening() -> None:
    from wmds_bringup.commands.estop import plant_drop_figures
    plant = [(9.0, _status('0.9', '1.0', 'pads_down')),       # an earlier drop: before
             (10.3, _status('0.1000', '', 'dropping')),
             (11.2, _status('0.1727', '11.100', 'pads_down'))]
    drop = plant_drop_figures(plant, 10.0)
    assert drop['airborne_s'] == 0.1727 and drop['settled']
    assert drop['airborne_phases'] == 3 and drop['pad_overload']
    assert not plant_drop_figures(plant[:2], 10.0)['settled']
    with pytest.raises(ValueError, match='no /diagnostics status of the plant'):
        plant_drop_figures(plant[:1], 10.0)


def test_the_model_beside_uses_the_profiles_plant_parameters() -> None:
    from wmds_bringup.commands.estop import model_figures
    from wmds_common.core.profiles import load_profile
    from wmds_sim.core.brake import PadDropParams, simulate_stop
    doc = model_figures(load_profile('prototype'), 2.4)
    r = simulate_stop(PadDropParams(mass=1302.0, pad_friction=0.7), 2.4, release_delay=0.02)
    assert doc['stop_distance_m'] == r.stop_distance and doc['airborne_s'] == r.airborne
    assert doc['release_delay_s'] == 0.02 and doc['airborne_s'] > 0.1
