"""Platform stalls: how late this machine wakes a real-time thread that does nothing else.

The graph's deadlines (a heartbeat every few ms, the watchdog's 50 ms timeout)
hold only if the machine runs the nodes when they are due. Some machines do not:
a virtual machine whose virtual CPUs the host deschedules, a laptop whose
firmware takes the CPU for a system-management interrupt. Then every process is
held up at once, the SCHED_FIFO watchdog included, and the watchdog trips on a
heartbeat that was never late by the graph's own doing.

This module tells the two apart, as ``cyclictest`` does: one probe process per
CPU, pinned to it, under SCHED_FIFO above every node (95 by default), with its
memory locked. It sleeps to an absolute deadline every ``period`` and notes each
wake-up that comes more than ``threshold`` late: a :class:`Stall`. Nothing else
runs in it, and no node can preempt it, so a late wake-up is the machine's.

Of two kinds, told apart by the probe's own ``run_delay`` (``/proc/thread-self/
schedstat``: time spent runnable but waiting for the CPU):

- *host*: the wake-up itself came late, the probe did not wait once woken. The
  CPU was not running this kernel at all (a descheduled virtual CPU, firmware).
  Only these explain a trip (:func:`stall_explaining`).
- *queued*: the probe woke on time and then waited. Something in this kernel
  outranked SCHED_FIFO 95: on Linux >= 6.12 the fair server, which takes up to
  50 ms a second for time-shared tasks once real-time ones have starved them
  (the real-time load is too high for the machine), or a long stretch of kernel
  work that does not preempt (seen here: 154 ms, both CPUs, during a test run).
  Not the host's doing, with one exception: a wait on one CPU while the other
  CPU's probe saw a host stall (:func:`of_the_host`). That is the virtual
  machine's lock-holder preemption: this CPU spins on a lock, or waits for an
  answer, held by the CPU that the host took (seen here: 181 ms queued on CPU 0
  beside 187 ms of the host on CPU 1).

Measured on the project's 2-core Firecracker VM, idle, for 180 s (a C version
of the probe gives the same): 46 wake-ups late by more than 5 ms, the worst
157 ms, both CPUs at once, in bursts about once a minute; the guest kernel
counted the time as idle and took no timer interrupt meanwhile, so the host had
the CPUs.

Run a probe by hand::

    python -m wmds_common.stall_monitor --cpu 0 --threshold-ms 5

It prints ``realtime`` (or ``time-shared: <why>``), then one line
``<system time [s]> <lateness [ms]> <of it, waiting runnable [ms]>`` per stall,
until SIGTERM/SIGINT.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Sequence
import ctypes
import ctypes.util
from dataclasses import dataclass
import gc
import os
import signal
import subprocess
import sys
import threading
import time

from .realtime import apply_sched_priority

__all__ = ['Stall', 'StallMonitor', 'of_the_host', 'split', 'stall_explaining', 'summarise',
           'EXPLAINS_TRIP',
           'TIMING_TRIP_CAUSES']

#: Trip causes (wmds_safety TripCause values) that a stall of the whole machine can
#: bring about: a heartbeat, a status or a keep-alive not seen in time, the
#: watchdog's own loop late, an emulated inverter or relay module timing out. Not:
#: geofence, over-speed, emergency stop, a manual trip, invalid input, shutdown.
TIMING_TRIP_CAUSES = frozenset({
    'heartbeat_lost', 'watchdog_loop_overrun', 'stale_state', 'missing_status',
    'relay_driver_fault', 'relay_feedback_mismatch', 'inverter_fault', 'diagnostics_error'})

#: The shortest stall that can explain a trip [s]: 40 % of the profiles' 50 ms
#: heartbeat timeout. The probe's lateness is a lower bound of the stall (it was due
#: somewhere inside it), and the stalls come in bursts.
EXPLAINS_TRIP = 0.02

#: A burst: host stalls on one CPU whose lateness adds up to EXPLAINS_TRIP within this
#: window before a trip explain it too [s] (seen: six of 7-11 ms on both CPUs in the
#: 30 ms before a 55 ms heartbeat gap).
BURST_WINDOW = 0.1

#: A trip this long after a stall ended still counts as its consequence [s]: the
#: watchdog's check comes at once, an inverter's timeout and the bridge's report
#: of it within a few status periods (20 ms each).
AFTERMATH = 0.5


@dataclass(frozen=True)
class Stall:
    """One wake-up of a probe that came late."""

    end: float    # system time of the late wake-up [s] (time.time())
    late: float   # how late it came [s]
    cpu: int      # the CPU the probe is pinned to
    queued: float = 0.0  # of that, time spent runnable, waiting for the CPU [s]

    @property
    def woke_late(self) -> bool:
        """The wake-up itself came late (the probe did not wait once woken): the host's."""
        return self.queued < 0.5 * self.late

    @property
    def start(self) -> float:
        """System time at which the probe was due [s]."""
        return self.end - self.late


def of_the_host(stall: Stall, stalls: Iterable[Stall]) -> bool:
    """Whether ``stall`` is the host's: its own kind, or a wait beside a host stall.

    A queued stall counts when it overlaps, in time, a host stall on another CPU
    (see the module's docstring).
    """
    if stall.woke_late:
        return True
    return any(o.woke_late and o.cpu != stall.cpu and o.start <= stall.end
               and stall.start <= o.end for o in stalls)


def split(stalls: Sequence[Stall]) -> tuple[list[Stall], list[Stall]]:
    """The host's stalls and the queued ones (:func:`of_the_host`), each in order."""
    host = [s for s in stalls if of_the_host(s, stalls)]
    return host, [s for s in stalls if not of_the_host(s, stalls)]


def stall_explaining(stalls: Iterable[Stall], trip_time: float,
                     min_late: float = EXPLAINS_TRIP, aftermath: float = AFTERMATH
                     ) -> Stall | None:
    """The longest stall of at least ``min_late`` [s] that a trip at ``trip_time`` followed.

    A stall of the host explains the trip when the trip came while it lasted or
    at most ``aftermath`` [s] after it ended; so does a burst, host stalls of one
    CPU ending within ``min_late`` + :data:`BURST_WINDOW` before the trip whose
    lateness adds up to ``min_late`` (returned as one stall: the last one's end,
    the sum, that CPU). ``None`` when neither does. ``wmds run`` passes the
    time-out that tripped as ``min_late``
    (:func:`wmds_bringup.core.supervision.trip_timeout`).
    """
    host, _ = split(list(stalls))
    found = [s for s in host if s.late >= min_late and s.start <= trip_time <= s.end
             + aftermath]
    for cpu in {s.cpu for s in host}:
        burst = [s for s in host
                 if s.cpu == cpu
                 and trip_time - min_late - BURST_WINDOW <= s.end <= trip_time + 0.05]
        total = sum(s.late for s in burst)
        if len(burst) > 1 and total >= min_late:
            found.append(Stall(max(s.end for s in burst), total, cpu))
    return max(found, key=lambda s: s.late, default=None)


def summarise(stalls: Sequence[Stall]) -> str:
    """One line, e.g. ``host: 3, worst 132 ms (CPU 0); queued: none`` (:func:`of_the_host`)."""
    parts = []
    for label, some in zip(('host', 'queued'), split(stalls), strict=True):
        if not some:
            parts.append(f'{label}: none')
            continue
        worst = max(some, key=lambda s: s.late)
        parts.append(f'{label}: {len(some)}, worst {worst.late * 1e3:.0f} ms (CPU {worst.cpu})')
    return '; '.join(parts)


class StallMonitor:
    """Probe processes, one per CPU of this process's affinity, reporting stalls.

    Use as a context manager or with :meth:`start` and :meth:`stop`. The probes
    end with the process that started them (``PR_SET_PDEATHSIG``).

    Parameters
    ----------
    threshold
        A wake-up this late is a stall [s].
    period
        Sleep between wake-ups [s]; a stall shorter than this may go unseen.
    priority
        SCHED_FIFO priority of the probes, above every node's.
    """

    def __init__(self, threshold: float = 0.005, period: float = 0.002,
                 priority: int = 95) -> None:
        if not 0.0 < period <= threshold:
            raise ValueError(f'stall monitor: need 0 < period ({period}) <= threshold '
                             f'({threshold})')
        self.threshold = threshold
        self.period = period
        self.priority = priority
        self._procs: list[subprocess.Popen[str]] = []
        self._readers: list[threading.Thread] = []
        self._stalls: list[Stall] = []
        self._lock = threading.Lock()
        #: per CPU: '' when the probe runs real-time, else why not
        self.refusals: dict[int, str] = {}
        self._all_said = threading.Event()
        self._cpus: list[int] = []

    @property
    def realtime(self) -> bool:
        """Every probe runs under SCHED_FIFO (so its stalls are the machine's)."""
        return (bool(self._procs) and len(self.refusals) == len(self._procs)
                and not any(self.refusals.values()))

    @property
    def started(self) -> bool:
        """Whether the probes were started; they may have been stopped since."""
        return bool(self._procs)

    def stalls(self) -> list[Stall]:
        """The stalls seen so far, in the order reported."""
        with self._lock:
            return list(self._stalls)

    def start(self, timeout: float = 5.0) -> StallMonitor:
        """Start one probe per CPU; wait until each said how it is scheduled."""
        self._cpus = sorted(os.sched_getaffinity(0))
        for cpu in self._cpus:
            proc = subprocess.Popen(
                [sys.executable, '-m', 'wmds_common.stall_monitor', '--cpu', str(cpu),
                 '--threshold-ms', f'{self.threshold * 1e3:g}',
                 '--period-ms', f'{self.period * 1e3:g}', '--priority', str(self.priority)],
                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                text=True, bufsize=1)
            self._procs.append(proc)
            reader = threading.Thread(target=self._read, args=(cpu, proc), daemon=True,
                                      name=f'stall-monitor-{cpu}')
            reader.start()
            self._readers.append(reader)
        self._all_said.wait(timeout)
        return self

    def _said(self, cpu: int, why: str) -> None:
        """The probe on ``cpu`` runs real-time (``why`` empty) or not, and why."""
        with self._lock:
            self.refusals[cpu] = why
            if len(self.refusals) == len(self._cpus):
                self._all_said.set()

    def _read(self, cpu: int, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        first = True
        for line in proc.stdout:
            line = line.strip()
            if first:
                self._said(cpu, '' if line == 'realtime' else line)
                first = False
                continue
            try:
                end, late_ms, queued_ms = (float(x) for x in line.split())
            except ValueError:
                continue
            with self._lock:
                self._stalls.append(Stall(end, late_ms * 1e-3, cpu, queued_ms * 1e-3))
        if first:  # the probe died before saying anything
            self._said(cpu, f'probe exited with {proc.wait()}')

    def stop(self) -> list[Stall]:
        """Stop the probes; return every stall they saw."""
        for proc in self._procs:
            if proc.poll() is None:
                proc.terminate()
        for proc in self._procs:
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5.0)
        for reader in self._readers:
            reader.join(2.0)
        return self.stalls()

    def __enter__(self) -> StallMonitor:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


# ---------------------------------------------------------------------------- the probe

_PR_SET_PDEATHSIG = 1
_MCL_CURRENT, _MCL_FUTURE = 1, 2


def _lock_down(cpu: int, priority: int) -> str:
    """Pin to ``cpu``, end with the parent, lock memory, SCHED_FIFO; '' or why not RT."""
    os.sched_setaffinity(0, {cpu})
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        libc.mlockall(_MCL_CURRENT | _MCL_FUTURE)  # a page fault is not a stall
    except (OSError, AttributeError):
        pass
    return apply_sched_priority(priority)


def probe(cpu: int, threshold: float, period: float, priority: int) -> None:
    """Run one probe until SIGTERM/SIGINT (see the module's docstring)."""
    refusal = _lock_down(cpu, priority)
    print('realtime' if not refusal else f'time-shared: {refusal}', flush=True)
    gc.disable()
    gc.freeze()
    try:
        schedstat = os.open('/proc/thread-self/schedstat', os.O_RDONLY)
    except OSError:
        schedstat = -1  # no run_delay here: every stall counts as the host's

    def run_delay() -> int:
        if schedstat < 0:
            return 0
        return int(os.pread(schedstat, 64, 0).split()[1])

    monotonic, sleep, wall = time.monotonic, time.sleep, time.time
    due = monotonic()
    waited = run_delay()
    while True:
        due += period
        delay = due - monotonic()
        if delay > 0.0:
            sleep(delay)
        late = monotonic() - due
        now_waited = run_delay()
        if late > threshold:
            queued = (now_waited - waited) * 1e-9
            print(f'{wall():.6f} {late * 1e3:.3f} {queued * 1e3:.3f}', flush=True)
            due = monotonic()
        waited = now_waited


def main(argv: list[str] | None = None) -> int:
    """Command line of one probe."""
    parser = argparse.ArgumentParser(prog='python -m wmds_common.stall_monitor',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--cpu', type=int, default=0, help='CPU to pin the probe to')
    parser.add_argument('--threshold-ms', type=float, default=5.0,
                        help='a wake-up this late is a stall [ms]')
    parser.add_argument('--period-ms', type=float, default=2.0, help='sleep period [ms]')
    parser.add_argument('--priority', type=int, default=95, help='SCHED_FIFO priority')
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        probe(args.cpu, args.threshold_ms * 1e-3, args.period_ms * 1e-3, args.priority)
    except (KeyboardInterrupt, BrokenPipeError):
        pass
    return 0


if __name__ == '__main__':
    sys.exit(main())
