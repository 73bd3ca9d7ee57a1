"""Harness: q1 (spurious not-alive over N s), q2 (detection latency), q3 (CPU cost).

Run each experiment with nothing else of the graph running, from the repository root, e.g.
  .venv/bin/python scripts/liveliness/run.py q1 --rel rel --duration 60
(results appended to out/liveliness/results.jsonl, each run's logs in out/liveliness/runs/)
"""
import argparse, json, os, random, signal, statistics, subprocess, sys, tempfile, time

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(os.path.dirname(os.path.dirname(HERE)), 'out', 'liveliness')
PY = sys.executable
ENV = dict(os.environ, AMENT_PREFIX_PATH=os.environ.get('AMENT_PREFIX_PATH', sys.prefix),
           ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
           ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '91'), RMW_IMPLEMENTATION='rmw_fastrtps_cpp',
           PYTHONUNBUFFERED='1')
ENV.pop('ROS_LOCALHOST_ONLY', None)
procs = []


def _term(*_):
    raise KeyboardInterrupt
signal.signal(signal.SIGTERM, _term)


def start(args, out):
    p = subprocess.Popen([PY, *args], cwd=HERE, env=ENV, stdout=open(out, 'w'),
                         stderr=subprocess.STDOUT, start_new_session=True)
    procs.append(p)
    return p


def stop_all(grace=3.0):
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGCONT)
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    t = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(max(0.05, t - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait()


def events(path):
    out = []
    try:
        with open(path) as f:
            for line in f:
                line = line.strip()
                if line.startswith('{'):
                    try:
                        out.append(json.loads(line))
                    except ValueError:
                        pass
    except OSError:
        pass
    return out


def wait_for(path, pred, timeout):
    t = time.monotonic() + timeout
    while time.monotonic() < t:
        for e in events(path):
            if pred(e):
                return e
        time.sleep(0.005)
    return None


def cpu_ticks(pid):
    with open(f'/proc/{pid}/stat') as f:
        s = f.read()
    fields = s[s.rindex(')') + 2:].split()
    return int(fields[11]) + int(fields[12])  # utime + stime (clock ticks)


def sys_busy():
    with open('/proc/stat') as f:
        v = [int(x) for x in f.readline().split()[1:]]
    idle = v[3] + v[4]
    return sum(v) - idle, sum(v)


def q1(a, d):
    names = [f'node{i}' for i in range(a.npubs)]
    sub = start(['sub.py', '--mode', 'live', '--rel', a.sub_rel or a.rel, '--lease-ms', str(a.lease_ms),
                 '--names', ','.join(names), '--tsdir', d, '--duration', str(a.duration + 40)],
                f'{d}/sub.log')
    wait_for(f'{d}/sub.log', lambda e: e.get('ev') == 'ready', 15)
    pubs = [start(['pub.py', '--name', n, '--mode', 'live', '--rel', a.rel, '--period', str(a.period),
                   '--lease-ms', str(a.lease_ms), '--tsfile', f'{d}/{n}.ts', '--duration', str(a.duration + 30)],
                  f'{d}/{n}.log') for n in names]
    t0 = time.time_ns()
    # wait until every node has been reported alive (or 15 s)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        ev = events(f'{d}/sub.log')
        if {e['name'] for e in ev if e.get('ev') == 'liveliness' and e['alive'] > 0} >= set(names):
            break
        time.sleep(0.05)
    t_alive = time.time_ns()
    time.sleep(a.duration)
    t_stop = time.time_ns()
    stop_all()
    ev = events(f'{d}/sub.log')
    res = {'q': 'q1', 'rel': a.rel, 'sub_rel': a.sub_rel or a.rel, 'lease_ms': a.lease_ms, 'period_s': a.period, 'npubs': a.npubs,
           'window_s': round((t_stop - t_alive) / 1e9, 2), 'startup_to_all_alive_s': round((t_alive - t0) / 1e9, 2)}
    per = {}
    for n in names:
        le = [e for e in ev if e.get('ev') == 'liveliness' and e['name'] == n]
        first_alive = next((e['t'] for e in le if e['alive'] > 0), None)
        spur = [e for e in le if first_alive and first_alive < e['t'] < t_stop and e['not_alive_change'] > 0]
        per[n] = {'ever_alive': first_alive is not None, 'events': len(le), 'spurious_not_alive': len(spur),
                  'spurious_gap_ms': [round((e['t'] - e['last_assert']) / 1e6, 1) for e in spur if e['last_assert']][:10]}
    res['per_node'] = per
    res['incompatible_qos'] = sum(1 for e in ev if e.get('ev') == 'incompatible_qos')
    res['spurious_total'] = sum(v['spurious_not_alive'] for v in per.values())
    res['pub_stats'] = [events(f'{d}/{n}.log')[-1:] for n in names]
    return res


def q2(a, d):
    name = 'victim'
    ts = f'{d}/{name}.ts'
    sublog = f'{d}/sub.log'
    start(['sub.py', '--mode', 'live', '--rel', a.rel, '--lease-ms', str(a.lease_ms),
           '--names', name, '--tsdir', d, '--duration', '170'], sublog)
    wait_for(sublog, lambda e: e.get('ev') == 'ready', 15)

    def new_pub(i):
        return start(['pub.py', '--name', name, '--mode', 'live', '--rel', a.rel, '--period', str(a.period),
                      '--lease-ms', str(a.lease_ms), '--tsfile', ts, '--duration', '160'], f'{d}/pub{i}.log')
    trials = []
    p = None
    t_ref = time.time_ns()
    for i in range(a.trials):
        if p is None or a.signal == 'KILL':
            t_ref = time.time_ns()
            p = new_pub(i)
        if not wait_for(sublog, lambda e: e.get('ev') == 'liveliness' and e['t'] > t_ref and e['alive_change'] > 0, 10):
            trials.append({'i': i, 'error': 'never alive'})
            continue
        time.sleep(0.7 + random.random() * 0.05)
        t_sig = time.time_ns()
        os.kill(p.pid, getattr(signal, 'SIG' + a.signal))
        e = wait_for(sublog, lambda e: e.get('ev') == 'liveliness' and e['t'] > t_sig and e['not_alive_change'] > 0, 3)
        if e is None:
            trials.append({'i': i, 'error': 'no not-alive event within 3 s'})
        else:
            trials.append({'i': i, 'after_last_assert_ms': round((e['t'] - e['last_assert']) / 1e6, 2),
                           'after_signal_ms': round((e['t'] - t_sig) / 1e6, 2)})
        t_ref = time.time_ns()
        if a.signal == 'STOP':
            os.kill(p.pid, signal.SIGCONT)
        else:
            p.wait()
    stop_all()
    ok = [t['after_last_assert_ms'] for t in trials if 'after_last_assert_ms' in t]
    sg = [t['after_signal_ms'] for t in trials if 'after_signal_ms' in t]
    res = {'q': 'q2', 'rel': a.rel, 'signal': a.signal, 'lease_ms': a.lease_ms, 'period_s': a.period,
           'trials': len(trials), 'detected': len(ok)}
    if ok:
        res.update({'after_last_assert_ms': {'min': min(ok), 'median': statistics.median(ok), 'max': max(ok)},
                    'after_signal_ms': {'min': min(sg), 'median': statistics.median(sg), 'max': max(sg)}})
    res['raw'] = trials
    return res


def q3(a, d):
    names = [f'node{i}' for i in range(a.npubs)]
    subargs = ['sub.py', '--mode', a.mode, '--rel', a.rel, '--lease-ms', str(a.lease_ms),
               '--names', ','.join(names), '--duration', str(a.duration + 40), '--check-hz', str(a.check_hz)]
    sub = start(subargs, f'{d}/sub.log')
    wait_for(f'{d}/sub.log', lambda e: e.get('ev') == 'ready', 15)
    pubs = [start(['pub.py', '--name', n, '--mode', a.mode, '--rel', a.rel, '--period', str(a.period),
                   '--lease-ms', str(a.lease_ms), '--duration', str(a.duration + 30)], f'{d}/{n}.log')
            for n in names]
    time.sleep(a.warmup)
    c0 = {p.pid: cpu_ticks(p.pid) for p in [sub, *pubs]}
    b0 = sys_busy()
    t0 = time.monotonic()
    time.sleep(a.duration)
    c1 = {p.pid: cpu_ticks(p.pid) for p in [sub, *pubs]}
    b1 = sys_busy()
    dt = time.monotonic() - t0
    hz = os.sysconf('SC_CLK_TCK')
    pct = {pid: 100.0 * (c1[pid] - c0[pid]) / hz / dt for pid in c0}
    stop_all()
    ev = events(f'{d}/sub.log')
    res = {'q': 'q3', 'mode': a.mode, 'rel': a.rel, 'npubs': a.npubs, 'period_s': a.period,
           'check_hz': a.check_hz, 'window_s': round(dt, 1),
           'sub_pct_core': round(pct[sub.pid], 2),
           'pubs_pct_core': [round(pct[p.pid], 2) for p in pubs],
           'pubs_sum_pct_core': round(sum(pct[p.pid] for p in pubs), 2),
           'total_pct_core': round(sum(pct.values()), 2),
           'machine_busy_pct_of_one_core': round(100.0 * (b1[0] - b0[0]) / (b1[1] - b0[1]) * os.cpu_count(), 1),
           'sub_exit': ev[-1] if ev else None,
           'liveliness_events': sum(1 for e in ev if e.get('ev') == 'liveliness'),
           'pub_stats': [events(f'{d}/{n}.log')[-1:] for n in names]}
    return res


def q4(a, d):
    """Steady graph of 6 heartbeat nodes; at t=10 s --joiners new participants join (and leave
    after 6 s). live: count not-alive events; msg: count arrival gaps > lease at the subscriber."""
    names = [f'node{i}' for i in range(a.npubs)]
    sub = start(['sub.py', '--mode', a.mode, '--rel', a.rel, '--lease-ms', str(a.lease_ms), '--gap-log',
                 '--names', ','.join(names), '--tsdir', d, '--duration', str(a.duration + 40)], f'{d}/sub.log')
    wait_for(f'{d}/sub.log', lambda e: e.get('ev') == 'ready', 15)
    for n in names:
        start(['pub.py', '--name', n, '--mode', a.mode, '--rel', a.rel, '--period', str(a.period),
               '--lease-ms', str(a.lease_ms), '--tsfile', f'{d}/{n}.ts', '--duration', str(a.duration + 30)],
              f'{d}/{n}.log')
    time.sleep(10)
    t_steady = time.time_ns()
    time.sleep(10)
    t_join = time.time_ns()
    for j in range(a.joiners):
        if a.joiner_nice:
            p = start(['joiner.py', str(j), '6'], f'{d}/joiner{j}.log')
            os.setpriority(os.PRIO_PROCESS, p.pid, 19)
        else:
            start(['joiner.py', str(j), '6'], f'{d}/joiner{j}.log')
    time.sleep(max(12, a.duration - 20))
    t_stop = time.time_ns()
    stop_all()
    ev = events(f'{d}/sub.log')
    def bad(e):
        return (e.get('ev') == 'liveliness' and e['not_alive_change'] > 0) or e.get('ev') == 'gap'
    before = [e for e in ev if bad(e) and t_steady < e['t'] < t_join]
    after = [e for e in ev if bad(e) and t_join < e['t'] < t_stop]
    return {'q': 'q4', 'mode': a.mode, 'rel': a.rel, 'joiners': a.joiners, 'joiner_nice': a.joiner_nice,
            'steady_window_s': round((t_join - t_steady) / 1e9, 1), 'bad_before_join': len(before),
            'join_window_s': round((t_stop - t_join) / 1e9, 1), 'bad_after_join': len(after),
            'after_detail': [{k: e.get(k) for k in ('name', 'gap_ms')} | {'t_rel_join_s': round((e['t'] - t_join) / 1e9, 3),
                              'last_assert_age_ms': round((e['t'] - e['last_assert']) / 1e6, 1) if e.get('last_assert') else None}
                             for e in after][:20]}


ap = argparse.ArgumentParser()
ap.add_argument('--sub-rel', choices=['be', 'rel'], default='')
ap.add_argument('--joiner-nice', action='store_true')
ap.add_argument('--joiners', type=int, default=3)
ap.add_argument('q', choices=['q1', 'q2', 'q3', 'q4'])
ap.add_argument('--rel', choices=['be', 'rel'], default='rel')
ap.add_argument('--mode', choices=['live', 'msg', 'none'], default='live')
ap.add_argument('--signal', choices=['STOP', 'KILL'], default='STOP')
ap.add_argument('--duration', type=float, default=60)
ap.add_argument('--warmup', type=float, default=5)
ap.add_argument('--trials', type=int, default=12)
ap.add_argument('--npubs', type=int, default=6)
ap.add_argument('--period', type=float, default=0.02)
ap.add_argument('--lease-ms', type=float, default=50)
ap.add_argument('--check-hz', type=float, default=0)
ap.add_argument('--out', default='')
a = ap.parse_args()
os.makedirs(os.path.join(OUT, 'runs'), exist_ok=True)
d = tempfile.mkdtemp(prefix=f'{a.q}_', dir=os.path.join(OUT, 'runs'))
try:
    res = {'q1': q1, 'q2': q2, 'q3': q3, 'q4': q4}[a.q](a, d)
except KeyboardInterrupt:
    res = {'error': 'interrupted'}
finally:
    stop_all()
res['logs'] = d
s = json.dumps(res)
print(s)
with open(a.out or os.path.join(OUT, 'results.jsonl'), 'a') as f:
    f.write(s + '\n')
