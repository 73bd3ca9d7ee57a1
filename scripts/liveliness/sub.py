"""Watchdog stand-in.

mode live: one subscription per node on /wmds/liveliness/<name> (MANUAL_BY_TOPIC, lease),
           liveliness-changed event callback -> JSON line per event on stdout
mode msg : one raw subscription on /wmds/heartbeat, stores newest arrival per frame_id
"""
import argparse, json, mmap, os, signal, struct, sys, time
from functools import partial
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.event_handler import SubscriptionEventCallbacks
from std_msgs.msg import Header
from common import live_qos, msg_qos, parse_frame_id

ap = argparse.ArgumentParser()
ap.add_argument('--names', required=True)
ap.add_argument('--mode', choices=['live', 'msg', 'none'], default='live')
ap.add_argument('--rel', choices=['be', 'rel'], default='rel')
ap.add_argument('--lease-ms', type=float, default=50.0)
ap.add_argument('--tsdir', default='')
ap.add_argument('--gap-log', action='store_true')
ap.add_argument('--check-hz', type=float, default=0.0)
ap.add_argument('--duration', type=float, default=120.0)
a = ap.parse_args()
names = a.names.split(',')

stop = False
def _term(*_):
    global stop
    stop = True
signal.signal(signal.SIGTERM, _term)

def last_assert(name):
    if not a.tsdir:
        return None
    try:
        with open(os.path.join(a.tsdir, name + '.ts'), 'rb') as f:
            return struct.unpack('<q', f.read(8))[0]
    except (OSError, struct.error):
        return None

rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
node = rclpy.create_node('watchdog_stub')
subs = []
n_events = 0
n_msgs = 0
newest = {}

def out(d):
    sys.stdout.write(json.dumps(d) + '\n')
    sys.stdout.flush()

def on_live(name, st):
    global n_events
    t = time.time_ns()
    n_events += 1
    out({'ev': 'liveliness', 'name': name, 't': t, 'last_assert': last_assert(name),
         'alive': st.alive_count, 'not_alive': st.not_alive_count,
         'alive_change': st.alive_count_change, 'not_alive_change': st.not_alive_count_change})

def on_incompat(name, st):
    out({'ev': 'incompatible_qos', 'name': name, 't': time.time_ns(),
         'policy': int(st.last_policy_kind), 'total': st.total_count})

def on_msg(data):
    global n_msgs
    n_msgs += 1
    now = time.monotonic()
    k = parse_frame_id(data)
    if a.gap_log:
        prev = newest.get(k)
        if prev is not None and now - prev > a.lease_ms / 1e3:
            out({'ev': 'gap', 'name': k.decode(), 't': time.time_ns(), 'gap_ms': round((now - prev) * 1e3, 1)})
    newest[k] = now

if a.mode == 'live':
    for name in names:
        cbs = SubscriptionEventCallbacks(liveliness=partial(on_live, name),
                                         incompatible_qos=partial(on_incompat, name))
        subs.append(node.create_subscription(Header, f'/wmds/liveliness/{name}',
                                             lambda m: None, live_qos(a.rel, a.lease_ms),
                                             event_callbacks=cbs))
else:
    subs.append(node.create_subscription(Header, '/wmds/heartbeat', on_msg, msg_qos(), raw=True))

if a.check_hz > 0:
    def check():
        now = time.monotonic()
        for k, v in newest.items():
            if now - v > a.lease_ms / 1e3:
                pass
    node.create_timer(1.0 / a.check_hz, check)

ex = SingleThreadedExecutor()
ex.add_node(node)
out({'ev': 'ready', 't': time.time_ns()})
t_end = time.monotonic() + a.duration
try:
    while not stop and time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.1)
finally:
    out({'ev': 'exit', 'events': n_events, 'msgs': n_msgs, 'cpu_s': time.process_time()})
    node.destroy_node()
    rclpy.try_shutdown()
