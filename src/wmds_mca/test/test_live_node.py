"""vehicle_input with a live source as a real process: UDP datagrams and a ROS topic.

The test sends real datagrams to the node over loopback (and publishes a real
sensor_msgs/Imu for ``topic:``) and watches /vehicle/imu and /diagnostics with a
probe: the cue follows what arrives, stamped with its arrival; bad datagrams are
counted and named, never used; a silent sender fades the cue to zero (WARN) and
the cue comes back without a step; a taken port is refused at start-up.
"""

from __future__ import annotations

import socket
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from wmds_common.msgs import seconds_stamp, stamp_seconds
from wmds_common.process import NodeProcess
from wmds_common.testing import Probe
import wmds_common.topics as topics
from wmds_mca.core.datagrams import encode_motionsim, encode_wmds

pytestmark = pytest.mark.graph

DEEP = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
WARN = 1
RATE = 200.0


def free_udp_port() -> int:
    """A UDP port of loopback that nothing uses now (the node binds it a moment later)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def start_live(maneuver: str, profile: str, env: dict[str, str], **overrides: Any
               ) -> NodeProcess:
    return NodeProcess('wmds_mca', 'vehicle_input', [profile],
                       {'maneuver': maneuver, 'rate': RATE, **overrides}, env=env).start()


def statuses(probe: Probe, node: str = 'vehicle_input') -> list[Any]:
    return [s for m in probe.messages(topics.DIAGNOSTICS) for s in m.status if s.name == node]


def warned(probe: Probe, text: str) -> list[Any]:
    return [s for s in statuses(probe) if s.level[0] == WARN and text in s.message]


def value(status: Any, key: str) -> str | None:
    return next((kv.value for kv in status.values if kv.key == key), None)


class Sender:
    """WMDS datagrams to the node, sequence and sender time counting up."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.port = port
        self.seq = 0
        self.sent: list[tuple[float, float]] = []     # (system time [s], a_x)

    def send(self, a_x: float, raw: bytes | None = None) -> None:
        data = raw if raw is not None else encode_wmds(self.seq, self.seq * 0.01, a_x, 0.0,
                                                       0.0)
        self.sock.sendto(data, ('127.0.0.1', self.port))
        if raw is None:
            self.sent.append((time.time(), a_x))
            self.seq += 1

    def play(self, a_x: float, seconds: float, rate: float = 100.0) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.send(a_x)
            time.sleep(1.0 / rate)

    def close(self) -> None:
        self.sock.close()


def test_udp_live_source_follows_fades_and_names_bad_input(
        probe: Probe, graph_env: dict, profile_path: str) -> None:
    port = free_udp_port()
    imu = probe.subscribe(topics.VEHICLE_IMU, Imu, DEEP)
    probe.subscribe(topics.DIAGNOSTICS, DiagnosticArray, DEEP)
    proc = start_live(f'udp:127.0.0.1:{port}', profile_path, graph_env,
                      input_end_timeout=0.0)
    sender = Sender(port)
    try:
        assert proc.wait_for_output('vehicle_input ready: live udp:127.0.0.1', 30.0), \
            proc.output()
        assert probe.wait_for(lambda: len(imu) > 20, 30.0)      # autostart: a subscriber
        sender.play(2.0, 1.5)
        n_live = len(imu)
        # bad datagrams: each kind is counted and named, none is used
        for raw in (b'JUNK' + bytes(28), encode_wmds(0, 0.0, 0, 0, 0)[:20],
                    encode_wmds(sender.seq, sender.seq * 0.01, float('nan'), 0.0, 0.0),
                    encode_wmds(1, 0.01, 25.0, 0.0, 0.0)):       # sequence back
            sender.send(0.0, raw)
            sender.send(2.0)
            time.sleep(0.01)
        sender.play(2.0, 0.5)
        assert probe.wait_for(lambda: warned(probe, 'wrong_magic'), 10.0)
        t_stop = time.time()
        time.sleep(1.5)                                          # the sender stops
        assert probe.wait_for(lambda: warned(probe, 'input_timeout'), 10.0)
        n_stop = len(imu)
        sender.play(2.0, 1.5)                                    # and comes back
        assert probe.wait_for(lambda: [s for s in statuses(probe)
                                       if (value(s, 'live_sequence_back') or '0') != '0'],
                              10.0)
    finally:
        sender.close()
        assert proc.stop() == 0
    msgs = list(imu)
    a = np.array([m.linear_acceleration.x for m in msgs])
    t = np.array([stamp_seconds(m.header.stamp) for m in msgs])
    assert np.all(np.diff(t) > 0.0)                               # strictly increasing stamps
    assert a[n_live - 1] == pytest.approx(2.0)
    assert np.max(a) == pytest.approx(2.0)        # the NaN, the 25 m/s² never reached the cue
    # stopped: held, then a ramp to zero (no step), zero until the sender came back;
    # back: a ramp up again. A ramp: monotone, and as long as input_fade_time (0.5 s)
    stopped = (t > t_stop + 0.1) & (t < t_stop + 1.4)
    assert a[stopped][-1] == 0.0

    def ramp_span(values: np.ndarray, stamps: np.ndarray) -> float:
        moving = np.flatnonzero((values > 1e-9) & (values < 2.0 - 1e-6))
        steps = np.diff(values[moving[0] - 1:moving[-1] + 2])
        assert np.all(steps <= 1e-9) or np.all(steps >= -1e-9), steps
        return float(stamps[moving[-1] + 1] - stamps[moving[0] - 1])

    window = (t > t_stop) & (t < t_stop + 1.4)
    assert ramp_span(a[window], t[window]) >= 0.45
    assert ramp_span(a[n_stop - 5:], t[n_stop - 5:]) >= 0.45
    assert a[-1] == pytest.approx(2.0)
    # stamps of fresh samples are their arrival: within a cycle and a half of sending
    sent_t = np.array([s for s, _ in sender.sent])
    live = t[(t > sent_t[0] + 0.6) & (t < t_stop)]
    gaps = np.array([np.min(np.abs(sent_t - x)) for x in live])
    assert np.median(gaps) < 1.0 / RATE
    last = statuses(probe)[-1]
    for key in ('live_wrong_magic', 'live_wrong_size', 'live_not_finite'):
        assert value(last, key) == '1', (key, [(kv.key, kv.value) for kv in last.values])


def test_motionsim_datagrams_are_converted_to_the_vehicle_frame(
        probe: Probe, graph_env: dict, profile_path: str) -> None:
    port = free_udp_port()
    imu = probe.subscribe(topics.VEHICLE_IMU, Imu, DEEP)
    proc = start_live(f'udp:{port}', profile_path, graph_env)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert proc.wait_for_output('vehicle_input ready: live udp:0.0.0.0', 30.0)
        assert probe.wait_for(lambda: len(imu) > 20, 30.0)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            sock.sendto(encode_motionsim(-1.5, 0.75, 0.2), ('127.0.0.1', port))
            time.sleep(0.02)                                    # BeamNG at 50 Hz
    finally:
        sock.close()
        assert proc.stop() == 0
    last = list(imu)[-1]
    assert (last.linear_acceleration.x, last.linear_acceleration.y,
            last.angular_velocity.z) == pytest.approx((-1.5, 0.75, 0.2), abs=1e-6)


def test_topic_live_source_relays_another_programs_imu(
        probe: Probe, graph_env: dict, profile_path: str) -> None:
    imu = probe.subscribe(topics.VEHICLE_IMU, Imu, DEEP)
    pub = probe.node.create_publisher(Imu, '/carla/ego_vehicle/imu', 10)
    proc = start_live('topic:/carla/ego_vehicle/imu', profile_path, graph_env)
    try:
        assert proc.wait_for_output('vehicle_input ready: live topic:', 30.0)
        assert probe.wait_for(lambda: len(imu) > 20, 30.0)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            msg = Imu()
            msg.header.stamp = seconds_stamp(time.time())
            msg.header.frame_id = 'ego_vehicle/imu'
            msg.linear_acceleration.x, msg.linear_acceleration.y = 1.25, -0.5
            msg.linear_acceleration.z = 9.81
            msg.angular_velocity.z = 0.1
            pub.publish(msg)
            time.sleep(0.01)
    finally:
        assert proc.stop() == 0
    last = list(imu)[-1]
    assert last.header.frame_id == 'vehicle'
    assert (last.linear_acceleration.x, last.linear_acceleration.y,
            last.linear_acceleration.z, last.angular_velocity.z) == pytest.approx(
        (1.25, -0.5, 0.0, 0.1))


def test_a_taken_port_is_refused_at_start_up(graph_env: dict, profile_path: str) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(('127.0.0.1', 0))
        port = taken.getsockname()[1]
        proc = start_live(f'udp:127.0.0.1:{port}', profile_path, graph_env)
        deadline = time.monotonic() + 30.0
        while proc.alive() and time.monotonic() < deadline:
            time.sleep(0.1)
        code = proc.returncode
        if code is None:
            proc.stop()
    assert code == 2
    assert f'cannot listen on 127.0.0.1:{port}' in proc.output()
