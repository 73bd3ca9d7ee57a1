"""Trip latencies of the watchdog, over repeated trials: ``python -m wmds_safety.trip_bench``.

One watchdog process with the prototype profile's timing (heartbeat_timeout
50 ms, odom_timeout 100 ms, loop 10 ms, keep-alive 20 ms), a relay module on a
udp_multicast bus in this process (:class:`wmds_safety.testing.RelayModuleBus`)
and the inputs from a probe. For each cause, each trial arms, injects the cause
at ``t0`` and takes two times: the relay opening seen by the module (open
command or time-out) and the arrival of ``/safety/stop = true``. ``t0`` is:

- heartbeat_lost: the last heartbeat of ``mca`` sent (the figure includes the
  50 ms time-out by design);
- stale_state: the last /wmds/odom sent (includes the 100 ms ``odom_timeout``);
- diagnostics_error: the ERROR status sent;
- geofence, over_speed: the first offending /wmds/odom sample sent;
- emergency_stop: the input pressed on the module (the relay opens there at
  once; the figure is the watchdog's reaction, /safety/stop);
- manual_trip: the /safety/trip call made.

Figures are printed (median and worst per cause) and returned by
:func:`trip_latencies` for ``wmds bench``; nothing here asserts on time.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import json
import statistics
import sys
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from wmds_common.core.profiles import resolve_profile
from wmds_common.process import NodeProcess
from wmds_common.testing import graph_env, Probe, unique_can_channel, unique_domain_id
from wmds_common.topics import LATCHED_QOS, SAFETY_STATE, SAFETY_STOP

from wmds_safety.testing import GraphFeeder, RelayModuleBus, state_values

__all__ = ['CAUSES', 'trip_latencies', 'main']

#: Causes measured, in order.
CAUSES = ('heartbeat_lost', 'stale_state', 'diagnostics_error', 'geofence', 'over_speed',
          'emergency_stop', 'manual_trip')

NODES = ['mca', 'plant']


class _Bench:
    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.domain = unique_domain_id()
        self.channel = unique_can_channel()
        self.probe = Probe(self.domain, name='trip_bench')
        self.module = RelayModuleBus(self.channel)
        self.feeder = GraphFeeder(self.probe, NODES)
        self._lock = threading.Lock()
        self.stop_times: list[tuple[float, bool]] = []
        self.probe.node.create_subscription(Bool, SAFETY_STOP, self._on_stop, LATCHED_QOS)
        self.states = self.probe.subscribe(SAFETY_STATE, DiagnosticArray)
        self.spurious: list[str] = []
        self.proc = NodeProcess(
            'wmds_safety', 'watchdog', [resolve_profile('prototype')],
            {'can_channel': self.channel, 'expected_nodes': NODES, 'max_speed': 5.0},
            env=graph_env(self.domain), on_line=self._line).start()

    def _line(self, line: str) -> None:
        if not self.quiet:
            print(f'[watchdog] {line}', flush=True)

    def _on_stop(self, msg: Bool) -> None:
        with self._lock:
            self.stop_times.append((time.monotonic(), msg.data))

    def state(self) -> dict[str, str]:
        msgs = self.probe.messages(SAFETY_STATE)
        return state_values(msgs[-1]) if msgs else {}

    def call(self, name: str) -> Any:
        return self.probe.call(Trigger, name, timeout=15.0)

    def _healthy(self) -> None:
        self.feeder.update(beating=set(NODES), odom_on=True, velocity=[0.0, 0.0],
                           position=[0.0, 0.0])
        self.module.press_estop(False)
        self.feeder.diagnostics('mca', 0, 'OK')

    def arm(self) -> bool:
        """Reset if needed and arm; False when the watchdog would not arm within 20 s."""
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            s = self.state()
            if s.get('state') == 'TRIPPED':
                self.call('/safety/reset')
            elif s.get('state') == 'DISARMED' and s.get('ready') == 'true':
                if self.call('/safety/arm').success and self.module.wait_closed(True, 3.0):
                    time.sleep(0.2)
                    s = self.state()
                    if s.get('state') == 'ARMED' and self.module.closed:
                        return True
                    self.spurious.append(f"arming: {s.get('state')} {s.get('trip_message', '')}")
            time.sleep(0.05)
        return False

    def _stop_after(self, t0: float) -> float | None:
        with self._lock:
            for t, data in self.stop_times:
                if data and t >= t0:
                    return t
        return None

    def trial(self, cause: str) -> tuple[float, float] | None:
        """One trial; (relay open, /safety/stop) latencies [s], or None when it failed."""
        self._healthy()
        if not self.arm():
            return None
        opened_before = len(self.module.events)
        t_inject = time.monotonic()
        t0 = self._inject(cause)
        deadline = time.monotonic() + 5.0
        t_open = t_stop = None
        while time.monotonic() < deadline and (t_open is None or t_stop is None):
            if t_open is None:
                for event in self.module.events[opened_before:]:
                    if not event.closed:
                        t_open = event.t
                        break
            t_stop = self._stop_after(t_inject) if t_stop is None else t_stop
            time.sleep(0.002)
        tripped = self.state().get('trip_cause', '')
        self._healthy()
        if t_open is None or t_stop is None:
            return None
        if tripped != cause and cause != 'emergency_stop':
            self.spurious.append(f'{cause}: tripped on {tripped}')
            return None
        if cause == 'emergency_stop':
            t_open = t0
        return t_open - t0, t_stop - t0

    def _inject(self, cause: str) -> float:
        f = self.feeder
        if cause == 'heartbeat_lost':
            f.update(beating={'plant'})
            return f.last_beat.get('mca', time.monotonic())
        if cause == 'stale_state':
            f.update(odom_on=False)
            return f.odom_log[-1][0]
        if cause == 'diagnostics_error':
            t0 = time.monotonic()
            f.diagnostics('mca', 2, 'benchmark: injected ERROR')
            return t0
        if cause in ('geofence', 'over_speed'):
            t_change = time.monotonic()
            if cause == 'geofence':
                f.update(position=[99.8, 0.0])
            else:
                f.update(velocity=[6.0, 0.0])
            return self._first_odom_after(t_change)
        if cause == 'emergency_stop':
            return self.module.press_estop(True)
        if cause == 'manual_trip':
            t0 = time.monotonic()
            self.call('/safety/trip')
            return t0
        raise ValueError(f'unknown cause {cause!r}, must be one of {", ".join(CAUSES)}')

    def _first_odom_after(self, t_change: float) -> float:
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            for t, _, _ in reversed(self.feeder.odom_log[-20:]):
                if t > t_change:
                    later = [e[0] for e in self.feeder.odom_log[-20:] if e[0] > t_change]
                    return min(later)
            time.sleep(0.001)
        return time.monotonic()

    def close(self) -> None:
        self.proc.stop()
        self.feeder.close()
        self.module.close()
        self.probe.close()


def _summary(values: list[float]) -> dict[str, float]:
    ms = [1e3 * v for v in values]
    return {'p50_ms': statistics.median(ms), 'max_ms': max(ms), 'min_ms': min(ms)}


def trip_latencies(trials: int = 5, causes: tuple[str, ...] = CAUSES, quiet: bool = True,
                   progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Measure and return the figures as a flat dict (``wmds bench`` merges it).

    Keys: ``trip_<cause>_relay_open_p50_ms``, ``..._max_ms``,
    ``trip_<cause>_stop_p50_ms``, ``..._max_ms``, ``trip_<cause>_trials``,
    ``trip_spurious`` (trips that were not the injected cause), ``trip_trials``.
    """
    bench = _Bench(quiet)
    figures: dict[str, Any] = {'trip_trials': trials}
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not bench.state():
            time.sleep(0.05)
        for cause in causes:
            opens: list[float] = []
            stops: list[float] = []
            for _ in range(trials):
                result = bench.trial(cause)
                if result is not None:
                    opens.append(result[0])
                    stops.append(result[1])
            figures[f'trip_{cause}_trials'] = len(opens)
            if opens:
                for key, values in (('relay_open', opens), ('stop', stops)):
                    for stat, value in _summary(values).items():
                        figures[f'trip_{cause}_{key}_{stat}'] = round(value, 2)
            if progress is not None:
                progress(cause)
    finally:
        bench.close()
    figures['trip_spurious'] = len(bench.spurious)
    if bench.spurious:
        figures['trip_spurious_causes'] = bench.spurious[:10]
    return figures


def main(argv: list[str] | None = None) -> int:
    """Print median and worst trip latency per cause."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--trials', type=int, default=10, help='trials per cause')
    parser.add_argument('--cause', action='append', choices=CAUSES,
                        help='only this cause (repeatable)')
    parser.add_argument('--json', help='also write the figures to this file')
    parser.add_argument('--verbose', action='store_true', help="show the watchdog's output")
    args = parser.parse_args(argv)
    causes = tuple(args.cause) if args.cause else CAUSES
    figures = trip_latencies(args.trials, causes, quiet=not args.verbose,
                             progress=lambda c: print(f'  {c} done', file=sys.stderr))
    print(f'{"cause":<20}{"n":>4}{"open p50":>11}{"open max":>11}{"stop p50":>11}'
          f'{"stop max":>11}   [ms]')
    for cause in causes:
        n = figures.get(f'trip_{cause}_trials', 0)
        row = [figures.get(f'trip_{cause}_{k}', float('nan'))
               for k in ('relay_open_p50_ms', 'relay_open_max_ms', 'stop_p50_ms',
                         'stop_max_ms')]
        print(f'{cause:<20}{n:>4}' + ''.join(f'{v:>11.1f}' for v in row))
    print(f'spurious trips (not the injected cause): {figures["trip_spurious"]}')
    for text in figures.get('trip_spurious_causes', []):
        print(f'  {text}')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(figures, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
