#!/usr/bin/env python3
"""Per-call CPU of wmds_common.core.cdr against rclpy, for the graph's six layouts.

For each type it prints the median over ``--repeats`` runs of ``--calls`` calls
(CPU time of this process, ``time.process_time_ns``) of:

- ``encode``: our encoder's ``encode(...)`` with the changing fields;
- ``fill+ser``: setting the same fields on a reused rclpy message, then
  ``serialize_message``;
- ``decode``: our decoder of our encoder's bytes (every field; for JointState a
  :class:`JointStateDecoder` knowing the names, its fixed-offset path);
- ``dec(rclpy)``: the same decoder of rclpy's bytes (for JointState its
  fallback, the general walk: rclpy's padding bytes are not zero);
- ``deser``: ``deserialize_message`` of the same bytes;
- ``pub(msg)``: ``Publisher.publish(msg)`` of the filled message;
- ``pub(bytes)``: ``Publisher.publish(bytes)`` of our encoded bytes;
- ``enc+pub``: our encode then ``publish(bytes)``: what a node would pay.

The publishers have no subscriber; ``--subscriber`` adds one per topic in this
process (never spun: a matched reader that DDS delivers to), ``--remote`` one
in a child process that spins (the graph's case: the writer sends over the
transport; only this process's CPU is counted). No asserts; the figures depend
on the host (run it on an idle machine).

Run:  cd /work/main; AMENT_PREFIX_PATH=$PWD/.venv .venv/bin/python scripts/bench_cdr.py
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import statistics
import subprocess
import sys
import time

from geometry_msgs.msg import AccelStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import rclpy
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header
from wmds_common.core import cdr

JOINTS = ['fl_drive', 'fr_drive', 'rl_drive', 'rr_drive', 'fl_steer', 'fr_steer']
STAMP = (1_765_000_000, 123_456_789)
TYPES = 'std_msgs.msg.Header sensor_msgs.msg.Imu nav_msgs.msg.Odometry ' \
    'geometry_msgs.msg.AccelStamped geometry_msgs.msg.Vector3Stamped sensor_msgs.msg.JointState'
REMOTE = f"""
import importlib, sys, rclpy
from rclpy.qos import QoSProfile
rclpy.init()
node = rclpy.create_node('bench_cdr_sink')
for i, path in enumerate('{TYPES}'.split()):
    mod, name = path.rsplit('.', 1)
    node.create_subscription(getattr(importlib.import_module(mod), name), f'/bench_cdr/t{{i}}',
                             lambda _m: None, QoSProfile(depth=10), raw=True)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


def per_call_us(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median CPU time of one call of ``fn`` [µs]."""
    runs = []
    for _ in range(repeats):
        t0 = time.process_time_ns()
        for _ in range(calls):
            fn()
        runs.append((time.process_time_ns() - t0) / calls / 1e3)
    return statistics.median(runs)


def cases() -> list[tuple[str, type, object, Callable[[], bytes], Callable[[object], None],
                          Callable[[bytes], object]]]:
    """(name, type, message, our encode, fill the message, our decode) per type."""
    v3, q = (0.1, -0.2, 9.81), (0.0, 0.0, 0.38, 0.92)
    out = []

    hb_enc = cdr.HeaderEncoder('motion_control')
    hb = Header(frame_id='motion_control')

    def fill_hb(m: Header) -> None:
        m.stamp.sec, m.stamp.nanosec = STAMP
    out.append(('Header', Header, hb, lambda: hb_enc.encode(*STAMP), fill_hb,
                cdr.decode_header))

    imu_enc = cdr.ImuEncoder('base_link')
    imu = Imu()
    imu.header.frame_id = 'base_link'

    def fill_imu(m: Imu) -> None:
        m.header.stamp.sec, m.header.stamp.nanosec = STAMP
        o = m.orientation
        o.x, o.y, o.z, o.w = q
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = v3
        a = m.linear_acceleration
        a.x, a.y, a.z = v3
    out.append(('Imu', Imu, imu, lambda: imu_enc.encode(*STAMP, q, v3, v3), fill_imu,
                cdr.decode_imu))

    odom_enc = cdr.OdometryEncoder('odom', 'base_link')
    odom = Odometry(child_frame_id='base_link')
    odom.header.frame_id = 'odom'

    def fill_odom(m: Odometry) -> None:
        m.header.stamp.sec, m.header.stamp.nanosec = STAMP
        p, t = m.pose.pose, m.twist.twist
        p.position.x, p.position.y, p.position.z = v3
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
        t.linear.x, t.linear.y, t.linear.z = v3
        t.angular.x, t.angular.y, t.angular.z = v3
    out.append(('Odometry', Odometry, odom, lambda: odom_enc.encode(*STAMP, v3, q, v3, v3),
                fill_odom, cdr.decode_odometry))

    acc_enc = cdr.AccelStampedEncoder('base_link')
    acc = AccelStamped()
    acc.header.frame_id = 'base_link'

    def fill_acc(m: AccelStamped) -> None:
        m.header.stamp.sec, m.header.stamp.nanosec = STAMP
        m.accel.linear.x, m.accel.linear.y, m.accel.linear.z = v3
        m.accel.angular.x, m.accel.angular.y, m.accel.angular.z = v3
    out.append(('AccelStamped', AccelStamped, acc, lambda: acc_enc.encode(*STAMP, v3, v3),
                fill_acc, cdr.decode_accel_stamped))

    vec_enc = cdr.Vector3StampedEncoder('base_link')
    vec = Vector3Stamped()
    vec.header.frame_id = 'base_link'

    def fill_vec(m: Vector3Stamped) -> None:
        m.header.stamp.sec, m.header.stamp.nanosec = STAMP
        m.vector.x, m.vector.y, m.vector.z = v3
    out.append(('Vector3Stamped', Vector3Stamped, vec, lambda: vec_enc.encode(*STAMP, v3),
                fill_vec, cdr.decode_vector3_stamped))

    values = [0.1 * i for i in range(len(JOINTS))]
    js_enc = cdr.JointStateEncoder('', JOINTS)
    js_dec = cdr.JointStateDecoder('', JOINTS)
    js = JointState(name=list(JOINTS))

    def fill_js(m: JointState) -> None:
        m.header.stamp.sec, m.header.stamp.nanosec = STAMP
        m.position = values
        m.velocity = values
        m.effort = values
    out.append(('JointState(6)', JointState, js,
                lambda: js_enc.encode(*STAMP, values, values, values), fill_js,
                js_dec.decode))
    return out


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--calls', type=int, default=2000)
    ap.add_argument('--repeats', type=int, default=5)
    ap.add_argument('--subscriber', action='store_true',
                    help='add a matched (never spun) subscription per topic')
    ap.add_argument('--remote', action='store_true',
                    help='add a spinning subscription per topic in a child process')
    args = ap.parse_args()
    child = None
    if args.remote:
        child = subprocess.Popen([sys.executable, '-c', REMOTE, str(len(cases()))])
        time.sleep(3.0)
    rclpy.init()
    node = rclpy.create_node('bench_cdr')
    n, r = args.calls, args.repeats
    cols = ('encode', 'fill+ser', 'decode', 'dec(rclpy)', 'deser', 'pub(msg)', 'pub(bytes)',
            'enc+pub')
    where = ('a subscriber in another process' if args.remote else
             'a subscriber in this process' if args.subscriber else 'no subscriber')
    print(f'per-call CPU [µs], median of {r} x {n} calls, {where}')
    print(f'{"type":<15}' + ''.join(f'{c:>11}' for c in cols))
    try:
        for i, (name, msg_type, msg, encode, fill, decode) in enumerate(cases()):
            topic = f'/bench_cdr/t{i}'
            pub = node.create_publisher(msg_type, topic, QoSProfile(depth=10))
            if args.subscriber or args.remote:
                if args.subscriber:
                    node.create_subscription(msg_type, topic, lambda _m: None,
                                             QoSProfile(depth=10), raw=True)
                time.sleep(1.0)
            fill(msg)
            data = serialize_message(msg)
            ours = encode()
            assert decode(data) == decode(ours)  # same values (no NaN here)

            def ser(fill: Callable[[object], None] = fill, msg: object = msg) -> None:
                fill(msg)
                serialize_message(msg)

            def enc_pub(encode: Callable[[], bytes] = encode, pub: object = pub) -> None:
                pub.publish(encode())  # type: ignore[attr-defined]

            row = [
                per_call_us(encode, n, r),
                per_call_us(ser, n, r),
                per_call_us(lambda decode=decode, ours=ours: decode(ours), n, r),
                per_call_us(lambda decode=decode, data=data: decode(data), n, r),
                per_call_us(lambda t=msg_type, data=data: deserialize_message(data, t), n, r),
                per_call_us(lambda pub=pub, msg=msg: pub.publish(msg), n, r),
                per_call_us(lambda pub=pub, ours=ours: pub.publish(ours), n, r),
                per_call_us(enc_pub, n, r),
            ]
            print(f'{name:<15}' + ''.join(f'{x:>11.1f}' for x in row), flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if child is not None:
            child.terminate()
            child.wait(timeout=10)


if __name__ == '__main__':
    main()
