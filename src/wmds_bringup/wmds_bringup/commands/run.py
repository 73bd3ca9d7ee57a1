"""``wmds run``: start the whole graph, arm, play a manoeuvre, stop in order (cli.md).

Exit codes: 0 the session ended without a trip; 1 the graph did not come up or
a step timed out; 2 a bad argument or profile; 3 a node crashed (named in the
output); 4 the watchdog tripped (the cause is printed); 130 interrupted
(Ctrl-C or SIGTERM; the graph is still stopped in order).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
import contextlib
import os
from pathlib import Path
import shlex
import signal
import subprocess
import sys
from typing import Any, TYPE_CHECKING

if TYPE_CHECKING:
    from ..graph import SessionResult

MANEUVERS = ('t_junction|t_junction_6|eight_track|eight_track_slow|urban|csv:PATH|mcap:PATH|'
             'udp:PORT|udp:HOST:PORT|topic:NAME')
PROFILES = 'prototype|full_scale_bc|full_scale_wc|mbs_study|FILE.yaml'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of cli.md (and ``--prefix``, ``--quiet``)."""
    add_session_arguments(parser)
    parser.add_argument('--report', metavar='DIR', type=Path,
                        help='run `wmds report` on the bag at the end, into DIR '
                             '(records to DIR/session.mcap unless --record is given)')


def add_session_arguments(parser: argparse.ArgumentParser, maneuver: str = 't_junction',
                          setup: str | None = None) -> None:
    """Options shared by ``wmds run`` and ``wmds demo``."""
    parser.add_argument('--profile', default='prototype', metavar=PROFILES,
                        help='parameter file of every node: a shipped profile or a .yaml path '
                             '(default: prototype)')
    parser.add_argument('--maneuver', default=maneuver, metavar=MANEUVERS,
                        help=f'what vehicle_input plays (default: {maneuver})')
    parser.add_argument('--setup', default=setup, choices=('kinOLC', 'kinCLC', 'dynOLC',
                                                           'dynCLC'),
                        help='motion control set-up (default: from the profile)')
    parser.add_argument('--scaling', type=float, metavar='K',
                        help='MCA scaling factor k in (0, 1] (default: from the profile)')
    parser.add_argument('--no-mca', action='store_true', default=None,
                        help='MCA bypass: no tilt, no washout, output = scaled input '
                             '(default for eight_track*)')
    parser.add_argument('--can-interface',
                        metavar='wmds_multicast|udp_multicast|socketcan|virtual',
                        help='python-can interface of can_bridge, plant and watchdog '
                             '(simulation default: wmds_multicast; udp_multicast, '
                             "python-can's own, only to compare with: it warns)")
    parser.add_argument('--can-channel', metavar='CH',
                        help='python-can channel (simulation default: the multicast group '
                             'of the profile)')
    parser.add_argument('--record', metavar='PATH.mcap', type=Path,
                        help='start the recorder, one MCAP file for the session')
    parser.add_argument('--live', action='store_true',
                        help='serve the session to Foxglove over WebSocket from the recorder '
                             '(ws://127.0.0.1:8765; recorder:live_port, recorder:live_address '
                             'with --param; layout config/foxglove/); without --record it '
                             'records to out/session-<UTC time>.mcap')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='session length from the manoeuvre start [s]; the session ends '
                             'when the manoeuvre is done and this time has passed '
                             '(default 0: at the end of the manoeuvre)')
    parser.add_argument('--hardware', action='store_true',
                        help='the real inverters and relay module: no simulated plant')
    parser.add_argument('--param', action='append', default=[], metavar='NODE:NAME:=VALUE',
                        help='override one node parameter (ROS 2 -p syntax after the node '
                             'name); repeatable; wins over everything else')
    parser.add_argument('--prefix', action='append', default=[], metavar='NODE:COMMAND',
                        help='run NODE under COMMAND (ros2 run --prefix), e.g. '
                             '"plant:taskset -c 1" or "plant:ip netns exec sim"; repeatable')
    parser.add_argument('--quiet', action='store_true',
                        help='print only the lines of the runner, not the output of the nodes')


def parse_prefixes(items: list[str]) -> dict[str, list[str]]:
    """``NODE:COMMAND`` items to node → argv prefix."""
    from ..core.session import NODE_PACKAGES, SessionError
    prefixes: dict[str, list[str]] = {}
    for item in items:
        node, sep, command = item.partition(':')
        if not sep or not command.strip():
            raise SessionError(f'--prefix {item!r}: expected NODE:COMMAND')
        if node not in NODE_PACKAGES:
            raise SessionError(f'--prefix {item!r}: unknown node {node!r}')
        prefixes[node] = shlex.split(command)
    return prefixes


def lp_tuning_for(maneuver: str, scaling: float) -> tuple[float, float] | None:
    """The study's low-pass (d [-], T [s]) for a manoeuvre (method.md §2.1), or None.

    From ``wmds_mca``'s ``study_tuning(maneuver, scaling)``; None when the
    manoeuvre has no study tuning: the profile's values apply.
    """
    from wmds_mca.core.maneuvers import study_tuning
    tuning = study_tuning(maneuver, scaling)
    return None if tuning is None else (float(tuning[0]), float(tuning[1]))


#: Parameter names of other nodes the runner sets (their packages' READMEs).
RECORDER_PATH_PARAM = 'path'
RECORDER_LIVE_PARAM = 'live_port'
WATCHDOG_EXPECTED_PARAM: str | None = 'expected_nodes'


def build_session(args: argparse.Namespace) -> tuple[Any, Path]:
    """Turn the parsed options into (SessionPlan, profile path); raise SessionError."""
    from wmds_common.core.profiles import load_profile

    from ..core import session
    profile = load_profile(args.profile)
    params = tuple(session.parse_param(p) for p in args.param)
    record = args.record
    report = getattr(args, 'report', None)
    if record is None and report is not None:
        record = Path(report) / 'session.mcap'
    if record is None and getattr(args, 'live', False):
        # the recorder's own default, named here so that the runner can say where it is
        import datetime

        from ..recorder_node import default_session_path
        record = default_session_path(datetime.datetime.now(datetime.UTC))
    options = session.SessionOptions(
        maneuver=args.maneuver, setup=args.setup, scaling=args.scaling, no_mca=args.no_mca,
        can_interface=args.can_interface, can_channel=args.can_channel,
        record=None if record is None else Path(record).absolute(),
        duration=args.duration, hardware=args.hardware, params=params,
        rate=getattr(args, 'rate', None), live=bool(getattr(args, 'live', False)))
    scaling = options.scaling
    if scaling is None:
        scaling = float(profile.for_node('mca').get('scaling', 1.0))
    tuning = lp_tuning_for(options.maneuver, scaling)
    plan = session.plan_session(options, profile.for_node('/**'), lp_tuning=tuning,
                                recorder_path_param=RECORDER_PATH_PARAM,
                                expected_nodes_param=WATCHDOG_EXPECTED_PARAM,
                                recorder_live_param=RECORDER_LIVE_PARAM)
    return plan, profile.path


@contextlib.contextmanager
def interrupts_to(runner: Any) -> Iterator[None]:
    """While inside, SIGINT, SIGTERM and SIGHUP ask ``runner`` to stop in order.

    SIGHUP: the terminal is gone (an SSH connection dropped); its default action
    would end the runner at once and leave the nodes running.
    """
    def handler(signum: int, frame: object) -> None:
        runner.say(f'{signal.Signals(signum).name} received: stopping in order '
                   '(again to shorten the waits)')
        runner.interrupt()

    handled = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    old = {s: signal.signal(s, handler) for s in handled}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def run_report(bag: Path, out: Path) -> int:
    """Run ``wmds report BAG --out DIR`` in a process of its own; return its exit code."""
    return subprocess.call([sys.executable, '-m', 'wmds_bringup.cli', 'report', str(bag),
                            '--out', str(out)])


def execute(args: argparse.Namespace, report: Path | None = None) -> int:
    """Plan, run and report one session; return the exit code."""
    return execute_session(args, report)[0]


def execute_session(args: argparse.Namespace, report: Path | None = None
                    ) -> tuple[int, SessionResult | None]:
    """Plan, run and report one session; return the exit code and how it ended.

    The result is None when the session was refused before it started.
    """
    from wmds_common.core.profiles import ProfileError

    from ..core.session import SessionError
    from ..graph import ExitCode, GraphRunner
    try:
        plan, profile = build_session(args)
        prefixes = parse_prefixes(args.prefix)
    except (SessionError, ProfileError) as exc:
        print(f'wmds run: {exc}', file=sys.stderr)
        return int(ExitCode.USAGE), None
    bag = plan.node('recorder').overrides.get(RECORDER_PATH_PARAM) \
        if 'recorder' in plan.names else None
    if bag is not None:
        Path(bag).parent.mkdir(parents=True, exist_ok=True)
    runner = GraphRunner(plan, profile, env=dict(os.environ), prefixes=prefixes,
                         quiet_nodes=args.quiet)
    with interrupts_to(runner):
        result = runner.run(duration=args.duration)
    if result.code == ExitCode.OK:
        runner.say('session ended without a trip')
    elif result.code == ExitCode.TRIPPED:
        runner.say(f'session TRIPPED, cause: {result.trip_cause}')
    else:
        runner.say(f'session failed: {result.reason}')
    code = int(result.code)
    if bag is not None:
        if Path(bag).is_file():
            runner.say(f'bag: {bag}')
        else:
            runner.say(f'no bag was written at {bag}')
            code = code or int(ExitCode.FAILED)
    if report is not None and bag is not None and Path(bag).is_file():
        runner.say(f'writing the report into {report}')
        rc = run_report(Path(bag), report)
        if rc != 0:
            runner.say(f'wmds report failed with exit code {rc}')
            code = code or int(ExitCode.FAILED)
        else:
            runner.say(f'report: {report}')
    return code, result


def main(args: argparse.Namespace) -> int:
    """Run ``wmds run``."""
    return execute(args, report=args.report)
