"""Fixtures shared by every test of the workspace.

Graph tests get a ROS domain of their own and a CAN multicast group of their own,
so that several test runs on one machine never see each other.

No test leaves a process behind (:class:`wmds_common.testing.ProcessGuard`): every
process a test, or a fixture, starts is marked in its environment; whatever is still
running when its test (or its fixture's module) is done is stopped, SIGINT then
SIGKILL of its process group, and that test errors at teardown with the names and
PIDs. A reaper kills what is left if pytest itself dies.

Time-outs: pytest-timeout on every test (pyproject.toml: 600 s, the signal method),
``SLOW_TIMEOUT`` for the whole-graph tests marked ``slow`` that set none of their own.
"""

from collections.abc import Iterator
import os
import sys

import pytest

os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

#: pytest-timeout of the tests marked ``slow`` without a timeout mark of their own [s]:
#: a module's whole-graph session (up to three attempts when the host stalls) runs in
#: its first test's setup.
SLOW_TIMEOUT = 1200


def pytest_configure(config: pytest.Config) -> None:
    from wmds_common.testing import ProcessGuard
    if not config.pluginmanager.has_plugin('wmds-process-guard'):
        config.pluginmanager.register(ProcessGuard(), 'wmds-process-guard')


def _announce(text: str) -> None:
    """One line on stderr, past pytest's capture (``WMDS_ANNOUNCE_CASES=1``)."""
    try:
        with open('/proc/uptime') as f:
            uptime = f.read().split()[0]
    except OSError:
        uptime = '?'
    os.write(2, f'\nvcan_vm_test: case {text} at {uptime} s\n'.encode())


def pytest_runtest_logstart(nodeid: str, location: object) -> None:
    # The vcan guest (scripts/vcan_vm_test.sh) says which case runs, so that a guest
    # stopped at its time limit names the case it was in.
    if os.environ.get('WMDS_ANNOUNCE_CASES') == '1':
        _announce(f'START {nodeid}')


def pytest_runtest_logfinish(nodeid: str, location: object) -> None:
    if os.environ.get('WMDS_ANNOUNCE_CASES') == '1':
        _announce(f'END {nodeid}')


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker('slow') and not item.get_closest_marker('timeout'):
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT))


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
