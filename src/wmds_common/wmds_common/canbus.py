"""Opening the python-can bus from the three CAN parameters, the same in every node.

Only python-can's public API: ``can.Bus(interface=..., channel=..., ...)``, so
every interface opens the same way and nothing here depends on an interface's
insides. The simulation's bus is ``wmds_multicast``
(:mod:`wmds_common.multicast_can`, a python-can plugin registered under the
``can.interface`` entry point: one multicast port per block of 16 ids, filters
below Python, groups isolated, no own frames, its receive buffer sized by its own
``receive_buffer`` option). ``udp_multicast`` (python-can's: every frame to every
bus of the host on its port, whatever the group; the kernel's default receive
buffer), ``socketcan`` and ``virtual`` open as python-can ships them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
import select
import time
from typing import Any

import can

__all__ = ['FILTERED_BELOW_RECV', 'SIMULATED_INTERFACES', 'WaitingFrames', 'describe_bus',
           'frame_sender', 'open_bus']

#: Interfaces without a bit rate (simulated buses).
SIMULATED_INTERFACES = ('virtual', 'udp_multicast', 'wmds_multicast')

#: Interfaces that apply ``can_filters`` below ``BusABC.recv`` (the kernel; the
#: sockets per id block): ``recv(timeout=0)`` returns a matching frame that waits
#: behind others. On the rest python-can filters in ``recv``, which then returns
#: ``None`` at the first frame that does not match.
FILTERED_BELOW_RECV = ('socketcan', 'wmds_multicast')


def describe_bus(params: Mapping[str, Any]) -> str:
    """``'wmds_multicast:239.74.163.2'`` for logs and error messages."""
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
    if interface not in SIMULATED_INTERFACES:
        options.setdefault('bitrate', params['can_bitrate'])
    try:
        bus = can.Bus(interface=interface, channel=channel, **options)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise can.CanInitializationError(
            f'cannot open CAN bus {describe_bus(params)}: {exc}') from exc
    return bus


class WaitingFrames:
    """Take every frame waiting on a bus without blocking, with its arrival time.

    For loops that read the bus themselves (no reader thread: a thread woke, and took
    the GIL, for every frame). ``bus.recv(0)`` also answers None for a frame its
    filters reject in software while more are waiting; when the bus has a file
    descriptor, the reading goes on while it is readable.

    The arrival time is the frame's receive stamp (python-can's ``timestamp``, wall
    clock) moved onto the monotonic clock with the offset at reading, so that frames
    read up to a cycle late do not look late; when a stamp is missing or implausible
    (more than 1 s off), or after the time of reading (the system clock stepped back
    meanwhile), the time of reading.
    """

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        try:
            fd = bus.fileno()
        except (NotImplementedError, OSError, AttributeError):
            fd = -1
        self._fd = fd if isinstance(fd, int) and fd >= 0 else None

    def readable(self) -> bool:
        """Whether the bus's descriptor has data (False without a descriptor)."""
        if self._fd is None:
            return False
        try:
            return bool(select.select((self._fd,), (), (), 0.0)[0])
        except (OSError, ValueError):
            return False

    def take(self) -> Iterator[tuple[float, int, bytes, bool, bool, bool]]:
        """Yield (arrival [s, monotonic], id, data, remote, extended, error) per waiting frame.

        The fields of python-can's message (``arbitration_id``, ``data`` as bytes,
        ``b''`` for a remote frame, ``is_remote_frame``, ``is_extended_id``,
        ``is_error_frame``); from ``wmds_multicast`` without building the message
        (:meth:`~wmds_common.multicast_can.WmdsMulticastBus.recv_fields`).

        Raises
        ------
        can.CanError
            From ``recv`` (the frames yielded before it are valid; the rest wait
            for the next call).
        """
        recv_fields = getattr(self.bus, 'recv_fields', None)
        recv = self.bus.recv if recv_fields is None else recv_fields
        monotonic = time.monotonic
        wall = time.time
        while True:
            got = recv(0.0)
            if got is None:
                if self.readable():
                    continue
                return
            now = monotonic()
            if recv_fields is None:
                remote = got.is_remote_frame
                stamp, can_id, data = got.timestamp, got.arbitration_id, (
                    b'' if remote else bytes(got.data))
                ext, error = got.is_extended_id, got.is_error_frame
            else:
                stamp, can_id, _dlc, data, remote, ext, error = got
            stamp += now - wall()   # the offset now: the clock may step
            yield (stamp if -1.0 < stamp - now <= 0.0 else now), can_id, data, remote, ext, error


def frame_sender(bus: can.BusABC) -> Callable[[int, bytes], None]:
    """``send(can_id, data)`` of standard-id data frames on ``bus``, the cheapest way it has.

    ``wmds_multicast``'s own ``send_data`` (no :class:`can.Message` per frame); on the
    other interfaces a message per frame through python-can's ``bus.send``. Raises what
    the bus's send raises.
    """
    send_data = getattr(bus, 'send_data', None)
    if send_data is not None:
        return send_data   # type: ignore[no-any-return]

    def send(can_id: int, data: bytes) -> None:
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
    return send
