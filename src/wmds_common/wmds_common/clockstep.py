"""Wake an executor when the system clock is stepped back.

The Fast DDS of the PyPI wheels waits, in ``rmw_wait``, with
``pthread_cond_timedwait`` on the system clock (``nm -D`` on
``librmw_fastrtps_shared_cpp.so`` shows no ``pthread_cond_clockwait``). A wait
that is in progress when the system clock is stepped back therefore lasts the
length of the step longer, whatever the timers' clock: measured here, a plant
published nothing for the 5 s of a 5 s step back. Nodes woken by messages go on;
nodes driven by their own timers (the plant, the vehicle input) stop, and with
them the chain. Builds on glibc 2.30 or newer (apt Jazzy on Ubuntu 24.04) wait
on the monotonic clock and are not affected.

:class:`ClockStepWaker` watches the offset between the system and the monotonic
clock from a thread (``time.sleep`` runs on the monotonic clock) and, on a step,
wakes the executor through its guard condition: the wait ends and the next one
is computed on the new system time. A step stops a node for at most one watch
period.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Protocol

from rclpy.exceptions import InvalidHandle

from .core.clock import describe_step, LOGGED_STEP_NS, WallAnchor

__all__ = ['ClockStepWaker', 'WATCH_PERIOD']

#: How often the waker compares the clocks [s]: the longest a step stops a node.
WATCH_PERIOD = 0.02


class _Wakeable(Protocol):
    def wake(self) -> None: ...


class ClockStepWaker:
    """A daemon thread that wakes ``executor`` whenever the system clock steps.

    Parameters
    ----------
    executor
        Anything with ``wake()``: an rclpy executor (its guard condition is in
        every wait of the stock executor and of :class:`StreamExecutor`).
    logger
        An rclpy logger; steps of :data:`LOGGED_STEP_NS` or more are logged.
    period
        Watch period [s].
    """

    def __init__(self, executor: _Wakeable, logger: Any = None,
                 period: float = WATCH_PERIOD) -> None:
        self._executor = executor
        self._logger = logger
        self._period = period
        self._anchor = WallAnchor()
        self._running = True
        self._thread = threading.Thread(target=self._watch, name='clock_step_waker',
                                        daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        anchor = self._anchor
        while self._running:
            step = anchor.update(time.monotonic_ns(), time.time_ns(), time.monotonic_ns())
            if step:
                try:
                    self._executor.wake()
                except InvalidHandle:  # the executor was shut down meanwhile: nothing to wake
                    return
                if self._logger is not None and abs(step) >= LOGGED_STEP_NS:
                    self._logger.warn(f'{describe_step(step)}: executor woken')
            time.sleep(self._period)

    def stop(self) -> None:
        """End the thread (within one period)."""
        self._running = False
        self._thread.join(timeout=1.0)
