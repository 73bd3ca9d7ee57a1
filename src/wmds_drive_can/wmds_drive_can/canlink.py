"""The bridge's side of the python-can bus: reading and sending from the cycle, back-off, re-open.

No threads: the node's cycle calls :meth:`CanLink.receive` first (every frame
waiting on the bus, non-blocking, handed to the callback with its arrival time,
:class:`wmds_common.canbus.WaitingFrames`) and then :meth:`CanLink.send` for each
batch (non-blocking sends; the input-to-CAN latency of batches that carry a stamp
is recorded). A receive thread and a send thread fed by a queue cost a GIL
hand-off and a wake-up for every frame (some 2850/s) and every batch.

On a failure the link backs off (``bus_retry_min`` doubling up to
``bus_retry_max``): the batches given meanwhile are stale and dropped (counted),
the first one after the back-off is tried; a bus that cannot be opened, or keeps
failing for :data:`REOPEN_AFTER`, is closed and opened again from the cycle. The
healthy path does none of that. Nothing here raises into the node: failures are
counted and described.

A real bus's faults go to :attr:`CanLink.health`
(:class:`wmds_common.core.can_errors.BusHealth`): error frames (socketcan delivers
them whatever the id filters; so does ``wmds_multicast``) are decoded and counted, the
controller state follows them and python-can's ``bus.state``
(:meth:`CanLink.poll_state`), and a send refused for a full transmit queue (``ENOBUFS``,
"Transmit buffer full", a simulated bus's full buffer) is counted with the frames of
the batch given up, backs off like any failure, but is no broken link: the bus is
neither marked disconnected nor re-opened for it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
import logging
import time
from typing import Any

import can
from wmds_common.canbus import describe_bus, open_bus, WaitingFrames
from wmds_common.core.can_errors import BusHealth, is_tx_queue_full

from .core.feedback import Frame

__all__ = ['CanLink', 'LinkStats']

_log = logging.getLogger('wmds_drive_can.canlink')

#: Consecutive failing time after which the bus is closed and opened again [s].
REOPEN_AFTER = 2.0


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Counters of the link, read by the node.

    Attributes
    ----------
    connected : bool
        The bus is open and the last send succeeded.
    frames_sent, send_failures, batches_dropped, reopens : int
        Counters since start (``send_failures`` counts receive errors too).
    last_error : str
        The last failure, naming the bus ('' when none yet).
    failing_since : float
        Monotonic time of the first failure of the current run of failures, or nan.
    """

    connected: bool
    frames_sent: int
    send_failures: int
    batches_dropped: int
    reopens: int
    last_error: str
    failing_since: float


class CanLink:
    """Open the bus; read and send when the node's cycle asks (one thread: the caller's).

    Parameters
    ----------
    params : mapping
        ``can_interface``, ``can_channel``, ``can_bitrate``.
    rx_ids : sequence of int
        Ids to receive (a filter; everything else is dropped by the bus or here).
    on_frame : callable
        ``on_frame(can_id, data, arrival, is_remote, is_extended)``: every received
        frame with an id of ``rx_ids`` (its data as bytes, ``b''`` for a remote frame)
        and its arrival time [s, monotonic], called from :meth:`receive` (no
        ``can.Message`` is built on ``wmds_multicast``).
    clock : callable
        Returns the ROS time now [s], for latencies against header stamps.
    retry_min, retry_max : float > 0
        Back-off range after failures [s].
    """

    def __init__(self, params: Mapping[str, Any], rx_ids: Sequence[int],
                 on_frame: Callable[[int, bytes, float, bool, bool], object],
                 clock: Callable[[], float],
                 retry_min: float = 0.01, retry_max: float = 1.0) -> None:
        self.params = dict(params)
        self.name = describe_bus(params)
        self._ids = frozenset(rx_ids)
        self._filters = [{'can_id': i, 'can_mask': 0x7FF, 'extended': False} for i in rx_ids]
        self._on_frame = on_frame
        self._clock = clock
        self._retry_min = retry_min
        self._retry_max = retry_max
        self._bus: can.BusABC | None = None
        self._reader: WaitingFrames | None = None
        self._latencies: list[float] = []
        self._sent = 0
        self._failures = 0
        self._dropped = 0
        self._reopens = 0
        self._last_error = ''
        self._failing_since = float('nan')
        self._connected = False
        self._last_reopen = -1e9
        self._backoff = retry_min
        self._retry_at = -1e9     # monotonic time before which batches are dropped
        self._msg = can.Message(is_extended_id=False, dlc=0)
        self.health = BusHealth(self.name)

    @property
    def connected(self) -> bool:
        """The bus is open and the last send succeeded (cheaper than :meth:`stats`)."""
        return self._connected

    # -- life cycle ----------------------------------------------------------------------

    def start(self) -> CanLink:
        """Open the bus (a failure is recorded, :meth:`send` retries)."""
        self._open()
        return self

    def _fail(self, text: str) -> None:
        self._failures += 1
        self._last_error = text
        self._connected = False
        if self._failing_since != self._failing_since:   # nan: first of a run
            self._failing_since = time.monotonic()

    def _open(self) -> bool:
        try:
            bus = open_bus(self.params, can_filters=self._filters)
        except can.CanError as exc:
            self._fail(str(exc))
            return False
        self._bus, self._reader = bus, WaitingFrames(bus)
        self._connected = True
        return True

    def _close_bus(self) -> None:
        bus, self._bus, self._reader = self._bus, None, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:  # noqa: BLE001 - closing must not raise
                pass

    def close(self) -> None:
        """Close the bus (idempotent)."""
        self._close_bus()

    # -- receiving -----------------------------------------------------------------------

    def receive(self) -> int:
        """Hand every waiting frame of ``rx_ids`` to ``on_frame``; the count read.

        A receive error is counted and described like a send failure; the frames
        still waiting are read at the next call.
        """
        reader = self._reader
        if reader is None:
            return 0
        ids = self._ids
        on_frame = self._on_frame
        n = 0
        try:
            for arrival, can_id, data, remote, ext, error in reader.take():
                n += 1
                if error:
                    self.health.on_error_frame(can_id, data, arrival)
                elif can_id in ids:   # software-filtered buses: recv filtered
                    on_frame(can_id, data, arrival, remote, ext)
        except (can.CanError, OSError, ValueError) as exc:
            self._fail(f'receive error on {self.name}: {exc}')
        return n

    # -- sending -------------------------------------------------------------------------

    def send(self, frames: list[Frame], stamp: float | None = None) -> None:
        """Send a batch now; ``stamp`` [s] (ROS time) gives its input-to-CAN latency.

        During a back-off after a failure the batch is dropped (counted); a bus
        that is closed or keeps failing is re-opened first.
        """
        if not frames:
            return
        now = time.monotonic()
        if now < self._retry_at:
            self._dropped += 1
            return
        bus = self._bus
        failing = self._failing_since
        if bus is None or (failing == failing and now - failing > REOPEN_AFTER
                           and now - self._last_reopen > REOPEN_AFTER):
            self._last_reopen = now
            self._close_bus()
            if not self._open():
                self._back_off(now)
                return
            self._reopens += 1
            bus = self._bus
            assert bus is not None
        if self._send_batch(bus, frames):
            self._backoff = self._retry_min
            if stamp is not None:
                self._latencies.append(self._clock() - stamp)
        else:
            self._back_off(now)

    def _back_off(self, now: float) -> None:
        self._dropped += 1
        self._retry_at = now + self._backoff
        self._backoff = min(2.0 * self._backoff, self._retry_max)

    def send_now(self, frames: list[Frame]) -> bool:
        """Send a batch regardless of a back-off (shutdown path); True when all went out."""
        bus = self._bus
        if bus is None:
            return False
        return self._send_batch(bus, frames)

    def _send_batch(self, bus: can.BusABC, frames: list[Frame]) -> bool:
        send_data = getattr(bus, 'send_data', None)   # wmds_multicast: no can.Message
        msg = self._msg
        for k, frame in enumerate(frames):
            try:
                if send_data is not None:
                    send_data(frame.can_id, frame.data, 0.0)
                else:
                    msg.arbitration_id = frame.can_id
                    msg.data = bytearray(frame.data)
                    msg.dlc = len(frame.data)
                    bus.send(msg, timeout=0.0)
            except (can.CanError, OSError, ValueError) as exc:
                text = f'send of 0x{frame.can_id:03X} on {self.name} failed: {exc}'
                code = getattr(exc, 'error_code', None) or getattr(exc, 'errno', None)
                if is_tx_queue_full(code, str(exc), isinstance(exc, can.CanTimeoutError)):
                    self.health.on_tx_full(len(frames) - k, text, time.monotonic())
                    self._last_error = text
                    return False
                self._fail(text)
                return False
            self._sent += 1
        self._connected = True
        self._failing_since = float('nan')
        self.health.on_sent()
        return True

    def poll_state(self) -> None:
        """Read python-can's ``bus.state`` into :attr:`health` (interfaces without one: ACTIVE)."""
        bus = self._bus
        if bus is None:
            return
        try:
            state = bus.state
        except (can.CanError, NotImplementedError, OSError, AttributeError):
            return
        self.health.on_driver_state(getattr(state, 'name', 'ACTIVE'), time.monotonic())

    # -- reading the counters ------------------------------------------------------------

    def take_latencies(self) -> list[float]:
        """The latencies measured since the last call [s]."""
        out, self._latencies = self._latencies, []
        return out

    def stats(self) -> LinkStats:
        """The counters now."""
        return LinkStats(self._connected, self._sent, self._failures, self._dropped,
                         self._reopens, self._last_error, self._failing_since)
