"""vehicle_input and mca as real processes over DDS, observed by a probe in the test."""

from __future__ import annotations

import math
from pathlib import Path
import signal
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from wmds_common.msgs import seconds_stamp, stamp_seconds, yaw_quaternion
from wmds_common.process import NodeProcess
from wmds_common.testing import Probe
import wmds_common.topics as topics
from wmds_mca.core.maneuvers import study_tuning
from wmds_mca.core.mca import BaseState, earth_to_ds, Mca, McaParams

pytestmark = pytest.mark.graph

#: Deep reader queues: the probe must not lose samples while the test thread works.
DEEP = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
ERROR = 2


def start(package_exe: str, profile: str, env: dict[str, str], **overrides: Any
          ) -> NodeProcess:
    return NodeProcess('wmds_mca', package_exe, [profile], overrides, env=env).start()


def publish_odom(pub: Any, probe: Probe, x: float = 0.0, y: float = 0.0, yaw: float = 0.0,
                 vx: float = 0.0, vy: float = 0.0, yaw_rate: float = 0.0) -> None:
    msg = Odometry()
    msg.header.stamp = probe.node.get_clock().now().to_msg()
    msg.header.frame_id = topics.FRAME_ODOM
    msg.child_frame_id = topics.FRAME_BASE
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation = yaw_quaternion(yaw)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = vx, vy
    msg.twist.twist.angular.z = yaw_rate
    pub.publish(msg)


def imu_msg(stamp: float, a_x: float = 0.0, a_y: float = 0.0, yaw_rate: float = 0.0) -> Imu:
    msg = Imu()
    msg.header.stamp = seconds_stamp(stamp)
    msg.header.frame_id = topics.FRAME_VEHICLE
    msg.orientation_covariance[0] = -1.0
    msg.linear_acceleration.x, msg.linear_acceleration.y = a_x, a_y
    msg.angular_velocity.z = yaw_rate
    return msg


def statuses(probe: Probe, node: str) -> list[Any]:
    return [s for m in probe.messages(topics.DIAGNOSTICS) for s in m.status if s.name == node]


def wait_status(probe: Probe, node: str, level: int, text: str, timeout: float = 20.0) -> Any:
    return probe.wait_for(lambda: [s for s in statuses(probe, node)
                                   if s.level[0] == level and text in s.message], timeout)


def core_params(profile: str, **overrides: Any) -> McaParams:
    from wmds_common.core.profiles import load_profile
    values = load_profile(profile).for_node('mca')
    values.update(overrides)
    return McaParams.from_params(values)


def test_chain_propagates_stamps_and_equals_the_pure_core(probe: Probe, graph_env: dict,
                                                          profile_path: str) -> None:
    imu = probe.subscribe(topics.VEHICLE_IMU, Imu, DEEP)
    accel = probe.subscribe(topics.ACCEL_REF, AccelStamped, DEEP)
    tilt = probe.subscribe(topics.TILT, Vector3Stamped, DEEP)
    done = probe.subscribe(topics.VEHICLE_DONE, Bool, topics.LATCHED_QOS)
    odom = probe.publisher(topics.ODOM, Odometry)
    probe.node.create_timer(0.02, lambda: publish_odom(odom, probe))   # base at rest
    overrides = {'input_max_age': 5.0}      # a loaded test host must not drop samples here
    mca = start('mca', profile_path, graph_env, **overrides)
    vin = start('vehicle_input', profile_path, graph_env, maneuver='t_junction_6',
                autostart=False)
    try:
        assert probe.wait_for(lambda: len(accel) > 50, 30.0), 'the chain does not run'
        # the probe's own reader of /vehicle/imu may match seconds after the mca's: the
        # manoeuvre starts once the probe sees the inputs too (it compares from rest)
        assert probe.wait_for(lambda: len(imu) > 50, 30.0), 'the probe sees no /vehicle/imu'
        reply = probe.call(Trigger, '/vehicle_input/start', timeout=20.0)
        assert reply.success, reply.message
        assert probe.wait_for(lambda: any(m.data for m in list(done)), 30.0)
        time.sleep(0.5)
    finally:
        assert vin.stop() == 0 and mca.stop() == 0
    inputs = sorted(imu, key=lambda m: stamp_seconds(m.header.stamp))
    outputs = {stamp_seconds(m.header.stamp): m for m in list(accel)}
    tilts = {stamp_seconds(m.header.stamp): m for m in list(tilt)}
    by_stamp = {stamp_seconds(m.header.stamp): m for m in inputs}
    moving = [stamp_seconds(m.header.stamp) for m in inputs
              if (m.linear_acceleration.x, m.linear_acceleration.y, m.angular_velocity.z)
              != (0.0, 0.0, 0.0)]
    assert len(moving) > 700, 'the manoeuvre did not reach the probe'
    # every output of the manoeuvre and after carries the stamp of an input. The probe
    # may have joined the stream late, or (time-shared, beside real-time nodes) lost a
    # few samples while the base was still at rest; a clean-clone run lost five, 65 ms
    # before the start. The comparison starts after the last of those, still at rest,
    # where the core's fresh state equals the node's (zero inputs from rest keep every
    # filter at zero); an output of the manoeuvre itself with an unseen stamp fails.
    unknown = [t for t in outputs if t not in by_stamp]
    begin = max(unknown, default=-math.inf)
    assert begin < moving[0], f'outputs with stamps not seen on /vehicle/imu: {unknown}'
    assert sum(m.linear_acceleration.x < -5.99 for m in inputs) > 150   # the braking phase
    # the pure core on the same accepted samples, from rest
    core = Mca(core_params(profile_path, **overrides))
    worst = 0.0
    compared = moved = 0
    for msg in inputs:
        t = stamp_seconds(msg.header.stamp)
        if t <= begin or t not in outputs:
            continue
        out = core.step(msg.linear_acceleration.x, msg.linear_acceleration.y,
                        msg.angular_velocity.z, BaseState())
        node_out = outputs[t].accel
        worst = max(worst, abs(node_out.linear.x - out.accel_x),
                    abs(node_out.linear.y - out.accel_y), abs(node_out.angular.z - out.yaw_accel),
                    abs(tilts[t].vector.x - out.roll), abs(tilts[t].vector.y - out.pitch))
        compared += 1
        moved += abs(out.tilt_x) > 0.1
    assert compared > 800 and worst < 1e-9
    assert moved > 100          # the comparison covered a real tilt


def test_washout_brings_the_base_back_with_a_test_local_double_integrator(
        probe: Probe, graph_env: dict, profile_path: str) -> None:
    dt = 1.0 / 200.0
    state = {'x': 0.0, 'y': 0.0, 'yaw': 0.0, 'r': 0.0, 'vx': 0.0, 'vy': 0.0}
    track: list[tuple[float, float]] = []
    odom = probe.publisher(topics.ODOM, Odometry)

    def send() -> None:
        vx, vy = earth_to_ds(state['vx'], state['vy'], state['yaw'])
        publish_odom(odom, probe, state['x'], state['y'], state['yaw'], vx, vy, state['r'])

    def integrate(msg: AccelStamped) -> None:
        a = msg.accel
        state['r'] += a.angular.z * dt
        state['yaw'] += state['r'] * dt
        c, s = math.cos(state['yaw']), math.sin(state['yaw'])
        state['vx'] += (c * a.linear.x - s * a.linear.y) * dt
        state['vy'] += (s * a.linear.x + c * a.linear.y) * dt
        state['x'] += state['vx'] * dt
        state['y'] += state['vy'] * dt
        track.append((time.monotonic(), math.hypot(state['x'], state['y'])))
        send()

    probe.node.create_subscription(AccelStamped, topics.ACCEL_REF, integrate, DEEP)
    probe.node.create_timer(0.02, send)
    done = probe.subscribe(topics.VEHICLE_DONE, Bool, topics.LATCHED_QOS)
    d, T = study_tuning('t_junction_6', 1.0)
    mca = start('mca', profile_path, graph_env, lp_damping=d, lp_time_constant=T,
                input_max_age=5.0)      # a loaded test host must not drop samples here
    vin = start('vehicle_input', profile_path, graph_env, maneuver='t_junction_6',
                autostart=False)
    try:
        assert probe.wait_for(lambda: len(track) > 50, 30.0), 'the chain does not run'
        assert probe.call(Trigger, '/vehicle_input/start', timeout=20.0).success
        assert probe.wait_for(lambda: any(m.data for m in list(done)), 30.0)
        n_end = len(track)
        # 20 s of washout in sample time (one /mca/accel_ref per 5 ms sample)
        assert probe.wait_for(lambda: len(track) > n_end + 4000, 90.0)
    finally:
        assert vin.stop() == 0 and mca.stop() == 0
    distances = [r for _, r in track]
    peak = max(distances)
    print(f'base: peak distance {peak:.1f} m, {distances[-1]:.1f} m 20 s after the end')
    assert peak > 20.0                                  # the T-junction moved the base
    assert distances[-1] < 0.5 * peak                   # and the washout brings it back
    tail = distances[-1000:]                            # the last 5 s
    assert tail[-1] < tail[0]                           # still approaching the origin


BAD_INPUTS = [
    ({'a_x': math.nan}, 'linear_acceleration.x = nan'),
    ({'yaw_rate': math.inf}, 'angular_velocity.z (yaw rate) = inf'),
    ({'a_y': 31.0}, 'linear_acceleration.y = 31 m/s², must be within ±30'),
    ({'yaw_rate': -3.5}, 'yaw rate) = -3.5 rad/s, must be within ±3'),
    ({'age': 0.5}, 'ms old, must be at most 100 ms'),
    ({'age': -0.5}, 'in the future'),
    ({'backwards': True}, 'time must not go backwards'),
    ({'truncate': True}, 'cannot decode Imu'),       # the node decodes the CDR bytes itself
]


def test_bad_input_is_dropped_with_an_error_naming_the_cause(
        probe: Probe, graph_env: dict, profile_path: str) -> None:
    accel = probe.subscribe(topics.ACCEL_REF, AccelStamped, DEEP)
    tilt = probe.subscribe(topics.TILT, Vector3Stamped, DEEP)
    probe.subscribe(topics.DIAGNOSTICS, DiagnosticArray, DEEP)
    odom = probe.publisher(topics.ODOM, Odometry)
    probe.node.create_timer(0.02, lambda: publish_odom(odom, probe))
    imu = probe.publisher(topics.VEHICLE_IMU, Imu)
    mca = start('mca', profile_path, graph_env)
    bad_stamps = []
    try:
        assert probe.wait_for(lambda: imu.get_subscription_count() > 0, 30.0)
        assert probe.wait_for(lambda: statuses(probe, 'mca'), 30.0)

        good_stamps: list[float] = []

        def accepted(t: float) -> bool:
            return any(stamp_seconds(m.header.stamp) == t for m in accel)

        def good() -> float:
            """Publish fresh good samples until one passes (a late delivery makes one old)."""
            for _ in range(5):
                t = probe.now()
                imu.publish(imu_msg(t, 1.0, -1.0, 0.1))
                good_stamps.append(t)
                if probe.wait_for(lambda t=t: accepted(t), 2.0):
                    return t
            raise AssertionError(f'none of 5 good samples passed: {statuses(probe, "mca")}')

        good()
        for fields, text in BAD_INPUTS:
            # A sample delivered more than input_max_age late is dropped as old, rightly,
            # before any other check: one CI run's backwards sample came 219 ms late.
            # That cause, and only it, allows another attempt.
            for attempt in range(3):
                last = good()
                time.sleep(0.05)
                stamp = probe.now() - fields.get('age', 0.0)
                if fields.get('backwards'):
                    stamp = last - 0.01
                values = {k: v for k, v in fields.items() if k in ('a_x', 'a_y', 'yaw_rate')}
                seen_before = len(statuses(probe, 'mca'))
                msg = imu_msg(stamp, **values)
                imu.publish(serialize_message(msg)[:60] if fields.get('truncate') else msg)
                bad_stamps.append(stamp)
                found = probe.wait_for(
                    lambda n=seen_before, text=text: [
                        s for s in statuses(probe, 'mca')[n:]
                        if s.level[0] == ERROR and text in s.message],
                    5.0 if attempt < 2 else 20.0)
                if found:
                    break
                seen = [s.message for s in statuses(probe, 'mca')[seen_before:]]
                assert any('ms old, must be at most' in m for m in seen), (
                    f'no ERROR naming {text!r}, and none saying the sample came late: {seen}')
            seen = [s.message for s in statuses(probe, 'mca')]
            assert found, f'no ERROR naming {text!r} in 3 attempts: {seen}'
            assert 'sample dropped' in found[0].message
        good()                                           # and the chain goes on
    finally:
        assert mca.stop() == 0
    published = [stamp_seconds(m.header.stamp) for m in accel]
    assert not set(published) & {stamp_seconds(seconds_stamp(s)) for s in bad_stamps}
    values = [v for m in accel for v in (m.accel.linear.x, m.accel.linear.y, m.accel.angular.z)]
    values += [v for m in tilt for v in (m.vector.x, m.vector.y)]
    assert values and all(math.isfinite(v) for v in values)
    # Every bad sample and every good one that came too late, counted, none more.
    late_good = len(set(good_stamps) - set(published))
    expected = str(len(bad_stamps) + late_good)
    counts = [kv.value for s in statuses(probe, 'mca') for kv in s.values
              if kv.key == 'dropped_inputs']
    assert expected in counts, f'dropped_inputs {counts[-3:]}, expected {expected}'


def test_missing_odom_is_an_error_except_in_bypass(probe: Probe, graph_env: dict,
                                                   profile_path: str) -> None:
    accel = probe.subscribe(topics.ACCEL_REF, AccelStamped, DEEP)
    probe.subscribe(topics.DIAGNOSTICS, DiagnosticArray, DEEP)
    imu = probe.publisher(topics.VEHICLE_IMU, Imu)
    probe.node.create_timer(0.01, lambda: imu.publish(imu_msg(probe.now(), 2.0, 1.0)))
    mca = start('mca', profile_path, graph_env)
    try:
        assert wait_status(probe, 'mca', ERROR, 'no /wmds/odom received'), 'no odom ERROR'
        odom = probe.publisher(topics.ODOM, Odometry)
        whole = Odometry()
        timer = probe.node.create_timer(0.02, lambda: odom.publish(
            serialize_message(whole)[:100]))            # bytes that do not decode
        assert wait_status(probe, 'mca', ERROR, '/wmds/odom: cannot decode Odometry'), \
            'no ERROR for undecodable /wmds/odom'
        probe.node.destroy_timer(timer)
        timer = probe.node.create_timer(0.02, lambda: publish_odom(odom, probe))
        assert probe.wait_for(lambda: 'odom' not in statuses(probe, 'mca')[-1].message, 20.0)
        probe.node.destroy_timer(timer)                  # odom stops: ERROR again
        assert wait_status(probe, 'mca', ERROR, '/wmds/odom older than 100 ms (odom_timeout)')
    finally:
        assert mca.stop() == 0
    time.sleep(0.5)                                      # the last statuses of that process
    probe.received[topics.DIAGNOSTICS].clear()
    accel.clear()
    mca = start('mca', profile_path, graph_env, bypass=True, scaling=0.5)
    try:
        assert probe.wait_for(lambda: len(accel) > 100, 30.0)
        seen = {s.message for s in statuses(probe, 'mca')}
        assert not [m for m in seen if 'odom' in m], f'bypass needs no odom: {seen}'
        last = list(accel)[-1].accel
        assert (last.linear.x, last.linear.y) == pytest.approx((1.0, 0.5))
    finally:
        assert mca.stop() == 0


def test_mpc_that_stays_degraded_is_an_error(probe: Probe, graph_env: dict,
                                             profile_path: str) -> None:
    """A base the plan cannot stop in time, held there: WARN first, ERROR after the timeout.

    The odometry says 10 m/s towards the wall 5 m away (the profile's 200 m hall) and
    never follows the plan, so every solve needs the braking margin's slack. Once the
    odometry is at rest in the centre the solves are clean and the ERROR goes.
    """
    probe.subscribe(topics.DIAGNOSTICS, DiagnosticArray, DEEP)
    imu = probe.publisher(topics.VEHICLE_IMU, Imu)
    odom = probe.publisher(topics.ODOM, Odometry)
    state = {'x': 95.0, 'vx': 10.0}
    probe.node.create_timer(0.01, lambda: imu.publish(imu_msg(probe.now())))
    probe.node.create_timer(0.01, lambda: publish_odom(odom, probe, x=state['x'],
                                                       vx=state['vx']))
    mca = start('mca', profile_path, graph_env, algorithm='mpc', mpc_degraded_timeout=0.5,
                input_max_age=5.0)
    try:
        # the WARN of the first solves (its status may be at ERROR for the odometry not
        # yet received), then the ERROR of the lasting slack
        assert probe.wait_for(lambda: [s for s in statuses(probe, 'mca')
                                       if 'MPC misses the braking margin' in s.message], 20.0)
        first_warn = next(i for i, s in enumerate(statuses(probe, 'mca'))
                          if 'MPC misses the braking margin' in s.message)
        error = wait_status(probe, 'mca', ERROR, 'mpc_degraded_timeout 0.5 s')
        assert error, 'a lasting slack is no ERROR'
        assert 'without a clean solve' in error[-1].message
        assert not [s for s in statuses(probe, 'mca')[:first_warn] if 'degraded' in s.message]
        state.update(x=0.0, vx=0.0)
        assert probe.wait_for(lambda: (statuses(probe, 'mca')[-1].level[0] != ERROR
                                       and 'degraded' not in statuses(probe, 'mca')[-1].message),
                              20.0), 'the ERROR stays after clean solves'
    finally:
        assert mca.stop() == 0


def wait_exit(proc: NodeProcess, timeout: float = 30.0) -> int:
    assert proc.proc is not None
    code = proc.proc.wait(timeout)
    proc.stop()
    return code


@pytest.mark.parametrize('overrides, words', [
    ({'lp_time_constant': 5.0}, ['lp_time_constant', '(5 s)²', 'stability condition [4]']),
    ({'lp_damping': -1.0}, ['lp_damping = -1.0', 'must be >= 0.01']),
    ({'tilt_convention': 'sae'}, ['tilt_convention', 'sae', 'must be one of']),
])
def test_mca_refuses_a_bad_parameter_set_with_exit_code_2(graph_env: dict, profile_path: str,
                                                          overrides: dict, words: list) -> None:
    proc = start('mca', profile_path, graph_env, **overrides)
    assert wait_exit(proc) == 2
    text = proc.output()
    assert 'configuration refused' in text and all(w in text for w in words), text
    assert 'Traceback' not in text


def test_mca_without_profile_names_the_missing_parameters(graph_env: dict) -> None:
    proc = NodeProcess('wmds_mca', 'mca', [], env=graph_env).start()
    assert wait_exit(proc) == 2
    assert 'lp_damping is not set' in proc.output()


def test_vehicle_input_refuses_a_bad_log_naming_the_line(graph_env: dict, profile_path: str,
                                                         tmp_path: Path) -> None:
    log = tmp_path / 'drive.csv'
    log.write_text('t,a_x,a_y,yaw_rate\n0.0,0,0,0\n0.01,0,nan,0\n')
    proc = start('vehicle_input', profile_path, graph_env, maneuver=f'csv:{log}')
    assert wait_exit(proc) == 2
    assert f'{log} line 3: a_y = nan, must be finite' in proc.output()
    proc = start('vehicle_input', profile_path, graph_env, maneuver='t_crossing')
    assert wait_exit(proc) == 2
    assert "maneuver = 't_crossing', must be one of" in proc.output()


def test_vehicle_input_zeros_start_service_and_done(probe: Probe, graph_env: dict,
                                                    profile_path: str, tmp_path: Path) -> None:
    log = tmp_path / 'drive.csv'
    log.write_text('t,a_x,a_y,yaw_rate\n' + ''.join(
        f'{k * 0.01},{1.5},{-0.5},{0.1}\n' for k in range(50)))
    imu = probe.subscribe(topics.VEHICLE_IMU, Imu, DEEP)
    done = probe.subscribe(topics.VEHICLE_DONE, Bool, topics.LATCHED_QOS)
    proc = start('vehicle_input', profile_path, graph_env, maneuver=f'csv:{log}',
                 autostart=False, rate=100.0)
    try:
        assert probe.wait_for(lambda: len(imu) > 30, 30.0)
        assert all(m.linear_acceleration.x == 0.0 for m in list(imu))   # standing: zeros
        assert probe.wait_for(lambda: list(done) and not list(done)[-1].data, 10.0)
        reply = probe.call(Trigger, '/vehicle_input/start')
        assert reply.success and '50 samples' in reply.message
        assert probe.wait_for(lambda: list(done)[-1].data, 20.0)
        n = len(imu)
        assert probe.wait_for(lambda: len(imu) > n + 20, 10.0)           # zeros after the end
    finally:
        assert proc.stop() == 0
    msgs = list(imu)
    played = [m for m in msgs if m.linear_acceleration.x == 1.5]
    assert len(played) == 50
    assert all(m.angular_velocity.z == pytest.approx(0.1) for m in played)
    assert msgs[-1].linear_acceleration.x == 0.0
    assert all(m.orientation_covariance[0] == -1.0 and m.header.frame_id == 'vehicle'
               for m in msgs)
    # the rest of the message (published as CDR bytes): no orientation, no covariances,
    # only a_x, a_y and the yaw rate carry values
    for m in (played[0], msgs[-1]):
        assert (m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w) == (
            0.0, 0.0, 0.0, 1.0)
        assert list(m.orientation_covariance[1:]) == [0.0] * 8
        assert not any(m.angular_velocity_covariance) and not any(
            m.linear_acceleration_covariance)
        assert (m.linear_acceleration.z, m.angular_velocity.x, m.angular_velocity.y) == (
            0.0, 0.0, 0.0)
    assert all(m.linear_acceleration.y == -0.5 for m in played)
    stamps = [stamp_seconds(m.header.stamp) for m in msgs]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('exe', ['vehicle_input', 'mca'])
def test_clean_exit_on_signals(graph_env: dict, profile_path: str, exe: str, sig: int) -> None:
    proc = start(exe, profile_path, graph_env)
    assert proc.wait_for_output(f'{exe} ready', 30.0), proc.output()
    time.sleep(0.3)
    assert proc.stop(sig=sig) == 0
    assert 'Traceback' not in proc.output()


def test_mca_without_the_qp_solver_refuses_mpc_at_start_with_the_install_step(
        graph_env: dict, profile_path: str, tmp_path: Path) -> None:
    # A PC where daqp is not installed: a package of that name that cannot be imported
    # shadows the real one (the import fails as for a missing one).
    hidden = tmp_path / 'no_daqp' / 'daqp'
    hidden.mkdir(parents=True)
    (hidden / '__init__.py').write_text("raise ImportError('No module named daqp')\n")
    env = dict(graph_env)
    env['PYTHONPATH'] = str(hidden.parent) + (
        ':' + env['PYTHONPATH'] if env.get('PYTHONPATH') else '')
    proc = start('mca', profile_path, env, algorithm='mpc')
    assert wait_exit(proc) == 2
    text = proc.output()
    assert 'daqp cannot be imported' in text and 'pip install daqp' in text, text
    assert 'Traceback' not in text
