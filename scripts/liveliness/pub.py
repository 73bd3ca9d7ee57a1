"""Supervised-node stand-in: 200 Hz no-op timer + a 50 Hz (period) heartbeat timer.

mode live: publisher MANUAL_BY_TOPIC on /wmds/liveliness/<name>, assert_liveliness() per tick
mode msg : raw CDR std_msgs/Header publish on /wmds/heartbeat per tick
Each tick writes time.time_ns() of the assert/publish into an mmap'ed file (--tsfile) so a
watcher can see the last assert even after SIGSTOP/SIGKILL.  Prints JSON stats on exit.
"""
import argparse, json, mmap, os, signal, struct, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Header
from common import live_qos, msg_qos, header_cdr

ap = argparse.ArgumentParser()
ap.add_argument('--name', required=True)
ap.add_argument('--mode', choices=['live', 'msg', 'none'], default='live')
ap.add_argument('--rel', choices=['be', 'rel'], default='rel')
ap.add_argument('--period', type=float, default=0.02)
ap.add_argument('--lease-ms', type=float, default=50.0)
ap.add_argument('--idle-hz', type=float, default=200.0)
ap.add_argument('--tsfile', default='')
ap.add_argument('--duration', type=float, default=120.0)
a = ap.parse_args()

stop = False
def _term(*_):
    global stop
    stop = True
signal.signal(signal.SIGTERM, _term)

mm = None
if a.tsfile:
    fd = os.open(a.tsfile, os.O_RDWR | os.O_CREAT, 0o644)
    os.ftruncate(fd, 8)
    mm = mmap.mmap(fd, 8)

rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
node = rclpy.create_node(a.name)
if a.mode == 'live':
    pub = node.create_publisher(Header, f'/wmds/liveliness/{a.name}', live_qos(a.rel, a.lease_ms))
else:
    pub = node.create_publisher(Header, '/wmds/heartbeat', msg_qos())
fid = a.name.encode()
n = 0
last = None
gaps_over = {'>30ms': 0, '>40ms': 0, '>50ms': 0}
max_gap = 0.0

def beat():
    global n, last, max_gap
    now = time.time_ns()
    if a.mode == 'live':
        pub.assert_liveliness()
    else:
        pub.publish(header_cdr(now, fid))
    if mm is not None:
        struct.pack_into('<q', mm, 0, now)
    if last is not None and n > 50:
        g = (now - last) / 1e6
        max_gap = max(max_gap, g)
        for k, thr in (('>30ms', 30), ('>40ms', 40), ('>50ms', 50)):
            if g > thr:
                gaps_over[k] += 1
    last = now
    n += 1

if a.mode != 'none':
    node.create_timer(a.period, beat)
if a.idle_hz > 0:
    node.create_timer(1.0 / a.idle_hz, lambda: None)
ex = SingleThreadedExecutor()
ex.add_node(node)
t_end = time.monotonic() + a.duration
try:
    while not stop and time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.1)
finally:
    print(json.dumps({'pub': a.name, 'beats': n, 'max_gap_ms': round(max_gap, 2),
                      'gaps': gaps_over, 'cpu_s': time.process_time()}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
