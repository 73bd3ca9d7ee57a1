"""The bridge's side of the python-can bus: receive thread, send thread, back-off, re-open.

The ROS executor never waits on CAN I/O: it hands frame batches to
:meth:`CanLink.send` (a bounded queue) and reads what arrived through the
callback given to the link (called in the receive thread, a ``can.Notifier``).
The send thread (``can-tx <bus>``) sends each batch, records the input-to-CAN
latency of batches that carry a stamp, and on a failure backs off
(``bus_retry_min`` doubling up to ``bus_retry_max``), drops what became stale
meanwhile, and re-opens the bus when it cannot be opened or keeps failing.
Nothing here raises into the node: failures are counted and described.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
import logging
import queue
import threading
import time
from typing import Any

import can
from wmds_common.canbus import describe_bus, open_bus

from .core.drive import Frame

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
        Counters since start.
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


class _Listener(can.Listener):
    def __init__(self, on_frame: Callable[[can.Message], None],
                 on_error: Callable[[Exception], None]) -> None:
        self._on_frame = on_frame
        self._on_error = on_error

    def on_message_received(self, msg: can.Message) -> None:
        self._on_frame(msg)

    def on_error(self, exc: Exception) -> None:
        self._on_error(exc)


class CanLink:
    """Open the bus, receive in a notifier thread, send from a thread of its own.

    Parameters
    ----------
    params : mapping
        ``can_interface``, ``can_channel``, ``can_bitrate``.
    rx_ids : sequence of int
        Ids to receive (a filter; everything else is dropped by the bus).
    on_frame : callable
        Called in the receive thread with every received ``can.Message``.
    clock : callable
        Returns the ROS time now [s], for latencies against header stamps.
    retry_min, retry_max : float > 0
        Back-off range after failures [s].
    queue_size : int
        Batches waiting at most; beyond that the oldest is dropped.
    """

    def __init__(self, params: Mapping[str, Any], rx_ids: Sequence[int],
                 on_frame: Callable[[can.Message], None], clock: Callable[[], float],
                 retry_min: float = 0.01, retry_max: float = 1.0,
                 queue_size: int = 64) -> None:
        self.params = dict(params)
        self.name = describe_bus(params)
        self._filters = [{'can_id': i, 'can_mask': 0x7FF, 'extended': False} for i in rx_ids]
        self._on_frame = on_frame
        self._clock = clock
        self._retry_min = retry_min
        self._retry_max = retry_max
        self._queue: queue.Queue[tuple[list[Frame], float | None]] = queue.Queue(queue_size)
        self._lock = threading.Lock()
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._stop = threading.Event()
        self._latencies: list[float] = []
        self._sent = 0
        self._failures = 0
        self._dropped = 0
        self._reopens = 0
        self._last_error = ''
        self._failing_since = float('nan')
        self._connected = False
        self._last_reopen = -1e9
        self._thread = threading.Thread(target=self._run, name=f'can-tx {self.name}',
                                        daemon=True)

    # -- life cycle ----------------------------------------------------------------------

    def start(self) -> CanLink:
        """Open the bus (a failure is recorded, the thread retries) and start sending."""
        self._open()
        self._thread.start()
        return self

    def _fail(self, text: str) -> None:
        with self._lock:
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
        listener = _Listener(self._on_frame, self._on_rx_error)
        try:
            notifier = can.Notifier(bus, [listener], timeout=0.1)
        except Exception as exc:  # noqa: BLE001 - any failure here is a bus failure
            bus.shutdown()
            self._fail(f'cannot start the receive thread on {self.name}: {exc}')
            return False
        with self._lock:
            self._bus, self._notifier = bus, notifier
            self._connected = True
        return True

    def _close_bus(self) -> None:
        with self._lock:
            bus, notifier = self._bus, self._notifier
            self._bus = self._notifier = None
        if notifier is not None:
            try:
                notifier.stop(timeout=1.0)
            except Exception:  # noqa: BLE001 - closing must not raise
                pass
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:  # noqa: BLE001
                pass

    def _on_rx_error(self, exc: Exception) -> None:
        self._fail(f'receive error on {self.name}: {exc}')

    def stop_sender(self) -> None:
        """Stop the send thread; the bus stays open for :meth:`send_now` (idempotent)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def close(self) -> None:
        """Stop the send thread, the notifier and the bus (idempotent)."""
        self.stop_sender()
        self._close_bus()

    # -- sending -------------------------------------------------------------------------

    def send(self, frames: list[Frame], stamp: float | None = None) -> None:
        """Queue a batch; ``stamp`` [s] (ROS time) gives its input-to-CAN latency."""
        if not frames:
            return
        try:
            self._queue.put_nowait((frames, stamp))
        except queue.Full:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                pass
            with self._lock:
                self._dropped += 1
            try:
                self._queue.put_nowait((frames, stamp))
            except queue.Full:
                pass

    def send_now(self, frames: list[Frame]) -> bool:
        """Send a batch from the calling thread (shutdown path); True when all went out."""
        with self._lock:
            bus = self._bus
        if bus is None:
            return False
        return self._send_batch(bus, frames)

    def _send_batch(self, bus: can.BusABC, frames: list[Frame]) -> bool:
        for frame in frames:
            msg = can.Message(arbitration_id=frame.can_id, data=frame.data,
                              is_extended_id=False)
            try:
                bus.send(msg, timeout=0.01)
            except (can.CanError, OSError, ValueError) as exc:
                self._fail(f'send of 0x{frame.can_id:03X} on {self.name} failed: {exc}')
                return False
            with self._lock:
                self._sent += 1
        with self._lock:
            self._connected = True
            self._failing_since = float('nan')
        return True

    def _drain(self) -> None:
        dropped = 0
        while True:
            try:
                self._queue.get_nowait()
                dropped += 1
            except queue.Empty:
                break
        with self._lock:
            self._dropped += dropped

    def _run(self) -> None:
        backoff = self._retry_min
        while not self._stop.is_set():
            with self._lock:
                bus = self._bus
                failing = self._failing_since
            now = time.monotonic()
            stuck = (bus is not None and failing == failing and now - failing > REOPEN_AFTER
                     and now - self._last_reopen > REOPEN_AFTER)
            if bus is None or stuck:
                self._last_reopen = now
                self._close_bus()
                if not self._open():
                    self._stop.wait(backoff)
                    backoff = min(2.0 * backoff, self._retry_max)
                    self._drain()
                    continue
                with self._lock:
                    self._reopens += 1
                    bus = self._bus
                assert bus is not None
            try:
                frames, stamp = self._queue.get(timeout=0.05)
            except queue.Empty:
                continue
            if self._send_batch(bus, frames):
                backoff = self._retry_min
                if stamp is not None:
                    latency = self._clock() - stamp
                    with self._lock:
                        self._latencies.append(latency)
            else:
                with self._lock:
                    self._dropped += 1
                self._stop.wait(backoff)
                backoff = min(2.0 * backoff, self._retry_max)
                self._drain()

    # -- reading the counters ------------------------------------------------------------

    def take_latencies(self) -> list[float]:
        """The latencies measured since the last call [s]."""
        with self._lock:
            out, self._latencies = self._latencies, []
        return out

    def stats(self) -> LinkStats:
        """The counters now."""
        with self._lock:
            return LinkStats(self._connected, self._sent, self._failures, self._dropped,
                             self._reopens, self._last_error, self._failing_since)
