"""``wmds preflight``: the checks a person runs on the prototype PC before arming (cli.md).

Each check prints PASS/FAIL, the measured value, the limit and, on a failure, the fix
(the verdicts: :mod:`wmds_bringup.core.preflight`):

- the CAN interface (socketcan): up, the profile's bitrate, ``txqueuelen`` >= 1000,
  bus-off restart set (``ip -details -json link show``); a simulated bus: skipped;
- SCHED_FIFO: root or an ``RLIMIT_RTPRIO`` at least the profile's highest
  ``sched_priority``;
- timer wake-up latency: probes under SCHED_FIFO on every CPU
  (:class:`wmds_common.stall_monitor.StallMonitor`, the cyclictest measurement) for
  ``--latency-window`` seconds (10; shorter is acceptable on the plant), the worst
  against the watchdog's ``loop_overrun - loop_period``;
- every inverter answers the status request ``3D 40 00`` (bamocar.md) on its receive
  id with a 0x40 reply on its transmit id;
- the relay module's status frames arrive at their rate;
- every sensor of the base state delivers at its rate
  (:func:`wmds_bringup.core.preflight.sensor_streams`, the hook for the state
  estimator's inputs);
- the clocks agree (chrony) when the graph spans several hosts (``--peer``,
  ``ROS_STATIC_PEERS``), else skipped.

Without ``--hardware`` it starts the plant itself (``--param plant:NAME:=VALUE`` sets
its test hooks) on the simulated bus and checks against the emulation. Exit 0 when all
checks pass, 1 otherwise, 2 for a bad argument or a plant that does not start.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import resource
import subprocess
import sys
import time
from typing import Any

#: Attempts of the status request per inverter.
REQUEST_ATTEMPTS = 3
#: Largest clock offset between the hosts [s] (README_graph.md "Several PCs").
CLOCK_LIMIT = 1e-3
#: Longest wait for the sensor topics' publishers to be discovered [s] (DDS discovery
#: between two fresh participants takes up to about a second here).
DISCOVERY_WAIT = 5.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of cli.md and the measuring windows."""
    parser.add_argument('--profile', default='prototype', metavar='NAME|FILE.yaml',
                        help='parameter file of every node (default: prototype)')
    parser.add_argument('--hardware', action='store_true',
                        help='check the real devices (no plant is started)')
    parser.add_argument('--can-interface', metavar='I',
                        help="python-can interface (default: the profile's)")
    parser.add_argument('--can-channel', metavar='C',
                        help="python-can channel (default: the profile's; its multicast "
                             'group on the plant)')
    parser.add_argument('--json', type=Path, metavar='PATH', help='write the JSON here')
    parser.add_argument('--param', action='append', default=[], metavar='plant:NAME:=VALUE',
                        help="override one of the plant's parameters (its test hooks), "
                             'repeatable; without --hardware only')
    parser.add_argument('--latency-window', type=float, default=10.0, metavar='S',
                        help='timer wake-up latency measured for S seconds (default 10)')
    parser.add_argument('--window', type=float, default=1.0, metavar='S',
                        help='relay status frames and sensors counted for S seconds '
                             '(default 1)')
    parser.add_argument('--reply-timeout', type=float, default=0.2, metavar='S',
                        help='wait for each inverter reply (default 0.2 s, '
                             f'{REQUEST_ATTEMPTS} attempts)')
    parser.add_argument('--peer', action='append', default=[], metavar='HOST',
                        help='another host of the graph (clock check), repeatable')
    parser.add_argument('--verbose', dest='quiet', action='store_false',
                        help="print the plant's output too")


def _ip_link(channel: str) -> tuple[dict[str, Any] | None, str]:
    """One interface from ``ip -details -json link show``, or (None, why)."""
    try:
        out = subprocess.run(['ip', '-details', '-json', 'link', 'show', channel],
                             capture_output=True, text=True, timeout=10.0)
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f'ip: {exc}'
    if out.returncode != 0:
        return None, out.stderr.strip() or f'ip exited {out.returncode}'
    try:
        entries = json.loads(out.stdout)
    except json.JSONDecodeError as exc:
        return None, f'ip -json: {exc}'
    return (entries[0], '') if entries else (None, 'no entry')


def _chrony() -> tuple[dict[str, str] | None, str]:
    """``chronyc -c tracking``: offset [s], leap status, reference; or (None, why)."""
    try:
        out = subprocess.run(['chronyc', '-c', 'tracking'], capture_output=True, text=True,
                             timeout=10.0)
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f'chronyc: {exc}'
    fields = out.stdout.strip().split(',')
    if out.returncode != 0 or len(fields) < 14:
        return None, out.stderr.strip() or 'chronyc -c tracking gave no tracking line'
    return {'reference': fields[1], 'offset_s': fields[4], 'leap': fields[13]}, ''


class _Counter:
    """Samples of one topic, counted from the subscription's callback."""

    def __init__(self) -> None:
        self.count = 0
        self.counting = False

    def __call__(self, _msg: Any) -> None:
        if self.counting:
            self.count += 1


def _plant(args: argparse.Namespace, profile: Any, bus: dict[str, Any],
           lines: list[str]) -> Any:
    from wmds_common.process import NodeProcess

    from ..core.session import parse_param
    extra: list[str] = []
    for text in args.param:
        p = parse_param(text)
        if p.node != 'plant':
            raise ValueError(f'--param {text!r}: only the plant is started by preflight')
        extra += ['-p', f'plant:{p.name}:={p.value}']
    show = None if not args.quiet else lines.append
    return NodeProcess('wmds_sim', 'plant', [profile.path], overrides=bus,
                       env=os.environ, on_line=show, extra_args=extra).start()


def _measure_devices(bus: Any, inverters: list[tuple[str, int, int]], status_id: int,
                     can_sensors: list[Any], window: float, reply_timeout: float
                     ) -> dict[str, Any]:
    """Inverter answers, relay status frames and CAN sensor frames on the open bus."""
    import can
    from wmds_drive_can.core import bamocar
    from wmds_drive_can.core.bamocar import Reg
    from wmds_safety.core import relay_protocol

    result: dict[str, Any] = {'relay_frames': 0, 'relay_malformed': 0, 'relay_status': None,
                              'can_sensors': {s.source: 0 for s in can_sensors},
                              'inverters': {}}
    sensor_ids = {int(s.source, 16): s.source for s in can_sensors}

    def take(msg: can.Message, counting: bool) -> None:
        if msg.is_error_frame or msg.is_extended_id or msg.is_remote_frame:
            return
        if msg.arbitration_id == status_id and counting:
            try:
                result['relay_status'] = relay_protocol.decode_status(msg.data)
                result['relay_frames'] += 1
            except relay_protocol.RelayFrameError:
                result['relay_malformed'] += 1
        elif msg.arbitration_id in sensor_ids and counting:
            result['can_sensors'][sensor_ids[msg.arbitration_id]] += 1

    # relay status and CAN sensors over the window
    end = time.monotonic() + window
    while (left := end - time.monotonic()) > 0:
        msg = bus.recv(min(left, 0.05))
        if msg is not None:
            take(msg, True)
    # each inverter: 3D 40 00 to its receive id, a 0x40 reply from its transmit id
    request = bamocar.encode_read_request(Reg.STATUS)
    for role, rx_id, tx_id in inverters:
        answer: tuple[float, int] | None = None
        for _ in range(REQUEST_ATTEMPTS):
            t0 = time.monotonic()
            bus.send(can.Message(arbitration_id=rx_id, data=request, is_extended_id=False))
            while answer is None and (left := t0 + reply_timeout - time.monotonic()) > 0:
                msg = bus.recv(left)
                if msg is None:
                    break
                if (msg.arbitration_id == tx_id and not msg.is_error_frame
                        and not msg.is_remote_frame and msg.data[:1] == bytes([Reg.STATUS])):
                    try:
                        value = bamocar.decode_reply(bytes(msg.data)).value
                    except bamocar.MalformedFrameError:
                        continue
                    answer = (time.monotonic() - t0, value)
                else:
                    take(msg, False)
            if answer is not None:
                break
        result['inverters'][role] = answer
    return result


def _latency(window: float) -> tuple[float, bool, float, int]:
    """(worst lateness [s], realtime, threshold [s], CPUs) of the wake-up probes."""
    from wmds_common.stall_monitor import StallMonitor
    threshold = 0.001
    with StallMonitor(threshold=threshold, period=0.001) as monitor:
        time.sleep(window)
        stalls = monitor.stalls()
        realtime = monitor.realtime
    worst = max((s.late for s in stalls), default=0.0)
    return worst, realtime, threshold, len(os.sched_getaffinity(0))


def _bus_params(args: argparse.Namespace, bridge: dict[str, Any]) -> dict[str, Any]:
    """The CAN bus to check: the options', else the profile's (hardware) or the sim's."""
    from ..core.session import sim_can_channel, SIM_CAN_INTERFACE
    if args.hardware:
        interface = args.can_interface or bridge['can_interface']
        channel = args.can_channel or str(bridge['can_channel'])
    else:
        interface = args.can_interface or SIM_CAN_INTERFACE
        channel = args.can_channel or sim_can_channel(bridge.get('can_channel'))
    return {'can_interface': interface, 'can_channel': channel,
            'can_bitrate': int(bridge['can_bitrate'])}


def _host_checks(bus_params: dict[str, Any], profile: Any) -> list[Any]:
    """The CAN link (or the simulated bus) and the SCHED_FIFO limit."""
    from ..core import preflight as pf
    from ..core.session import NODE_PACKAGES
    interface, channel = bus_params['can_interface'], bus_params['can_channel']
    checks: list[Any] = []
    if interface == 'socketcan':
        link, why = _ip_link(channel)
        checks += pf.check_can_link(channel, link, bus_params['can_bitrate'], why)
    else:
        checks.append(pf.check_simulated_bus(interface, channel))
    wanted = max(int(profile.for_node(n).get('sched_priority', 0)) for n in NODE_PACKAGES)
    soft, _hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
    checks.append(pf.check_rtprio(os.geteuid(), soft, wanted, resource.RLIM_INFINITY))
    return checks


def _count_topics(ros: Any, streams: list[Any]) -> dict[str, _Counter]:
    """A counter subscribed to every sensor stream that is a topic, by topic."""
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu
    from wmds_common.topics import STREAM_QOS
    types = {'Imu': Imu, 'Odometry': Odometry}
    counters = {}
    for s in streams:
        if s.kind == 'topic':
            counters[s.source] = _Counter()
            ros.node.create_subscription(types[s.msg_type], s.source, counters[s.source],
                                         STREAM_QOS)
    return counters


def _start_plant(args: argparse.Namespace, profile: Any, bus_params: dict[str, Any],
                 lines: list[str], ros: Any) -> Any:
    """Start the simulated plant and wait for its heartbeat (60 s at most)."""
    from std_msgs.msg import Header
    from wmds_common.topics import HEARTBEAT, STREAM_QOS
    beats: list[str] = []
    ros.node.create_subscription(Header, HEARTBEAT, lambda m: beats.append(m.frame_id),
                                 STREAM_QOS)
    plant = _plant(args, profile, bus_params, lines)
    deadline = time.monotonic() + 60.0
    while 'plant' not in beats:
        if time.monotonic() > deadline or not plant.alive():
            raise RuntimeError('the plant did not start (no heartbeat within 60 s):\n'
                               + '\n'.join(plant.output().splitlines()[-20:]))
        time.sleep(0.1)
    return plant


def _device_checks(args: argparse.Namespace, bus_params: dict[str, Any], bridge: Any,
                   watchdog: Any, plant_section: Any, streams: list[Any],
                   counters: dict[str, _Counter]) -> list[Any]:
    """Open the bus, listen to the inverters, the relay module and the sensors; judge."""
    import can
    from wmds_common.canbus import open_bus
    from wmds_drive_can.core.inverter_config import INVERTER_ROLES

    from ..core import preflight as pf
    inverters = list(zip(INVERTER_ROLES, bridge['inverter_rx_ids'], bridge['inverter_tx_ids'],
                         strict=True))
    status_id = int(watchdog['relay_status_id'])
    status_period = 1e-3 * float(plant_section.get('relay_status_period_ms', 20.0))
    can_sensors = [s for s in streams if s.kind == 'can']
    ids = ([tx for _, _, tx in inverters] + [status_id]
           + [int(s.source, 16) for s in can_sensors])
    try:
        bus = open_bus(bus_params, can_filters=[
            {'can_id': i, 'can_mask': 0x7FF, 'extended': False} for i in ids])
    except can.CanError as exc:
        return [pf.Check('can_open', False, str(exc), 'the bus opens',
                         'see can_link_up; the interface and channel as the '
                         'profile says (--can-interface, --can-channel)')]
    try:
        for c in counters.values():
            c.counting = True
        t0 = time.monotonic()
        got = _measure_devices(bus, inverters, status_id, can_sensors, args.window,
                               args.reply_timeout)
        for c in counters.values():
            c.counting = False
        window = time.monotonic() - t0   # the topics were counted that long
    finally:
        bus.shutdown()
    checks: list[Any] = []
    for role, rx_id, tx_id in inverters:
        answer = got['inverters'][role]
        checks.append(pf.check_inverter(role, rx_id, tx_id,
                                        None if answer is None else answer[0],
                                        args.reply_timeout,
                                        None if answer is None else answer[1]))
    status = got['relay_status']
    checks += pf.check_relay(got['relay_frames'], args.window, status_period, status_id,
                             None if status is None else status.relay_closed,
                             None if status is None else status.estop_pressed,
                             got['relay_malformed'])
    for s in streams:
        count = (counters[s.source].count if s.kind == 'topic'
                 else got['can_sensors'][s.source])
        checks.append(pf.check_stream(s, count, window if s.kind == 'topic'
                                      else args.window))
    return checks


def run(args: argparse.Namespace) -> tuple[list[Any], list[str]]:
    """Measure and judge; returns the checks and the plant's output lines."""
    from wmds_common.background import BackgroundNode
    from wmds_common.core.profiles import load_profile

    from ..core import preflight as pf

    profile = load_profile(args.profile)
    bridge = profile.for_node('can_bridge')
    watchdog = profile.for_node('watchdog')
    plant_section = profile.for_node('plant')
    bus_params = _bus_params(args, bridge)
    streams = pf.sensor_streams(plant_section, args.hardware)
    lines: list[str] = []
    checks = _host_checks(bus_params, profile)
    latency_index = len(checks)
    plant = None
    ros = BackgroundNode('wmds_preflight', int(os.environ.get('ROS_DOMAIN_ID', '0')))
    try:
        counters = _count_topics(ros, streams)
        if not args.hardware:
            plant = _start_plant(args, profile, bus_params, lines, ros)
        # discovery: wait (a while) until every sensor topic has its publisher, so the
        # counting window does not start before the samples can arrive
        deadline = time.monotonic() + DISCOVERY_WAIT
        while time.monotonic() < deadline and not all(
                ros.node.count_publishers(topic) for topic in counters):
            time.sleep(0.1)
        checks += _device_checks(args, bus_params, bridge, watchdog, plant_section, streams,
                                 counters)
        # the latency last: its probes run at SCHED_FIFO 95 and the plant is not needed
        worst, realtime, threshold, cpus = _latency(args.latency_window)
        bound = pf.latency_bound(float(watchdog['loop_period']),
                                 float(watchdog['loop_overrun']))
        checks.insert(latency_index, pf.check_latency(worst, args.latency_window, bound,
                                                      realtime, threshold, cpus))
    finally:
        if plant is not None:
            plant.stop(10.0)
        ros.close()
    peers = list(args.peer) + [p for p in os.environ.get('ROS_STATIC_PEERS', '').split(';')
                               if p.strip()]
    tracking, why = (_chrony() if peers else (None, ''))
    checks.append(pf.check_clock(peers, tracking, CLOCK_LIMIT, why))
    return checks, lines


def main(args: argparse.Namespace) -> int:
    """Run the checks; exit 0 when all pass, 1 otherwise, 2 on a bad argument."""
    from wmds_common.core.profiles import ProfileError

    from ..core import preflight as pf
    from ..core.session import SessionError
    if args.latency_window <= 0 or args.window <= 0 or args.reply_timeout <= 0:
        print('wmds preflight: --latency-window, --window and --reply-timeout must be > 0',
              file=sys.stderr)
        return 2
    if args.hardware and args.param:
        print('wmds preflight: --param sets the plant, which --hardware does not start',
              file=sys.stderr)
        return 2
    try:
        checks, _lines = run(args)
    except (ProfileError, SessionError, ValueError) as exc:
        print(f'wmds preflight: {exc}', file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f'wmds preflight: {exc}', file=sys.stderr)
        return 2
    for c in checks:
        print(pf.format_check(c), flush=True)
    doc = pf.summary(checks)
    failed = [c.name for c in checks if not c.ok]
    if failed:
        print(f'preflight: {len(failed)} of {len(checks)} checks failed: {", ".join(failed)}')
    else:
        print(f'preflight: all {len(checks)} checks passed')
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1) + '\n')
    return 0 if doc['ok'] else 1


__all__ = ['add_arguments', 'main', 'run']
