"""``wmds bench``: latency and load of the graph on the simulated plant, beside the floor.

For each input rate (200 and 500 Hz unless ``--rate``), first the floor: a relay
chain of the same three DDS hops with trivial callbacks
(:mod:`wmds_bringup.bench_floor`), in the nodes' executor and at the chain's
SCHED_FIFO priority, alone on the machine for ``--floor-duration`` seconds; then
one run of the whole graph (urban drive, dynCLC, recorder on), with the floor's
processes gone, so that neither loads the other. Measured over ``--duration``
seconds after the manoeuvre started:

- input-to-CAN latency (the can_bridge's own figure, from the stamp each
  /vehicle/imu sample carries down the chain);
- missed cycles: input periods without a torque setpoint (0x90) of traction
  inverter 1 on the bus within 1.5 periods, seen by a CAN reader of its own at the
  chain's priority (:mod:`wmds_bringup.can_sniffer`), and how many of them fell in
  a stall of the whole machine (:mod:`wmds_common.stall_monitor`); input samples
  that never came out of the chain (from the bag);
- platform stalls: wake-ups of a SCHED_FIFO 95 probe late by half an input period
  or more (the delay that makes a cycle miss), of the host (the wake-up came late)
  or queued (woken on time, then kept waiting: the machine's real-time load too
  high, see :mod:`wmds_common.stall_monitor`);
- CPU per node [% of one core]: utime + stime of every thread of each node
  process over the window (:mod:`wmds_common.proc_stats`), the user and system
  shares apart, and the context switches per second (voluntary, involuntary);
- CAN frames/s and the bus load at 500 kbit/s (47 + 8·DLC bits per standard
  frame, bit stuffing not counted);
- recorder drops (its /diagnostics);
- trip latencies, from wmds_safety's benchmark (``wmds_safety.trip_bench``);
- offline analysis speed (``wmds analyze --maneuver urban``);
- the cost of the pure cores' hot steps, in this process (:func:`core_step_costs`):
  one 1 ms step of the plant's base dynamics against its 1 ms of real time, and
  the MPC's solves on a T-junction against the time between two solves.

A session that trips is measured up to the trip (the stream stops there); one
that tripped after a stall of the host is followed by another for the time still
to measure. ``--timeout-factor F`` runs the graph with the profile's supervision
time-outs x F (:mod:`wmds_bringup.core.supervision`): for the 10-minute
missed-cycle figure on a machine whose pauses outlast the shipped time-outs.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
import json
import os
from pathlib import Path
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

from wmds_common.stall_monitor import split

from ..can_sniffer import BusRecord, missed_cycles

BUS_BITRATE = 500_000

#: A tripped session's measuring window ends this long before the trip [s].
TRIP_MARGIN = 0.05


def _factor(text: str) -> float:
    from ..core.supervision import checked_factor
    try:
        return checked_factor(float(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of cli.md (and a few of the bench's own)."""
    parser.add_argument('--rate', type=float, action='append', metavar='HZ',
                        help='input rate [Hz] (repeatable; default: 200 and 500)')
    parser.add_argument('--duration', type=float, default=60.0, metavar='S',
                        help='measuring time per rate [s] (default 60; 600 for the '
                             'missed-cycle target)')
    parser.add_argument('--json', type=Path, metavar='PATH', help='write the figures here')
    parser.add_argument('--profile', default='prototype', help='profile (default prototype)')
    parser.add_argument('--timeout-factor', type=_factor, default=1.0, metavar='F',
                        help="the profile's supervision time-outs x F (default 1: as "
                             'shipped), for an endurance run on a machine that pauses '
                             'longer than they allow; the figures say F. The trip '
                             'latencies are measured as shipped regardless')
    parser.add_argument('--floor-duration', type=float, default=30.0, metavar='S',
                        help='how long the floor runs, alone, before the graph at each '
                             'rate [s] (default 30; 0: no floor)')
    parser.add_argument('--no-trips', action='store_true', help='skip the trip latencies')
    parser.add_argument('--no-offline', action='store_true',
                        help="skip the offline analysis speed and the cost of the cores' steps")
    parser.add_argument('--verbose', action='store_true', help="print the nodes' output")
    parser.add_argument('--joins', type=int, default=0, metavar='N',
                        help='N participants join and leave the armed graph, one after the '
                             'other, as ros2 CLI calls do (wmds_bringup.joins)')


def percentiles(values: list[float]) -> dict[str, float]:
    """p50, p99 and max of a list [same unit]; empty dict when there is nothing."""
    import numpy as np
    if not values:
        return {}
    a = np.asarray(values, dtype=float)
    return {'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99)),
            'max': float(a.max()), 'n': int(a.size)}


def latest_before(history: list[tuple[float, dict[str, str]]], before: float | None
                  ) -> dict[str, str]:
    """The last values received before ``before`` [s] (None: the last of all).

    ``history`` holds (receive time [s], values) pairs in time order; empty when
    none came before.
    """
    seen = [v for t, v in history if before is None or t < before]
    return dict(seen[-1]) if seen else {}


def measuring_end(wall1: float, trip_stamp: float | None) -> float:
    """End of a session's measuring window [s, system time].

    ``wall1``, or :data:`TRIP_MARGIN` before the trip when it tripped earlier.
    """
    if trip_stamp is None:
        return wall1
    return min(wall1, trip_stamp - TRIP_MARGIN)


def _diagnostics_probe(domain_id: int) -> Any:
    """A background node keeping the /diagnostics values of each node, as they came (a few Hz)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from wmds_common.background import BackgroundNode
    import wmds_common.topics as topics

    class DiagnosticsProbe(BackgroundNode):
        def __init__(self) -> None:
            self.lock = threading.Lock()
            self.status: dict[str, list[tuple[float, dict[str, str]]]] = {}
            super().__init__('wmds_bench', domain_id)
            self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, 50)

        def _on_diag(self, msg: Any) -> None:
            now = time.time()
            with self.lock:
                for s in msg.status:
                    values = {kv.key: kv.value for kv in s.values}
                    values['_message'] = s.message
                    self.status.setdefault(s.name, []).append((now, values))

        def values(self, name: str, before: float | None = None) -> dict[str, str]:
            """The status values of the node ``name`` (:func:`latest_before`)."""
            with self.lock:
                return latest_before(self.status.get(name, []), before)

    return DiagnosticsProbe()


def chain_lost_samples(bag: Path, t0: float, t1: float) -> int:
    """/vehicle/imu samples stamped in [t0, t1] [s] with no /motion_control/wheel_cmd of theirs.

    Each wheel command carries the stamp of the input sample it was computed
    from (interfaces.md); the recorder's bag holds both streams.
    """
    from wmds_common.core.bag_reader import messages_by_topic
    import wmds_common.topics as topics
    stamps: dict[str, set[int]] = {topics.VEHICLE_IMU: set(), topics.WHEEL_CMD: set()}
    for topic, messages in messages_by_topic(bag, topics=list(stamps)).items():
        for _, msg in messages:
            st = msg.header.stamp
            stamps[topic].add(st.sec * 1_000_000_000 + st.nanosec)
    lo, hi = int(t0 * 1e9), int(t1 * 1e9)
    inputs = {s for s in stamps[topics.VEHICLE_IMU] if lo <= s <= hi}
    return len(inputs - stamps[topics.WHEEL_CMD])


def missed_in_stalls(gaps: list[tuple[float, float, int]], stalls: list[Any]) -> int:
    """Missed cycles of the gaps that overlap a platform stall (its span, 10 ms either side)."""
    margin = 0.01
    return sum(missed for start, end, missed in gaps
               if any(s.start - margin <= end and start <= s.end + margin for s in stalls))


def _bridge_latency(values: Mapping[str, str]) -> dict[str, float]:
    """The can_bridge's input-to-CAN latency figures from its /diagnostics values [ms]."""
    out: dict[str, float] = {}
    for key, value in values.items():
        k = key.lower()
        if 'latency' not in k:
            continue
        for name in ('p50', 'p99', 'max'):
            if name in k:
                try:
                    out[name] = float(value.split()[0])
                except (ValueError, IndexError):
                    pass
    return out


def _start_sniffer(interface: str, channel: str, torque_id: int, priority: int,
                   env: Mapping[str, str], out: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, '-m', 'wmds_bringup.can_sniffer', '--interface', interface,
         '--channel', channel, '--bitrate', str(BUS_BITRATE), '--torque-id', hex(torque_id),
         '--sched-priority', str(priority), '--out', str(out)],
        env=dict(env), stdout=subprocess.DEVNULL, start_new_session=True)


def _start_floor(rate: float, env: Mapping[str, str], out: Path, priority: int) -> list[Any]:
    procs = []
    base = [sys.executable, '-m', 'wmds_bringup.bench_floor', '--sched-priority', str(priority)]
    for role in (['sink', '--out', str(out)], ['relay', '--stage', '2'],
                 ['relay', '--stage', '1']):
        procs.append(subprocess.Popen(base + role, env=dict(env), stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, start_new_session=True))
    time.sleep(2.0)
    procs.append(subprocess.Popen(base + ['source', '--rate', f'{rate:g}'], env=dict(env),
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True))
    return procs


def measure_floor(rate: float, duration: float, env: Mapping[str, str], priority: int,
                  tmp: Path) -> dict[str, Any]:
    """The floor alone on the machine for ``duration`` [s] at ``rate`` [Hz].

    Its latency percentiles and missed cycles (the sink's arrivals, the same rule
    as the graph's torque frames), and how many of them fell in a stall of the
    host seen by a stall monitor of its own; the first 2 s after the source
    started (discovery) are left out.
    """
    from wmds_common.stall_monitor import StallMonitor
    out = tmp / f'floor_{rate:g}.json'
    out.unlink(missing_ok=True)
    figures: dict[str, Any] = {}
    with StallMonitor(threshold=0.5 / rate) as monitor:
        procs = _start_floor(rate, env, out, priority)
        try:
            time.sleep(2.0)  # discovery of the source's stream
            wall0, t0 = time.time(), time.monotonic()
            time.sleep(duration)
            wall1, t1 = time.time(), time.monotonic()
        finally:
            _stop_processes(procs)
        stalls, _ = split([s for s in monitor.stalls() if wall0 <= s.end and s.start <= wall1])
    if not out.is_file():
        return {'floor_problem': "the floor's sink wrote no figures"}
    record = json.loads(out.read_text())
    arrivals = record.get('arrivals_s', [])
    kept = [lat for t, lat in zip(arrivals, record['latencies_ms'], strict=True)
            if wall0 <= t <= wall1]
    floor_lat = percentiles(kept)
    for key in ('p50', 'p99', 'max'):
        if key in floor_lat:
            figures[f'floor_{key}_ms'] = floor_lat[key]
    missed, _, gaps = missed_cycles(arrivals, 1.0 / rate, wall0, wall1)
    figures['floor_missed_cycles'] = missed
    figures['floor_missed_cycles_in_platform_stalls'] = missed_in_stalls(gaps, stalls)
    # the window's length from the monotonic clock (the wall clock may be slewed meanwhile)
    figures['floor_window_s'] = t1 - t0
    return figures


def _stop_processes(procs: list[Any]) -> None:
    import signal
    for p in procs[::-1]:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(15)
        except subprocess.TimeoutExpired:
            p.kill()


def _bench_session(rate: float, duration: float, profile: Any, tmp: Path
                   ) -> tuple[Any, Any]:
    """The bench's session at ``rate`` [Hz]: (SessionOptions, SessionPlan).

    The urban drive on dynCLC, recorded to ``tmp``, the bridge's latency
    percentiles over the whole measuring window.
    """
    from wmds_common.testing import unique_can_channel

    from ..core.session import ParamOverride, plan_session, SessionOptions
    from .run import lp_tuning_for, RECORDER_PATH_PARAM, WATCHDOG_EXPECTED_PARAM

    window = str(int(min(max(rate * duration, 10), 1_000_000)))
    options = SessionOptions(maneuver='urban', setup='dynCLC', rate=rate,
                             can_channel=unique_can_channel(),
                             record=tmp / f'bench_{rate:g}.mcap',
                             params=(ParamOverride('can_bridge', 'latency_window', window),))
    plan = plan_session(options, profile.for_node('/**'),
                        lp_tuning=lp_tuning_for('urban', 1.0),
                        recorder_path_param=RECORDER_PATH_PARAM,
                        expected_nodes_param=WATCHDOG_EXPECTED_PARAM)
    return options, plan


def _stall_figures(result: Any, runner: Any, wall0: float, wall1: float
                   ) -> tuple[dict[str, Any], list[Any]]:
    """Platform and queued stalls within [wall0, wall1]: (figures, the platform stalls)."""
    seen = [s for s in result.platform_stalls if wall0 <= s.end and s.start <= wall1]
    stalls, queued = split(seen)
    figures: dict[str, Any] = {}
    if runner.stall_monitor is not None:
        figures['platform_stall_threshold_ms'] = runner.stall_monitor.threshold * 1e3
    figures['platform_stalls'] = len(stalls)
    figures['platform_stall_max_ms'] = max((s.late for s in stalls), default=0.0) * 1e3
    figures['queued_stalls'] = len(queued)
    figures['queued_stall_max_ms'] = max((s.late for s in queued), default=0.0) * 1e3
    return figures, stalls


def _bus_figures(sniff_out: Path, rate: float, wall0: float, wall1: float,
                 stalls: list[Any]) -> dict[str, Any]:
    """Missed cycles, gaps and bus load from the sniffer's record of [wall0, wall1]."""
    if not sniff_out.is_file():
        return {}
    bus = BusRecord.from_json(json.loads(sniff_out.read_text()))
    missed, longest, gaps = missed_cycles(bus.torque_times, 1.0 / rate, wall0, wall1)
    frames, bits, span = bus.totals(wall0, wall1)
    figures: dict[str, Any] = {
        'missed_cycles': missed,
        'missed_cycles_in_platform_stalls': missed_in_stalls(gaps, stalls),
        # the rest, for diagnosis: when (from the window's start [s]) and how long [ms]
        'gaps_outside_platform_stalls': [
            [round(a - wall0, 3), round((b - a) * 1e3, 2)] for a, b, n in gaps
            if not missed_in_stalls([(a, b, n)], stalls)][:5000],
        'torque_frame_longest_gap_ms': longest * 1e3}
    if span > 0:
        figures['can_frames_per_s'] = frames / span
        figures['can_bus_load_pct'] = 100.0 * bits / span / BUS_BITRATE
    return figures


def _window_figures(marks: Mapping[str, Any], result: Any, runner: Any, options: Any,
                    sniff_out: Path, rate: float) -> dict[str, Any]:
    """The figures of the measuring window ``marks`` (t0/t1, wall0/wall1, cpu, probes)."""
    wall0, wall1 = marks['wall0'], marks['wall1']
    figures: dict[str, Any] = {'window_s': marks['t1'] - marks['t0']}
    latency = _bridge_latency(marks['bridge'])
    for key in ('p50', 'p99', 'max'):
        if key in latency:
            figures[f'latency_input_to_can_{key}_ms'] = latency[key]
    stall_figures, stalls = _stall_figures(result, runner, wall0, wall1)
    figures.update(stall_figures)
    figures.update(_bus_figures(sniff_out, rate, wall0, wall1, stalls))
    if result.trip_explained_by is not None:
        figures['trip_after_platform_stall_ms'] = result.trip_explained_by.late * 1e3
    if options.record is not None and Path(options.record).is_file():
        # the last 0.1 s of input may still have been on its way when measuring stopped
        figures['chain_lost_samples'] = chain_lost_samples(Path(options.record), wall0,
                                                           wall1 - 0.1)
    figures.update(cpu_figures(marks['cpu0'], marks['cpu1'], marks['cpu_window']))
    dropped = marks['recorder'].get('dropped_total')
    if dropped is not None:
        figures['recorder_dropped'] = int(dropped)
    return figures


def measure_rate(rate: float, duration: float, profile_name: str, verbose: bool,
                 tmp: Path, joins: int = 0) -> dict[str, Any]:
    """One graph run at ``rate`` [Hz] (no floor beside it); return the figures."""
    from wmds_common.core.profiles import load_profile
    from wmds_common.testing import graph_env, unique_domain_id

    from ..graph import GraphRunner
    from ..joins import JoinTrials

    domain = unique_domain_id()
    env = graph_env(domain)
    profile = load_profile(profile_name)
    options, plan = _bench_session(rate, duration, profile, tmp)
    torque_id = int(profile.for_node('can_bridge').get('inverter_rx_ids', [0x201])[0])
    sniff_out = tmp / f'sniff_{rate:g}.json'
    for stale in (Path(options.record), sniff_out):
        stale.unlink(missing_ok=True)  # of the previous session at this rate
    # The CAN reader at the priority of the chain's nodes (one place: the profile).
    chain_priority = int(profile.for_node('mca')['sched_priority'])
    probe = _diagnostics_probe(domain)
    sniffer = _start_sniffer(plan.can_interface, plan.can_channel, torque_id, chain_priority,
                             env, sniff_out)
    # A delay of half a period makes a cycle miss (missed_cycles): the probes report
    # every such stall of the machine.
    runner = GraphRunner(plan, profile.path, env=env, quiet_nodes=not verbose,
                         stall_threshold=0.5 / rate)
    marks: dict[str, Any] = {}
    joiners = JoinTrials(joins, env)

    def start() -> None:
        time.sleep(2.0)  # past the start transient
        joiners.start()
        marks['t0'] = time.monotonic()
        marks['wall0'] = time.time()
        marks['cpu0'] = _samples(runner.processes)

    def stop() -> None:
        joiners.stop()
        if 't0' not in marks:
            return
        marks['t1'] = time.monotonic()
        marks['wall1'] = time.time()
        marks['cpu1'] = _samples(runner.processes)
        marks['cpu_window'] = marks['t1'] - marks['t0']
        # A tripped session is measured up to its trip: the stream stops there, and
        # the chain's latency after it is not the control path's.
        end = measuring_end(marks['wall1'], runner.result.trip_stamp)
        marks['t1'] -= marks['wall1'] - end
        marks['wall1'] = end
        marks['bridge'] = probe.values('can_bridge', end)
        marks['recorder'] = probe.values('recorder')

    runner.say(f'bench at {rate:g} Hz for {duration:g} s')
    try:
        # the session's duration counts from the end of start(): the window is never short
        result = runner.run(duration=duration, wait_done=False, on_playing=start,
                            before_stop=stop)
    finally:
        probe.close()
        _stop_processes([sniffer])
    figures: dict[str, Any] = {'rate_hz': rate, 'session_exit_code': int(result.code)}
    if result.code != 0:
        figures['session_problem'] = result.reason
    if joins:
        from ..joins import heartbeat_stamps
        figures.update(joiners.figures(heartbeat_stamps(options.record), result.trip_stamp))
    if 't1' in marks:
        figures.update(_window_figures(marks, result, runner, options, sniff_out, rate))
    return figures


#: How the figures of several sessions at one rate combine (see measure_through_stalls).
_SUMMED = ('window_s', 'missed_cycles', 'missed_cycles_in_platform_stalls', 'platform_stalls',
           'queued_stalls', 'chain_lost_samples', 'recorder_dropped', 'join_trials', 'join_trips')
_WORST = ('latency_input_to_can_p99_ms', 'latency_input_to_can_max_ms',
          'platform_stall_max_ms', 'queued_stall_max_ms', 'torque_frame_longest_gap_ms',
          'platform_stall_threshold_ms', 'join_pause_max_ms', 'join_pause_away_max_ms')
_WEIGHTED = ('latency_input_to_can_p50_ms', 'can_frames_per_s', 'can_bus_load_pct',
             'cpu_user_cores', 'cpu_system_cores', 'context_switches_per_s')
#: Sessions at one rate at most.
MAX_SESSIONS = 10


def combine_sessions(sessions: list[dict[str, Any]]) -> dict[str, Any]:
    """One rate's figures from several sessions: counts summed, the worst percentiles.

    p99 and max are the worst session's (not a pooled percentile), p50, frame
    rates and CPU the window-weighted means.
    """
    if len(sessions) == 1:
        return {**sessions[0], 'sessions': 1}
    measured = [f for f in sessions if f.get('window_s')]
    out: dict[str, Any] = {'rate_hz': sessions[0]['rate_hz'], 'sessions': len(sessions),
                           'session_exit_code': sessions[-1]['session_exit_code'],
                           'session_ends': [f.get('session_problem', 'complete')
                                            for f in sessions]}
    if sessions[-1].get('session_problem'):
        out['session_problem'] = sessions[-1]['session_problem']
    total = sum(f['window_s'] for f in measured)
    for key in _SUMMED:
        if any(key in f for f in measured):
            out[key] = sum(f.get(key, 0) for f in measured)
    for key in _WORST:
        if any(key in f for f in measured):
            out[key] = max(f[key] for f in measured if key in f)
    for key in _WEIGHTED:
        have = [f for f in measured if key in f]
        if have:
            out[key] = sum(f[key] * f['window_s'] for f in have) / sum(
                f['window_s'] for f in have)
    out['gaps_outside_platform_stalls'] = [
        [i, *gap] for i, f in enumerate(sessions)
        for gap in f.get('gaps_outside_platform_stalls', [])][:5000]
    nodes = {n for f in measured for n in f.get('cpu_percent', {})}
    if total > 0:
        out['cpu_percent'] = {n: sum(f.get('cpu_percent', {}).get(n, 0.0) * f['window_s']
                                     for f in measured) / total for n in nodes}
        out['cpu_cores_total'] = sum(out['cpu_percent'].values()) / 100.0
    return out


def _samples(processes: Mapping[str, Any]) -> dict[str, Any]:
    """A :class:`~wmds_common.proc_stats.ProcessSample` of each live node process."""
    from wmds_common.proc_stats import process_sample
    out = {}
    for name, proc in processes.items():
        try:
            out[name] = process_sample(proc.pid)
        except OSError:
            pass  # ended: it is missing from both ends of the window, or from this one
    return out


def cpu_figures(before: Mapping[str, Any], after: Mapping[str, Any], window_s: float
                ) -> dict[str, Any]:
    """cli.md's CPU keys from two samples of the node processes ``window_s`` [s] apart.

    ``cpu_percent`` per node [% of one core] and ``cpu_cores_total``: utime + stime
    of every thread; beside them ``cpu_user_cores``, ``cpu_system_cores`` and
    ``context_switches_per_s`` (voluntary and involuntary, summed over the nodes'
    threads), and the same per node under ``cpu_per_node``. A node missing from
    either sample (it ended) is left out, never counted as zero.
    """
    from wmds_common.proc_stats import usage
    per = {n: usage(before[n], after[n], window_s) for n in before if n in after}
    out: dict[str, Any] = {
        'cpu_percent': {n: 100.0 * u.cores for n, u in per.items()},
        'cpu_cores_total': sum(u.cores for u in per.values()),
        'cpu_user_cores': sum(u.user_cores for u in per.values()),
        'cpu_system_cores': sum(u.system_cores for u in per.values()),
        'context_switches_per_s': sum(u.switches_per_s for u in per.values()),
        'cpu_per_node': {n: {'user_percent': 100.0 * u.user_cores,
                             'system_percent': 100.0 * u.system_cores,
                             'voluntary_switches_per_s': u.voluntary_per_s,
                             'involuntary_switches_per_s': u.involuntary_per_s}
                         for n, u in per.items()}}
    return out


def measure_through_stalls(rate: float, duration: float, profile_name: str, verbose: bool,
                           tmp: Path, floor_duration: float = 30.0, joins: int = 0
                           ) -> dict[str, Any]:
    """The floor, then ``duration`` [s] of the graph at ``rate`` (more sessions if needed).

    The floor runs first, alone (:func:`measure_floor`, ``floor_duration`` [s]; 0:
    none). A session that trips after a stall of the host (``wmds run``: platform
    stall at the trip) is followed by another one for the time still missing (at
    most :data:`MAX_SESSIONS`); any other end is final.
    """
    floor: dict[str, Any] = {}
    if floor_duration > 0:
        from wmds_common.core.profiles import load_profile
        from wmds_common.testing import graph_env, unique_domain_id
        priority = int(load_profile(profile_name).for_node('mca')['sched_priority'])
        print(f'bench: the floor at {rate:g} Hz for {floor_duration:g} s, alone', flush=True)
        floor = measure_floor(rate, floor_duration, graph_env(unique_domain_id()), priority,
                              tmp)
    sessions: list[dict[str, Any]] = []
    measured = 0.0
    while len(sessions) < MAX_SESSIONS:
        figures = measure_rate(rate, duration - measured, profile_name, verbose, tmp,
                               joins - sum(f.get('join_trials', 0) for f in sessions))
        sessions.append(figures)
        measured += figures.get('window_s', 0.0)
        if 'trip_after_platform_stall_ms' not in figures or duration - measured < 5.0:
            break
        print(f'bench: the {rate:g} Hz session tripped after a host stall of '
              f'{figures["trip_after_platform_stall_ms"]:.0f} ms; another one for the '
              f'{duration - measured:.0f} s still to measure', flush=True)
    out = {**combine_sessions(sessions), **floor}
    p99 = out.get('latency_input_to_can_p99_ms')
    if p99 is not None and out.get('floor_p99_ms'):
        out['latency_p99_over_floor'] = p99 / out['floor_p99_ms']
    return out


def trip_latencies() -> dict[str, Any]:
    """Trip latencies: wmds_safety's benchmark (python -m wmds_safety.trip_bench)."""
    from wmds_safety.trip_bench import trip_latencies as measure
    return dict(measure())


def offline_speed(tmp: Path) -> dict[str, Any]:
    """``wmds analyze --maneuver urban``: simulated seconds per wall-clock second."""
    out = tmp / 'analyze_urban.json'
    t0 = time.monotonic()
    rc = subprocess.call([sys.executable, '-m', 'wmds_bringup.cli', 'analyze', '--maneuver',
                          'urban', '--json', str(out)], stdout=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    if rc != 0 or not out.is_file():
        return {'offline_problem': f'wmds analyze exited with {rc}'}
    data = json.loads(out.read_text())
    speed = data.get('offline_speed_x_realtime')
    if speed is None:
        speed = float(data['duration_s']) / wall
    out = {'offline_speed_x_realtime': float(speed), 'offline_wall_s': wall,
           'offline_duration_s': float(data.get('duration_s', 0.0))}
    if 'offline_speed_x_realtime_cpu' in data:
        out['offline_speed_x_realtime_cpu'] = float(data['offline_speed_x_realtime_cpu'])
    return out


def core_step_costs(profile_name: str, drive_s: float = 12.0) -> dict[str, Any]:
    """The hot steps of two pure cores on this machine, one thread, no graph running.

    ``plant_step_us``: one 1 ms step of the plant's base dynamics
    (:class:`wmds_sim.core.dynamics.BaseDynamics`, the profile's plant, steady
    torques) [µs], beside ``plant_step_budget_us``, the 1 ms of real time it
    stands for. ``mpc_solve_ms_p50`` / ``_p99`` / ``_max``: the MPC steps that
    solved a QP (:class:`wmds_mca.core.mpc.MpcMca`, the profile's mca and hall
    parameters) over ``drive_s`` of the T-junction (K = 3 m/s²) with an ideal base
    following the output [ms], beside ``mpc_solve_period_ms``, the time between two
    solves: a solve runs in the callback of one input sample, and every sample
    after it waits for it. Measured here, asserted nowhere (the tests check what
    the cores compute).
    """
    import math

    from wmds_common.core.profiles import load_profile
    from wmds_mca.core.maneuvers import t_junction
    from wmds_mca.core.mca import BaseState
    from wmds_mca.core.mpc import MpcMca, MpcParams
    from wmds_sim.core.config import SimConfig
    from wmds_sim.core.dynamics import BaseDynamics

    profile = load_profile(profile_name)
    dyn = BaseDynamics(SimConfig.from_params(profile.for_node('plant')).plant)
    n = 5000
    t0 = time.perf_counter()
    for _ in range(n):
        dyn.step([300.0, 200.0, 100.0], [10.0, 0.0, -10.0])
    out: dict[str, Any] = {'plant_step_us': (time.perf_counter() - t0) / n * 1e6,
                           'plant_step_budget_us': 1000.0}
    values = dict(profile.for_node('mca'))
    values['algorithm'] = 'mpc'
    params = MpcParams.from_params(values)
    mpc = MpcMca(params)
    dt = params.mca.dt
    drive = t_junction(3.0, rate_hz=1.0 / dt)
    x = y = vxe = vye = psi = 0.0
    solves = []
    for k in range(min(drive.a_x.shape[0], int(round(drive_s / dt)))):
        base = BaseState.from_earth_velocity(x, y, psi, vxe, vye)
        t0 = time.perf_counter()
        o = mpc.step(float(drive.a_x[k]), float(drive.a_y[k]), float(drive.yaw_rate[k]), base)
        if mpc.solved:
            solves.append((time.perf_counter() - t0) * 1e3)
        c, s = math.cos(psi), math.sin(psi)
        aex, aey = c * o.accel_x - s * o.accel_y, s * o.accel_x + c * o.accel_y
        x, y = x + vxe * dt + 0.5 * aex * dt * dt, y + vye * dt + 0.5 * aey * dt * dt
        vxe, vye = vxe + aex * dt, vye + aey * dt
        psi += float(drive.yaw_rate[k]) * dt
    figures = percentiles(solves)
    out.update({f'mpc_solve_ms_{key}': value for key, value in figures.items() if key != 'n'})
    out['mpc_solves'] = len(solves)
    out['mpc_solve_period_ms'] = params.solve_every * dt * 1e3
    return out


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    model = platform.processor() or ''
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.startswith('model name'):
                    model = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    return {'cpu': model, 'cores': os.cpu_count(), 'kernel': platform.release(),
            'python': platform.python_version(),
            'load_average_1min': os.getloadavg()[0]}


def host_loop_s(runs: int = 5) -> float:
    """The host's speed: the median time [s] of ``runs`` pure-Python loops of 10^6 ``s += i*i``.

    The same work takes this machine kind 0.08-0.2 s from one hour to the next (the
    host's load and clock): every CPU figure of a run is read against it, measured
    before and after the run's sessions.
    """
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        s = 0
        for i in range(1_000_000):
            s += i * i
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _fmt(value: Any, unit: str = '') -> str:
    if value is None:
        return '-'
    if isinstance(value, float):
        return f'{value:.2f}{unit}'
    return f'{value}{unit}'


def print_table(result: dict[str, Any]) -> None:
    """The figures as a table (one column per rate)."""
    rates = result['rates']
    cols = list(rates)
    rows = [('input-to-CAN latency p50 [ms]', 'latency_input_to_can_p50_ms'),
            ('input-to-CAN latency p99 [ms]', 'latency_input_to_can_p99_ms'),
            ('input-to-CAN latency max [ms]', 'latency_input_to_can_max_ms'),
            ('floor (3 hops) p50 [ms]', 'floor_p50_ms'),
            ('floor (3 hops) p99 [ms]', 'floor_p99_ms'),
            ('p99 / floor p99 [-]', 'latency_p99_over_floor'),
            ('missed cycles', 'missed_cycles'),
            ('  of them in platform stalls', 'missed_cycles_in_platform_stalls'),
            ('floor: missed cycles', 'floor_missed_cycles'),
            ('  of them in platform stalls', 'floor_missed_cycles_in_platform_stalls'),
            ('platform stall threshold [ms]', 'platform_stall_threshold_ms'),
            ('platform stalls (host)', 'platform_stalls'),
            ('worst platform stall [ms]', 'platform_stall_max_ms'),
            ('probe waits behind RT load', 'queued_stalls'),
            ('worst such wait [ms]', 'queued_stall_max_ms'),
            ('input samples lost in the chain', 'chain_lost_samples'),
            ('longest torque-frame gap [ms]', 'torque_frame_longest_gap_ms'),
            ('CAN frames/s', 'can_frames_per_s'),
            ('CAN bus load at 500 kbit/s [%]', 'can_bus_load_pct'),
            ('recorder dropped', 'recorder_dropped'),
            ('participants joined and left', 'join_trials'),
            ('  trips during a join', 'join_trips'),
            ('  longest heartbeat gap near one [ms]', 'join_pause_max_ms'),
            ('  ... away from every join [ms]', 'join_pause_away_max_ms'),
            ('measured window [s]', 'window_s'),
            ('sessions', 'sessions')]
    width = max(len(r[0]) for r in rows) + 2
    print(f'{"":<{width}}' + ''.join(f'{c + " Hz":>14}' for c in cols))
    for label, key in rows:
        print(f'{label:<{width}}' + ''.join(f'{_fmt(rates[c].get(key)):>14}' for c in cols))
    nodes = sorted({n for c in cols for n in rates[c].get('cpu_percent', {})})
    for n in nodes:
        print(f'{"CPU " + n + " [% core]":<{width}}'
              + ''.join(f'{_fmt(rates[c].get("cpu_percent", {}).get(n)):>14}' for c in cols))
    for label, key in (('CPU of the nodes [cores]', 'cpu_cores_total'),
                       ('  user [cores]', 'cpu_user_cores'),
                       ('  system [cores]', 'cpu_system_cores'),
                       ('context switches/s', 'context_switches_per_s')):
        print(f'{label:<{width}}' + ''.join(f'{_fmt(rates[c].get(key)):>14}' for c in cols))
    for c in cols:
        if rates[c].get('session_problem'):
            print(f'{c} Hz session: {rates[c]["session_problem"]}')
    for key, value in result.items():
        if key.startswith(('trip_', 'offline_', 'plant_step_', 'mpc_solve')):
            print(f'{key:<{width}}{_fmt(value):>14}')
    if result.get('supervision_timeout_factor', 1.0) != 1.0:
        print(f"supervision time-outs x {result['supervision_timeout_factor']:g} "
              '(--timeout-factor), not as shipped')
    m = result['machine']
    print(f'machine: {m["cpu"]}, {m["cores"]} cores, Linux {m["kernel"]}, '
          f'Python {m["python"]}, load average {m["load_average_1min"]:.2f}')
    if 'host_loop_s_before' in m:
        print(f'host speed: 10^6 s += i*i in {m["host_loop_s_before"]:.3f} s before the '
              f'sessions, {m["host_loop_s_after"]:.3f} s after (median of 5)')


def main(args: argparse.Namespace) -> int:
    """Run the benchmark; print the table; write ``--json``."""
    from ..core.supervision import scaled_timeouts_profile
    rates = args.rate or [200.0, 500.0]
    result: dict[str, Any] = {'machine': machine(), 'duration_s': args.duration, 'rates': {},
                              'supervision_timeout_factor': args.timeout_factor}
    result['machine']['host_loop_s_before'] = host_loop_s()
    code = 0
    with tempfile.TemporaryDirectory(prefix='wmds-bench-') as tmpdir:
        tmp = Path(tmpdir)
        profile = args.profile
        if args.timeout_factor != 1.0:
            profile = str(scaled_timeouts_profile(tmp, args.timeout_factor, args.profile))
            print(f'bench: supervision time-outs x {args.timeout_factor:g} ({profile})',
                  flush=True)
        for rate in rates:
            figures = measure_through_stalls(rate, args.duration, profile, args.verbose, tmp,
                                             floor_duration=args.floor_duration,
                                             joins=args.joins if rate == rates[0] else 0)
            result['rates'][f'{rate:g}'] = figures
            if figures.get('session_exit_code'):
                code = 1
        result['machine']['host_loop_s_after'] = host_loop_s()
        if not args.no_trips:
            print('trip latencies (wmds_safety.trip_bench) ...', flush=True)
            result.update(trip_latencies())
        if not args.no_offline:
            print('offline analysis speed (wmds analyze --maneuver urban) ...', flush=True)
            result.update(offline_speed(tmp))
            print('pure cores: plant step, MPC solves ...', flush=True)
            result.update(core_step_costs(args.profile))
    # cli.md's keys at the top level: the first rate (200 Hz, the target's rate).
    first = result['rates'][f'{rates[0]:g}']
    for key in ('latency_input_to_can_p50_ms', 'latency_input_to_can_p99_ms',
                'latency_input_to_can_max_ms', 'floor_p50_ms', 'floor_p99_ms',
                'missed_cycles', 'can_frames_per_s', 'can_bus_load_pct', 'recorder_dropped',
                'cpu_cores_total', 'cpu_percent', 'cpu_user_cores', 'cpu_system_cores',
                'context_switches_per_s', 'join_trials', 'join_trips', 'join_pause_max_ms'):
        if key in first:
            result[key] = first[key]
    print_table(result)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2, sort_keys=True) + '\n')
        print(f'figures written to {args.json}')
    return code


def latency_origin_note(maneuver: str = 'urban') -> str:
    """Where the bench's input-to-CAN latency counts from, as a sentence to print.

    The bench plays a canned manoeuvre (``urban``): from vehicle_input's publication;
    a live source (``udp:``, ``topic:``) counts from the sample's arrival
    (:func:`wmds_bringup.core.report.latency_origin`).
    """
    from ..core.report import latency_origin
    return f'input-to-CAN latency counts {latency_origin(maneuver)}'
