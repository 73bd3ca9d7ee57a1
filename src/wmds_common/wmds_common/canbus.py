"""Opening the python-can bus from the three CAN parameters, the same in every node."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import can

__all__ = ['open_bus', 'describe_bus']


def describe_bus(params: Mapping[str, Any]) -> str:
    """``'udp_multicast:239.74.163.2'`` for logs and error messages."""
    return f"{params['can_interface']}:{params['can_channel']}"


def open_bus(params: Mapping[str, Any], **kwargs: Any) -> can.BusABC:
    """Open ``can.Bus`` from ``can_interface``, ``can_channel``, ``can_bitrate``.

    Raises
    ------
    can.CanInitializationError
        With the interface and channel named in the message.
    """
    interface = params['can_interface']
    channel = params['can_channel']
    options: dict[str, Any] = dict(kwargs)
    if interface not in ('virtual', 'udp_multicast'):
        options.setdefault('bitrate', params['can_bitrate'])
    try:
        return can.Bus(interface=interface, channel=channel, **options)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise can.CanInitializationError(
            f'cannot open CAN bus {describe_bus(params)}: {exc}') from exc
