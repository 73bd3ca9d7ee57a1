"""WmdsNode.ros_now_ns: the node's ROS time, with and without simulated time."""

import time

import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from wmds_common.node import WmdsNode


def test_ros_now_ns_reads_the_ros_clock(ros_domain: int) -> None:
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = WmdsNode('ros_now_subject', (), context=context,
                        parameter_overrides=[Parameter('heartbeat_period', value=0.02)])
        try:
            # no simulated time: the system clock, between two readings of rclpy's clock
            before = node.get_clock().now().nanoseconds
            now = node.ros_now_ns()
            after = node.get_clock().now().nanoseconds
            assert before <= now <= after
            assert abs(now - time.time_ns()) < 10**9 * 3600   # the system clock, not 0
            # simulated time: the clock's own time (0 until a /clock message arrives)
            node.set_parameters([Parameter('use_sim_time', value=True)])
            assert node.get_clock().ros_time_is_active
            assert node.ros_now_ns() == node.get_clock().now().nanoseconds == 0
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
