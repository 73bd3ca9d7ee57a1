"""Shared QoS helpers for the liveliness experiments."""
import struct
from rclpy.duration import Duration
from rclpy.qos import (QoSProfile, ReliabilityPolicy, HistoryPolicy, DurabilityPolicy,
                       LivelinessPolicy)


def live_qos(rel: str, lease_ms: float) -> QoSProfile:
    return QoSProfile(
        depth=1, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if rel == 'rel' else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
        liveliness_lease_duration=Duration(nanoseconds=int(lease_ms * 1e6)))


def msg_qos() -> QoSProfile:
    # as the project's watchdog INPUT_QOS: best effort, volatile
    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def header_cdr(stamp_ns: int, frame_id: bytes) -> bytes:
    """std_msgs/Header as CDR little endian: encapsulation, sec, nanosec, string."""
    s = frame_id + b'\0'
    b = struct.pack('<4siII', b'\x00\x01\x00\x00', stamp_ns // 1_000_000_000,
                    stamp_ns % 1_000_000_000, len(s)) + s
    return b + b'\0' * (-len(b) % 4)


def parse_frame_id(data: bytes) -> bytes:
    (n,) = struct.unpack_from('<I', data, 12)
    return data[16:16 + n - 1]
