"""The latency floor of ``wmds bench``: a relay chain with trivial callbacks.

The control path crosses three DDS hops (vehicle_input → mca → motion_control →
can_bridge). The floor is the same: a source publishes sensor_msgs/Imu at the
input rate, two relays copy the stamp into geometry_msgs/AccelStamped and then
sensor_msgs/JointState (the real messages, the same QoS), and a sink measures
``now − stamp`` when the last message arrives. Four processes, three hops, no
work: what Python, rclpy and Fast DDS cost on this machine under the same load.
Each spins in the nodes' executor (:func:`wmds_common.node.make_executor`) and,
with ``--sched-priority``, at the chain's SCHED_FIFO priority, so that the floor
differs from the chain only by the work of the callbacks.

Run one role per process::

    python -m wmds_bringup.bench_floor source --rate 200
    python -m wmds_bringup.bench_floor relay --stage 1
    python -m wmds_bringup.bench_floor relay --stage 2
    python -m wmds_bringup.bench_floor sink --out floor.json

The sink writes its latencies [ms] and arrival times (system clock) [s] as JSON
on SIGINT/SIGTERM. SIGUSR1 prints every thread's stack on stderr.
"""

from __future__ import annotations

import argparse
import faulthandler
import gc
import json
import signal
import sys
from typing import Any

from geometry_msgs.msg import AccelStamped
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from wmds_common.node import make_executor
from wmds_common.realtime import apply_sched_priority
from wmds_common.topics import LATEST_QOS, STREAM_QOS, WHEEL_JOINTS

TOPICS = ('/bench_floor/imu', '/bench_floor/accel', '/bench_floor/wheel_cmd')


class Source(Node):
    """Publish Imu samples stamped with the publication time at ``rate`` [Hz]."""

    def __init__(self, rate: float) -> None:
        super().__init__('bench_floor_source')
        self.pub = self.create_publisher(Imu, TOPICS[0], STREAM_QOS)
        self.msg = Imu()
        self.msg.header.frame_id = 'vehicle'
        self.msg.orientation_covariance[0] = -1.0
        self.create_timer(1.0 / rate, self.tick)

    def tick(self) -> None:
        """Publish one sample stamped now."""
        self.msg.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(self.msg)


class Relay(Node):
    """Stage 1: Imu → AccelStamped; stage 2: AccelStamped → JointState (stamp kept)."""

    def __init__(self, stage: int) -> None:
        super().__init__(f'bench_floor_relay_{stage}')
        if stage == 1:
            self.out = AccelStamped()
            self.pub = self.create_publisher(AccelStamped, TOPICS[1], STREAM_QOS)
            self.create_subscription(Imu, TOPICS[0], self.relay, STREAM_QOS)
        else:
            self.out = JointState(name=list(WHEEL_JOINTS), position=[0.0] * 6,
                                  velocity=[0.0] * 6, effort=[0.0] * 6)
            self.pub = self.create_publisher(JointState, TOPICS[2], STREAM_QOS)
            # as motion_control takes /mca/accel_ref: the newest wins
            self.create_subscription(AccelStamped, TOPICS[1], self.relay, LATEST_QOS)

    def relay(self, msg: Any) -> None:
        """Publish the next message with the stamp of ``msg``."""
        self.out.header.stamp = msg.header.stamp
        self.pub.publish(self.out)


class Sink(Node):
    """Collect the input-to-sink latency of every sample [ms]."""

    def __init__(self) -> None:
        super().__init__('bench_floor_sink')
        self.latencies_ms: list[float] = []
        self.arrivals: list[float] = []
        self.create_subscription(JointState, TOPICS[2], self.receive, STREAM_QOS)

    def receive(self, msg: JointState) -> None:
        """Keep the latency of one sample and its arrival time."""
        now = self.get_clock().now().nanoseconds
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.latencies_ms.append((now - stamp) * 1e-6)
        self.arrivals.append(now * 1e-9)


def main(argv: list[str] | None = None) -> int:
    """Run one role of the floor chain until SIGINT/SIGTERM."""
    parser = argparse.ArgumentParser(prog='python -m wmds_bringup.bench_floor',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('role', choices=('source', 'relay', 'sink'))
    parser.add_argument('--rate', type=float, default=200.0, help='source rate [Hz]')
    parser.add_argument('--stage', type=int, choices=(1, 2), default=1, help='relay stage')
    parser.add_argument('--out', help='sink: write the latencies [ms] as JSON here')
    parser.add_argument('--sched-priority', type=int, default=0,
                        help="SCHED_FIFO priority (0: time-shared), as the nodes' parameter")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # where a hung stop waits
    rclpy.init()
    if args.role == 'source':
        node: Node = Source(args.rate)
    elif args.role == 'relay':
        node = Relay(args.stage)
    else:
        node = Sink()
    refusal = apply_sched_priority(args.sched_priority)
    if refusal:
        node.get_logger().warning(refusal)
    gc.collect()
    gc.freeze()
    try:
        rclpy.spin(node, executor=make_executor())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # the signal shut the context down while a callback was publishing: a clean stop
    finally:
        if isinstance(node, Sink) and args.out:
            with open(args.out, 'w') as f:
                json.dump({'latencies_ms': node.latencies_ms, 'arrivals_s': node.arrivals}, f)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
