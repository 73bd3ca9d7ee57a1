r"""The lifting brake's sequence (method.md §6) as a small state machine.

The clamps hold pre-loaded springs while the relay powers them. States and
transitions (the table is :data:`TRANSITIONS`):

``PADS_UP``
    Normal operation: the wheels carry the base. Relay opens → ``DROPPING``.
``DROPPING``
    The clamps let go; the knee levers push the pads down for
    ``release_delay`` (default 20 ms) while the wheels still carry the base.
    Once released the springs finish the stroke whatever the relay does:
    after the delay → ``PADS_DOWN``.
``PADS_DOWN``
    The pads carry the base and brake it by sliding friction; the wheels have
    no contact. Relay closed and the base at rest → ``LIFTING``.
``LIFTING``
    The clamps are re-cocked (assumed: by an actuator, ``reset_delay``,
    default 0.5 s; the prototype may need a manual reset). Relay opens →
    ``PADS_DOWN``; after the delay → ``PADS_UP``.

The plant starts in ``PADS_DOWN`` (relay open at power-up) unless told otherwise.

Examples
--------
>>> b = LiftingBrake(release_delay=0.02, reset_delay=0.5, state=BrakeState.PADS_UP)
>>> b.update(0.0, relay_closed=False, at_rest=False)
<BrakeState.DROPPING: 'dropping'>
>>> b.update(0.0195, False, False), b.update(0.02, False, False)
(<BrakeState.DROPPING: 'dropping'>, <BrakeState.PADS_DOWN: 'pads_down'>)
"""

from __future__ import annotations

import enum
import math

__all__ = ['BrakeState', 'TRANSITIONS', 'LiftingBrake']


class BrakeState(enum.Enum):
    """States of the lifting brake."""

    PADS_UP = 'pads_up'
    DROPPING = 'dropping'
    PADS_DOWN = 'pads_down'
    LIFTING = 'lifting'

    @property
    def on_pads(self) -> bool:
        """The pads carry the base (the wheels have no contact)."""
        return self in (BrakeState.PADS_DOWN, BrakeState.LIFTING)


#: (state, event) → next state. Events: relay_open, relay_closed_at_rest, delay_over.
TRANSITIONS: dict[tuple[BrakeState, str], BrakeState] = {
    (BrakeState.PADS_UP, 'relay_open'): BrakeState.DROPPING,
    (BrakeState.DROPPING, 'delay_over'): BrakeState.PADS_DOWN,
    (BrakeState.PADS_DOWN, 'relay_closed_at_rest'): BrakeState.LIFTING,
    (BrakeState.LIFTING, 'relay_open'): BrakeState.PADS_DOWN,
    (BrakeState.LIFTING, 'delay_over'): BrakeState.PADS_UP,
}


class LiftingBrake:
    """The brake's state over time.

    Parameters
    ----------
    release_delay : float >= 0
        From the relay opening to the pads taking the load [s].
    reset_delay : float >= 0
        From the relay closing (base at rest) to the wheels carrying again [s].
    state : BrakeState
        Initial state.

    Attributes
    ----------
    state : BrakeState
        The present state.
    since : float
        When the present state was entered [s].
    relay_opened_at : float or None
        When the relay last opened while the pads were up [s].
    pads_down_at : float or None
        When the pads last took the load [s].
    """

    def __init__(self, release_delay: float = 0.02, reset_delay: float = 0.5,
                 state: BrakeState = BrakeState.PADS_DOWN) -> None:
        for name, value in (('release_delay', release_delay), ('reset_delay', reset_delay)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} = {value} s, must be >= 0')
        self.release_delay = release_delay
        self.reset_delay = reset_delay
        self.state = state
        self.since = 0.0
        self.relay_opened_at: float | None = None
        self.pads_down_at: float | None = None

    def _go(self, event: str, t: float) -> None:
        nxt = TRANSITIONS[(self.state, event)]
        self.state = nxt
        self.since = t
        if nxt is BrakeState.DROPPING:
            self.relay_opened_at = t
        elif nxt is BrakeState.PADS_DOWN and event == 'delay_over':
            self.pads_down_at = t

    def update(self, t: float, relay_closed: bool, at_rest: bool) -> BrakeState:
        """Advance to time ``t`` [s] with the relay's state; return the new state."""
        s = self.state
        if s is BrakeState.PADS_UP and not relay_closed:
            self._go('relay_open', t)
        if self.state is BrakeState.DROPPING and t - self.since >= self.release_delay - 1e-9:
            self._go('delay_over', t)
        elif self.state is BrakeState.PADS_DOWN and relay_closed and at_rest:
            self._go('relay_closed_at_rest', t)
        elif self.state is BrakeState.LIFTING:
            if not relay_closed:
                self._go('relay_open', t)
            elif t - self.since >= self.reset_delay - 1e-9:
                self._go('delay_over', t)
        return self.state
