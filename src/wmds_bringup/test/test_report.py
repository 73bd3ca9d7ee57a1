"""``wmds report`` on a synthetic bag with known motion returns the known figures.

The bag is written with mcap_ros2's own writer (not the recorder's code): the base
drives two laps of a circle of radius R at speed v, starting at the origin; the
wheels carry known torques and speeds, the steer axes oscillate sinusoidally; the
reference accelerations are off by known amounts; the watchdog trips at the end.
"""

from __future__ import annotations

import json
import math
import sys
from types import SimpleNamespace
from typing import Any

from mcap_ros2.writer import Writer
import numpy as np
import pytest
from wmds_bringup.cli import main as wmds
from wmds_bringup.core.bag_defs import ament_prefixes, DefinitionSource
from wmds_common.core.vehicle import GRAVITY

R = 10.0            # circle radius [m]
V = 5.0             # speed [m/s]
RATE = 200.0        # samples [Hz]
LAPS = 2
TORQUE = (50.0, 60.0, 70.0)       # wheel torques [N m]
R_WHEEL = 0.15                    # wheel radius of the prototype [m]
STEER_AMP = 0.2                   # steer oscillation amplitude [rad]
STEER_FREQ = 2.5                  # [Hz]: the power peaks fall on samples
THETA_STEER = 2.1                 # prototype Θ_steer [kg m²]
REF_OFFSET = (0.2, 0.3, 0.05)     # reference minus measured: a_x, a_y [m/s²], ψ̈ [rad/s²]
TILT_AMP, TILT_FREQ, TILT_LIMIT = 0.05, 0.5, 0.1   # [rad], [Hz], [rad/s]
T0_NS = 1_700_000_000 * 10**9
VEHICLE = {'mass': 1302.0, 'cg_height': 0.481, 'triangle_edge': 2.3, 'yaw_inertia': 1177.0,
           'steer_inertia': THETA_STEER, 'wheel_radius': R_WHEEL, 'gear_ratio': 5.0,
           'wheel_torque_max': 1200.0, 'steer_torque_max': 1200.0, 'mu_max': 1.0}
JOINTS = ['wheel_1_drive', 'wheel_2_drive', 'wheel_3_drive', 'wheel_1_steer', 'wheel_2_steer',
          'wheel_3_steer']


def _stamp(t: float) -> dict:
    ns = T0_NS + int(round(t * 1e9))
    return {'sec': ns // 10**9, 'nanosec': ns % 10**9}


def _safety_state(state: str, cause: str = '', message: str = '') -> list:
    values = [{'key': 'state', 'value': state}]
    if cause:
        values += [{'key': 'trip_cause', 'value': cause},
                   {'key': 'trip_message', 'value': message}]
    return [{'level': 2 if state == 'TRIPPED' else 0, 'name': 'watchdog', 'message': state,
             'hardware_id': 'watchdog', 'values': values}]


def write_circle_bag(path, vehicle_record: bool = True, attach_profile: bool = True,
                     setup: str = 'dynCLC', trip_at: float | None = None) -> dict:
    """Write the synthetic session; return the sample count and times.

    ``trip_at``: the watchdog ARMED at t = 0 and TRIPPED at this time [s]; from then on
    the measured lateral acceleration is zero (the pads brake, not the control).
    """
    defs = DefinitionSource(ament_prefixes(sys.prefix))
    n = int(round(LAPS * 2.0 * math.pi * R / V * RATE))
    dt = 1.0 / RATE
    omega_yaw = V / R
    wheel_speed = V / R_WHEEL
    with open(path, 'wb') as f:
        w = Writer(f)
        schemas = {name: w.register_msgdef(name, defs.definition(name).text) for name in (
            'nav_msgs/msg/Odometry', 'sensor_msgs/msg/Imu', 'sensor_msgs/msg/JointState',
            'geometry_msgs/msg/AccelStamped', 'geometry_msgs/msg/Vector3Stamped',
            'diagnostic_msgs/msg/DiagnosticArray')}
        if vehicle_record:
            w.add_metadata('wmds_session', {k: repr(v) for k, v in VEHICLE.items()})
        if attach_profile:
            w.add_attachment(T0_NS, T0_NS, 'params/test.yaml', 'application/yaml',
                             f'mca:\n  ros__parameters:\n    tilt_rate_limit: {TILT_LIMIT}\n'
                             .encode())
        if trip_at is not None:
            w.write_message('/safety/state', schemas['diagnostic_msgs/msg/DiagnosticArray'], {
                'header': {'stamp': _stamp(0.0), 'frame_id': ''},
                'status': _safety_state('ARMED')}, T0_NS, T0_NS)
        for k in range(n):
            t = k * dt
            log = T0_NS + int(round(t * 1e9)) + 1_000_000
            th = omega_yaw * t
            tripped = trip_at is not None and t >= trip_at
            if trip_at is not None and k == int(math.ceil(trip_at * RATE)):
                trip_log = T0_NS + int(round(trip_at * 1e9))
                w.write_message('/safety/state', schemas['diagnostic_msgs/msg/DiagnosticArray'], {
                    'header': {'stamp': _stamp(trip_at), 'frame_id': ''},
                    'status': _safety_state('TRIPPED', 'over_speed', 'over-speed')},
                    trip_log, trip_log)
            header = {'stamp': _stamp(t), 'frame_id': 'odom'}
            w.write_message('/wmds/odom', schemas['nav_msgs/msg/Odometry'], {
                'header': header, 'child_frame_id': 'base_link',
                'pose': {'pose': {'position': {'x': R * math.sin(th),
                                               'y': R * (1.0 - math.cos(th)), 'z': 0.0},
                                  'orientation': {'x': 0.0, 'y': 0.0, 'z': math.sin(th / 2),
                                                  'w': math.cos(th / 2)}},
                         'covariance': [0.0] * 36},
                'twist': {'twist': {'linear': {'x': V, 'y': 0.0, 'z': 0.0},
                                    'angular': {'x': 0.0, 'y': 0.0, 'z': omega_yaw}},
                          'covariance': [0.0] * 36}}, log, log)
            w.write_message('/wmds/imu', schemas['sensor_msgs/msg/Imu'], {
                'header': {'stamp': _stamp(t), 'frame_id': 'base_link'},
                'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0},
                'orientation_covariance': [-1.0] + [0.0] * 8,
                'angular_velocity': {'x': 0.0, 'y': 0.0, 'z': omega_yaw},
                'angular_velocity_covariance': [0.0] * 9,
                'linear_acceleration': {'x': 0.0, 'y': 0.0 if tripped else V * V / R,
                                        'z': GRAVITY},
                'linear_acceleration_covariance': [0.0] * 9}, log, log)
            phase = 2.0 * math.pi * STEER_FREQ * t
            steer = [0.3 + STEER_AMP * math.sin(phase)] * 3
            steer_rate = [STEER_AMP * 2.0 * math.pi * STEER_FREQ * math.cos(phase)] * 3
            w.write_message('/drive/joint_states', schemas['sensor_msgs/msg/JointState'], {
                'header': {'stamp': _stamp(t), 'frame_id': 'base_link'}, 'name': JOINTS,
                'position': [0.0, 0.0, 0.0] + steer,
                'velocity': [wheel_speed] * 3 + steer_rate,
                'effort': list(TORQUE) + [0.0, 0.0, 0.0]}, log, log)
            w.write_message('/mca/accel_ref', schemas['geometry_msgs/msg/AccelStamped'], {
                'header': {'stamp': _stamp(t), 'frame_id': 'base_link'},
                'accel': {'linear': {'x': REF_OFFSET[0], 'y': V * V / R + REF_OFFSET[1],
                                     'z': 0.0},
                          'angular': {'x': 0.0, 'y': 0.0, 'z': REF_OFFSET[2]}}}, log, log)
            roll = TILT_AMP * math.sin(2.0 * math.pi * TILT_FREQ * t)
            w.write_message('/mca/tilt', schemas['geometry_msgs/msg/Vector3Stamped'], {
                'header': {'stamp': _stamp(t), 'frame_id': 'base_link'},
                'vector': {'x': roll, 'y': 0.0, 'z': 0.0}}, log, log)
            if k % 10 == 0:  # the can_bridge's latency figures at 20 Hz
                peak = 5.0 if k == 1000 else 3.0
                w.write_message('/diagnostics', schemas['diagnostic_msgs/msg/DiagnosticArray'], {
                    'header': {'stamp': _stamp(t), 'frame_id': ''},
                    'status': [{'level': 0, 'name': 'can_bridge', 'message': 'OK',
                                'hardware_id': 'can_bridge', 'values': [
                                    {'key': 'latency_input_to_can_p50_ms', 'value': '1.000'},
                                    {'key': 'latency_input_to_can_p99_ms', 'value': '2.000'},
                                    {'key': 'latency_input_to_can_max_ms',
                                     'value': f'{peak:.3f}'}]},
                               {'level': 0, 'name': 'motion_control', 'message': 'OK',
                                'hardware_id': 'motion_control',
                                'values': [{'key': 'setup', 'value': setup}]}]}, log, log)
        end = (n - 1) * dt
        w.write_message('/safety/state', schemas['diagnostic_msgs/msg/DiagnosticArray'], {
            'header': {'stamp': _stamp(end), 'frame_id': ''},
            'status': _safety_state('TRIPPED', 'geofence', 'geofence: 0.5 m outside')},
            T0_NS + int(end * 1e9) + 2_000_000)
        w.finish()
    return {'n': n, 'dt': dt}


@pytest.fixture(scope='module')
def circle(tmp_path_factory):
    folder = tmp_path_factory.mktemp('circle')
    bag = folder / 'circle.mcap'
    info = write_circle_bag(bag)
    out = folder / 'report'
    assert wmds(['report', str(bag), '--out', str(out)]) == 0
    return json.loads((out / 'summary.json').read_text()), out, info


def test_displacement_is_the_circle_geometry(circle):
    keys, _, info = circle
    # Each sample holds for one interval (metrics.duration_stats).
    assert keys['duration_s'] == pytest.approx(info['n'] * info['dt'], abs=1e-6)
    assert keys['displacement_max_m'] == pytest.approx(2.0 * R, rel=1e-5)
    # Uniform motion on the circle: d = 2 R sin(θ/2), θ uniform, so the q-quantile is
    # 2 R sin(q π / 2) and the mean 4 R / π.
    assert keys['displacement_mean_m'] == pytest.approx(4.0 * R / math.pi, rel=1e-3)
    for q in (80, 90, 95):
        assert keys[f'displacement_q{q}_m'] == pytest.approx(
            2.0 * R * math.sin(q / 100.0 * math.pi / 2.0), rel=1e-3)


def test_speed_and_acceleration_are_v_and_v2_over_r(circle):
    keys, _, _ = circle
    for k in ('velocity_max_mps', 'velocity_mean_mps', 'velocity_q90_mps'):
        assert keys[k] == pytest.approx(V, rel=1e-9)
    for k in ('accel_max_mps2', 'accel_mean_mps2', 'accel_q90_mps2'):
        assert keys[k] == pytest.approx(V * V / R, rel=1e-9)


def test_power_and_energy_follow_the_known_torques(circle):
    keys, _, info = circle
    wheel_speed = V / R_WHEEL
    assert keys['traction_power_wheel_max_kw'] == pytest.approx(
        max(TORQUE) * wheel_speed / 1e3, rel=1e-6)
    assert keys['traction_power_wheel_mean_kw'] == pytest.approx(
        max(TORQUE) * wheel_speed / 1e3, rel=1e-6)
    # P_steer = Θ δ̇ δ̈ = -Θ A² Ω³ sin cos: peak Θ A² Ω³ / 2, mean of |.| Θ A² Ω³ / π.
    # δ̈ comes from differences of the measured δ̇: (Ω dt)² / 6 = 1e-3 low; the mean
    # also misses a fraction of a period at the end.
    big_omega = 2.0 * math.pi * STEER_FREQ
    peak = THETA_STEER * STEER_AMP ** 2 * big_omega ** 3 / 2.0
    assert keys['steer_power_wheel_max_kw'] == pytest.approx(peak / 1e3, rel=2e-3)
    assert keys['steer_power_wheel_mean_kw'] == pytest.approx(2.0 * peak / math.pi / 1e3,
                                                              rel=5e-3)
    # Traction always positive (6 kW ± the small steer power): battery side P/η; the
    # steer power averages out over whole periods.
    p_in = sum(TORQUE) * wheel_speed / 0.8
    assert keys['mean_input_power_kw'] == pytest.approx(p_in / 1e3, rel=1e-3)
    assert keys['energy_kwh'] == pytest.approx(
        p_in * info['n'] * info['dt'] / 3.6e6, rel=1e-3)


def test_friction_demand_is_lateral_acceleration_over_g(circle):
    keys, _, _ = circle
    # Steady circle, no yaw acceleration: μ_i = μ_trans = a / g on every wheel.
    for k in ('mu_max', 'mu_mean', 'mu_q90'):
        assert keys[k] == pytest.approx(V * V / R / GRAVITY, rel=1e-6)


def test_acceleration_errors_are_the_known_offsets(circle):
    keys, _, _ = circle
    for axis, offset, unit in (('accel_error_x', REF_OFFSET[0], 'mps2'),
                               ('accel_error_y', REF_OFFSET[1], 'mps2'),
                               ('yaw_accel_error', REF_OFFSET[2], 'radps2')):
        for stat in ('mean', 'q90', 'q99'):
            assert keys[f'{axis}_{stat}_{unit}'] == pytest.approx(offset, abs=1e-6)


def test_acceleration_figures_end_where_the_watchdog_tripped(tmp_path):
    """After the trip the pads brake: those samples are not the control's, nor the drive's."""
    bag = tmp_path / 'tripped.mcap'
    info = write_circle_bag(bag, trip_at=10.0025)   # between two samples
    out = tmp_path / 'report'
    assert wmds(['report', str(bag), '--out', str(out)]) == 0
    keys = json.loads((out / 'summary.json').read_text())
    for stat in ('mean', 'q90', 'q99'):     # the a_y offset alone, not V²/R of the braking
        assert keys[f'accel_error_y_{stat}_mps2'] == pytest.approx(REF_OFFSET[1], abs=1e-6)
    assert keys['trip_cause'] == 'over_speed'
    left_out = info['n'] - int(math.ceil(10.0025 * RATE))
    assert f'{left_out} samples of /wmds/imu, {left_out} of /mca/accel_ref left out' in (
        out / 'report.md').read_text()
    # the friction demand and the acceleration too: the circle's V²/R, not zero's share
    assert keys['accel_q90_mps2'] == pytest.approx(V * V / R, rel=1e-6)


def test_tilt_violations_latency_and_trip(circle):
    keys, _, info = circle
    # |roll rate| = A Ω |cos| > limit: two episodes per tilt period.
    span_min = (info['n'] - 1) * info['dt'] / 60.0
    episodes = keys['tilt_rate_violations_per_min'] * span_min
    expected = 2.0 * TILT_FREQ * span_min * 60.0
    assert abs(episodes - expected) <= 1.0
    assert keys['latency_input_to_can_p50_ms'] == pytest.approx(1.0)
    assert keys['latency_input_to_can_p99_ms'] == pytest.approx(2.0)
    assert keys['latency_input_to_can_max_ms'] == pytest.approx(5.0)
    assert keys['trip_cause'] == 'geofence'


def test_report_files_and_only_cli_keys(circle):
    keys, out, _ = circle
    for name in ('report.md', 'trajectory.png', 'cdf_speed_accel.png', 'cdf_power.png',
                 'cdf_friction.png', 'cdf_accel_error.png', 'time_plots.png',
                 'latency_histogram.png'):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert (out / 'trajectory.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    allowed = {'duration_s', 'displacement_max_m', 'displacement_mean_m', 'displacement_q80_m',
               'displacement_q90_m', 'displacement_q95_m', 'velocity_max_mps',
               'velocity_mean_mps', 'velocity_q90_mps', 'accel_max_mps2', 'accel_mean_mps2',
               'accel_q90_mps2', 'mean_input_power_kw', 'energy_kwh', 'mu_max', 'mu_mean',
               'mu_q90', 'tilt_rate_violations_per_min', 'trip_cause',
               'latency_input_to_can_p50_ms', 'latency_input_to_can_p99_ms',
               'latency_input_to_can_max_ms'}
    allowed |= {f'{p}_power_wheel_{s}_kw' for p in ('traction', 'steer')
                for s in ('max', 'mean', 'q90')}
    errors = (('accel_error_x', 'mps2'), ('accel_error_y', 'mps2'),
              ('yaw_accel_error', 'radps2'))
    allowed |= {f'{a}_{s}_{u}' for a, u in errors for s in ('mean', 'q90', 'q99')}
    assert set(keys) == allowed
    text = (out / 'report.md').read_text()
    assert '| displacement max | 20 | m | `displacement_max_m` |' in text
    assert 'geofence: 0.5 m outside' in text


def test_missing_inputs_leave_keys_out_never_faked(tmp_path):
    bag = tmp_path / 'bare.mcap'
    write_circle_bag(bag, vehicle_record=False, attach_profile=False, setup='kinOLC')
    out = tmp_path / 'report'
    assert wmds(['report', str(bag), '--out', str(out)]) == 0
    keys = json.loads((out / 'summary.json').read_text())
    assert 'displacement_max_m' in keys
    for k in ('traction_power_wheel_max_kw', 'energy_kwh', 'mu_max',
              'tilt_rate_violations_per_min', 'accel_error_x_q99_mps2'):
        assert k not in keys
    assert not (out / 'cdf_accel_error.png').exists()
    assert 'vehicle parameters unknown' in (out / 'report.md').read_text()
    # The same bag with the vehicle from a profile.
    assert wmds(['report', str(bag), '--out', str(out), '--profile', 'prototype']) == 0
    keys = json.loads((out / 'summary.json').read_text())
    assert keys['mu_max'] == pytest.approx(V * V / R / GRAVITY, rel=1e-6)


def test_a_truncated_bag_is_reported_up_to_its_cut(tmp_path):
    bag = tmp_path / 'full.mcap'
    write_circle_bag(bag)
    data = bag.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    out = tmp_path / 'report'
    assert wmds(['report', str(cut), '--out', str(out)]) == 0
    keys = json.loads((out / 'summary.json').read_text())
    assert 0.0 < keys['duration_s'] < LAPS * 2.0 * math.pi * R / V
    assert keys['velocity_max_mps'] == pytest.approx(V)
    assert 'without its summary' in (out / 'report.md').read_text()


def test_bad_arguments_exit_non_zero_and_name_the_file(tmp_path, capsys):
    assert wmds(['report', str(tmp_path / 'missing.mcap'), '--out', str(tmp_path)]) == 2
    assert 'missing.mcap' in capsys.readouterr().err
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    assert wmds(['report', str(junk), '--out', str(tmp_path)]) == 2
    assert 'junk.mcap' in capsys.readouterr().err


def test_uniform_grid_spans_the_samples_at_their_median_interval():
    from wmds_bringup.core.report import uniform_grid
    grid, dt = uniform_grid(np.array([0.0, 0.01, 0.02, 0.031, 0.04]))
    assert dt == pytest.approx(0.01) and grid.size == 5
    assert grid[0] == 0.0 and grid[-1] == pytest.approx(0.04)
    grid, dt = uniform_grid(np.array([1.0]))
    assert dt == 0.0 and grid.size == 1


def _tripped(cause: str, log_ns: int, names: Any) -> SimpleNamespace:
    values = [SimpleNamespace(key='state', value='TRIPPED'),
              SimpleNamespace(key='trip_cause', value=cause)]
    return SimpleNamespace(topic=names.safety_state, log_time_ns=log_ns,
                           decoded=SimpleNamespace(status=[SimpleNamespace(values=values)]))


@pytest.mark.parametrize('done_at, cause, expected', [
    (1_000_000_000, 'manual_trip', ''),              # wmds run's ordered end: not a trip
    (3_000_000_000, 'manual_trip', 'manual_trip'),   # tripped by hand during the manoeuvre
    (None, 'manual_trip', 'manual_trip'),            # stopped before the manoeuvre was done
    (1_000_000_000, 'geofence', 'geofence'),         # any other cause after the end counts
])
def test_a_manual_trip_after_the_manoeuvre_is_the_sessions_end_not_a_trip(
        done_at: int | None, cause: str, expected: str) -> None:
    from wmds_bringup.core.report import collect, Topics
    names = Topics(odom='/o', imu='/i', joint_states='/j', wheel_cmd='/w', accel_ref='/a',
                   tilt='/t', safety_state='/safety/state', diagnostics='/d', rosout='/r',
                   parameter_events='/p', drive_joints=(), steer_joints=(),
                   vehicle_done='/vehicle/done')
    messages = [_tripped(cause, 2_000_000_000, names)]
    if done_at is not None:
        messages.append(SimpleNamespace(topic='/vehicle/done', log_time_ns=done_at,
                                        decoded=SimpleNamespace(data=True)))
    messages.sort(key=lambda m: m.log_time_ns)
    assert collect(messages, names).trip_cause == expected


def test_heartbeat_silences_while_armed_name_the_node_and_the_margin(tmp_path):
    # Armed at 1 s, tripped at 3 s; beats every 20 ms from 0 s. 'steady' never pauses,
    # 'paused' skips the beats between 2.00 and 2.10 s (a 100 ms silence, ended 1.10 s
    # after arming), 'crashed' stops after its beat at 2.5 s (silent until the trip),
    # and every beat reaches the bag 3 ms after its stamp. A 200 ms pause before
    # arming (0.30 to 0.50 s) must not count.
    defs = DefinitionSource(ament_prefixes(sys.prefix))
    bag, out = tmp_path / 'beats.mcap', tmp_path / 'report'
    armed, tripped, period, lag = 1.0, 3.0, 0.02, 0.003
    with open(bag, 'wb') as f:
        w = Writer(f)
        header = w.register_msgdef('std_msgs/msg/Header',
                                   defs.definition('std_msgs/msg/Header').text)
        diag = w.register_msgdef('diagnostic_msgs/msg/DiagnosticArray',
                                 defs.definition('diagnostic_msgs/msg/DiagnosticArray').text)
        w.add_attachment(T0_NS, T0_NS, 'params/test.yaml', 'application/yaml',
                         b'watchdog:\n  ros__parameters:\n    heartbeat_timeout: 0.05\n')
        for t, state, cause in ((armed, 'ARMED', ''), (tripped, 'TRIPPED', 'manual_trip')):
            log = T0_NS + int(round(t * 1e9))
            w.write_message('/safety/state', diag, {
                'header': {'stamp': _stamp(t), 'frame_id': ''},
                'status': _safety_state(state, cause, cause)}, log, log)
        for k in range(int(round(3.5 / period)) + 1):
            t = k * period
            for node in ('steady', 'paused', 'crashed'):
                if node == 'paused' and (2.0 < t < 2.09 or 0.3 < t < 0.49):
                    continue
                if node == 'crashed' and t > 2.5 + 1e-9:
                    continue
                log = T0_NS + int(round((t + lag) * 1e9))
                w.write_message('/wmds/heartbeat', header,
                                {'stamp': _stamp(t), 'frame_id': node}, log, log)
        w.finish()
    assert wmds(['report', str(bag), '--out', str(out)]) == 0
    text = (out / 'report.md').read_text()
    section = text.split('## Heartbeats while armed', 1)[1].split('\n## ', 1)[0]
    rows = {cells[0]: cells[1:] for cells in
            ([c.strip() for c in line.strip('|').split('|')] for line in section.splitlines()
             if line.startswith('| ') and not line.startswith('| node'))}
    assert set(rows) == {'steady', 'paused', 'crashed'}
    # beats, sent p50, sent p99, longest silence [ms], ended at [s after arming], margin [ms]
    beats_in_window = int(round((tripped - armed) / period))   # stamps 1.00+lag ... 2.98+lag
    assert int(rows['steady'][0]) == beats_in_window
    assert float(rows['steady'][3]) == pytest.approx(1e3 * period, abs=0.2)
    assert float(rows['steady'][5]) == pytest.approx(1e3 * (0.05 - period), abs=0.2)
    assert float(rows['paused'][1]) == pytest.approx(1e3 * period, abs=0.05)
    assert float(rows['paused'][3]) == pytest.approx(100.0, abs=0.2)   # 2.00 → 2.10 s
    assert float(rows['paused'][4]) == pytest.approx(2.10 + lag - armed, abs=0.005)
    assert float(rows['paused'][5]) == pytest.approx(-50.0, abs=0.2)
    assert float(rows['crashed'][3]) == pytest.approx(1e3 * (tripped - 2.5 - lag), abs=0.2)
    assert float(rows['crashed'][4]) == pytest.approx(tripped - armed, abs=0.005)
    assert 'margin to the 50 ms time-out' in section
