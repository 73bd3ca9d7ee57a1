"""A participant joining the running graph (like a ros2 CLI call or a restarted node)."""
import sys, time
import rclpy
from std_msgs.msg import Header
rclpy.init()
node = rclpy.create_node(f'joiner_{sys.argv[1]}')
node.create_subscription(Header, '/other', lambda m: None, 10)
node.create_publisher(Header, '/other2', 10)
t = time.monotonic() + float(sys.argv[2])
while time.monotonic() < t:
    rclpy.spin_once(node, timeout_sec=0.1)
node.destroy_node(); rclpy.try_shutdown()
