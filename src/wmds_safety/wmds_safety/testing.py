"""A relay module on a python-can bus, for the watchdog's own tests and benchmark.

:class:`RelayModuleBus` runs :class:`~wmds_safety.core.relay_protocol.RelayModule`
(the module's rules of bamocar.md) in a named thread on a real bus: it reads the
keep-alive identifier, sends the status frame every ``status_period`` and
records when the relay opened and why, so that tests can assert on the module
side and the benchmark can time the trip. The plant (wmds_sim) has its own
emulation inside the simulated vehicle; this one lets the watchdog be tested
without it.
"""

from __future__ import annotations

import threading
import time

import can

from wmds_safety.core import relay_protocol as rp

__all__ = ['RelayModuleBus', 'RelayEvent']


class RelayEvent:
    """One change of the relay seen on the module side.

    Attributes
    ----------
    t : float
        Monotonic time [s].
    closed : bool
        The relay's new state.
    reason : str
        Why it opened ('' when it closed).
    """

    __slots__ = ('t', 'closed', 'reason')

    def __init__(self, t: float, closed: bool, reason: str) -> None:
        self.t = t
        self.closed = closed
        self.reason = reason

    def __repr__(self) -> str:
        return f'RelayEvent(t={self.t:.4f}, closed={self.closed}, reason={self.reason!r})'


class RelayModuleBus:
    """The relay module on ``udp_multicast`` (or any python-can interface).

    Parameters
    ----------
    channel : str
        The bus channel (the test's multicast group).
    interface : str
        python-can interface.
    keepalive_id, status_id : int
        Identifiers (``relay_keepalive_id``, ``relay_status_id``).
    timeout : float > 0
        Keep-alive time-out [s] (``relay_timeout_ms``).
    rearm_frames : int >= 1
        Valid frames to close again.
    status_period : float > 0
        Period of the status frame [s]; 0 sends none (a silent module).
    """

    def __init__(self, channel: str, interface: str = 'udp_multicast',
                 keepalive_id: int = 0x0F0, status_id: int = 0x0F1, timeout: float = 0.05,
                 rearm_frames: int = 10, status_period: float = 0.02) -> None:
        self.module = rp.RelayModule(timeout, rearm_frames)
        self.keepalive_id = keepalive_id
        self.status_id = status_id
        self.status_period = status_period
        self.bus = can.Bus(interface=interface, channel=channel)
        self.events: list[RelayEvent] = []
        self.commands: list[tuple[float, bytes]] = []
        self.keepalives = 0
        self.open_commands: list[float] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._send_status = status_period > 0.0
        self._thread = threading.Thread(target=self._run, name=f'relay-module-{channel}',
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_status = time.monotonic()
        closed = False
        while not self._stop.is_set():
            msg = self.bus.recv(timeout=0.002)
            t = time.monotonic()
            with self._lock:
                if (msg is not None and msg.arbitration_id == self.keepalive_id
                        and not msg.is_extended_id):
                    data = bytes(msg.data)
                    self.commands.append((t, data))
                    del self.commands[:-1000]
                    if data == rp.OPEN_COMMAND:
                        self.open_commands.append(t)
                    else:
                        self.keepalives += 1
                    self.module.on_command(data, t)
                now_closed = self.module.update(t)
                if now_closed != closed:
                    closed = now_closed
                    self.events.append(RelayEvent(t, closed,
                                                  '' if closed else self.module.open_reason))
                status = self.module.status()
            if self._send_status and t >= next_status:
                next_status = t + self.status_period
                self.bus.send(can.Message(arbitration_id=self.status_id, is_extended_id=False,
                                          data=rp.encode_status(status)))

    @property
    def closed(self) -> bool:
        """True while the relay is closed."""
        with self._lock:
            return self.module.closed

    def press_estop(self, pressed: bool = True) -> float:
        """Press (or release) the emergency stop; return the time [s]."""
        with self._lock:
            self.module.set_estop(pressed)
            return time.monotonic()

    def set_status_period(self, period: float) -> None:
        """Change the status period; 0 silences the module's status."""
        self.status_period = period
        self._send_status = period > 0.0

    def send_raw_status(self, data: bytes) -> None:
        """Send one status frame with arbitrary data (a malformed frame, for tests)."""
        self.bus.send(can.Message(arbitration_id=self.status_id, is_extended_id=False,
                                  data=data))

    def wait_closed(self, closed: bool, timeout: float) -> bool:
        """Wait until the relay is ``closed`` (or not); False on timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.closed == closed:
                return True
            time.sleep(0.005)
        return self.closed == closed

    def last_open(self) -> RelayEvent | None:
        """The last opening of the relay."""
        with self._lock:
            for event in reversed(self.events):
                if not event.closed:
                    return event
        return None

    def close(self) -> None:
        """Stop the thread and shut the bus down (twice is fine)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(2.0)
        self.bus.shutdown()

    def __enter__(self) -> RelayModuleBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
