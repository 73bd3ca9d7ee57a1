"""Wake an executor when the system clock is stepped.

The Fast DDS of the PyPI wheels waits, in ``rmw_wait``, with
``pthread_cond_timedwait`` on the system clock (``nm -D`` on
``librmw_fastrtps_shared_cpp.so`` shows no ``pthread_cond_clockwait``). A wait
that is in progress when the system clock is stepped back therefore lasts the
length of the step longer, whatever the timers' clock: measured here, a plant
published nothing for the 5 s of a 5 s step back. Nodes woken by messages go on;
nodes driven by their own timers (the plant, the vehicle input) stop, and with
them the chain. Builds on glibc 2.30 or newer (apt Jazzy on Ubuntu 24.04) wait
on the monotonic clock and are not affected.

:class:`ClockStepWaker` is a thread that sleeps until the kernel reports a step
and then wakes the executor through its guard condition: the wait ends and the
next one is computed on the new system time.

- Linux: a ``timerfd`` on ``CLOCK_REALTIME`` armed with ``TFD_TIMER_ABSTIME |
  TFD_TIMER_CANCEL_ON_SET`` for a time far in the future; its read fails with
  ``ECANCELED`` whenever the system clock is set (``clock_settime``,
  ``settimeofday``, an NTP step, a resume from suspend). The thread sleeps in
  ``poll`` on it and on a pipe that :meth:`ClockStepWaker.stop` writes to: no
  wake-up at all while the clock runs (the polling it replaced woke every 20 ms,
  350 wake-ups/s over the seven nodes, each taking the interpreter lock from the
  node's main thread). A slewed clock (``adjtime``, chrony's gradual
  corrections) is no step and wakes nothing. Python 3.11 has no
  ``os.timerfd_create`` (3.13 has): the calls go through :mod:`ctypes` to libc.
- Elsewhere, or when the timerfd cannot be made: the thread compares the
  offset between the system and the monotonic clocks every
  :data:`WATCH_PERIOD` (``time.sleep`` runs on the monotonic clock), and says
  so once in the log. A step then stops a node for at most one watch period.

Either way the step is measured with :class:`~wmds_common.core.clock.WallAnchor`
and logged when it is :data:`~wmds_common.core.clock.LOGGED_STEP_NS` or larger.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import select
import sys
import threading
import time
from typing import Any, Protocol

from rclpy.exceptions import InvalidHandle

from .core.clock import describe_step, LOGGED_STEP_NS, WallAnchor

__all__ = ['ClockStepWaker', 'WATCH_PERIOD', 'open_step_timerfd']

#: How often the polling fallback compares the clocks [s]: the longest a step stops a node.
WATCH_PERIOD = 0.02

_CLOCK_REALTIME = 0
_TFD_CLOEXEC = 0o2000000
_TFD_NONBLOCK = 0o4000
_TFD_TIMER_ABSTIME = 1
_TFD_TIMER_CANCEL_ON_SET = 2
#: The timer's expiry (system time, 2100-01-01) [s]: never reached, only cancelled.
_FAR_FUTURE_S = 4_102_444_800
#: Readings of the clocks tried after a step for one whose bracket is narrow enough.
_MEASURE_TRIES = 5


class _Timespec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [('it_interval', _Timespec), ('it_value', _Timespec)]


def open_step_timerfd() -> int:
    """A non-blocking timerfd whose read fails with ``ECANCELED`` when the system clock is set.

    Raises
    ------
    OSError
        Not Linux, no libc to load, or a call refused (the message says which).
    """
    if not sys.platform.startswith('linux'):
        raise OSError(f'no timerfd on {sys.platform}')
    libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
    create, settime = libc.timerfd_create, libc.timerfd_settime
    create.argtypes = [ctypes.c_int, ctypes.c_int]
    create.restype = ctypes.c_int
    settime.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Itimerspec),
                        ctypes.POINTER(_Itimerspec)]
    settime.restype = ctypes.c_int
    fd = create(_CLOCK_REALTIME, _TFD_CLOEXEC | _TFD_NONBLOCK)
    if fd < 0:
        err = ctypes.get_errno()
        raise OSError(err, f'timerfd_create: {os.strerror(err)}')
    spec = _Itimerspec(it_value=_Timespec(_FAR_FUTURE_S, 0))
    if settime(fd, _TFD_TIMER_ABSTIME | _TFD_TIMER_CANCEL_ON_SET, ctypes.byref(spec), None) < 0:
        err = ctypes.get_errno()
        os.close(fd)
        raise OSError(err, f'timerfd_settime: {os.strerror(err)}')
    return fd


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
        An rclpy logger; steps of :data:`LOGGED_STEP_NS` or more are logged, and
        so is the fallback to polling.
    period
        Watch period of the polling fallback [s].
    use_timerfd
        False: poll even where the timerfd is available (for tests and comparison).

    Attributes
    ----------
    mode : str
        ``'timerfd'`` or ``'polling'``.
    wakes : int
        Executor wake-ups so far (one per step seen).
    loops : int
        Wake-ups of the thread so far (timerfd: one per clock set; polling: one
        per period).
    """

    def __init__(self, executor: _Wakeable, logger: Any = None,
                 period: float = WATCH_PERIOD, use_timerfd: bool = True) -> None:
        self._executor = executor
        self._logger = logger
        self._period = period
        self._anchor = WallAnchor()
        self._measure()  # the first reading sets the offset
        self._running = True
        self.wakes = 0
        self.loops = 0
        self.native_id: int | None = None
        self._timerfd = -1
        self._stop_r = self._stop_w = -1
        self.mode = 'polling'
        if use_timerfd:
            try:
                self._timerfd = open_step_timerfd()
                self._stop_r, self._stop_w = os.pipe()
                self.mode = 'timerfd'
            except (OSError, AttributeError) as exc:  # AttributeError: libc without timerfd_*
                if self._timerfd >= 0:
                    os.close(self._timerfd)
                    self._timerfd = -1
                if logger is not None:
                    logger.info(f'clock step waker: no timerfd ({exc}); comparing the clocks '
                                f'every {period * 1e3:g} ms instead')
        target = self._watch_timerfd if self.mode == 'timerfd' else self._watch_polling
        self._thread = threading.Thread(target=target, name='clock_step_waker', daemon=True)
        self._thread.start()

    @property
    def anchor(self) -> WallAnchor:
        """The offset of the system clock from the monotonic clock, as last measured."""
        return self._anchor

    def _measure(self) -> int:
        """Read the clocks (retrying a preempted reading); the step of the offset [ns]."""
        anchor = self._anchor
        for _ in range(_MEASURE_TRIES):
            before = time.monotonic_ns()
            wall = time.time_ns()
            after = time.monotonic_ns()
            if after - before <= anchor.max_bracket_ns or anchor.offset_ns is None:
                return anchor.update(before, wall, after)
        return 0

    def _on_step(self, step: int) -> bool:
        """Wake the executor; False when it is gone (the thread ends)."""
        try:
            self._executor.wake()
        except InvalidHandle:  # the executor was shut down meanwhile: nothing to wake
            return False
        self.wakes += 1
        if self._logger is not None and abs(step) >= LOGGED_STEP_NS:
            self._logger.warn(f'{describe_step(step)}: executor woken')
        return True

    def _watch_timerfd(self) -> None:
        self.native_id = threading.get_native_id()
        poller = select.poll()
        poller.register(self._timerfd, select.POLLIN)
        poller.register(self._stop_r, select.POLLIN)
        try:
            while self._running:
                events = poller.poll()
                self.loops += 1
                if not self._running or any(fd == self._stop_r for fd, _ in events):
                    return
                try:
                    os.read(self._timerfd, 8)
                    # expired (the clock was set past 2100): arm it again
                    os.close(self._timerfd)
                    poller.unregister(self._timerfd)
                    self._timerfd = open_step_timerfd()
                    poller.register(self._timerfd, select.POLLIN)
                    continue
                except BlockingIOError:
                    continue
                except OSError as exc:
                    if exc.errno != errno.ECANCELED:
                        raise
                # ECANCELED: the system clock was set. Every set wakes the executor,
                # whatever the measured step (a set to the same time measures ~0).
                if not self._on_step(self._measure()):
                    return
        finally:
            for fd in (self._timerfd, self._stop_r):
                try:
                    os.close(fd)
                except OSError:
                    pass

    def _watch_polling(self) -> None:
        self.native_id = threading.get_native_id()
        while self._running:
            self.loops += 1
            step = self._measure()
            if step and not self._on_step(step):
                return
            time.sleep(self._period)

    def stop(self) -> None:
        """End the thread (at once with the timerfd, within one period when polling)."""
        self._running = False
        if self._stop_w >= 0:
            try:
                os.write(self._stop_w, b'x')
            except OSError:
                pass
        self._thread.join(timeout=1.0)
        if self._stop_w >= 0:
            os.close(self._stop_w)
            self._stop_w = -1
