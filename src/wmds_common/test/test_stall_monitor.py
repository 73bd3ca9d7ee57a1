"""The stall monitor: real probe processes; a stall made by stopping them; the attribution rule."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from wmds_common.stall_monitor import of_the_host, Stall, stall_explaining, StallMonitor, summarise


def test_a_stopped_probe_reports_a_stall_of_the_time_it_was_held() -> None:
    """SIGSTOP holds a probe as a descheduled CPU would: its next wake-up comes that late."""
    held = 0.3
    with StallMonitor(threshold=0.05, period=0.005, priority=0) as monitor:
        assert len(monitor.refusals) == len(os.sched_getaffinity(0))
        pids = [p.pid for p in monitor._procs]
        time.sleep(0.2)
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)
        stopped_at = time.time()
        time.sleep(held)
        for pid in pids:
            os.kill(pid, signal.SIGCONT)
        resumed_at = time.time()
        time.sleep(0.3)  # let the late lines reach the reader threads
    stalls = monitor.stalls()
    cpus = {s.cpu for s in stalls if s.late >= 0.8 * held}
    assert cpus == set(os.sched_getaffinity(0)), stalls
    for s in stalls:
        if s.late >= 0.8 * held:
            # it was due while it was held, and woke once it was let go
            assert stopped_at - 0.01 <= s.start <= resumed_at, (s, stopped_at, resumed_at)
            assert s.end >= resumed_at - 0.01
            # a stopped process is not runnable: as with a descheduled CPU, it never waited
            assert s.woke_late, s


SPINNER = r"""
import os, sys, time
os.sched_setaffinity(0, {int(sys.argv[1])})
os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    pass
"""


def test_a_probe_kept_waiting_by_a_higher_priority_task_reports_a_queued_stall() -> None:
    """Woken on time, then runnable behind a SCHED_FIFO 50 spinner: not the host's stall."""
    cpu = min(os.sched_getaffinity(0))
    with StallMonitor(threshold=0.05, period=0.005, priority=0) as monitor:
        time.sleep(0.2)
        try:
            subprocess.run([sys.executable, '-c', SPINNER, str(cpu), '0.3'], check=True,
                           timeout=30)
        except subprocess.CalledProcessError:
            pytest.skip('SCHED_FIFO not permitted here: no task can outrank the probe')
        time.sleep(0.3)
    held = [s for s in monitor.stalls() if s.cpu == cpu and s.late >= 0.2]
    assert held, monitor.stalls()
    assert all(not s.woke_late and s.queued >= 0.5 * s.late for s in held), held
    assert stall_explaining(held, held[0].end) is None  # the machine's load, not the host


def test_the_probes_end_with_stop() -> None:
    monitor = StallMonitor(priority=0).start()
    procs = list(monitor._procs)
    assert all(p.poll() is None for p in procs)
    monitor.stop()
    assert all(p.poll() is not None for p in procs)


def test_the_probes_say_whether_they_run_real_time() -> None:
    with StallMonitor(priority=95) as monitor:
        pass
    if monitor.realtime:
        assert set(monitor.refusals.values()) == {''}
    else:
        assert all('sched_priority = 95' in why for why in monitor.refusals.values() if why)
    with StallMonitor(priority=0) as monitor:
        pass
    assert monitor.realtime  # nothing asked, nothing refused


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match='period'):
        StallMonitor(threshold=0.002, period=0.005)


def test_a_stall_explains_a_trip_during_it_or_shortly_after() -> None:
    stall = Stall(end=100.0, late=0.08, cpu=1)  # from 99.92 to 100.0
    assert stall_explaining([stall], 99.95, min_late=0.025) is stall
    assert stall_explaining([stall], 100.4, min_late=0.025) is stall
    assert stall_explaining([stall], 100.6, min_late=0.025) is None  # too long after
    assert stall_explaining([stall], 99.9, min_late=0.025) is None   # before it began
    assert stall_explaining([stall], 99.95, min_late=0.1) is None    # too short to explain


def test_the_longest_of_several_explaining_stalls_is_named() -> None:
    short, long_ = Stall(10.0, 0.03, 0), Stall(10.1, 0.09, 1)
    assert stall_explaining([short, long_], 10.1, min_late=0.025) is long_
    queued = Stall(10.2, 0.05, 0, queued=0.049)
    assert stall_explaining([queued], 10.2) is None
    assert summarise([short, long_, queued]) == (
        'host: 2, worst 90 ms (CPU 1); queued: 1, worst 50 ms (CPU 0)')
    assert summarise([]) == 'host: none; queued: none'


def test_by_default_a_stall_of_a_few_ms_explains_no_trip() -> None:
    assert stall_explaining([Stall(1.0, 0.008, 0)], 1.0) is None
    assert stall_explaining([Stall(1.0, 0.03, 0)], 1.0) is not None


def test_a_wait_beside_a_host_stall_on_the_other_cpu_is_the_hosts() -> None:
    """Lock-holder preemption: CPU 0 waits for CPU 1, which the host took."""
    host = Stall(end=50.19, late=0.187, cpu=1)
    beside = Stall(end=50.18, late=0.181, cpu=0, queued=0.180)
    alone = Stall(end=60.0, late=0.04, cpu=0, queued=0.039)
    same_cpu = Stall(end=50.19, late=0.05, cpu=1, queued=0.05)
    stalls = [host, beside, alone, same_cpu]
    assert of_the_host(beside, stalls)
    assert not of_the_host(alone, stalls)
    assert not of_the_host(same_cpu, [same_cpu])
    assert stall_explaining(stalls, 60.0) is None
    assert stall_explaining([beside, host], 50.19) is host
    assert stall_explaining([beside, Stall(50.18, 0.01, 1)], 50.18) is beside


def test_a_burst_of_short_host_stalls_on_one_cpu_explains_a_trip() -> None:
    """Three of 8-11 ms on one CPU in the 30 ms before the trip: 29 ms lost in all."""
    burst = [Stall(99.97, 0.008, 0), Stall(99.99, 0.010, 0), Stall(100.0, 0.011, 0)]
    explained = stall_explaining(burst, 100.0)
    assert explained is not None and explained.cpu == 0
    assert explained.late == pytest.approx(0.029) and explained.end == 100.0
    spread = [Stall(99.97, 0.008, 0), Stall(99.99, 0.010, 1)]  # 18 ms, two CPUs
    assert stall_explaining(spread, 100.0) is None
    old = [Stall(99.5, 0.015, 0), Stall(99.6, 0.015, 0)]  # more than 100 ms before
    assert stall_explaining(old, 100.0) is None
