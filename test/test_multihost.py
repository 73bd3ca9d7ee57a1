"""The graph split over two hosts: network namespaces joined by a veth pair.

Host ``ctl`` runs vehicle_input, mca and motion_control (and ``wmds run``
itself); host ``sim`` runs can_bridge, plant, watchdog and recorder, and holds
the simulated CAN bus on its own loopback. Every process uses UDPv4 only
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: otherwise processes of one machine find
each other over shared memory and the test would not cross the link) and
discovery over the subnet (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``). The
namespaces are created and removed by the test; it needs root and is skipped,
loudly, without.
"""

from __future__ import annotations

from collections.abc import Iterator
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest
from wmds_bringup.graph_testing import rerun_after_platform_stalls, tolerant_profile
import wmds_bringup.netns as netns

ROOT = Path(__file__).resolve().parents[1]
CTL_NODES = ('vehicle_input', 'mca', 'motion_control')
SIM_NODES = ('can_bridge', 'plant', 'watchdog', 'recorder')

pytestmark = [pytest.mark.graph, pytest.mark.slow]


@pytest.fixture
def hosts() -> Iterator[netns.HostPair]:
    reason = netns.available()
    if reason:
        print(f'\n*** SKIPPING the multi-host test: {reason} ***', file=sys.stderr)
        pytest.skip(f'multi-host test not run: {reason}')
    tag = f'{os.getpid() % 10000}'
    pair = netns.HostPair(names=(f'wctl{tag}', f'wsim{tag}'))
    pair.up()
    try:
        yield pair
    finally:
        pair.down()


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), FASTDDS_BUILTIN_TRANSPORTS='UDPv4',
               ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', PYTHONUNBUFFERED='1',
               RCUTILS_COLORIZED_OUTPUT='0', AMENT_PREFIX_PATH=sys.prefix)
    return env


def _floor(role: list[str], host: netns.HostPair, index: int, env: dict[str, str],
           log: Path) -> subprocess.Popen[str]:
    with log.open('w') as out:
        return subprocess.Popen(host.exec_prefix(index)
                                + [sys.executable, '-m', 'wmds_bringup.bench_floor'] + role,
                                env=env, stdout=out, stderr=subprocess.STDOUT, text=True)


def _stop_all(procs: list[subprocess.Popen[str]], logs: list[Path]) -> list[str]:
    """SIGINT each, last first; the stacks and output of any still running 20 s later."""
    for p in procs[::-1]:
        p.send_signal(signal.SIGINT)
    hung = []
    for p, log in zip(procs, logs, strict=True):
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGUSR1)  # bench_floor: every thread's stack on stderr
            time.sleep(1.0)
            p.kill()
            p.wait(10)
            hung.append(f'{" ".join(p.args[-3:])}:\n{log.read_text()[-4000:]}')
    return hung


def test_dds_crosses_the_link_and_stops_when_it_is_down(hosts: netns.HostPair, ros_domain: int,
                                                        tmp_path: Path) -> None:
    """A three-hop relay chain split over the hosts: it flows, and stops with the link."""
    env = _env(ros_domain)
    out = tmp_path / 'floor.json'
    roles = [(['sink', '--out', str(out)], 1), (['relay', '--stage', '2'], 1),
             (['relay', '--stage', '1'], 0), (['source', '--rate', '100'], 0)]
    logs = [tmp_path / f'floor_{i}.log' for i in range(len(roles))]
    procs = [_floor(role, hosts, host, env, log) for (role, host), log in
             zip(roles, logs, strict=True)]
    down_at = up_at = math.inf
    try:
        time.sleep(8.0)
        hosts.set_link(False)
        down_at = time.time()
        time.sleep(4.0)
    finally:
        up_at = time.time()
        # the stop is not the subject: with the link back (once, in a full suite run, a
        # relay did not end within 20 s of SIGINT with the link down)
        hosts.set_link(True)
        hung = _stop_all(procs, logs)
    assert not hung, 'floor processes did not stop on SIGINT:\n' + '\n'.join(hung)
    data = json.loads(out.read_text())
    arrivals = data['arrivals_s']
    assert len(arrivals) > 100, 'nothing crossed the veth link'
    late = [t - down_at for t in arrivals if down_at + 0.5 < t < up_at]
    assert not late, f'{len(late)} samples arrived after the link went down (UDP not forced?)'


def test_a_session_completes_across_the_two_hosts(hosts: netns.HostPair, ros_domain: int,
                                                  tmp_path: Path) -> None:
    env = _env(ros_domain)
    prefix = ' '.join(hosts.exec_prefix(1))
    profile = tolerant_profile(tmp_path)  # functional: see wmds_bringup.graph_testing

    def attempt(number: int) -> tuple[subprocess.CompletedProcess[str], Path]:
        bag = tmp_path / f'session_{number}.mcap'
        cmd = (hosts.exec_prefix(0)
               + [sys.executable, '-m', 'wmds_bringup.cli', 'run', '--profile', str(profile),
                  '--maneuver', 't_junction', '--scaling', '0.5',
                  '--setup', 'dynCLC', '--record', str(bag), '--duration', '12', '--quiet']
               + [f'--prefix={node}:{prefix}' for node in SIM_NODES])
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=400,
                              cwd=ROOT), bag
    run, bag = rerun_after_platform_stalls(attempt, lambda r: r[0].stdout + r[0].stderr)
    output = run.stdout + run.stderr
    assert run.returncode == 0, f'wmds run across two hosts failed:\n{output}'
    assert 'session ended without a trip' in output

    from wmds_common.core.bag_reader import iter_bag
    topics: dict[str, int] = {}
    for message in iter_bag(bag, decode=False):
        topics[message.topic] = topics.get(message.topic, 0) + 1
    # Recorded on the sim host: messages from the ctl host crossed the link.
    for topic in ('/vehicle/imu', '/mca/accel_ref', '/motion_control/wheel_cmd'):
        assert topics.get(topic, 0) > 100, f'{topic} did not cross the link: {topics}'
    for topic in ('/wmds/odom', '/drive/joint_states', '/safety/state'):
        assert topics.get(topic, 0) > 10, f'{topic} missing: {topics}'
