"""Plane geometry shared by the nodes and the readers (no ROS)."""

from __future__ import annotations

import math

__all__ = ['quaternion_yaw']


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw angle [rad] of the unit quaternion (x, y, z, w) (ZYX convention), in (-π, π].

    Examples
    --------
    >>> round(quaternion_yaw(0.0, 0.0, math.sin(0.25), math.cos(0.25)), 12)
    0.5
    """
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
