"""Fixtures shared by every test of the workspace.

Graph tests get a ROS domain of their own and a CAN multicast group of their own,
so that several test runs on one machine never see each other.
"""

from collections.abc import Iterator
import os
import sys

import pytest

os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


@pytest.fixture
def ros_domain() -> int:
    """A ROS domain id for one test graph."""
    from wmds_common.testing import unique_domain_id
    return unique_domain_id()


@pytest.fixture
def graph_env(ros_domain: int) -> dict[str, str]:
    """Environment for the node processes of one test graph."""
    from wmds_common.testing import graph_env as make_env
    return make_env(ros_domain)


@pytest.fixture
def can_channel() -> str:
    """A udp_multicast group of its own for one test's CAN bus."""
    from wmds_common.testing import unique_can_channel
    return unique_can_channel()


@pytest.fixture
def probe(ros_domain: int) -> Iterator['object']:
    """An rclpy node in the test process, on the test's domain."""
    from wmds_common.testing import Probe
    p = Probe(ros_domain)
    try:
        yield p
    finally:
        p.close()


@pytest.fixture
def profile_path() -> str:
    """Path of the prototype profile."""
    from wmds_common.core.profiles import resolve_profile
    return str(resolve_profile('prototype'))
