"""Helpers for tests that start real nodes over DDS and real python-can buses.

- :func:`graph_env`: an environment with its own ``ROS_DOMAIN_ID`` and discovery
  kept on this machine, so tests (and developers) running at the same time do not
  see each other's graphs.
- :func:`unique_can_channel`: a multicast group of its own for python-can's
  ``udp_multicast`` interface (the project routes 239.74.0.0/16 to loopback).
- :class:`Probe`: an rclpy node in the test process, on its own context and
  executor thread, to publish, subscribe, call services and wait for conditions.
"""

from __future__ import annotations

from collections.abc import Callable
import fcntl
import os
import random
import sys
import tempfile
import threading
import time
from typing import Any

from rclpy.qos import QoSProfile

from .background import BackgroundNode
from .topics import STREAM_QOS

__all__ = ['graph_env', 'unique_domain_id', 'unique_can_channel', 'Probe']

_rng = random.Random(os.getpid() ^ time.time_ns())


#: Lock files of the domains this process holds, oldest first (see unique_domain_id).
_domain_claims: list[int] = []
_MAX_CLAIMS = 16


def unique_domain_id() -> int:
    """A ROS domain id that no other test run on this machine holds.

    Each id is claimed with an exclusive lock on ``<tmp>/wmds-ros-domain-<id>.lock``
    (released when the process ends, or when it holds more than 16 claims, the
    oldest first), so test runs started at the same time by different people get
    different domains; a random pick alone collided (a plant of one run published
    into another run's test). Falls back to a random id when every id is held.
    """
    ids = list(range(1, 101))
    _rng.shuffle(ids)
    for domain in ids:
        path = os.path.join(tempfile.gettempdir(), f'wmds-ros-domain-{domain}.lock')
        try:
            fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _domain_claims.append(fd)
        while len(_domain_claims) > _MAX_CLAIMS:
            os.close(_domain_claims.pop(0))
        return domain
    return _rng.randrange(1, 101)


def unique_can_channel() -> str:
    """A multicast group in 239.74.0.0/16 for one test's CAN bus."""
    return f'239.74.{_rng.randrange(1, 255)}.{_rng.randrange(1, 255)}'


def graph_env(domain_id: int, **extra: str) -> dict[str, str]:
    """Environment for node processes of one test graph."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    env.update(extra)
    return env


class Probe(BackgroundNode):
    """A test-side rclpy node on its own context, spun in a background thread.

    Parameters
    ----------
    domain_id : int
        The test graph's ROS domain.
    name : str
        Node name.
    """

    def __init__(self, domain_id: int, name: str = 'test_probe') -> None:
        self._lock = threading.Lock()
        self.received: dict[str, list[Any]] = {}
        super().__init__(name, domain_id)

    def subscribe(self, topic: str, msg_type: type, qos: QoSProfile | int = STREAM_QOS
                  ) -> list[Any]:
        """Collect every message of ``topic``; returns the (live) list."""
        with self._lock:
            box = self.received.setdefault(topic, [])

        def store(msg: Any) -> None:
            with self._lock:
                box.append(msg)

        self.node.create_subscription(msg_type, topic, store, qos)
        return box

    def messages(self, topic: str) -> list[Any]:
        """A copy of what arrived on ``topic`` so far."""
        with self._lock:
            return list(self.received.get(topic, []))

    def publisher(self, topic: str, msg_type: type, qos: QoSProfile | int = STREAM_QOS) -> Any:
        """Create a publisher on the probe node."""
        return self.node.create_publisher(msg_type, topic, qos)

    @staticmethod
    def wait_for(condition: Callable[[], Any], timeout: float, interval: float = 0.02) -> Any:
        """Poll ``condition`` until it returns something truthy; return it (or None)."""
        deadline = time.monotonic() + timeout
        while True:
            result = condition()
            if result:
                return result
            if time.monotonic() > deadline:
                return None
            time.sleep(interval)

    @classmethod
    def wait_latest(cls, messages: list[Any], predicate: Callable[[Any], bool],
                    timeout: float) -> Any:
        """Wait until the newest of ``messages`` (a list from :meth:`subscribe`) passes.

        Returns that message, or None. A latched topic's value may arrive after
        other topics that say the node is ready: indexing ``messages[-1]`` at once
        failed a CI run on an empty list.
        """
        return cls.wait_for(lambda: bool(messages) and predicate(messages[-1]) and messages[-1],
                            timeout)

    def now(self) -> float:
        """The probe's ROS time [s]."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def __enter__(self) -> Probe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
