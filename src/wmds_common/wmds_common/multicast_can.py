"""``wmds_multicast``: a simulated CAN bus over UDP multicast that filters below Python.

python-can's ``udp_multicast`` sends every frame to one group and port, so every
bus on it receives, and msgpack-decodes, every frame (its own too) and filters in
Python. On the simulated bus of a session (some 2950 frames/s) that was the
largest single CPU cost of the graph. This interface gives the simulation the
filtering socketcan does in the kernel::

    bus = can.Bus(interface='wmds_multicast', channel='239.74.163.2',
                  can_filters=[{'can_id': 0x181, 'can_mask': 0x7FF, 'extended': False}])

Design
------
*Blocks.* Frames are spread over 144 UDP ports of the channel's multicast group,
one per block of CAN ids:

- a standard (11-bit) id goes to block ``id >> 4`` (0-127: 16 ids a block);
- an extended (29-bit) id goes to block ``128 + ((id >> 4) & 0xF)`` (128-143).

Block ``b`` is UDP port ``port + b`` (``port`` 29960 by default, so 29960-30103, and
30104 for error frames;
``udp_multicast`` uses 43113). The ports lie below Linux's ephemeral range
(32768-60999): a socket bound to port 0 anywhere on the machine (a bus's own send
socket, Fast DDS's) may get a port in that range, and bound to INADDR_ANY without
``SO_REUSEADDR`` it makes the bind of a block socket fail with EADDRINUSE (seen in
CI with the first choice, 43200). They also lie in a gap of DDS's port map (7400 +
250 domain + offsets: domain 90 takes 29900 upwards, two ports per participant from
29910, so up to 25 participants of domain 90 leave them free). A bus opens one
receive socket for each block its ``can_filters`` can match (no filters: all 144,
the bench's sniffer), so the kernel never queues, and Python never reads, a frame
of another block. One id always maps to one socket: frames of one id arrive in the
order they were sent (as on a real bus; frames of different ids may interleave
differently in different receivers).
Inside a block the filters are applied in software, before a
:class:`can.Message` is built, with python-can's matching rule exactly
(:meth:`can.BusABC.set_filters`); :meth:`_recv_internal` reports
``already_filtered``.

*Error frames.* As on socketcan, where the kernel delivers a controller's error
frames (``is_error_frame``, the error class bits as ``arbitration_id``,
:mod:`wmds_common.core.can_errors`) to every socket whatever its id filters, an error
frame travels on a port of its own, :data:`ERROR_BLOCK` (``port + 144``), which every
bus receives (``receive_error_frames``, default True, python-can's
``ignore_rx_error_frames`` inverted); the filters do not apply to it. On the simulated
bus an error frame is sent by whoever emulates the fault (the plant) and reaches every
bus of the group, as a fault of the wires does every controller.

*Isolation.* Each receive socket is bound to the group address itself (not
INADDR_ANY) with ``IP_MULTICAST_ALL`` = 0 set before the bind, so a bus receives
only datagrams sent to its own group: graphs on different channels (tests running
in parallel) do not see each other, even on the same ports.

*Own frames.* As socketcan by default (``recv_own_msgs`` off) a bus does not
receive the frames it sent. All frames leave through one send socket on a port of
its own, with the source address of the group's route; a datagram from exactly that
address and port is dropped right after the receive call, before it is decoded.

*Wire format.* One frame per datagram, 16 bytes, little-endian
(:data:`FRAME`): version (u8, 1), flags (u8: 1 extended, 2 remote, 4 error
frame, other bits 0), DLC (u8, 0-8), reserved (u8, 0), arbitration id (u32), data
(8 bytes, zero-padded; the first DLC bytes count; none for a remote frame, whose
DLC is the requested length). A datagram of another size, version or flag, a
DLC above 8, an id out of range for its kind or sent to the port of another block
is *malformed*: counted (:attr:`WmdsMulticastBus.stats`), logged at most once
every 10 s, never delivered; the reader goes on. CAN FD is not carried (sending an
FD frame raises :class:`can.CanOperationError`).

*Time stamps.* ``Message.timestamp`` is the kernel's receive time of the datagram
(``SO_TIMESTAMPNS``, wall clock, ``time.time()`` seconds), as socketcan gives it:
the time the frame was queued on the receiving socket, not the time it was read.
Where the kernel gives no stamp, the time of reading.

*Cost per frame.* One ``recvmsg`` call per frame: the sockets found readable are
read without blocking until empty (round robin), and only when all are empty does
the bus wait in ``epoll`` (one ``epoll`` object over all its sockets; its file
descriptor is :meth:`fileno`, readable whenever a frame waits). Sending is one
``sendto`` on a non-blocking socket (it waits for ``timeout`` only if the socket's
buffer is full). Beside python-can's ``recv`` and ``send``, the bus takes and gives a
frame as its fields (:meth:`WmdsMulticastBus.recv_fields`,
:meth:`WmdsMulticastBus.send_data`: the same datagrams, filters and errors): the
plant and the bridge read and send every frame of their cycle so
(:class:`wmds_common.canbus.WaitingFrames`, :func:`wmds_common.canbus.frame_sender`),
without the :class:`can.Message` that costs about a microsecond a frame.

Limits
------
IPv4 groups only; the datagrams go where the kernel routes the group (the project
routes 239.74.0.0/16 to the loopback, ``make net`` and
:mod:`wmds_bringup.netns`), with TTL ``hop_limit`` (1: never beyond the first
router). :meth:`set_filters` after construction opens and closes sockets; call it
only while no other thread is receiving. A bus opened while others send misses the
frames sent before its sockets joined (as on a real bus).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence
import errno
import ipaddress
import logging
import select
import socket
import struct
import sys
import time
from typing import Any

import can

__all__ = ['BLOCKS', 'DEFAULT_PORT', 'ERROR_BLOCK', 'FRAME', 'WmdsMulticastBus', 'block_of',
           'blocks_for_filters', 'encode_frame']

_log = logging.getLogger(__name__)

#: The first UDP port of a channel's blocks (block ``b`` is ``DEFAULT_PORT + b``).
DEFAULT_PORT = 29960
#: Standard-id blocks (``id >> 4``).
STD_BLOCKS = 128
#: Extended-id blocks (``128 + ((id >> 4) & 0xF)``).
EXT_BLOCKS = 16
#: All blocks of a channel.
BLOCKS = STD_BLOCKS + EXT_BLOCKS
#: The port offset that carries error frames (received by every bus, filters or not).
ERROR_BLOCK = BLOCKS
#: The datagram of one frame: version, flags, dlc, reserved, arbitration id, data.
FRAME = struct.Struct('<BBBBI8s')
VERSION = 1
FLAG_EXTENDED, FLAG_REMOTE, FLAG_ERROR = 1, 2, 4
_FLAGS = FLAG_EXTENDED | FLAG_REMOTE | FLAG_ERROR
_STD_MAX, _EXT_MAX = 0x7FF, 0x1FFFFFFF

#: Receive buffer asked for each block socket [bytes] (the kernel doubles it and caps
#: it at net.core.rmem_max). Six inverters' cyclic replies plus the bridge's setpoints
#: are about 3500 frames/s; the 208 KiB default (some 200 datagrams, 60 ms) overflowed
#: during a stall of a loaded process (frames dropped silently, UDP RcvbufErrors; an
#: enable sequence failed for a lost reply). 512 KiB rides out about 0.3 s; much more
#: only turns an overloaded receiver's drops into seconds of backlog.
DEFAULT_RECEIVE_BUFFER = 512 * 1024

#: Linux socket options not exported by Python's socket module.
_IP_MULTICAST_ALL = 49
_SO_TIMESTAMPNS = 35
_TIMESPEC = struct.Struct('@ll')
_ANC_SIZE = socket.CMSG_SPACE(_TIMESPEC.size) if hasattr(socket, 'CMSG_SPACE') else 0
#: Malformed datagrams are logged at most once per this interval [s].
_LOG_INTERVAL = 10.0


def _source_address(group: str, port: int) -> str:
    """The address the kernel sends datagrams to ``group`` from (its route's source)."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect((group, port))   # picks the route; sends nothing
        return str(probe.getsockname()[0])
    finally:
        probe.close()


def block_of(can_id: int, extended: bool) -> int:
    """The block (0-143) that carries ``can_id``; see the module docstring."""
    return STD_BLOCKS + ((can_id >> 4) & 0xF) if extended else can_id >> 4


def _std_ids_matching(filters: Sequence[can.typechecking.CanFilter]) -> frozenset[int]:
    """Standard ids that match at least one filter (python-can's rule)."""
    ids: set[int] = set()
    for f in filters:
        if f.get('extended', False) is True:  # type: ignore[comparison-overlap]
            continue
        c, m = int(f['can_id']), int(f['can_mask'])
        ids.update(i for i in range(_STD_MAX + 1) if (i ^ c) & m == 0)
    return frozenset(ids)


def _ext_filters(filters: Sequence[can.typechecking.CanFilter]) -> tuple[tuple[int, int], ...]:
    """(can_id, can_mask) of the filters that can match extended ids."""
    return tuple((int(f['can_id']), int(f['can_mask'])) for f in filters
                 if f.get('extended', True) is not False)  # type: ignore[comparison-overlap]


def _ext_blocks(ext_filters: Iterable[tuple[int, int]]) -> set[int]:
    blocks: set[int] = set()
    for c, m in ext_filters:
        if c & m & ~_EXT_MAX:
            continue  # needs a bit above bit 28: matches no extended id
        blocks.update(STD_BLOCKS + k for k in range(EXT_BLOCKS)
                      if ((k << 4) ^ c) & m & 0xF0 == 0)
    return blocks


def blocks_for_filters(filters: Sequence[can.typechecking.CanFilter] | None) -> list[int]:
    """The blocks a bus with these ``can_filters`` must receive (sorted; all if none)."""
    if not filters:
        return list(range(BLOCKS))
    blocks = {i >> 4 for i in _std_ids_matching(filters)} | _ext_blocks(_ext_filters(filters))
    return sorted(blocks)


def encode_frame(msg: can.Message) -> bytes:
    """The datagram of ``msg``.

    Raises
    ------
    ValueError
        An id out of range for its kind, a DLC above 8, or more than 8 data bytes.
    can.CanOperationError
        A CAN FD frame (not carried).
    """
    if msg.is_fd:
        raise can.CanOperationError('wmds_multicast carries classic CAN only, not CAN FD')
    can_id, ext = msg.arbitration_id, msg.is_extended_id
    if not 0 <= can_id <= (_EXT_MAX if ext else _STD_MAX):
        raise ValueError(f'CAN id 0x{can_id:X} out of range for an '
                         f'{"extended" if ext else "standard"} frame')
    dlc = msg.dlc
    if not 0 <= dlc <= 8 or len(msg.data) > 8:
        raise ValueError(f'DLC {dlc} / {len(msg.data)} data bytes: classic CAN has 0-8')
    flags = ((FLAG_EXTENDED if ext else 0) | (FLAG_REMOTE if msg.is_remote_frame else 0)
             | (FLAG_ERROR if msg.is_error_frame else 0))
    return FRAME.pack(VERSION, flags, dlc, 0, can_id,
                      b'' if msg.is_remote_frame else bytes(msg.data))


class WmdsMulticastBus(can.BusABC):
    """The simulated CAN bus with per-block sockets (see the module docstring).

    Parameters
    ----------
    channel : str
        An IPv4 multicast group (``'239.74.163.2'``): the bus. Buses on other groups
        never see its frames.
    can_filters : list of dict, optional
        python-can filters; they choose the blocks received and are applied exactly.
    port : int within [1, 65535 - 143]
        UDP port of block 0 (default :data:`DEFAULT_PORT`).
    hop_limit : int >= 1
        TTL of the datagrams.
    receive_own_messages : bool
        Must be False (the bus never receives its own frames).
    receive_buffer : int >= 0
        ``SO_RCVBUF`` asked for each block socket [bytes]
        (:data:`DEFAULT_RECEIVE_BUFFER`); 0 keeps the kernel's default.
    receive_error_frames : bool
        Receive the error frames of the group (default True, as socketcan).

    Attributes
    ----------
    stats : dict of str to int
        ``received`` datagrams read, ``own`` of them dropped as this bus's own,
        ``filtered`` dropped by the filters, ``malformed`` dropped as malformed,
        ``delivered`` frames returned.
    """

    def __init__(self, channel: str = '239.74.163.2',
                 can_filters: can.typechecking.CanFilters | None = None,
                 port: int = DEFAULT_PORT, hop_limit: int = 1,
                 receive_own_messages: bool = False,
                 receive_buffer: int = DEFAULT_RECEIVE_BUFFER,
                 receive_error_frames: bool = True, **kwargs: Any) -> None:
        if receive_own_messages:
            raise can.CanInterfaceNotImplementedError(
                'wmds_multicast never receives its own frames (receive_own_messages)')
        try:
            group = ipaddress.ip_address(str(channel))
        except ValueError:
            group = None
        if not isinstance(group, ipaddress.IPv4Address) or not group.is_multicast:
            raise ValueError(f'wmds_multicast channel {channel!r}: not an IPv4 multicast group '
                             '(224.0.0.0/4)')
        if not 1 <= int(port) <= 65535 - BLOCKS:
            raise ValueError(f'wmds_multicast port {port}: block 0 must be in '
                             f'[1, {65535 - BLOCKS}]')
        if int(hop_limit) < 1:
            raise ValueError(f'wmds_multicast hop_limit {hop_limit}: must be >= 1')
        if int(receive_buffer) < 0:
            raise ValueError(f'wmds_multicast receive_buffer {receive_buffer} bytes: '
                             'must be >= 0')
        self._receive_buffer = int(receive_buffer)
        self._error_frames = bool(receive_error_frames)
        self.channel = str(group)
        self.channel_info = f'wmds_multicast {self.channel}:{port}+'
        self._group = self.channel
        self._port = int(port)
        self._dest = [(self._group, self._port + b) for b in range(BLOCKS + 1)]
        self.stats = {'received': 0, 'own': 0, 'filtered': 0, 'malformed': 0, 'delivered': 0}
        self._log_after = 0.0
        self._unlogged = 0
        self._closed = False
        self._rx: dict[int, tuple[socket.socket, int]] = {}   # block → (socket, block)
        self._by_fd: dict[int, tuple[socket.socket, int]] = {}
        self._ready: deque[tuple[socket.socket, int]] = deque()
        self._filtering = False
        self._std_ids: frozenset[int] = frozenset()
        self._ext: tuple[tuple[int, int], ...] = ()
        self._epoll = select.epoll() if hasattr(select, 'epoll') else None
        self._tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, int(hop_limit))
            self._tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            # A port of its own; the kernel gives its datagrams the source address of
            # the group's route. By that pair every receiver (this bus included) knows
            # the datagrams of this bus. (Neither connected nor bound to that address:
            # on Linux either stops the datagrams looping back to local receivers.)
            self._tx.bind(('0.0.0.0', 0))
            self._own = (_source_address(self._group, self._port), self._tx.getsockname()[1])
            self._tx.setblocking(False)
            super().__init__(channel=self.channel, can_filters=can_filters, **kwargs)
        except (OSError, ValueError) as exc:
            self._close_sockets()
            raise can.CanInitializationError(
                f'wmds_multicast {self.channel}: cannot open the bus: {exc}') from exc
        except BaseException:
            self._close_sockets()
            raise

    # -- filters and sockets ------------------------------------------------------------

    def _apply_filters(self, filters: can.typechecking.CanFilters | None) -> None:
        self._filtering = bool(filters)
        self._std_ids = _std_ids_matching(filters) if filters else frozenset()
        self._ext = _ext_filters(filters) if filters else ()
        wanted = set(blocks_for_filters(filters))
        if self._error_frames:
            wanted.add(ERROR_BLOCK)
        for block in sorted(set(self._rx) - wanted):
            sock, _ = self._rx.pop(block)
            self._forget(sock)
        for block in sorted(wanted - set(self._rx)):
            self._open_block(block)
        self._ready = deque(entry for entry in self._ready if entry[1] in wanted)

    def _open_block(self, block: int) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if self._receive_buffer:
                try:
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self._receive_buffer)
                except OSError:
                    pass  # the default buffer: frames may be lost under load, nothing else
            if sys.platform.startswith('linux'):
                # Only the groups this socket joined, set before the bind: no datagram
                # of another group is ever queued here.
                sock.setsockopt(socket.IPPROTO_IP, _IP_MULTICAST_ALL, 0)
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
            sock.bind(self._dest[block])   # the group address: its datagrams only
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                            socket.inet_aton(self._group) + socket.inet_aton('0.0.0.0'))
            sock.setblocking(False)
            entry = (sock, block)
            if self._epoll is not None:
                self._epoll.register(sock.fileno(), select.EPOLLIN)
        except BaseException:
            sock.close()
            raise
        self._rx[block] = entry
        self._by_fd[sock.fileno()] = entry

    def _forget(self, sock: socket.socket) -> None:
        fd = sock.fileno()
        self._by_fd.pop(fd, None)
        if self._epoll is not None and fd >= 0:
            try:
                self._epoll.unregister(fd)
            except (OSError, ValueError):
                pass
        sock.close()

    @property
    def receive_sockets(self) -> tuple[socket.socket, ...]:
        """The receive sockets, one per block received and the error frames' (for tests)."""
        return tuple(sock for sock, _ in self._rx.values())

    @property
    def blocks(self) -> list[int]:
        """The blocks of frames received (sorted; without :data:`ERROR_BLOCK`)."""
        return sorted(b for b in self._rx if b != ERROR_BLOCK)

    # -- receiving ---------------------------------------------------------------------

    def _malformed(self, reason: str) -> None:
        self.stats['malformed'] += 1
        self._unlogged += 1
        now = time.monotonic()
        if now >= self._log_after:
            _log.warning('%s: %d malformed datagram(s) dropped (%d in all), latest: %s',
                         self.channel_info, self._unlogged, self.stats['malformed'], reason)
            self._unlogged = 0
            self._log_after = now + _LOG_INTERVAL

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        got = self.recv_fields(timeout)
        if got is None:
            return None, True
        stamp, can_id, dlc, data, remote, ext, error = got
        return can.Message(
            timestamp=stamp, arbitration_id=can_id, is_extended_id=ext,
            is_remote_frame=remote, is_error_frame=error, dlc=dlc, data=data,
            channel=self.channel), True

    def recv_fields(self, timeout: float | None = None
                    ) -> tuple[float, int, int, bytes, bool, bool, bool] | None:
        """The next frame as its fields, without building a :class:`can.Message`; or None.

        What :meth:`recv` returns, as ``(timestamp [s, wall clock], arbitration_id, dlc,
        data, is_remote_frame, is_extended_id, is_error_frame)`` (``data`` is ``b''``
        for a remote frame): for loops that read every frame of a busy bus (building
        a ``can.Message`` costs about what reading its datagram does).

        Parameters
        ----------
        timeout : float or None
            The longest wait for a frame [s]; None waits without a limit, 0 only takes
            a frame already waiting.

        Raises
        ------
        can.CanOperationError
            The bus is shut down, or receiving failed.
        """
        if self._closed:
            raise can.CanOperationError(f'{self.channel_info}: the bus is shut down')
        ready = self._ready
        stats = self.stats
        own = self._own
        deadline: float | None = None
        last_look = False
        while True:
            while ready:
                entry = ready[0]
                try:
                    data, anc, _flags, addr = entry[0].recvmsg(FRAME.size + 1, _ANC_SIZE)
                except BlockingIOError:
                    ready.popleft()
                    continue
                except OSError as exc:
                    raise can.CanOperationError(
                        f'{self.channel_info}: receiving failed: {exc}') from exc
                ready.rotate(-1)
                stats['received'] += 1
                if addr == own:
                    stats['own'] += 1
                    continue
                if len(data) != FRAME.size:
                    self._malformed(f'{len(data)} bytes from {addr[0]}:{addr[1]} '
                                    f'(a frame is {FRAME.size})')
                    continue
                version, flags, dlc, reserved, can_id, payload = FRAME.unpack(data)
                ext = flags & FLAG_EXTENDED
                error = flags & FLAG_ERROR
                if (version != VERSION or reserved or flags & ~_FLAGS or dlc > 8
                        or can_id > (_EXT_MAX if ext else _STD_MAX)
                        or (ERROR_BLOCK if error else block_of(can_id, bool(ext)))
                        != entry[1]):
                    self._malformed(f'version {version}, flags 0x{flags:02X}, dlc {dlc}, '
                                    f'id 0x{can_id:X} on block {entry[1]} from '
                                    f'{addr[0]}:{addr[1]}')
                    continue
                if self._filtering and not error and not (
                        any((can_id ^ c) & m == 0 for c, m in self._ext) if ext
                        else can_id in self._std_ids):
                    stats['filtered'] += 1
                    continue
                if anc:
                    sec, nsec = _TIMESPEC.unpack_from(anc[0][2])
                    stamp = sec + 1e-9 * nsec
                else:
                    stamp = time.time()
                stats['delivered'] += 1
                if flags & FLAG_REMOTE:
                    return stamp, can_id, dlc, b'', True, bool(ext), bool(error)
                return stamp, can_id, dlc, payload[:dlc], False, bool(ext), bool(error)
            # Nothing waiting: wait for a socket (after the deadline, one last look).
            if timeout is None:
                wait = -1.0
            else:
                now = time.monotonic()
                if deadline is None:
                    deadline = now + max(timeout, 0.0)
                wait = deadline - now
                if wait <= 0.0:
                    if last_look:
                        return None
                    last_look, wait = True, 0.0
            got = self._wait(wait)
            if not got and wait >= 0.0:
                return None
            ready.extend(got)

    def _wait(self, wait: float) -> list[tuple[socket.socket, int]]:
        """The sockets readable within ``wait`` [s] (< 0: no limit)."""
        try:
            if self._epoll is not None:
                events = self._epoll.poll(wait if wait >= 0 else -1)
                by_fd = self._by_fd
                return [by_fd[fd] for fd, _ in events if fd in by_fd]
            socks = [sock for sock, _ in self._rx.values()]
            readable, _, _ = select.select(socks, [], [], None if wait < 0 else wait)
            return [self._by_fd[s.fileno()] for s in readable]
        except (OSError, ValueError) as exc:
            if self._closed:
                raise can.CanOperationError(f'{self.channel_info}: the bus is shut down') from exc
            raise can.CanOperationError(f'{self.channel_info}: waiting failed: {exc}') from exc

    def fileno(self) -> int:
        """A file descriptor readable whenever a frame may be waiting (the epoll object)."""
        if self._epoll is None:
            raise NotImplementedError('wmds_multicast: no single descriptor without epoll')
        return self._epoll.fileno()

    # -- sending -----------------------------------------------------------------------

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` to every other bus on the channel.

        Raises
        ------
        can.CanOperationError
            The socket refused it (or a CAN FD frame).
        can.CanTimeoutError
            The send buffer stayed full for ``timeout`` [s].
        ValueError
            A frame classic CAN cannot carry (see :func:`encode_frame`).
        """
        if self._closed:
            raise can.CanOperationError(f'{self.channel_info}: the bus is shut down')
        self._sendto(encode_frame(msg), self._dest[
            ERROR_BLOCK if msg.is_error_frame
            else block_of(msg.arbitration_id, msg.is_extended_id)], timeout)

    def send_data(self, can_id: int, data: bytes, timeout: float | None = None) -> None:
        """Send a standard-id data frame given by its fields, without a :class:`can.Message`.

        The same datagram, and the same errors, as :meth:`send` of
        ``can.Message(arbitration_id=can_id, data=data, is_extended_id=False)``; for
        loops that send many frames (building the message costs about what the send does).

        Parameters
        ----------
        can_id : int within [0, 0x7FF]
            11-bit identifier.
        data : bytes
            0 to 8 data bytes (the DLC is their number).
        timeout : float or None
            The longest wait for room in a full send buffer [s].
        """
        if self._closed:
            raise can.CanOperationError(f'{self.channel_info}: the bus is shut down')
        if not 0 <= can_id <= _STD_MAX:
            raise ValueError(f'CAN id 0x{can_id:X} out of range for a standard frame')
        dlc = len(data)
        if dlc > 8:
            raise ValueError(f'DLC {dlc} / {dlc} data bytes: classic CAN has 0-8')
        self._sendto(FRAME.pack(VERSION, 0, dlc, 0, can_id, data), self._dest[can_id >> 4],
                     timeout)

    def _sendto(self, packet: bytes, dest: tuple[str, int], timeout: float | None) -> None:
        try:
            self._tx.sendto(packet, dest)
            return
        except BlockingIOError:
            pass
        except OSError as exc:
            raise can.CanOperationError(f'{self.channel_info}: sending failed: {exc}') from exc
        # The send buffer is full: wait for room, once.
        _, writable, _ = select.select([], [self._tx], [], timeout)
        if not writable:
            raise can.CanTimeoutError(f'{self.channel_info}: send buffer full for {timeout} s')
        try:
            self._tx.sendto(packet, dest)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                raise can.CanTimeoutError(f'{self.channel_info}: send buffer full') from exc
            raise can.CanOperationError(f'{self.channel_info}: sending failed: {exc}') from exc

    # -- closing -----------------------------------------------------------------------

    def _close_sockets(self) -> None:
        self._closed = True
        for sock, _ in list(self._rx.values()):
            try:
                self._forget(sock)
            except OSError:
                pass
        self._rx.clear()
        self._by_fd.clear()
        self._ready.clear()
        for closable in (self._tx, self._epoll):
            if closable is not None:
                try:
                    closable.close()
                except OSError:
                    pass

    def shutdown(self) -> None:
        """Close every socket; a second call does nothing (BusABC.shutdown is idempotent too)."""
        if getattr(self, '_closed', True):   # closed, or the constructor failed early
            return
        super().shutdown()
        self._close_sockets()

    @staticmethod
    def _detect_available_configs() -> list[can.typechecking.AutoDetectedConfig]:
        return [{'interface': 'wmds_multicast', 'channel': '239.74.163.2'}]
