"""Small conversions between ROS messages and plain numbers (no node, no clock)."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion

from .core import geometry

__all__ = ['stamp_seconds', 'seconds_stamp', 'yaw_quaternion', 'quaternion_yaw', 'all_finite']


def stamp_seconds(stamp: Time) -> float:
    """A header stamp in seconds [s]."""
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_stamp(t: float) -> Time:
    """Seconds [s] as a header stamp."""
    sec = math.floor(t)
    nanosec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return Time(sec=int(sec), nanosec=nanosec)


def yaw_quaternion(yaw: float) -> Quaternion:
    """Quaternion of a rotation by ``yaw`` [rad] about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def quaternion_yaw(q: Quaternion) -> float:
    """Yaw angle [rad] of a quaternion (ZYX convention), in (-π, π]."""
    return geometry.quaternion_yaw(q.x, q.y, q.z, q.w)


def all_finite(*values: float) -> bool:
    """True when every value is a finite float."""
    return all(math.isfinite(v) for v in values)
