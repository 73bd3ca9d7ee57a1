"""Opening the python-can bus from the three CAN parameters, the same in every node.

The simulation's bus is ``wmds_multicast`` (:mod:`wmds_common.multicast_can`: one
multicast port per block of 16 ids, filters below Python, no own frames);
``udp_multicast`` (python-can's, every frame to every bus), ``socketcan`` and
``virtual`` open as before.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
import select
import socket
import sys
import time
from typing import Any

import can

__all__ = ['FILTERED_BELOW_RECV', 'SIMULATED_INTERFACES', 'WaitingFrames', 'describe_bus',
           'open_bus']

#: Interfaces without a bit rate (simulated buses).
SIMULATED_INTERFACES = ('virtual', 'udp_multicast', 'wmds_multicast')

#: Interfaces that apply ``can_filters`` below ``BusABC.recv`` (the kernel; the
#: sockets per id block): ``recv(timeout=0)`` returns a matching frame that waits
#: behind others. On the rest python-can filters in ``recv``, which then returns
#: ``None`` at the first frame that does not match.
FILTERED_BELOW_RECV = ('socketcan', 'wmds_multicast')

#: Linux socket option (not exported by Python's socket module): 0 = deliver only the
#: groups this socket joined. The default 1 delivers every group joined by any socket on
#: the host to every socket bound to the port, so two udp_multicast buses on different
#: groups (two tests running at once) would see each other's frames.
_IP_MULTICAST_ALL = 49


def _isolate_multicast_group(bus: can.BusABC) -> None:
    """Restrict a udp_multicast bus to its own group (Linux only; no-op elsewhere)."""
    sock = getattr(getattr(bus, '_multicast', None), '_socket', None)
    if sys.platform.startswith('linux') and isinstance(sock, socket.socket):
        level = socket.IPPROTO_IPV6 if sock.family == socket.AF_INET6 else socket.IPPROTO_IP
        option = 29 if sock.family == socket.AF_INET6 else _IP_MULTICAST_ALL  # IPV6_MULTICAST_ALL
        try:
            sock.setsockopt(level, option, 0)
        except OSError:
            return  # an old kernel: groups may cross-talk, nothing else changes
        # Between the bind (in can.Bus) and this option, datagrams of every group on
        # the port were delivered: drop what is queued (another graph's frames were
        # seen; a bus opened mid-traffic misses earlier frames anyway).
        sock.setblocking(False)
        try:
            while True:
                sock.recv(65536)
        except OSError:
            pass   # empty (BlockingIOError)
        finally:
            sock.setblocking(True)


#: Receive buffer asked for a udp_multicast socket [bytes] (the kernel doubles it and
#: caps it at net.core.rmem_max). Every bus also receives its own frames: six
#: inverters' cyclic replies plus the bridge's setpoints are about 3500 datagrams/s,
#: and the 208 KiB default (some 200 datagrams, 60 ms) overflowed during a stall of a
#: loaded process: frames dropped silently (UDP RcvbufErrors), an enable sequence
#: failed for a lost reply. 1 MiB rides out about 0.3 s; much more only turns an
#: overloaded receiver's drops into seconds of backlog (replies that come too late).
_UDP_RCVBUF = 512 * 1024


def _enlarge_receive_buffer(bus: can.BusABC) -> None:
    """Give a udp_multicast bus a receive buffer for 0.3 s of traffic, not 60 ms.

    A wmds_multicast bus gets the same buffer on each of its block sockets (each
    carries a part of the traffic; the kernel only charges what is queued).
    """
    sock = getattr(getattr(bus, '_multicast', None), '_socket', None)
    socks = [sock] if isinstance(sock, socket.socket) else list(
        getattr(bus, 'receive_sockets', ()))
    for s in socks:
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _UDP_RCVBUF)
        except OSError:
            pass  # the default buffer: frames may be lost under load, nothing else changes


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
    if interface == 'udp_multicast':
        _isolate_multicast_group(bus)
        _enlarge_receive_buffer(bus)
    elif interface == 'wmds_multicast':
        _enlarge_receive_buffer(bus)   # it isolates its groups itself, before binding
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

    def take(self) -> Iterator[tuple[float, can.Message]]:
        """Yield (arrival [s, monotonic], message) for every waiting frame.

        Raises
        ------
        can.CanError
            From ``recv`` (the frames yielded before it are valid; the rest wait
            for the next call).
        """
        recv = self.bus.recv
        monotonic = time.monotonic
        wall = time.time
        while True:
            msg = recv(0.0)
            if msg is None:
                if self.readable():
                    continue
                return
            now = monotonic()
            stamp = msg.timestamp + (now - wall())  # the offset now: the clock may step
            yield (stamp if -1.0 < stamp - now <= 0.0 else now), msg
