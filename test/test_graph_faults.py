"""Faults of the whole graph as ``wmds run`` meets them.

The watchdog's own trips are tested in wmds_safety; here, what the runner does
and says:

- a node crashes during a session: the runner names it, stops the rest in order
  and exits non-zero;
- Ctrl-C or a hang-up during the manoeuvre: every node stopped in order, cleanly,
  the bag finalised with the relay open; the same when the runner's output closes;
- a node refuses its configuration at start-up: named, non-zero, nothing armed;
- a bad argument: refused before anything starts.
"""

from __future__ import annotations

import os
from pathlib import Path
import selectors
import signal
import subprocess
import time
from typing import IO
import uuid

import pytest
from wmds_bringup.graph_testing import (read_bag, rerun_after_platform_stalls, RUN_ID_ENV,
                                        run_wmds, Session, start_wmds, tolerant_profile,
                                        wmds_command)
from wmds_common.testing import graph_env, pid_gone, unique_can_channel, unique_domain_id

ALL_NODES = ('vehicle_input', 'mca', 'motion_control', 'can_bridge', 'watchdog', 'plant',
             'recorder')


def _env() -> dict[str, str]:
    return graph_env(unique_domain_id())


def test_bad_arguments_are_refused_before_anything_starts() -> None:
    code, output = run_wmds(['run', '--param', 'nobody:x:=1'], _env(), timeout=60)
    assert code == 2 and "unknown node 'nobody'" in output
    code, output = run_wmds(['run', '--profile', 'no_such_profile'], _env(), timeout=60)
    assert code == 2 and 'no_such_profile' in output
    code, output = run_wmds(['run', '--scaling', '3'], _env(), timeout=60)
    assert code == 2 and '--scaling' in output


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.parametrize('victim', ['mca', 'plant'])
def test_a_node_crash_during_the_session_is_named_and_fails_the_run(victim: str,
                                                                    tmp_path: Path) -> None:
    profile = tolerant_profile(tmp_path)  # functional: see wmds_bringup.graph_testing

    def attempt(_number: int) -> tuple[int, str]:
        session = start_wmds(['run', '--profile', str(profile),
                              '--maneuver', 't_junction', '--scaling', '0.5',
                              '--duration', '60',
                              '--can-channel', unique_can_channel()], _env())
        try:
            if not session.wait_for_line('manoeuvre started', 240):
                return session.wait(180), session.output()
            pid = session.children()[victim]
            os.kill(pid, signal.SIGKILL)
            return session.wait(180), session.output()
        finally:
            session.stop()   # the runner and every node it started, bounded
    code, output = rerun_after_platform_stalls(attempt, lambda r: r[1])
    assert code == 3, output
    assert f'node crashed: {victim} (exit code -9)' in output, output
    # The others were still stopped in order, each cleanly.
    for node in set(ALL_NODES) - {victim, 'recorder'}:
        assert f'stopped {node}' in output, f'{node} not stopped:\n{output}'


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGHUP], ids=['ctrl_c', 'hangup'])
def test_ctrl_c_during_the_manoeuvre_stops_in_order(sig: signal.Signals, tmp_path: Path) -> None:
    """Ctrl-C, and a hang-up (the terminal gone with its SSH connection) the same way."""
    profile = tolerant_profile(tmp_path)  # functional: see wmds_bringup.graph_testing

    def attempt(number: int) -> tuple[int, Path, list[str]]:
        bag = tmp_path / f'session_{number}.mcap'
        session = start_wmds(['run', '--profile', str(profile),
                              '--maneuver', 't_junction', '--scaling', '0.5',
                              '--record', str(bag), '--duration', '60',
                              '--can-channel', unique_can_channel()], _env())
        try:
            if session.wait_for_line('manoeuvre started', 240):
                session.proc.send_signal(sig)
            return session.wait(180), bag, session.lines
        finally:
            session.stop()   # the runner and every node it started, bounded
    code, bag, lines = rerun_after_platform_stalls(attempt, lambda r: '\n'.join(r[2]))
    output = '\n'.join(lines)
    assert code == 130, output
    assert f'{sig.name} received: stopping in order' in output, output
    stops = [line for line in lines if '] stopped ' in line]
    order = [line.rsplit(' ', 1)[1] for line in stops]
    assert order == ['vehicle_input', 'mca', 'motion_control', 'can_bridge', 'watchdog',
                     'plant', 'recorder'], output
    safe = [line for line in lines if 'safe state:' in line]
    assert safe and 'relay open' in safe[0], output
    assert output.index('safe state:') < output.index('stopped can_bridge')
    topics = read_bag(bag)
    assert topics['/safety/relay_closed'][-1][1].data is False
    assert topics['/safety/stop'][-1][1].data is True


@pytest.mark.graph
@pytest.mark.slow
def test_a_closed_output_stops_the_session_in_order_and_no_node_outlives_it(
        tmp_path: Path) -> None:
    """``wmds run | head``: the runner's output closes mid-session. The runner stops the
    graph in order (the relay open), says why on stderr, and leaves no node running."""
    profile = tolerant_profile(tmp_path)  # functional: see wmds_bringup.graph_testing

    def attempt(number: int) -> tuple[int, str, str, dict[str, int], Path]:
        bag = tmp_path / f'session_{number}.mcap'
        run_id = uuid.uuid4().hex
        proc = subprocess.Popen(
            wmds_command('run', '--profile', str(profile), '--maneuver', 't_junction',
                         '--scaling', '0.5', '--record', str(bag), '--duration', '60',
                         '--can-channel', unique_can_channel()),
            env={**_env(), RUN_ID_ENV: run_id}, text=True, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, start_new_session=True)
        session = Session(proc, run_id=run_id)
        try:
            assert proc.stdout is not None and proc.stderr is not None
            seen = _read_until(proc.stdout, 'manoeuvre started', 240.0)
            nodes = session.children()
            proc.stdout.close()
            code = proc.wait(180)
            return code, seen, proc.stderr.read(), nodes, bag
        finally:
            session.stop()   # the runner and every node it started, bounded
    code, seen, errors, nodes, bag = rerun_after_platform_stalls(
        attempt, lambda r: r[1] + r[2])
    assert 'manoeuvre started' in seen, seen + errors
    assert set(nodes) == set(ALL_NODES), nodes
    assert code == 130, seen + errors
    assert 'output lost (BrokenPipeError' in errors and 'stopping in order' in errors, errors
    # every node had ended when the runner had (Session.stop found nothing to stop)
    assert all(pid_gone(pid) for pid in nodes.values()), nodes
    topics = read_bag(bag)
    assert topics['/safety/relay_closed'][-1][1].data is False
    assert topics['/safety/stop'][-1][1].data is True


def _read_until(stream: IO[str], text: str, timeout: float) -> str:
    """Lines of ``stream`` until one contains ``text``, the stream ends or ``timeout`` [s]."""
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    with selectors.DefaultSelector() as sel:
        sel.register(stream, selectors.EVENT_READ)
        while time.monotonic() < deadline and sel.select(deadline - time.monotonic()):
            line = stream.readline()
            lines.append(line)
            if not line or text in line:
                break
    return ''.join(lines)


@pytest.mark.graph
def test_a_refused_configuration_is_named_and_nothing_is_armed() -> None:
    code, output = run_wmds(['run', '--param', 'mca:lp_time_constant:=-1.0',
                             '--can-channel', unique_can_channel()], _env(), timeout=300)
    assert code == 3, output
    assert 'node crashed: mca (exit code 2)' in output, output
    assert 'lp_time_constant' in output
    assert 'ARMED, relay closed' not in output
