"""Whole-graph sessions through ``wmds run``: T-junction and 8-track on the simulated plant.

Every node in its own process, the CAN bus between bridge, plant and watchdog,
each test on its own ROS domain and multicast group. Assertions are on
behaviour: the session ends without a trip, the base moves as the manoeuvre
demands and comes back, the measured accelerations follow the reference within
a bound derived from the method, the bag holds every topic, and the shutdown
left the inverters locked and the relay open before the plant stopped.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
import json
from pathlib import Path
import re
from typing import Any

import numpy as np
import pytest
from wmds_bringup.graph import LONG_HOST_STALLS
from wmds_bringup.graph_testing import (LONG_SESSION_TIMEOUT_FACTOR, read_bag,
                                        rerun_after_platform_stalls, run_wmds, series,
                                        TEST_TIMEOUT_FACTOR, tolerant_profile)
from wmds_common.stall_monitor import AFTERMATH
from wmds_common.testing import graph_env, unique_can_channel, unique_domain_id

pytestmark = [pytest.mark.graph, pytest.mark.slow]

#: Every topic of interfaces.md that the graph publishes during a session.
CONTRACT_TOPICS = ('/vehicle/imu', '/mca/accel_ref', '/mca/tilt', '/motion_control/wheel_cmd',
                   '/drive/joint_states', '/drive/status', '/wmds/odom', '/wmds/imu',
                   '/vehicle/done', '/wmds/heartbeat', '/diagnostics', '/safety/state',
                   '/safety/relay_closed', '/safety/stop')

#: The acceleration PI of method.md §3 (g): KI = 5 1/s, KP = 0. For a reference
#: step of height ΔA, a loop closed by this integrator alone leaves the error
#: ΔA·exp(−t/τ) with τ = 1/KI: its time integral is ΔA·τ. The feed-forward of
#: dynCLC makes the real error smaller; this bound holds even without it.
KI = 5.0
TAU_LOOP = 1.0 / KI
#: Allowance for sensor noise and the 1 ms integration of the plant [m/s²].
NOISE = 0.1

#: Session length [s]: offline, the washout has the base back at 13 % of its peak
#: distance after 28 s (25 % after 25 s, 6 % after 40 s); the test asks for below 50 %.
T_JUNCTION_DURATION = 28.0
#: k = 0.5 keeps the base inside the prototype's workspace (±100 m) and below its
#: max_speed (15 m/s): offline, the ideal base peaks near 47 m at 7.7 m/s and is
#: back within a few metres after 40 s. At k = 1 with the study's low-pass it would
#: travel some 130 m at 21 m/s, and the watchdog would rightly trip.
T_JUNCTION_SCALING = '0.5'


def _session(tmp: Path, *args: str, factor: float = TEST_TIMEOUT_FACTOR) -> dict[str, Any]:
    """One session, time-outs x ``factor``; again if a host stall still tripped it.

    See wmds_bringup.graph_testing: these tests are functional, the profile's 50 ms
    are proven by the watchdog's tests and measured by ``wmds bench``.
    """
    profile = tolerant_profile(tmp, factor=factor)

    def attempt(number: int) -> dict[str, Any]:
        bag = tmp / f'session_{number}.mcap'
        code, output = run_wmds(['run', '--profile', str(profile), '--record', str(bag),
                                 '--can-channel', unique_can_channel(), *args],
                                graph_env(unique_domain_id()), timeout=900.0)
        return {'code': code, 'output': output, 'bag': bag,
                'topics': read_bag(bag) if bag.is_file() else {}}
    return rerun_after_platform_stalls(attempt, lambda r: r['output'])


@pytest.fixture(scope='module')
def t_junction(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    tmp = tmp_path_factory.mktemp('t_junction')
    yield _session(tmp, '--maneuver', 't_junction', '--setup', 'dynCLC',
                   '--scaling', T_JUNCTION_SCALING, '--duration', str(T_JUNCTION_DURATION))


def _odom(topics: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    t, xy = series(topics['/wmds/odom'], 'pose.pose.position.x', 'pose.pose.position.y')
    return t, xy


def _manoeuvre_span(topics: dict[str, Any]) -> tuple[float, float]:
    """Stamps [s] of the first moving /vehicle/imu sample and of the last one before done."""
    t, a = series(topics['/vehicle/imu'], 'linear_acceleration.x', 'linear_acceleration.y',
                  'angular_velocity.z')
    moving = np.flatnonzero(np.abs(a).max(axis=1) > 1e-6)
    assert moving.size, 'vehicle_input never played the manoeuvre'
    return float(t[moving[0]]), float(t[moving[-1]])


def _step_count(t: np.ndarray, a: np.ndarray, height: float) -> float:
    """Sum of the reference's jumps taller than half the step height, over 60 ms [m/s²]."""
    total = 0.0
    i = 0
    while i < len(t):
        j = np.searchsorted(t, t[i] + 0.06)
        if j < len(t) and abs(a[j] - a[i]) > 0.5 * height:
            total += abs(a[j] - a[i])
            i = j
        else:
            i += 1
    return total


def _host_stalls(output: str) -> list[tuple[float, float]]:
    """Spans [s] the runner named as host stalls of 20 ms or more, each with its aftermath."""
    spans = []
    for line in output.splitlines():
        if LONG_HOST_STALLS in line:
            for start, ms in re.findall(r'(\d+\.\d+) \((\d+) ms\)', line):
                spans.append((float(start), float(start) + float(ms) * 1e-3 + AFTERMATH))
    return spans


def _tracking(topics: dict[str, Any], t_start: float, t_end: float,
              stalls: Sequence[tuple[float, float]] = ()
              ) -> dict[str, tuple[float, float, float]]:
    """Per axis: (mean |e|, the bound on it, q90 |e|) of reference − measured [m/s²].

    The spans of ``stalls`` are left out: while the host holds the CPUs the plant
    runs on (it catches up in its 1 ms steps) and the controller does not.
    """
    t_ref, ref = series(topics['/mca/accel_ref'], 'accel.linear.x', 'accel.linear.y')
    t_meas, meas = series(topics['/wmds/imu'], 'linear_acceleration.x',
                          'linear_acceleration.y')
    keep = (t_ref >= t_start) & (t_ref <= t_end)
    span = keep.sum()
    for a, b in stalls:
        keep &= (t_ref < a) | (t_ref > b)
    assert keep.sum() > 0.5 * span, f'host stalls {stalls} cover most of the manoeuvre'
    t_ref, ref = t_ref[keep], ref[keep]
    out = {}
    for k, axis in enumerate('xy'):
        measured = np.interp(t_ref, t_meas, meas[:, k])
        error = np.abs(ref[:, k] - measured)
        window = t_ref[-1] - t_ref[0]
        jumps = _step_count(t_ref, ref[:, k], 1.0)
        bound = jumps * TAU_LOOP / window + NOISE
        out[axis] = (float(error.mean()), float(bound), float(np.quantile(error, 0.9)))
    return out


def test_t_junction_ends_without_a_trip(t_junction: dict[str, Any]) -> None:
    assert t_junction['code'] == 0, t_junction['output']
    assert 'session ended without a trip' in t_junction['output']
    states = [m.status[0].message for _, m in t_junction['topics']['/safety/state']
              if m.status]
    armed = [i for i, s in enumerate(states) if 'ARMED' in s.upper().split()]
    assert armed, 'the watchdog was never ARMED'


def test_t_junction_bag_holds_every_topic(t_junction: dict[str, Any]) -> None:
    topics = t_junction['topics']
    missing = [t for t in CONTRACT_TOPICS if not topics.get(t)]
    assert not missing, f'topics missing from the bag: {missing}'
    heartbeats = {m.frame_id for _, m in topics['/wmds/heartbeat']}
    assert heartbeats >= {'vehicle_input', 'mca', 'motion_control', 'can_bridge', 'watchdog',
                          'plant', 'recorder'}


def test_t_junction_arms_and_the_relay_holds_during_the_manoeuvre(
        t_junction: dict[str, Any]) -> None:
    topics = t_junction['topics']
    relay = [(t, m.data) for t, m in topics['/safety/relay_closed']]
    stop = [(t, m.data) for t, m in topics['/safety/stop']]
    assert any(v for _, v in relay), 'the relay never closed'
    assert any(not v for _, v in stop), '/safety/stop never went false (never armed)'
    t_done = min(t for t, m in topics['/vehicle/done'] if m.data)
    closed_at = min(t for t, v in relay if v)
    opened = [t for t, v in relay if not v and t > closed_at]
    assert not opened or min(opened) > t_done, 'the relay opened before the manoeuvre ended'


def test_t_junction_base_moves_as_demanded_and_returns(t_junction: dict[str, Any],
                                                       tmp_path: Path) -> None:
    topics = t_junction['topics']
    t, xy = _odom(topics)
    distance = np.hypot(xy[:, 0], xy[:, 1])
    # Offline reference: the same manoeuvre through the MCA and the ideal integration
    # of its output (wmds analyze, no plant), over the same span.
    out = tmp_path / 'analyze.json'
    code, output = run_wmds(['analyze', '--maneuver', 't_junction', '--scaling',
                             T_JUNCTION_SCALING, '--duration', str(T_JUNCTION_DURATION),
                             '--json', str(out)], graph_env(0), timeout=300.0)
    assert code == 0, output
    offline = json.loads(out.read_text())
    peak = float(distance.max())
    assert 0.5 * offline['displacement_max_m'] <= peak <= 2.0 * offline['displacement_max_m'], (
        f'peak displacement {peak:.2f} m, offline analysis '
        f'{offline["displacement_max_m"]:.2f} m')
    # Braking first: the base accelerates backwards, so it moves to -x before anything else.
    first = np.argmax(distance > 0.2)
    assert xy[first, 0] < 0.0, f'first move to {xy[first]}: braking should push the base to -x'
    # Washout: back towards the origin at the end of the session.
    assert distance[-1] < 0.5 * peak, (
        f'final distance {distance[-1]:.2f} m, peak {peak:.2f} m: no return towards the origin')


def test_t_junction_measured_accelerations_follow_the_reference(
        t_junction: dict[str, Any]) -> None:
    topics = t_junction['topics']
    start, end = _manoeuvre_span(topics)
    stalls = _host_stalls(t_junction['output'])
    for axis, (mean, bound, q90) in _tracking(topics, start, end, stalls).items():
        assert mean <= bound, (f'a_{axis}: mean |a_ref - a| = {mean:.3f} m/s² over the '
                               f'manoeuvre, bound from the PI time constant {bound:.3f} m/s² '
                               f'(q90 {q90:.3f} m/s²; host stalls left out: {stalls})')


def test_t_junction_shutdown_locks_inverters_and_opens_the_relay_before_the_plant_stops(
        t_junction: dict[str, Any]) -> None:
    topics = t_junction['topics']
    plant_end = max(t for t, _ in topics['/wmds/odom'])
    relay_open = [t for t, m in topics['/safety/relay_closed'] if not m.data]
    assert relay_open and max(relay_open) < plant_end, 'relay not open before the plant stopped'
    assert topics['/safety/relay_closed'][-1][1].data is False
    assert topics['/safety/stop'][-1][1].data is True
    last = topics['/drive/status'][-1][1]
    enabled = {s.name: {kv.key: kv.value for kv in s.values}.get('enabled')
               for s in last.status}
    assert enabled and all(str(v).lower() in ('false', '0') for v in enabled.values()), (
        f'inverters still enabled in the last /drive/status: {enabled}')
    assert max(t for t, _ in topics['/drive/status']) <= plant_end + 1.0


@pytest.fixture(scope='module')
def eight_track(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    tmp = tmp_path_factory.mktemp('eight_track')
    fence = '[-150.0,-150.0,150.0,-150.0,150.0,150.0,-150.0,150.0]'
    yield _session(tmp, '--maneuver', 'eight_track', '--setup', 'dynCLC',
                   '--param', f'watchdog:workspace_polygon:={fence}',
                   factor=LONG_SESSION_TIMEOUT_FACTOR)


def test_eight_track_through_the_whole_graph(eight_track: dict[str, Any]) -> None:
    assert eight_track['code'] == 0, eight_track['output']
    topics = eight_track['topics']
    t, xy = _odom(topics)
    _, v = series(topics['/wmds/odom'], 'twist.twist.linear.x', 'twist.twist.linear.y')
    speed = np.hypot(v[:, 0], v[:, 1])
    _, yaw_rate = series(topics['/wmds/odom'], 'twist.twist.angular.z')
    cruising = speed > 0.9 * 12.2
    assert cruising.mean() > 0.5, f'the base cruised at 12.2 m/s only {cruising.mean():.0%}'
    # On the circles: |ψ̇| = v/R with R = 25 m.
    circle = cruising & (np.abs(yaw_rate[:, 0]) > 0.3)
    assert np.median(np.abs(yaw_rate[circle, 0])) == pytest.approx(12.2 / 25.0, rel=0.1)
    # Both turning directions: a figure eight, two loops.
    assert (yaw_rate[circle, 0] > 0).any() and (yaw_rate[circle, 0] < 0).any()
    extent = np.ptp(xy, axis=0)
    assert max(extent) == pytest.approx(4 * 25.0, rel=0.25), f'extent {extent} m'
    start, end = _manoeuvre_span(topics)
    stalls = _host_stalls(eight_track['output'])
    for axis, (mean, bound, q90) in _tracking(topics, start, end, stalls).items():
        assert mean <= bound, (f'a_{axis}: mean |a_ref - a| = {mean:.3f} m/s², bound '
                               f'{bound:.3f} m/s² (q90 {q90:.3f} m/s²; host stalls left '
                               f'out: {stalls})')
