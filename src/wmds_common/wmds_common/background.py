"""An rclpy node of a tool, on its own context, spun in a background thread.

The runner (``wmds run``), the benchmark and the tests watch the graph from a
process that does other work meanwhile: they need a node that spins by itself
and that they can close cleanly, whatever the rest of the process does. Each
gets its own :class:`~rclpy.context.Context` (and so its own ROS domain and
shutdown), rclpy's stock executor (these observers are not on the control path)
and a daemon thread, so a forgotten ``close()`` cannot keep the process alive;
a :class:`~wmds_common.clockstep.ClockStepWaker` keeps it spinning across a step
of the system clock.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from .clockstep import ClockStepWaker

__all__ = ['BackgroundNode']


class BackgroundNode:
    """A node named ``name`` on ``domain_id``, spinning until :meth:`close`.

    Subscriptions and clients may be created on :attr:`node` at any time, from
    any thread (rclpy's executor picks them up when it next wakes).
    """

    def __init__(self, name: str, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._waker = ClockStepWaker(self.executor, self.node.get_logger())
        self._thread = threading.Thread(target=self._spin, name=f'spin-{name}', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except InvalidHandle:
                # An entity destroyed from another thread while this one built its
                # wait set (the runner drops its heartbeat subscription once the graph
                # is up; a client goes after its call). Seen once: the thread died and
                # the runner waited 60 s on a stale /safety/state. The next turn builds
                # the wait set without it (the short sleep keeps an entity that stays
                # invalid from spinning this thread hot).
                time.sleep(0.01)
                continue
            except Exception:  # noqa: BLE001 - the context went down under us
                if not self.context.ok():
                    return
                raise

    def call(self, srv_type: type, name: str, request: Any = None, timeout: float = 10.0
             ) -> Any:
        """Call the service ``name`` and return its response; raises TimeoutError."""
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f'service {name} not available after {timeout:g} s')
            future = client.call_async(request if request is not None else srv_type.Request())
            deadline = time.monotonic() + timeout
            while not future.done():
                if time.monotonic() > deadline:
                    raise TimeoutError(f'service {name} did not answer in {timeout:g} s')
                time.sleep(0.01)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self._waker.stop()
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(2.0)
