"""A node stopped by SIGINT or SIGTERM while its inputs stream at 200 Hz exits 0, quietly.

Issue 14, item 3: ``mca`` and ``motion_control`` once exited 1 with ``RuntimeError:
Unable to convert call argument '0' to Python object`` from ``take_message`` (the
KeyboardInterrupt of a SIGINT raised inside the message's conversion, while
``rclpy.ok()`` was still true). A probe in the test process publishes every input of
both nodes at 200 Hz; each round starts both, waits until each has published an
output of its own (it is working through the stream), and signals them, SIGINT and
SIGTERM in turn. Any non-zero exit or any traceback in a node's output fails.
"""

from __future__ import annotations

from collections.abc import Iterator
import os
import random
import signal
import threading
import time

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from wmds_common.msgs import yaw_quaternion
from wmds_common.process import NodeProcess
from wmds_common.testing import Probe
import wmds_common.topics as topics

pytestmark = pytest.mark.graph

#: Rounds; each signals both nodes once (mca and motion_control get opposite signals):
#: 24 stops mid-stream, each of the four (node, signal) pairs six times.
ROUNDS = 12
RATE = 200.0
#: mca's /mca/accel_ref is renamed so that motion_control takes only the probe's.
MCA_ACCEL = '/clean_stop/mca_accel_ref'
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


class Streamer:
    """Publishes /vehicle/imu, /wmds/odom, /wmds/imu and /mca/accel_ref at 200 Hz."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        self.pubs = {
            'vimu': probe.publisher(topics.VEHICLE_IMU, Imu, topics.STREAM_QOS),
            'odom': probe.publisher(topics.ODOM, Odometry, topics.STREAM_QOS),
            'imu': probe.publisher(topics.IMU, Imu, topics.STREAM_QOS),
            'ref': probe.publisher(topics.ACCEL_REF, AccelStamped, topics.STREAM_QOS),
        }
        self.sent = 0
        self._burst = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='streamer', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        odom = Odometry()
        odom.header.frame_id = topics.FRAME_ODOM
        odom.child_frame_id = topics.FRAME_BASE
        odom.pose.pose.orientation = yaw_quaternion(0.0)
        vimu = Imu()
        vimu.header.frame_id = topics.FRAME_VEHICLE
        vimu.orientation_covariance[0] = -1.0
        imu = Imu()
        imu.header.frame_id = topics.FRAME_BASE
        imu.orientation_covariance[0] = -1.0
        ref = AccelStamped()
        ref.header.frame_id = topics.FRAME_BASE
        clock = self.probe.node.get_clock()
        period = 1.0 / RATE
        next_t = time.monotonic()
        while not self._stop.is_set():
            stamp = clock.now().to_msg()
            i = self.sent
            vimu.header.stamp = imu.header.stamp = odom.header.stamp = ref.header.stamp = stamp
            vimu.linear_acceleration.x = 0.5 * ((i % 200) / 200.0)
            imu.linear_acceleration.x = 0.1
            ref.accel.linear.x = 0.2
            try:
                self.pubs['odom'].publish(odom)
                self.pubs['imu'].publish(imu)
                self.pubs['vimu'].publish(vimu)
                self.pubs['ref'].publish(ref)
            except Exception:  # noqa: BLE001 - the probe's context ended: the test is over
                return
            with self._burst:
                self.sent += 1
                self._burst.notify_all()
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()

    def signal_after_next_burst(self, node: NodeProcess, sig: int, delay: float) -> None:
        """Send ``sig`` ``delay`` seconds after the next burst of the four inputs.

        Within a millisecond of a burst the node is taking and converting its messages:
        where a KeyboardInterrupt used to come out as a RuntimeError.
        """
        with self._burst:
            sent = self.sent
            self._burst.wait_for(lambda: self.sent > sent, timeout=1.0)
        deadline = time.perf_counter() + delay
        while time.perf_counter() < deadline:
            pass
        node.signal(sig)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)


class Started:
    """Every node process a test started; all are killed (process group) in teardown."""

    def __init__(self) -> None:
        self.procs: list[NodeProcess] = []

    def add(self, proc: NodeProcess) -> NodeProcess:
        self.procs.append(proc)
        return proc.start()

    def kill_all(self) -> None:
        for proc in self.procs:
            if proc.proc is not None and proc.proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
                try:
                    proc.proc.wait(5.0)
                except Exception:  # noqa: BLE001 - best effort in teardown
                    pass


@pytest.fixture
def started() -> Iterator[Started]:
    s = Started()
    try:
        yield s
    finally:
        s.kill_all()


def _count(probe: Probe, topic: str) -> int:
    return len(probe.received.get(topic, ()))


def _stop_rounds(probe: Probe, graph_env: dict, profile_path: str, started: Started,
                 rounds: int, again_after: float | None = None) -> list[str]:
    """Start both nodes, signal them mid-stream, ``rounds`` times; return the failures.

    ``again_after``: a second signal (the other one) up to that long after the first.
    """
    outputs = {'mca': MCA_ACCEL, 'motion_control': topics.WHEEL_CMD}
    for topic, msg_type in ((MCA_ACCEL, AccelStamped), (topics.WHEEL_CMD, JointState)):
        if topic not in probe.received:
            probe.subscribe(topic, msg_type, QOS)
    streamer = Streamer(probe)
    rng = random.Random(14)
    failures: list[str] = []
    try:
        for round_ in range(rounds):
            first = signal.SIGINT if round_ % 2 == 0 else signal.SIGTERM
            other = signal.SIGTERM if first == signal.SIGINT else signal.SIGINT
            sigs = {'mca': first, 'motion_control': other}
            before = {name: _count(probe, topic) for name, topic in outputs.items()}
            nodes = {
                'mca': started.add(NodeProcess(
                    'wmds_mca', 'mca', [profile_path], env=graph_env, on_line=lambda _: None,
                    extra_args=['-r', f'{topics.ACCEL_REF}:={MCA_ACCEL}'])),
                'motion_control': started.add(NodeProcess(
                    'wmds_motion_control', 'motion_control', [profile_path], env=graph_env,
                    on_line=lambda _: None)),
            }
            for name, node in nodes.items():
                # mid-stream: the node has published outputs of its own since its start
                working = probe.wait_for(
                    lambda node=node, name=name, before=before:
                    not node.alive() or _count(probe, outputs[name]) > before[name] + 5,
                    timeout=60.0)
                assert working and node.alive(), (
                    f'round {round_}: {name} did not start working on the 200 Hz stream '
                    f'(exit {node.returncode}):\n{node.output()[-3000:]}')
            for name, node in nodes.items():
                streamer.signal_after_next_burst(node, sigs[name], rng.uniform(0.0, 0.0015))
            if again_after is not None:
                time.sleep(rng.uniform(0.0, again_after))
                for name, node in nodes.items():
                    node.signal(signal.SIGTERM if sigs[name] == signal.SIGINT else signal.SIGINT)
            for name, node in nodes.items():
                assert node.proc is not None
                try:
                    code = node.proc.wait(20.0)
                except Exception:  # noqa: BLE001 - subprocess.TimeoutExpired
                    code = None
                if node._reader is not None:  # noqa: SLF001 - all output read
                    node._reader.join(2.0)  # noqa: SLF001
                text = node.output()
                if code != 0 or 'Traceback' in text or 'Error:' in text:
                    failures.append(f'round {round_}: {name} on {sigs[name].name}: exit '
                                    f'{code}\n{text[-2500:]}')
            started.kill_all()
        assert streamer.sent > rounds * RATE, 'the stream did not run'
    finally:
        streamer.close()
    return failures


def test_mca_and_motion_control_exit_0_on_sigint_and_sigterm_mid_stream(
        probe: Probe, graph_env: dict, profile_path: str, started: Started) -> None:
    failures = _stop_rounds(probe, graph_env, profile_path, started, ROUNDS)
    assert not failures, f'{len(failures)} unclean stops of {2 * ROUNDS}:\n' + '\n'.join(
        failures[:4])


def test_a_second_signal_during_the_stop_is_no_crash_either(
        probe: Probe, graph_env: dict, profile_path: str, started: Started) -> None:
    # Ctrl-C, then the runner's SIGTERM (or the other way round) while the node stops:
    # with Python's default handlers this was a KeyboardInterrupt in the clean-up or a
    # death by SIGTERM once rclpy had given its handlers back.
    rounds = 6
    failures = _stop_rounds(probe, graph_env, profile_path, started, rounds, again_after=0.05)
    assert not failures, f'{len(failures)} unclean stops of {2 * rounds}:\n' + '\n'.join(
        failures[:4])
