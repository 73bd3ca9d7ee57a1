"""BackgroundNode: a spinning tool node survives an entity destroyed under its executor."""

from __future__ import annotations

import time

from std_msgs.msg import Header
from wmds_common.background import BackgroundNode
from wmds_common.testing import unique_domain_id


def test_an_entity_destroyed_while_still_listed_does_not_stop_the_spin_thread() -> None:
    """The state of the race the runner met once, made to last.

    ``Node.destroy_subscription`` from another thread can destroy a subscription's
    QoS event handlers while the spin thread still holds them in the wait set it
    is building; rclpy then raises InvalidHandle in the spin thread. Here the
    handlers are destroyed first and taken off the node 0.3 s later, so the spin
    thread meets them on every turn meanwhile (rclpy's stock spin dies at once).
    """
    node = BackgroundNode('test_background', unique_domain_id())
    try:
        got: list[Header] = []
        node.node.create_subscription(Header, '/test_background/keep', got.append, 10)
        pub = node.node.create_publisher(Header, '/test_background/keep', 10)
        doomed = node.node.create_subscription(Header, '/test_background/doomed',
                                               lambda _msg: None, 10)
        time.sleep(0.2)
        assert doomed.event_handlers
        for handler in doomed.event_handlers:
            handler.destroy()   # destroyed, still among the node's waitables
        time.sleep(0.3)
        node.node.destroy_subscription(doomed)  # now off the node too
        assert node._thread.is_alive(), 'the spin thread died'
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            pub.publish(Header(frame_id='still spinning'))
            time.sleep(0.05)
        assert got and got[0].frame_id == 'still spinning'
    finally:
        node.close()
