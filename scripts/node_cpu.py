#!/usr/bin/env python3
"""CPU and wake-ups of the nodes of one running ``wmds run``, per node, from /proc.

Usage: ``python3 scripts/node_cpu.py TAG WAIT WINDOW``

``TAG`` is a unique part of the runner's command line (e.g. its ``--record`` path),
so that only that session's nodes count (other sessions and tests on the machine
run processes of the same names). After ``WAIT`` seconds the script reads utime +
stime and the voluntary context switches of every thread of each node (the runner's
children) and again ``WINDOW`` seconds later, and prints % of one core and context
switches per second per node, and the total in cores. ``wmds bench`` measures the
same (``cpu_cores_total``, ``cpu_percent``) over its own window; this is for a
session with a profile of your own, e.g. the supervision time-outs x10::

    .venv/bin/python -c "from wmds_bringup.core.supervision import \\
        scaled_timeouts_profile as s; print(s('/tmp', 10))"
    .venv/bin/wmds run --profile /tmp/prototype_timeouts_x10.yaml \\
        --maneuver eight_track --duration 40 --record /tmp/tag1.mcap --quiet &
    python3 scripts/node_cpu.py tag1.mcap 30 20
"""

import collections
import os
import sys
import time

NODES = ['vehicle_input', 'mca', 'motion_control', 'can_bridge', 'watchdog', 'plant',
         'recorder']
TICK = os.sysconf('SC_CLK_TCK')


def _cmd(pid: str) -> list[bytes]:
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as f:
            return f.read().split(b'\0')
    except OSError:
        return []


def _ppid(pid: str) -> int:
    with open(f'/proc/{pid}/stat') as f:
        return int(f.read().rsplit(')', 1)[1].split()[1])


def _threads(pid: int) -> dict[str, tuple[float, int]]:
    out = {}
    for t in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{t}/stat') as f:
                fields = f.read().rsplit(')', 1)[1].split()
            with open(f'/proc/{pid}/task/{t}/status') as f:
                switches = int(f.read().split('voluntary_ctxt_switches:')[1].split()[0])
        except (OSError, IndexError):
            continue
        out[t] = ((int(fields[11]) + int(fields[12])) / TICK, switches)
    return out


def main() -> int:
    """Print the figures; exit 1 when no single runner matches TAG."""
    tag, wait, window = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    time.sleep(wait)
    pids = [p for p in os.listdir('/proc') if p.isdigit()]
    runners = [p for p in pids if any(b'wmds' in a for a in _cmd(p)[:2])
               and tag.encode() in b' '.join(_cmd(p)) and b'timeout' not in _cmd(p)[0]]
    if len(runners) != 1:
        print(f'{len(runners)} runners match {tag!r}: need exactly one', file=sys.stderr)
        return 1
    runner = int(runners[0])
    procs = {}
    for p in pids:
        try:
            if _ppid(p) != runner:
                continue
        except OSError:
            continue
        for a in _cmd(p)[:3]:
            name = os.path.basename(a.decode(errors='ignore'))
            if name in NODES:
                procs[name] = int(p)
    before = {n: _threads(p) for n, p in procs.items()}
    t0 = time.monotonic()
    time.sleep(window)
    after = {n: _threads(p) for n, p in procs.items()}
    dt = time.monotonic() - t0
    total = 0.0
    for name in NODES:
        if name not in after:
            continue
        cpu = collections.Counter()
        for t, (c, v) in after[name].items():
            if t in before[name]:
                cpu['cpu'] += c - before[name][t][0]
                cpu['switches'] += v - before[name][t][1]
        total += cpu['cpu'] / dt
        print(f'{name:15s} {100 * cpu["cpu"] / dt:6.1f} %  {cpu["switches"] / dt:6.0f} '
              'switches/s')
    print(f'{"total":15s} {total:6.2f} cores  (window {dt:.1f} s, {len(after)} nodes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
