"""Health's /diagnostics: a few Hz while nothing changes, at once on a change.

The Health of a real rclpy node (the probe's, spun in its background thread)
publishes; the probe's subscription on the same domain counts what arrives.
"""

from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from wmds_common.node import ERROR, Health, OK
from wmds_common.testing import Probe
from wmds_common.topics import DIAGNOSTICS


def _mine(probe: Probe, since: int = 0) -> list[Any]:
    name = probe.node.get_name()
    return [s for a in probe.messages(DIAGNOSTICS)[since:] for s in a.status if s.name == name]


def test_regular_status_at_its_period(probe: Probe) -> None:
    """Nothing changes: one status per period (2 Hz), not more."""
    probe.subscribe(DIAGNOSTICS, DiagnosticArray, 50)
    health = Health(probe.node, heartbeat_period=0.02, period=0.5)
    health.set_value('answer', 42)
    assert probe.wait_for(lambda: _mine(probe), 10.0)
    n0 = len(probe.messages(DIAGNOSTICS))
    window = 3.0
    time.sleep(window)
    got = _mine(probe, n0)
    print(f'/diagnostics over {window:g} s without a change: {len(got)} statuses')
    assert window / 0.5 * 0.5 <= len(got) <= window / 0.5 * 1.5 + 1, len(got)
    assert all(s.level[0] == OK for s in got)


def test_a_condition_raised_and_ended_is_published_at_once(probe: Probe) -> None:
    """With a regular period far longer than the test, both the raise and the end show."""
    probe.subscribe(DIAGNOSTICS, DiagnosticArray, 50)
    health = Health(probe.node, heartbeat_period=0.02, hold=0.2, period=1000.0)
    time.sleep(0.5)   # the probe's subscription has matched the publisher
    n0 = len(probe.messages(DIAGNOSTICS))
    health.fault('input_bad', 'input out of range')
    assert probe.wait_for(lambda: any(s.level[0] == ERROR for s in _mine(probe, n0)), 10.0)
    health.clear('input_bad')          # within the hold time: still reported
    assert health.active('input_bad')
    time.sleep(0.3)
    health.clear('input_bad')          # after it: ended, and said at once
    assert not health.active('input_bad')
    assert probe.wait_for(lambda: _mine(probe, n0) and _mine(probe, n0)[-1].level[0] == OK,
                          10.0), [(s.level, s.message) for s in _mine(probe, n0)]
    got = _mine(probe, n0)
    assert [s.level[0] for s in got] == [ERROR, OK], [(s.level, s.message) for s in got]
    assert got[-1].message == 'OK'


def test_the_heartbeat_is_a_header_named_and_stamped_on_the_system_clock(probe: Probe) -> None:
    """The bytes beat() publishes decode as a Header: frame_id = the node, stamp = ROS now."""
    from std_msgs.msg import Header
    from wmds_common.topics import HEARTBEAT

    probe.subscribe(HEARTBEAT, Header, 50)
    health = Health(probe.node, heartbeat_period=0.02, period=1000.0)
    clock = probe.node.get_clock()
    assert probe.wait_for(lambda: health.beat() or probe.messages(HEARTBEAT), 10.0)
    time.sleep(0.3)  # the beats still on their way are in
    n0 = len(probe.messages(HEARTBEAT))
    before = clock.now().nanoseconds
    time.sleep(0.03)
    health.beat()
    health.beat()   # within the heartbeat period: not sent
    after = clock.now().nanoseconds
    assert probe.wait_for(lambda: len(probe.messages(HEARTBEAT)) > n0, 10.0)
    time.sleep(0.2)
    got = probe.messages(HEARTBEAT)[n0:]
    assert len(got) == 1, got
    stamp = got[0].stamp.sec * 1_000_000_000 + got[0].stamp.nanosec
    assert got[0].frame_id == probe.node.get_name()
    assert before <= stamp <= after, (before, stamp, after)
