"""The detectors (pure, time passed in)."""

import math

import pytest
from wmds_safety.core import geofence as gf
from wmds_safety.core import supervision as sv
from wmds_safety.core.state_machine import SafetyState, TripCause

SQUARE = [-10.0, -10.0, 10.0, -10.0, 10.0, 10.0, -10.0, 10.0]


def causes(trips: list) -> list[tuple[TripCause, str]]:
    return [(t.cause, t.node) for t in trips]


# ---------------------------------------------------------------- heartbeats

def test_missing_then_fresh_then_lost() -> None:
    hb = sv.HeartbeatMonitor(['mca', 'plant'], timeout=0.05)
    found = hb.evaluate(0.0)
    assert causes(found) == [(TripCause.HEARTBEAT_LOST, 'mca'), (TripCause.HEARTBEAT_LOST,
                                                                 'plant')]
    assert all('missing' in t.detail for t in found)
    for k in range(10):
        hb.on_beat('mca', 0.01 * k, 100.0 + 0.01 * k, 0.001)
        hb.on_beat('plant', 0.01 * k, 100.0 + 0.01 * k, 0.001)
    assert hb.evaluate(0.1) == []
    hb.on_beat('plant', 0.12, 100.12, 0.001)
    [lost] = hb.evaluate(0.16)  # mca last at 0.09: 0.07 s > 0.05 s
    assert (lost.cause, lost.node) == (TripCause.HEARTBEAT_LOST, 'mca')
    assert '0.070 s > heartbeat_timeout 0.05 s' in lost.detail
    assert hb.ages(0.16) == pytest.approx({'mca': 0.07, 'plant': 0.04})


def test_the_deadline_detector_counts_a_late_arrival_between_evaluations() -> None:
    hb = sv.HeartbeatMonitor(['mca'], timeout=0.05)
    hb.on_beat('mca', 0.0, 1.0, 0.0)
    hb.on_beat('mca', 0.08, 1.08, 0.0)  # 80 ms gap, but fresh again at evaluation
    [late] = hb.evaluate(0.09)
    assert 'late heartbeat: 0.080 s' in late.detail and hb.late_count('mca') == 1
    assert hb.evaluate(0.10) == []  # reported once


def test_the_vanished_detector_needs_the_graph() -> None:
    hb = sv.HeartbeatMonitor(['mca'], timeout=0.05)
    hb.set_graph(['mca', 'watchdog'])
    hb.on_beat('mca', 0.0, 1.0, 0.0)
    assert hb.evaluate(0.01) == []
    hb.set_graph(['watchdog'])
    hb.on_beat('mca', 0.02, 1.02, 0.0)  # even a last beat in flight does not hide it
    [gone] = hb.evaluate(0.03)
    assert 'vanished' in gone.detail and gone.node == 'mca'


def test_a_node_never_seen_in_the_graph_is_not_vanished() -> None:
    hb = sv.HeartbeatMonitor(['mca'], timeout=0.05)
    hb.set_graph(['test_probe'])
    hb.on_beat('mca', 0.0, 1.0, 0.0)
    assert hb.evaluate(0.01) == []


def test_stale_and_backward_stamps() -> None:
    hb = sv.HeartbeatMonitor(['mca'], timeout=0.05)
    hb.on_beat('mca', 0.0, 10.0, 0.2)
    [stale] = hb.evaluate(0.001)
    assert 'stale heartbeat stamp: 0.200 s old' in stale.detail
    hb.on_beat('mca', 0.01, 9.0, 0.0)
    [back] = hb.evaluate(0.011)
    assert 'went back' in back.detail


def test_non_finite_stamp_is_invalid_input() -> None:
    hb = sv.HeartbeatMonitor(['mca'], timeout=0.05)
    hb.on_beat('mca', 0.0, 1.0, 0.0)
    hb.on_beat('mca', 0.01, math.nan, math.nan)
    assert (TripCause.INVALID_INPUT, 'mca') in causes(hb.evaluate(0.011))


def test_unexpected_nodes_are_ignored() -> None:
    hb = sv.HeartbeatMonitor(['mca'], timeout=0.05)
    hb.on_beat('mca', 0.0, 1.0, 0.0)
    hb.on_beat('stranger', 0.0, 1.0, 5.0)
    assert hb.evaluate(0.01) == []


def test_heartbeat_timeout_must_be_positive() -> None:
    with pytest.raises(ValueError, match='heartbeat_timeout'):
        sv.HeartbeatMonitor(['mca'], 0.0)


# ---------------------------------------------------------------- diagnostics, drive status

def test_diagnostics_error_trips_and_a_short_error_is_not_missed() -> None:
    d = sv.DiagnosticsMonitor('watchdog')
    d.on_status('mca', sv.LEVEL_OK, 'OK', 0.0)
    d.on_status('watchdog', sv.LEVEL_ERROR, 'own status', 0.0)
    assert d.evaluate(0.0) == []
    d.on_status('mca', sv.LEVEL_ERROR, 'vehicle/imu: linear_acceleration.x = nan m/s²', 0.1)
    d.on_status('mca', sv.LEVEL_OK, 'OK', 0.11)
    [err] = d.evaluate(0.12)
    assert (err.cause, err.node) == (TripCause.DIAGNOSTICS_ERROR, 'mca')
    assert 'nan' in err.detail
    assert d.evaluate(0.13) == []


def test_warn_and_stale_on_diagnostics_do_not_trip() -> None:
    d = sv.DiagnosticsMonitor('watchdog')
    d.on_status('recorder', sv.LEVEL_WARN, 'disk slow', 0.0)
    d.on_status('plant', sv.LEVEL_STALE, 'no input yet', 0.0)
    assert d.evaluate(0.0) == []


def test_drive_status_required_count_error_silence() -> None:
    ds = sv.DriveStatusMonitor(timeout=0.5, expected_count=2, required=True)
    assert causes(ds.evaluate(0.0)) == [(TripCause.MISSING_STATUS, '/drive/status')]
    ds.on_status('traction_1', sv.LEVEL_OK, 'OK', 0.0)
    assert '1 inverter statuses, expected 2' in ds.evaluate(0.0)[0].detail
    ds.on_status('traction_2', sv.LEVEL_OK, 'OK', 0.0)
    assert ds.evaluate(0.1) == []
    ds.on_status('traction_2', sv.LEVEL_ERROR, 'error bits: 9 peak current', 0.2)
    assert causes(ds.evaluate(0.2)) == [(TripCause.INVERTER_FAULT, 'traction_2')]
    ds.on_status('traction_2', sv.LEVEL_STALE, 'no frame for 0.2 s', 0.3)
    [silent] = ds.evaluate(0.3)
    assert 'silent' in silent.detail
    ds.on_status('traction_2', sv.LEVEL_OK, 'OK', 0.4)
    [gone] = ds.evaluate(0.61)  # traction_1 last at 0.0
    assert (gone.cause, gone.node) == (TripCause.MISSING_STATUS, 'traction_1')


def test_drive_status_not_required_without_the_bridge() -> None:
    assert sv.DriveStatusMonitor(0.5, 6, required=False).evaluate(0.0) == []


# ---------------------------------------------------------------- odometry

def _odom(t: float, x: float = 0.0, vx: float = 0.0, stamp: float | None = None,
          delay: float = 0.001, yaw: float = 0.0, yaw_rate: float = 0.0) -> sv.OdomSample:
    return sv.OdomSample(t=t, stamp=100.0 + t if stamp is None else stamp, delay=delay, x=x,
                         y=0.0, yaw=yaw, vx=vx, vy=0.0, yaw_rate=yaw_rate)


def _odom_monitor() -> sv.OdomMonitor:
    fence = gf.Geofence.from_flat(SQUARE, a_stop=6.5, t_latency=0.1, margin=0.5)
    return sv.OdomMonitor(fence, timeout=0.1, max_speed=5.0, standstill_speed=0.05,
                          standstill_yaw_rate=0.05)


def test_odom_missing_fresh_stale() -> None:
    om = _odom_monitor()
    assert causes(om.evaluate(0.0)) == [(TripCause.MISSING_STATUS, '/wmds/odom')]
    om.on_odom(_odom(0.0))
    assert om.evaluate(0.05) == [] and om.standstill(0.05)
    [stale] = om.evaluate(0.15)
    assert stale.cause is TripCause.STALE_STATE and not om.standstill(0.15)
    assert 'odom_timeout' in om.motion(0.15)


def test_odom_stale_by_stamp() -> None:
    om = _odom_monitor()
    om.on_odom(_odom(0.0, delay=0.5))
    assert 'stamp 0.500 s old' in om.evaluate(0.01)[0].detail


def test_nan_odom_is_refused_and_reported() -> None:
    om = _odom_monitor()
    om.on_odom(_odom(0.0))
    om.on_odom(_odom(0.01, x=math.nan))
    [bad] = om.evaluate(0.02)
    assert bad.cause is TripCause.INVALID_INPUT and 'not finite' in bad.detail
    assert om.last is not None and om.last.x == 0.0  # the last good sample stays


def test_out_of_order_odom_is_refused() -> None:
    om = _odom_monitor()
    om.on_odom(_odom(0.0, stamp=5.0))
    om.on_odom(_odom(0.01, stamp=4.9, x=3.0))
    assert causes(om.evaluate(0.02)) == [(TripCause.INVALID_INPUT, '/wmds/odom')]
    assert om.last.x == 0.0


def test_over_speed_and_geofence() -> None:
    om = _odom_monitor()
    om.on_odom(_odom(0.0, vx=6.0))
    found = om.evaluate(0.0)
    assert (TripCause.OVER_SPEED, '/wmds/odom') in causes(found)
    om = _odom_monitor()
    om.on_odom(_odom(0.0, x=6.0, vx=4.0, yaw=0.0))  # stop at 6 + 0.4 + 1.23 < 9.5: inside
    assert om.evaluate(0.0) == []
    om.on_odom(_odom(0.01, x=8.0, vx=4.0))  # stop at 9.63: within the 0.5 m margin
    [fence] = om.evaluate(0.01)
    assert fence.cause is TripCause.GEOFENCE and 'predicted stop' in fence.detail
    assert om.last_fence is not None and om.last_fence.clearance < 0.0


def test_velocity_is_rotated_into_odom() -> None:
    om = _odom_monitor()
    # heading +y (yaw 90°) at 4 m/s body-forward from y = 8: stops within the margin of y = 10
    om.on_odom(sv.OdomSample(0.0, 100.0, 0.0, 0.0, 8.0, math.pi / 2, 4.0, 0.0, 0.0))
    assert [t.cause for t in om.evaluate(0.0)] == [TripCause.GEOFENCE]


def test_standstill_needs_low_speed_and_yaw_rate() -> None:
    om = _odom_monitor()
    om.on_odom(_odom(0.0, vx=0.2))
    assert 'speed 0.200 m/s' in om.motion(0.0)
    om.on_odom(_odom(0.01, yaw_rate=0.3))
    assert 'yaw rate' in om.motion(0.01)
    om.on_odom(_odom(0.02))
    assert om.motion(0.02) == ''


# ---------------------------------------------------------------- relay, loop

def test_relay_status_missing_estop_and_mismatch() -> None:
    r = sv.RelayMonitor(has_feedback=True, status_timeout=0.1, feedback_grace=0.3)
    assert causes(r.evaluate(0.0, SafetyState.DISARMED, 0.0)) == [
        (TripCause.MISSING_STATUS, 'relay module')]
    r.on_status(False, False, 0.0)
    assert r.evaluate(0.05, SafetyState.DISARMED, 0.0) == []
    # armed at 1.0: open is fine during the grace, a mismatch after it
    r.on_status(False, False, 1.2)
    assert r.evaluate(1.2, SafetyState.ARMED, 1.0) == []
    r.on_status(False, False, 1.35)
    [mismatch] = r.evaluate(1.35, SafetyState.ARMED, 1.0)
    assert mismatch.cause is TripCause.RELAY_MISMATCH and 'not closed within' in mismatch.detail
    # armed at 3.0 and closed: an opening is a mismatch at once, grace or not
    r.on_status(True, False, 3.1)
    assert r.evaluate(3.1, SafetyState.ARMED, 3.0) == []
    r.on_status(False, False, 3.12)
    [opened] = r.evaluate(3.12, SafetyState.ARMED, 3.0)
    assert 'it was closed' in opened.detail
    r.on_status(True, True, 1.4)
    found = r.evaluate(1.4, SafetyState.ARMED, 1.0)
    assert found[0].cause is TripCause.EMERGENCY_STOP
    r.on_status(True, False, 2.0)
    [closed] = r.evaluate(2.0, SafetyState.TRIPPED, 1.5)
    assert 'closed while TRIPPED' in closed.detail


def test_a_short_estop_press_is_not_missed() -> None:
    r = sv.RelayMonitor(has_feedback=True, status_timeout=0.1, feedback_grace=0.3)
    r.on_status(True, True, 0.0)
    r.on_status(True, False, 0.02)
    found = r.evaluate(0.03, SafetyState.ARMED, -1.0)
    assert TripCause.EMERGENCY_STOP in [t.cause for t in found]


def test_malformed_status_is_a_relay_fault() -> None:
    r = sv.RelayMonitor(has_feedback=True, status_timeout=0.1, feedback_grace=0.3)
    r.on_status(False, False, 0.0)
    r.on_malformed('relay status DLC = 3, must be 2', 0.01)
    assert causes(r.evaluate(0.01, SafetyState.DISARMED, 0.0)) == [
        (TripCause.RELAY_FAULT, 'relay module')]


def test_no_feedback_driver_checks_no_status() -> None:
    r = sv.RelayMonitor(has_feedback=False, status_timeout=0.1, feedback_grace=0.3)
    assert r.evaluate(10.0, SafetyState.ARMED, 0.0) == []


def test_loop_overrun() -> None:
    lm = sv.LoopMonitor(limit=0.025)
    for k in range(5):
        lm.on_tick(0.01 * k)
    assert lm.evaluate(0.04) == []
    assert lm.on_tick(0.08) == pytest.approx(0.04)
    [over] = lm.evaluate(0.08)
    assert over.cause is TripCause.LOOP_OVERRUN and lm.overruns == 1
    assert lm.worst == pytest.approx(0.04)


# ---------------------------------------------------------------- the supervisor

def _config(**kw: object) -> sv.SupervisionConfig:
    base: dict[str, object] = {
        'expected_nodes': ('mca',), 'heartbeat_timeout': 0.05, 'odom_timeout': 0.1,
        'max_speed': 5.0, 'standstill_speed': 0.05, 'standstill_yaw_rate': 0.05,
        'drive_status_timeout': 0.5, 'expected_inverters': 0, 'require_drive_status': False,
        'relay_feedback': True, 'relay_status_timeout': 0.1, 'relay_feedback_grace': 0.3,
        'loop_overrun': 0.025}
    base.update(kw)
    return sv.SupervisionConfig(**base)


def test_supervisor_green_and_readiness() -> None:
    s = sv.Supervisor(_config(), gf.Geofence.from_flat(SQUARE, 6.5, 0.1, 0.5))
    first = s.evaluate(0.0, SafetyState.DISARMED, 0.0)
    assert {t.cause for t in first} == {TripCause.MISSING_STATUS, TripCause.HEARTBEAT_LOST}
    ready = s.readiness(first, 0.0)
    assert ready.problems and not ready.standstill
    s.heartbeats.on_beat('mca', 0.01, 1.0, 0.0)
    s.odom.on_odom(_odom(0.01))
    s.relay.on_status(False, False, 0.01)
    s.loop.on_tick(0.01)
    found = s.evaluate(0.02, SafetyState.DISARMED, 0.0)
    assert found == []
    assert s.readiness(found, 0.02).problems == () and s.readiness(found, 0.02).standstill


def test_supervisor_puts_the_emergency_stop_first() -> None:
    s = sv.Supervisor(_config(), gf.Geofence.from_flat(SQUARE, 6.5, 0.1, 0.5))
    s.relay.on_status(False, True, 0.0)
    found = s.evaluate(0.0, SafetyState.ARMED, 0.0)
    assert found[0].cause is TripCause.EMERGENCY_STOP
