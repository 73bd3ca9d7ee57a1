"""The recorder node in a real graph: every message in the bag, a kill -9 loses about 1 s.

The publishers run in a process of their own (this file, run as a script), so the
test process stays light. Each stream message carries its index in
``header.frame_id``: the bag must hold exactly the sent sequence, in order. The
topics carry the graph's names under a prefix of this run's own: a graph of
another test run that happens to share the ROS domain neither disturbs this one
nor receives its samples (a latched /vehicle/done would end its manoeuvre).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

import pytest

PREFIX = os.environ.setdefault('WMDS_TEST_TOPIC_PREFIX', f'/rec{os.getpid()}')
BEST_EFFORT = PREFIX + '/test/best_effort'
STREAMS = {  # topic: (type, rate divider)
    PREFIX + '/wmds/odom': ('nav_msgs/msg/Odometry', 1),
    PREFIX + '/wmds/imu': ('sensor_msgs/msg/Imu', 1),
    PREFIX + '/drive/joint_states': ('sensor_msgs/msg/JointState', 1),
    PREFIX + '/mca/accel_ref': ('geometry_msgs/msg/AccelStamped', 1),
    BEST_EFFORT: ('std_msgs/msg/Header', 4),
}
LATE = PREFIX + '/test/late'        # created a third into the session
MIXED = PREFIX + '/test/mixed'      # a best-effort publisher joins a reliable one half-way
LATCHED = PREFIX + '/vehicle/done'  # published once, before the recorder subscribes


# --- the publisher process -------------------------------------------------------------

def _publish(duration: float, rate: float, out: str) -> None:  # noqa: C901 - a script
    import importlib

    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Bool, Header
    from wmds_common.topics import LATCHED_QOS

    # A deep writer history: a depth-10 writer (STREAM_QOS) overwrites samples that a
    # CPU-starved reader has not acknowledged yet (seen here at a load of 15 on 2 cores:
    # about 1 in 1000 lost, on the DDS level). The test is about what the recorder
    # loses, not about the publishers' QoS.
    reliable = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)

    rclpy.init()
    node = rclpy.create_node('session_publisher')

    def cls(type_name: str) -> type:
        pkg, ns, name = type_name.split('/')
        return getattr(importlib.import_module(f'{pkg}.{ns}'), name)

    latched = node.create_publisher(Bool, LATCHED, LATCHED_QOS)
    latched.publish(Bool(data=True))
    pubs = {}
    for topic, (type_name, _) in STREAMS.items():
        qos = qos_profile_sensor_data if topic == BEST_EFFORT else reliable
        pubs[topic] = node.create_publisher(cls(type_name), topic, qos)
    pubs[MIXED] = node.create_publisher(Header, MIXED, reliable)
    sent = dict.fromkeys(list(pubs) + [LATE, MIXED + '#be'], 0)

    def wait_matched(pub: object, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while pub.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                raise SystemExit(f'no subscriber on {pub.topic_name} after {timeout} s')
            time.sleep(0.01)

    for pub in pubs.values():
        wait_matched(pub)
    messages = {topic: cls(STREAMS[topic][0])() for topic in STREAMS}
    period = 1.0 / rate
    n_cycles = int(round(duration * rate))
    late = mixed_be = None
    t0 = time.monotonic()
    for k in range(n_cycles):
        for topic, (_, divider) in STREAMS.items():
            if k % divider:
                continue
            msg = messages[topic]
            (msg if isinstance(msg, Header) else msg.header).frame_id = str(sent[topic])
            pubs[topic].publish(msg)
            sent[topic] += 1
        if k % 4 == 0:
            pubs[MIXED].publish(Header(frame_id=f'r{sent[MIXED]}'))
            sent[MIXED] += 1
        if k == n_cycles // 3:
            late = node.create_publisher(Header, LATE, reliable)
        if late is not None and (sent[LATE] or late.get_subscription_count() > 0):
            late.publish(Header(frame_id=str(sent[LATE])))
            sent[LATE] += 1
        if k == n_cycles // 2:
            mixed_be = node.create_publisher(Header, MIXED, qos_profile_sensor_data)
        if mixed_be is not None and k % 4 == 2 and (
                sent[MIXED + '#be'] or mixed_be.get_subscription_count() > 0):
            mixed_be.publish(Header(frame_id=f'b{sent[MIXED + "#be"]}'))
            sent[MIXED + '#be'] += 1
        delay = t0 + (k + 1) * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    for pub in list(pubs.values()) + [late]:
        pub.wait_for_all_acked(Duration(seconds=10))
    time.sleep(1.0)  # let the best-effort samples arrive too
    with open(out, 'w') as f:
        json.dump({'sent': sent, 'elapsed_s': time.monotonic() - t0}, f)
    node.destroy_node()
    rclpy.try_shutdown()


def _publisher(env: dict[str, str], duration: float, rate: float, out: str
               ) -> subprocess.Popen[bytes]:
    env = dict(env, WMDS_TEST_TOPIC_PREFIX=PREFIX)
    return subprocess.Popen([sys.executable, __file__, '--duration', str(duration),
                             '--rate', str(rate), '--out', out], env=env,
                            start_new_session=True)


# --- the tests -------------------------------------------------------------------------

def _recorder(profile_path: str, graph_env: dict[str, str], path: str, **overrides: object):
    from wmds_common.process import NodeProcess
    return NodeProcess('wmds_bringup', 'recorder', params_files=[profile_path],
                       overrides={'path': path, **overrides}, env=graph_env)


def _recorder_counts(probe: object) -> dict[str, int]:
    """The latest per-topic message counts the recorder reports on /diagnostics."""
    counts: dict[str, int] = {}
    for array in probe.messages('/diagnostics'):
        for status in array.status:
            if status.name == 'recorder':
                counts = {kv.key[len('messages:'):]: int(kv.value) for kv in status.values
                          if kv.key.startswith('messages:')}
    return counts


@pytest.mark.graph
def test_a_session_at_200_hz_is_recorded_completely(profile_path, graph_env, probe, tmp_path):
    # 15 s of six streams at 200 Hz: 15 of the recorder's flushes (flush_period 1 s)
    from diagnostic_msgs.msg import DiagnosticArray
    from wmds_common.core.bag_reader import read_bag

    bag_path = tmp_path / 'session/s.mcap'
    counts_path = tmp_path / 'sent.json'
    probe.subscribe('/diagnostics', DiagnosticArray, 50)
    rec = _recorder(profile_path, graph_env, str(bag_path)).start()
    try:
        assert rec.wait_for_output('recording every topic', 30.0), rec.output()
        pub = _publisher(graph_env, 15.0, 200.0, str(counts_path))
        assert pub.wait(timeout=180) == 0
        sent = json.loads(counts_path.read_text())['sent']
        expected = dict(sent)
        expected[MIXED] = sent[MIXED] + sent.pop(MIXED + '#be')
        expected.pop(MIXED + '#be')
        expected[LATCHED] = 1
        # Wait until the recorder has written everything it was sent.
        # Best effort may lose samples (DDS drops them for a starved reader).
        least = {t: (n * 99 // 100 if t == BEST_EFFORT else n) for t, n in expected.items()}
        least[MIXED] = sent[MIXED] + (expected[MIXED] - sent[MIXED]) * 99 // 100
        done = probe.wait_for(lambda: all(
            _recorder_counts(probe).get(t, -1) >= n for t, n in least.items()), 30.0)
        time.sleep(2.0)  # a best-effort straggler
        print('recorder counts', _recorder_counts(probe))
        assert done, (expected, _recorder_counts(probe))
    finally:
        code = rec.stop(sig=signal.SIGTERM, timeout=30.0)
    assert code == 0, rec.output()

    messages, result = read_bag(bag_path)
    assert result.complete, result.error
    by_topic: dict[str, list] = {}
    for m in messages:
        by_topic.setdefault(m.topic, []).append(m)
    for topic, (type_name, _) in STREAMS.items():
        got = by_topic[topic]
        assert {m.type_name for m in got} == {type_name}
        frames = [int(getattr(m.decoded, 'header', m.decoded).frame_id) for m in got]
        if topic == BEST_EFFORT:  # in order, no duplicates, at most 1 % lost
            assert frames == sorted(set(frames)) and len(frames) >= sent[topic] * 0.99
            assert set(frames) <= set(range(sent[topic]))
            continue
        missing = sorted(set(range(sent[topic])) - set(frames))
        assert frames == list(range(sent[topic])), (topic, len(frames), sent[topic],
                                                    missing[:10])
    assert [m.decoded.frame_id for m in by_topic[LATE]] == [str(i) for i in range(sent[LATE])]
    mixed = [m.decoded.frame_id for m in by_topic[MIXED]]
    assert [f for f in mixed if f[0] == 'r'] == [f'r{i}' for i in range(sent[MIXED])]
    be = sorted(int(f[1:]) for f in mixed if f[0] == 'b')  # best effort: at most 1 % lost
    assert be == sorted(set(be)) and set(be) <= set(range(expected[MIXED] - sent[MIXED]))
    assert len(be) >= (expected[MIXED] - sent[MIXED]) * 0.99
    assert [m.decoded.data for m in by_topic[LATCHED]] == [True]
    assert {m.type_name for m in by_topic['/wmds/heartbeat']} == {'std_msgs/msg/Header'}
    assert {m.type_name for m in by_topic['/diagnostics']} == {
        'diagnostic_msgs/msg/DiagnosticArray'}
    assert any(s.name == 'recorder' for m in by_topic['/diagnostics'] for s in m.decoded.status)
    assert all(m.log_time_ns > 0 and m.publish_time_ns > 0 for m in messages)
    assert all(m.decoded is not None for m in messages), result.undecodable
    assert not result.decode_errors
    # The summary agrees, for readers that use it (ros2 bag info, Foxglove).
    from mcap.reader import make_reader
    with open(bag_path, 'rb') as f:
        summary = make_reader(f).get_summary()
    per_channel = {summary.channels[c].topic: n
                   for c, n in summary.statistics.channel_message_counts.items()}
    assert per_channel == {t: len(v) for t, v in by_topic.items()}
    assert 'wmds_session' in result.metadata and 'rosbag2' in result.metadata
    assert any(name.startswith('params/') for name in result.attachments)
    print(f'{len(messages)} messages, {bag_path.stat().st_size / 1e6:.1f} MB, '
          f'sent {sent}')


@pytest.mark.graph
def test_kill_9_leaves_a_file_readable_up_to_its_last_flush(
        profile_path, graph_env, tmp_path):
    from wmds_common.core.bag_reader import read_bag

    bag_path = tmp_path / 'killed.mcap'
    rec = _recorder(profile_path, graph_env, str(bag_path)).start()
    pub = None
    try:
        assert rec.wait_for_output('recording every topic', 30.0), rec.output()
        pub = _publisher(graph_env, 30.0, 200.0, str(tmp_path / 'sent.json'))
        time.sleep(8.0)
        kill_ns = time.time_ns()
        rec.signal(signal.SIGKILL)
        rec.proc.wait(10.0)
    finally:
        rec.stop()
        if pub is not None:
            os.killpg(pub.pid, signal.SIGINT)
            pub.wait(30.0)
    assert rec.returncode == -signal.SIGKILL
    messages, result = read_bag(bag_path)
    assert not result.complete and result.error  # no summary: the stream ended early
    odom = [m for m in messages if m.topic == PREFIX + '/wmds/odom']
    assert odom, 'nothing of the session survived'
    # What survived is a contiguous prefix of what was sent ...
    assert [m.decoded.header.frame_id for m in odom] == [str(i) for i in range(len(odom))]
    assert all(m.decoded is not None for m in messages)
    # ... up to about one flush period before the kill.
    lost_s = (kill_ns - max(m.log_time_ns for m in messages)) * 1e-9
    print(f'kill -9: {len(messages)} messages survived, the last {lost_s:.2f} s before the '
          f'kill were lost (flush period 1.0 s); reader stopped with: {result.error}')
    assert lost_s < 3.0


@pytest.mark.graph
def test_an_unwritable_path_is_refused_at_start_up(profile_path, graph_env, tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    rec = _recorder(profile_path, graph_env, str(blocker / 's.mcap')).start()
    try:
        rec.proc.wait(30.0)
    finally:
        rec.stop()
    assert rec.returncode == 2
    assert 'cannot be created' in rec.output()


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description='publishers of a recorder test session')
    parser.add_argument('--duration', type=float, required=True)
    parser.add_argument('--rate', type=float, required=True)
    parser.add_argument('--out', required=True)
    a = parser.parse_args()
    try:
        _publish(a.duration, a.rate, a.out)
    except KeyboardInterrupt:
        pass
