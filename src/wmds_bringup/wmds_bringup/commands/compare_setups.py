"""``wmds compare-setups``: the control set-ups on the 8-track, each through the whole graph.

For each set-up (default the study's four: kinOLC, kinCLC, dynOLC, dynCLC) one
session as ``wmds run`` starts it (the simulated plant, the 8-track at
``--speed``: 12.2 m/s ``eight_track`` or 7.1 m/s ``eight_track_slow``, no MCA),
recorded to ``DIR/<set-up>/session.mcap`` and analysed by the report's bag
analysis (``wmds report``). Then one table of the absolute acceleration errors
(x, y, yaw; Q50, Q90, Q99) per set-up and CDF overlays (method.md).

JSON (cli.md "Next"): ``speed_mps`` and ``setups``: per set-up, the report's
``accel_error_*`` keys and ``trip_cause`` if it tripped; also ``bag`` and
``exit_code`` per set-up. ``--duration S`` > 0 ends each session S seconds after
the manoeuvre start even if the 8-track goes on (short runs, tests).

Exit code: 0 when every session ran (a trip is a result, named in the table);
1 when a session failed or its bag cannot be analysed; 2 a bad argument.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
from typing import Any

#: The workspace fence of the 8-track sessions: the track spans 4 R = 100 m.
EIGHT_TRACK_FENCE = '[-150.0,-150.0,150.0,-150.0,150.0,150.0,-150.0,150.0]'

#: Sessions of one set-up at most: one that tripped in a pause of the host is run again.
ATTEMPTS = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of cli.md "Next" and the session options that apply."""
    from ..core.compare import SETUPS
    parser.add_argument('--speed', type=float, default=12.2, metavar='V',
                        help='speed on the circles [m/s]: 12.2 or 7.1 (default 12.2)')
    parser.add_argument('--setups', default=','.join(SETUPS), metavar='A,B,...',
                        help=f'comma-separated set-ups (default {",".join(SETUPS)})')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='end each session S s after the manoeuvre start (default 0: '
                             'at the end of the 8-track)')
    parser.add_argument('--profile', default='prototype', metavar='NAME|FILE.yaml',
                        help='parameter file of every node (default: prototype)')
    parser.add_argument('--can-channel', metavar='CH',
                        help='python-can channel (default: the multicast group of the profile)')
    parser.add_argument('--param', action='append', default=[], metavar='NODE:NAME:=VALUE',
                        help='override one node parameter, repeatable')
    parser.add_argument('--out', type=Path, default=Path('out/compare_setups'), metavar='DIR',
                        help='folder for the bags, report.md and the PNG figures '
                             '(default: out/compare_setups)')
    parser.add_argument('--json', type=Path, metavar='PATH', help='write the JSON here')
    parser.add_argument('--from-bags', action='store_true',
                        help='run nothing: analyse the sessions already in --out (DIR/<set-up>/'
                             'session.mcap), e.g. after a change of the analysis')
    parser.add_argument('--verbose', dest='quiet', action='store_false',
                        help="print the nodes' output too")


def _session_args(args: argparse.Namespace, maneuver: str, setup: str, bag: Path
                  ) -> argparse.Namespace:
    """The options of one ``wmds run`` session."""
    from .run import add_session_arguments
    parser = argparse.ArgumentParser()
    add_session_arguments(parser)
    run = parser.parse_args([])
    run.profile = args.profile
    run.maneuver = maneuver
    run.setup = setup
    run.can_channel = args.can_channel
    run.record = bag
    run.duration = args.duration
    run.quiet = args.quiet
    run.param = [f'watchdog:workspace_polygon:={EIGHT_TRACK_FENCE}', *args.param]
    return run


def run_one(args: argparse.Namespace, maneuver: str, setup: str, bag: Path) -> tuple[int, str]:
    """One set-up's session; returns (exit code, trip cause)."""
    from wmds_common.core.profiles import ProfileError

    from ..core.session import SessionError
    from ..graph import ExitCode, GraphRunner
    from .run import build_session, interrupts_to
    run = _session_args(args, maneuver, setup, bag)
    try:
        plan, profile = build_session(run)
    except (SessionError, ProfileError) as exc:
        print(f'wmds compare-setups: {exc}', file=sys.stderr)
        return int(ExitCode.USAGE), ''
    bag.parent.mkdir(parents=True, exist_ok=True)
    for attempt in range(1, ATTEMPTS + 1):
        if bag.exists():
            bag.unlink()
        runner = GraphRunner(plan, profile, env=dict(os.environ), quiet_nodes=run.quiet)
        with interrupts_to(runner):
            result = runner.run(duration=run.duration, wait_done=run.duration <= 0.0)
        if result.trip_explained_by is None or attempt == ATTEMPTS:
            break
        runner.say(f'{setup}: tripped in a pause of this machine, again '
                   f'(attempt {attempt + 1} of {ATTEMPTS})')
    if result.code == ExitCode.TRIPPED:
        runner.say(f'{setup}: session TRIPPED, cause: {result.trip_cause}')
    elif result.code != ExitCode.OK:
        runner.say(f'{setup}: session failed: {result.reason}')
    return int(result.code), result.trip_cause


def main(args: argparse.Namespace) -> int:
    """Run ``wmds compare-setups``."""
    from ..core import compare
    from ..graph import ExitCode
    from ..core.report import MANUAL_TRIP
    from .report import summarize_bag
    try:
        maneuver = compare.maneuver_for_speed(args.speed)
    except ValueError as exc:
        print(f'wmds compare-setups: {exc}', file=sys.stderr)
        return 2
    setups = [s.strip() for s in args.setups.split(',') if s.strip()]
    unknown = [s for s in setups if s not in compare.SETUPS]
    if not setups or unknown or len(set(setups)) != len(setups):
        print(f'wmds compare-setups: --setups {args.setups!r}: each of '
              f'{",".join(compare.SETUPS)}, at least one, none twice', file=sys.stderr)
        return 2
    if not args.duration >= 0.0:
        print(f'wmds compare-setups: --duration {args.duration:g}: must be >= 0',
              file=sys.stderr)
        return 2
    out = Path(args.out).absolute()
    out.mkdir(parents=True, exist_ok=True)
    code = 0
    results: dict[str, dict[str, Any]] = {}
    rows: dict[str, dict[str, float]] = {}
    errors: dict[str, dict[str, Any]] = {}
    notes: list[str] = []
    for i, setup in enumerate(setups, 1):
        bag = out / setup / 'session.mcap'
        print(f'compare-setups: [{i}/{len(setups)}] {setup} on {maneuver} '
              f'({args.speed:g} m/s)' + (f', {args.duration:g} s' if args.duration else ''),
              flush=True)
        if args.from_bags:
            rc, cause = None, ''
        else:
            rc, cause = run_one(args, maneuver, setup, bag)
        entry: dict[str, Any] = {'exit_code': rc, 'bag': str(bag)}
        if rc not in (None, int(ExitCode.OK), int(ExitCode.TRIPPED)):
            code = 1
        try:
            summary, data, _, _ = summarize_bag(bag, None, open_loop_errors=True)
        except (FileNotFoundError, ValueError) as exc:
            print(f'compare-setups: {setup}: no analysis: {exc}', file=sys.stderr)
            notes.append(f'{setup}: no analysis ({exc})')
            code = 1
            results[setup] = entry
            continue
        entry.update({k: summary.keys[k] for k in compare.ERROR_KEYS if k in summary.keys})
        # The runner trips the watchdog for its ordered shutdown: only a trip that
        # ended the session (exit code TRIPPED) is the set-up's.
        trip = cause if rc == int(ExitCode.TRIPPED) else ''
        if rc is None and data.trip_cause != MANUAL_TRIP:
            # from the bag: a manual trip is the runner's ordered end (--duration too)
            trip = data.trip_message or data.trip_cause
        if trip:
            entry['trip_cause'] = str(trip)
        if 'accel_error' in summary.series:
            err = summary.series['accel_error']
            errors[setup] = {'x': err[:, 0], 'y': err[:, 1], 'yaw': err[:, 2]}
            rows[setup] = compare.quantile_rows(errors[setup])
        else:
            rows[setup] = {}
            notes.append(f'{setup}: no acceleration errors in the bag')
        results[setup] = entry
        shown = ', '.join(f'{k} {entry[k]:.3f}' for k in (
            'accel_error_x_q90_mps2', 'accel_error_y_q90_mps2', 'yaw_accel_error_q90_radps2')
            if k in entry)
        print(f'compare-setups: {setup}: {shown}'
              + (f', TRIPPED: {trip}' if trip else ''), flush=True)
    figures = compare.setup_figures(errors, out) if errors else []
    (out / 'report.md').write_text(compare.render_markdown(args.speed, maneuver, rows, results,
                                                           figures, notes))
    doc = {'speed_mps': args.speed, 'maneuver': maneuver,
           'duration_s': args.duration or None, 'setups': results}
    text = json.dumps(doc, indent=2, allow_nan=False) + '\n'
    if args.json is not None:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text)
    print(f'compare-setups: report {out / "report.md"}', flush=True)
    return code
