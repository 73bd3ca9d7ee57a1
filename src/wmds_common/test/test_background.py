"""BackgroundNode: a spinning tool node survives entities destroyed from another thread."""

from __future__ import annotations

import time

from std_msgs.msg import Header
from wmds_common.background import BackgroundNode
from wmds_common.testing import unique_domain_id


def test_destroying_subscriptions_while_it_spins_does_not_stop_it() -> None:
    """The runner drops its heartbeat subscription while the spin thread builds a wait set."""
    node = BackgroundNode('test_background', unique_domain_id())
    try:
        got: list[Header] = []
        node.node.create_subscription(Header, '/test_background/keep', got.append, 10)
        pub = node.node.create_publisher(Header, '/test_background/keep', 10)
        for _ in range(2000):
            sub = node.node.create_subscription(Header, '/test_background/churn',
                                                lambda _msg: None, 10)
            node.node.destroy_subscription(sub)
        assert node._thread.is_alive(), 'the spin thread died'
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            pub.publish(Header(frame_id='still spinning'))
            time.sleep(0.05)
        assert got and got[0].frame_id == 'still spinning'
    finally:
        node.close()
