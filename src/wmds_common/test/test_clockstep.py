"""ClockStepWaker: woken by a real step of the system clock, and by nothing else.

The steps are real ``clock_settime`` calls (CAP_SYS_TIME, skipped without it) of
3 ms, each undone by the opposite step at once: the host's other processes see
the clock off by a few microseconds at most.
"""

from __future__ import annotations

import threading
import time

import pytest
from wmds_common.clockstep import ClockStepWaker, open_step_timerfd

STEP_NS = 3_000_000  # above WallAnchor's 1 ms tolerance


def _clock_refused() -> str:
    try:
        time.clock_settime_ns(time.CLOCK_REALTIME, time.time_ns())  # a step of about 0
    except (PermissionError, OSError) as exc:
        return f'stepping the system clock needs CAP_SYS_TIME: {exc}'
    return ''


_CLOCK_REFUSED = _clock_refused()


def _timerfd_missing() -> str:
    try:
        fd = open_step_timerfd()
    except OSError as exc:
        return f'no timerfd here: {exc}'
    import os
    os.close(fd)
    return ''


_TIMERFD_MISSING = _timerfd_missing()


class _Executor:
    """Counts wake() calls; ``woken`` is set at each."""

    def __init__(self) -> None:
        self.count = 0
        self.woken = threading.Event()

    def wake(self) -> None:
        self.count += 1
        self.woken.set()


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, text: str) -> None:
        self.lines.append(text)

    def warn(self, text: str) -> None:
        self.lines.append(text)


def _voluntary_switches(tid: int) -> int:
    with open(f'/proc/self/task/{tid}/status') as f:
        return int(f.read().split('voluntary_ctxt_switches:')[1].split()[0])


def _step_and_back(executor: _Executor) -> list[bool]:
    """Step the clock +3 ms, wait for the wake, step it back, wait again."""
    woken = []
    for sign in (1, -1):
        executor.woken.clear()
        time.clock_settime_ns(time.CLOCK_REALTIME, time.time_ns() + sign * STEP_NS)
        woken.append(executor.woken.wait(5.0))
    return woken


@pytest.mark.skipif(bool(_TIMERFD_MISSING), reason=_TIMERFD_MISSING)
def test_the_timerfd_is_used_where_there_is_one() -> None:
    waker = ClockStepWaker(_Executor())
    try:
        assert waker.mode == 'timerfd'
    finally:
        waker.stop()


@pytest.mark.skipif(bool(_TIMERFD_MISSING), reason=_TIMERFD_MISSING)
def test_without_a_step_the_thread_never_wakes() -> None:
    """1 s without a step: the thread has not run once (the polling woke 50 times)."""
    executor = _Executor()
    waker = ClockStepWaker(executor)
    try:
        deadline = time.monotonic() + 5.0
        while waker.native_id is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert waker.native_id is not None, 'the waker thread did not start'
        time.sleep(0.1)  # into its poll
        before, loops = _voluntary_switches(waker.native_id), waker.loops
        time.sleep(1.0)
        assert (_voluntary_switches(waker.native_id) - before, waker.loops - loops) == (0, 0)
        assert executor.count == 0
    finally:
        waker.stop()


@pytest.mark.skipif(bool(_TIMERFD_MISSING), reason=_TIMERFD_MISSING)
@pytest.mark.skipif(bool(_CLOCK_REFUSED), reason=_CLOCK_REFUSED)
def test_a_real_step_of_the_system_clock_wakes_the_executor() -> None:
    executor, logger = _Executor(), _Logger()
    waker = ClockStepWaker(executor, logger)
    try:
        assert _step_and_back(executor) == [True, True]
        assert executor.count == waker.wakes == 2
        anchor = waker.anchor
        assert anchor.steps == 2, 'both steps measured by the WallAnchor'
        assert anchor.largest_step_ns >= STEP_NS // 2
        assert logger.lines == [], 'steps under 50 ms are counted, not logged'
    finally:
        waker.stop()


@pytest.mark.skipif(bool(_CLOCK_REFUSED), reason=_CLOCK_REFUSED)
def test_the_polling_fallback_wakes_on_a_step_too() -> None:
    executor = _Executor()
    waker = ClockStepWaker(executor, period=0.005, use_timerfd=False)
    try:
        assert waker.mode == 'polling'
        assert _step_and_back(executor) == [True, True]
        assert executor.count == 2
    finally:
        waker.stop()


def test_stop_ends_the_thread_in_either_mode() -> None:
    for use_timerfd in (True, False):
        waker = ClockStepWaker(_Executor(), use_timerfd=use_timerfd)
        waker.stop()
        assert not waker._thread.is_alive(), waker.mode  # noqa: SLF001


def test_an_executor_that_is_gone_ends_the_thread() -> None:
    from rclpy.exceptions import InvalidHandle

    class Gone:
        def wake(self) -> None:
            raise InvalidHandle('shut down')

    if _CLOCK_REFUSED:
        pytest.skip(_CLOCK_REFUSED)
    waker = ClockStepWaker(Gone())
    try:
        time.clock_settime_ns(time.CLOCK_REALTIME, time.time_ns() + STEP_NS)
        time.clock_settime_ns(time.CLOCK_REALTIME, time.time_ns() - STEP_NS)
        waker._thread.join(5.0)  # noqa: SLF001
        assert not waker._thread.is_alive()  # noqa: SLF001
    finally:
        waker.stop()
