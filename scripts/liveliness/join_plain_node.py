"""A node with a 200 Hz timer; prints timer gaps > 15 ms (wall time, monotonic)."""
import sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from std_msgs.msg import Bool, Header
kind = sys.argv[1]
rclpy.init()
n = rclpy.create_node(f'n_{kind}')
latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
if kind == 'tl_writer':
    p = n.create_publisher(Bool, '/stop', latched); p.publish(Bool(data=True))
elif kind == 'tl_reader':
    n.create_subscription(Bool, '/stop', lambda m: None, latched)
elif kind == 'be':
    n.create_subscription(Header, '/hb', lambda m: None, 10)
    pub = n.create_publisher(Header, '/hb', 10)
last = [time.monotonic()]
def tick():
    now = time.monotonic()
    gap = now - last[0]
    last[0] = now
    if gap > 0.015:
        print(f'{time.time():.3f} {kind} gap {gap*1e3:.1f} ms', flush=True)
n.create_timer(0.005, tick)
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.05)
n.destroy_node(); rclpy.try_shutdown()
