"""Participants joining and leaving the graph of a session, on the shipped time-outs.

docs/dds-joins.md: a participant joining the domain used to stop the nodes for 333 ms
(Fast DDS's shared-memory health check) and trip the 50 ms supervision. Here, on the
shipped profile (no time-out factor):

- a participant that does what ``ros2 node list`` and ``ros2 topic echo`` do
  (:mod:`wmds_bringup.joins`: a time-shared rclpy process with Fast DDS's defaults,
  which lists the graph and takes /wmds/heartbeat) joins and leaves five times during
  an armed session: no trip;
- a node of the graph is stopped and started again while DISARMED, then the graph is
  armed and plays: no trip.

Only a trip that ``wmds run`` traced to a stall of the whole machine repeats a session
(:func:`~wmds_bringup.graph_testing.rerun_after_platform_stalls`).
"""

from __future__ import annotations

import io
from pathlib import Path
import signal
import time

import pytest
from wmds_bringup.graph_testing import NODES, read_bag, rerun_after_platform_stalls, start_wmds
from wmds_bringup.joins import JoinTrials
from wmds_common.testing import graph_env, unique_can_channel, unique_domain_id

#: Participants joining and leaving the armed session, one after the other.
JOINS = 5
#: The session's longest length from the manoeuvre's start [s]: room for the joins; the
#: test stops it once they are done.
SESSION_S = 120


@pytest.mark.graph
@pytest.mark.slow
def test_participants_joining_an_armed_session_trip_nothing(tmp_path: Path) -> None:
    def attempt(number: int) -> tuple[int, str, JoinTrials, Path]:
        env = graph_env(unique_domain_id())
        bag = tmp_path / f'joins_{number}.mcap'
        joins = JoinTrials(JOINS, env, list_time=2.0)   # discovery of the graph: 2 s
        # the T-junction, then the base stands armed until the joins are done: the five
        # take 25-55 s here (a joiner's Python and rclpy start-up included)
        session = start_wmds(['run', '--maneuver', 't_junction', '--scaling', '0.5',
                              '--duration', str(SESSION_S),
                              '--record', str(bag), '--can-channel', unique_can_channel()],
                             env)
        try:
            if session.wait_for_line('manoeuvre started', 240):
                joins.start()
                deadline = time.monotonic() + 120.0
                while (len(joins.trials) + len(joins.problems) < JOINS
                       and session.proc.poll() is None and time.monotonic() < deadline):
                    time.sleep(0.2)
                joins.stop()
                # the joins are done: the session need not stand armed any longer
                session.proc.send_signal(signal.SIGINT)
            return session.wait(240), session.output(), joins, bag
        finally:
            joins.stop()
            session.stop()

    code, output, joins, bag = rerun_after_platform_stalls(attempt, lambda r: r[1])
    # stopped by the test's Ctrl-C once the joins were done, and not by a trip before
    assert code == 130 and 'session failed: interrupted' in output, output
    assert 'session TRIPPED' not in output and 'watchdog TRIPPED:' not in output, output
    assert not joins.problems, joins.problems
    assert len(joins.trials) == JOINS, (joins.trials, output)
    for trial in joins.trials:
        # each one saw the graph and took heartbeats: it matched the nodes' endpoints
        # (how many nodes it lists after its spin depends on discovery's progress)
        assert trial.nodes > 1 and trial.topics > len(NODES), trial
        assert trial.received > 0, trial
    # and it was all during the armed session: the bag holds the relay closed meanwhile
    relay = [m.data for t, m in read_bag(bag).get('/safety/relay_closed', [])
             if t <= joins.trials[-1].left]
    assert relay and relay[-1] is True, relay


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.parametrize('victim', ['mca'])
def test_a_node_restarted_while_disarmed_then_armed_trips_nothing(victim: str) -> None:
    from wmds_bringup.commands.run import (
        lp_tuning_for,
        RECORDER_PATH_PARAM,
        WATCHDOG_EXPECTED_PARAM,
    )
    from wmds_bringup.core.session import plan_session, SessionOptions
    from wmds_bringup.graph import GraphRunner
    from wmds_common.core.profiles import load_profile

    profile = load_profile('prototype')

    def attempt(_number: int) -> tuple[int, str, list[str]]:
        env = graph_env(unique_domain_id())
        options = SessionOptions(maneuver='eight_track_slow', setup='dynCLC',
                                 can_channel=unique_can_channel())
        plan = plan_session(options, profile.for_node('/**'),
                            lp_tuning=lp_tuning_for('eight_track_slow', 1.0),
                            recorder_path_param=RECORDER_PATH_PARAM,
                            expected_nodes_param=WATCHDOG_EXPECTED_PARAM)
        out = io.StringIO()
        runner = GraphRunner(plan, profile.path, env=env, out=out, quiet_nodes=True)
        restarted: list[str] = []

        def restart() -> None:
            runner.restart(victim)
            restarted.append(victim)
        result = runner.run(duration=15.0, wait_done=False, before_arm=restart)
        return int(result.code), out.getvalue(), restarted

    code, output, restarted = rerun_after_platform_stalls(attempt, lambda r: r[1])
    assert restarted == [victim], output
    assert f'restarted {victim}' in output, output
    assert code == 0, output    # 4 would be a trip (wmds_bringup.graph.ExitCode)
    assert 'ARMED, relay closed' in output, output
    assert 'session end: watchdog tripped on request' in output, output
