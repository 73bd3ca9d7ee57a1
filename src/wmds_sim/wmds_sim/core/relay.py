r"""Emulation of the clamp relay module (bamocar.md, "Clamp relay module"), device side.

Written from bamocar.md on its own terms (the watchdog's side lives in
:mod:`wmds_safety`); frame layouts are checked here byte by byte:

- keep-alive on ``keepalive_id``, DLC 2: ``[counter, counter ^ 0xA5]``;
- open command on the same id, DLC 1, data ``00``;
- status on ``status_id``, DLC 2, every ``status_period`` (20 ms):
  ``[relay closed, emergency stop pressed]``.

Rules, as implemented (energise to run, the relay starts open):

1. A keep-alive is **valid** when its check byte is right and its counter is the
   previous counter + 1 (mod 256). The first keep-alive after the module lost
   track (power-up, time-out, open command, malformed frame) has no previous
   counter and is valid if its check byte is right.
2. The relay **opens** at once on: the open command; a keep-alive with a wrong
   check byte; a keep-alive whose counter does not advance by exactly 1; any
   other frame on ``keepalive_id`` (wrong DLC, DLC 1 not ``00``) — a malformed
   frame is not a keep-alive; no valid keep-alive for more than ``timeout``
   (strictly more); the emergency-stop input pressed.
3. Every opening event resets the count of consecutive valid keep-alives. After
   a wrong counter the new counter becomes the reference (the next frame must
   follow it); after a wrong check byte, a malformed frame or the open command
   there is no reference (rule 1).
4. The relay **closes** when ``rearm_frames`` (10) consecutive valid keep-alives
   arrived, each within ``timeout`` of the previous, while the emergency stop
   is not pressed. Frames received while it is pressed do not count.
5. RTR frames on ``keepalive_id`` are ignored.

Examples
--------
>>> m = RelayModuleEmulator(0x0F0, 0x0F1, timeout=0.05, rearm_frames=2)
>>> for k, t in ((1, 0.0), (2, 0.02)):
...     _ = m.receive(CanFrame(0x0F0, bytes([k, k ^ 0xA5])), t)
>>> m.update(0.03), m.update(0.0705)
(True, False)
>>> m.open_reason
'no valid keep-alive for 50.5 ms > 50 ms'
"""

from __future__ import annotations

import math

from .types import CanFrame

__all__ = ['CHECK_XOR', 'RelayModuleEmulator']

#: Check byte = counter XOR this constant (bamocar.md).
CHECK_XOR = 0xA5


class RelayModuleEmulator:
    """The relay module's behaviour (rules in the module docstring).

    Parameters
    ----------
    keepalive_id, status_id : int
        CAN ids of the keep-alive/open command and of the status frame.
    timeout : float > 0
        Longest allowed gap between valid keep-alives [s].
    rearm_frames : int >= 1
        Consecutive valid keep-alives needed to close [-].
    status_period : float > 0
        Period of the status frame [s].
    """

    def __init__(self, keepalive_id: int = 0x0F0, status_id: int = 0x0F1,
                 timeout: float = 0.05, rearm_frames: int = 10,
                 status_period: float = 0.02) -> None:
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f'relay_timeout_ms = {timeout * 1e3} ms, must be > 0')
        if rearm_frames < 1:
            raise ValueError(f'relay_rearm_frames = {rearm_frames}, must be >= 1')
        if not (math.isfinite(status_period) and status_period > 0.0):
            raise ValueError(f'relay status period = {status_period} s, must be > 0')
        self.keepalive_id = keepalive_id
        self.status_id = status_id
        self.timeout = timeout
        self.rearm_frames = rearm_frames
        self.status_period = status_period
        self.closed = False
        self.estop_pressed = False
        self.valid_in_row = 0
        self.reference: int | None = None
        self.last_valid = -math.inf
        self.open_reason = 'power-up (no keep-alive yet)'
        self.opened_at: float | None = None
        self.invalid_frames = 0
        self._next_status = 0.0

    def _open(self, reason: str, t: float) -> None:
        if self.closed:
            self.opened_at = t
        self.open_reason = reason
        self.closed = False
        self.valid_in_row = 0

    def receive(self, frame: CanFrame, t: float) -> None:
        """Handle one frame on ``keepalive_id`` received at ``t`` [s]."""
        if frame.is_remote or frame.arbitration_id != self.keepalive_id:
            return
        data = frame.data
        if len(data) == 1 and data[0] == 0x00:
            self._open('open command', t)
            self.reference = None
            return
        if len(data) != 2:
            self.invalid_frames += 1
            self._open(f'malformed frame on 0x{self.keepalive_id:03X}: DLC {len(data)} '
                       f'({data.hex(" ")})', t)
            self.reference = None
            return
        counter, check = data[0], data[1]
        if check != counter ^ CHECK_XOR:
            self.invalid_frames += 1
            self._open(f'keep-alive check byte 0x{check:02X}, '
                       f'expected 0x{counter ^ CHECK_XOR:02X}', t)
            self.reference = None
            return
        self._expire(t)
        if self.reference is not None and counter != (self.reference + 1) % 256:
            self.invalid_frames += 1
            self._open(f'keep-alive counter {counter} after {self.reference}, '
                       f'must advance by exactly 1', t)
            self.reference = counter
            return
        self.reference = counter
        self.last_valid = t
        if self.estop_pressed:
            self.valid_in_row = 0
            return
        self.valid_in_row += 1
        if self.valid_in_row >= self.rearm_frames and not self.closed:
            self.closed = True
            self.opened_at = None

    def _expire(self, t: float) -> None:
        """The time-out rule at time ``t``: the module forgets the sequence."""
        if t - self.last_valid > self.timeout + 1e-9:
            if self.closed or self.valid_in_row:
                gap = t - self.last_valid
                self._open(f'no valid keep-alive for {gap * 1e3:.1f} ms > '
                           f'{self.timeout * 1e3:.0f} ms', t)
            self.valid_in_row = 0
            self.reference = None

    def press_estop(self, pressed: bool, t: float) -> None:
        """Press (True) or release (False) the hard-wired emergency-stop input."""
        self.estop_pressed = bool(pressed)
        if self.estop_pressed:
            self._open('emergency stop pressed', t)

    def update(self, t: float) -> bool:
        """Apply the time-out at ``t`` [s]; return whether the relay is closed."""
        self._expire(t)
        return self.closed

    def status_data(self) -> bytes:
        """Data of the status frame now."""
        return bytes([1 if self.closed else 0, 1 if self.estop_pressed else 0])

    def poll(self, t: float) -> list[CanFrame]:
        """The status frame when one is due at ``t`` [s] (every ``status_period``)."""
        if t + 1e-9 < self._next_status:
            return []
        self._next_status += self.status_period
        if self._next_status <= t:
            self._next_status = t + self.status_period
        return [CanFrame(self.status_id, self.status_data())]
