"""``none``: no relay hardware (offline tests); the relay counts as closed while fed."""

from __future__ import annotations

from collections.abc import Mapping
import math
from typing import Any

from wmds_safety.core.relay_protocol import RelayStatus
from wmds_safety.relay import RelayDriver, RelayFeedback

__all__ = ['NoRelayDriver']


class NoRelayDriver(RelayDriver):
    """Records what would be sent; ``relay_closed`` follows the feeding.

    Nothing drops the clamps if this watchdog dies: never use it with hardware.
    """

    name = 'none'
    has_feedback = False

    def __init__(self, keepalive_period: float, slack: float = 0.0) -> None:
        super().__init__(keepalive_period, slack)
        self.opened = 0
        self._ready()

    @classmethod
    def from_params(cls, params: Mapping[str, Any], slack: float = 0.0) -> NoRelayDriver:
        """Build from ``relay_keepalive_period_ms``."""
        return cls(1e-3 * float(params['relay_keepalive_period_ms']), slack)

    def _send_keepalive(self, counter: int) -> None:
        pass

    def _send_open(self) -> None:
        self.opened += 1

    def _read_status(self) -> RelayFeedback:
        return RelayFeedback(RelayStatus(relay_closed=self.feeding, estop_pressed=False),
                             -math.inf)
