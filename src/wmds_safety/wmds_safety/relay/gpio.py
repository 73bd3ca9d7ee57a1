"""``gpio``: a relay on a GPIO line through libgpiod's Python bindings (``gpiod`` >= 2).

``gpiod`` is imported only when this driver is selected. Two modes
(``gpio_mode``):

- ``toggle`` (default): every keep-alive inverts the line, a square wave of
  half period ``relay_keepalive_period_ms``. The wave must drive a charge pump
  or a retriggerable monostable that holds the relay only while edges keep
  coming, so a frozen or dead watchdog (line stuck high or low) drops it.
- ``level``: the line is active while fed. A watchdog frozen with the line
  active keeps the relay closed: use it only behind an external hardware
  watchdog.

The open command drives the line inactive. An optional input line
(``gpio_estop_line`` >= 0) reads the emergency-stop contact (active = pressed).
There is no relay feedback line: ``relay_closed`` is the commanded value.
"""

from __future__ import annotations

from collections.abc import Mapping
import logging
import math
import time
from typing import Any

from wmds_safety.core.relay_protocol import RelayStatus
from wmds_safety.relay import RelayDriver, RelayDriverError, RelayFeedback

__all__ = ['GpioDriver']

_log = logging.getLogger(__name__)


class GpioDriver(RelayDriver):
    """A relay on one GPIO output line.

    Parameters
    ----------
    chip : str
        GPIO chip device, e.g. ``/dev/gpiochip0``.
    line : int
        Offset of the output line.
    mode : str
        ``toggle`` or ``level``.
    estop_line : int
        Offset of the emergency-stop input line, -1 for none.
    keepalive_period : float > 0
        [s].
    slack : float >= 0
        [s].

    Raises
    ------
    RelayDriverError
        ``gpiod`` is missing or the lines cannot be requested.
    """

    name = 'gpio'
    has_feedback = False

    def __init__(self, chip: str, line: int, mode: str, estop_line: int,
                 keepalive_period: float, slack: float = 0.0) -> None:
        super().__init__(keepalive_period, slack)
        if mode not in ('toggle', 'level'):
            raise ValueError(f'gpio_mode = {mode!r}, must be toggle or level')
        try:
            import gpiod
            from gpiod.line import Direction, Value
        except ImportError as exc:
            raise RelayDriverError(
                'relay driver gpio: the libgpiod Python bindings (module gpiod >= 2) are not '
                f'installed: {exc}') from exc
        self._value_on = Value.ACTIVE
        self._value_off = Value.INACTIVE
        self.chip = chip
        self.line = line
        self.mode = mode
        self.estop_line = estop_line
        config = {line: gpiod.LineSettings(direction=Direction.OUTPUT,
                                           output_value=Value.INACTIVE)}
        if estop_line >= 0:
            config[estop_line] = gpiod.LineSettings(direction=Direction.INPUT)
        try:
            self._request = gpiod.request_lines(chip, consumer='wmds_watchdog', config=config)
        except (OSError, ValueError) as exc:
            raise RelayDriverError(f'relay driver gpio: cannot request line {line} '
                                   f'(estop line {estop_line}) on {chip}: {exc}') from exc
        self._level = False
        self._ready()

    @classmethod
    def from_params(cls, params: Mapping[str, Any], slack: float = 0.0) -> GpioDriver:
        """Build from ``gpio_chip``, ``gpio_line``, ``gpio_mode``, ``gpio_estop_line``."""
        return cls(str(params['gpio_chip']), int(params['gpio_line']),
                   str(params['gpio_mode']), int(params['gpio_estop_line']),
                   1e-3 * float(params['relay_keepalive_period_ms']), slack)

    def _set(self, level: bool) -> None:
        try:
            self._request.set_value(self.line, self._value_on if level else self._value_off)
        except OSError as exc:
            raise RelayDriverError(f'relay driver gpio: cannot set line {self.line} on '
                                   f'{self.chip}: {exc}') from exc
        self._level = level

    def _send_keepalive(self, counter: int) -> None:
        self._set(not self._level if self.mode == 'toggle' else True)

    def _send_open(self) -> None:
        self._set(False)

    def _read_status(self) -> RelayFeedback:
        estop = False
        if self.estop_line >= 0:
            try:
                estop = self._request.get_value(self.estop_line) == self._value_on
            except OSError as exc:
                raise RelayDriverError(f'relay driver gpio: cannot read the emergency-stop '
                                       f'line {self.estop_line} on {self.chip}: {exc}') from exc
        return RelayFeedback(RelayStatus(relay_closed=self.feeding, estop_pressed=estop),
                             time.monotonic() if self.estop_line >= 0 else -math.inf)

    def _close(self) -> None:
        try:
            self._request.release()
        except OSError as exc:
            _log.warning('relay driver gpio: release of %s failed: %s', self.chip, exc)
