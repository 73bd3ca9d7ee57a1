"""Pieces of the graph runner that need no running graph: safety state, commands, CLI."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import pytest
import wmds_bringup.commands.run as run_cmd
import wmds_bringup.graph as graph


def _state(message: str, **values: str) -> DiagnosticArray:
    return DiagnosticArray(status=[DiagnosticStatus(
        name='watchdog', message=message,
        values=[KeyValue(key=k, value=v) for k, v in values.items()])])


def test_safety_state_is_read_from_the_watchdog_values() -> None:
    view = graph.parse_safety_state(_state('DISARMED: ready to arm', state='DISARMED',
                                           ready='true'))
    assert (view.state, view.ready, view.cause) == ('DISARMED', True, '')
    view = graph.parse_safety_state(_state('DISARMED: not ready: x', state='DISARMED',
                                           ready='false'))
    assert not view.ready
    view = graph.parse_safety_state(_state(
        'TRIPPED: heartbeat lost: mca', state='TRIPPED', trip_cause='heartbeat_lost',
        trip_node='mca', trip_message='heartbeat lost: mca: no heartbeat for 0.06 s'))
    assert view.state == 'TRIPPED'
    assert view.cause == 'heartbeat lost: mca: no heartbeat for 0.06 s'


def test_safety_state_falls_back_to_the_message_words() -> None:
    assert graph.parse_safety_state(_state('ARMED (relay closing)')).state == 'ARMED'
    assert graph.parse_safety_state(_state('DISARMED: ready')).state == 'DISARMED'
    view = graph.parse_safety_state(_state('TRIPPED: manual trip'))
    assert view.state == 'TRIPPED' and view.cause == 'TRIPPED: manual trip'
    assert graph.parse_safety_state(DiagnosticArray()).state == ''


def test_node_command_through_ros2_run_with_a_prefix(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(graph.shutil, 'which', lambda name: f'/opt/ros/jazzy/bin/{name}')
    proc = graph.GraphProcess('wmds_mca', 'mca', [Path('p.yaml')], {'bypass': True}, {},
                              on_line=print, prefix=['ip', 'netns', 'exec', 'a'])
    assert proc.command[:8] == ['ip', 'netns', 'exec', 'a', '/opt/ros/jazzy/bin/ros2', 'run',
                                'wmds_mca', 'mca']
    assert proc.command[8:] == ['--ros-args', '--params-file', 'p.yaml', '-p',
                                'mca:bypass:=true']


def test_node_command_without_the_ros2_cli(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(graph.shutil, 'which', lambda name: None)
    proc = graph.GraphProcess('wmds_mca', 'mca', [Path('p.yaml')], {}, {}, on_line=print)
    assert Path(proc.command[0]).name == 'mca'
    assert Path(proc.command[0]).parent == Path(sys.prefix) / 'bin'


def test_prefix_option_parsing() -> None:
    assert run_cmd.parse_prefixes(['plant:ip netns exec sim']) == {
        'plant': ['ip', 'netns', 'exec', 'sim']}
    with pytest.raises(ValueError, match='unknown node'):
        run_cmd.parse_prefixes(['nobody:nice'])
    with pytest.raises(ValueError, match='NODE:COMMAND'):
        run_cmd.parse_prefixes(['plant:'])


def test_run_options_become_a_plan_with_the_manoeuvre_tuning(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    run_cmd.add_arguments(parser)
    args = parser.parse_args(['--maneuver', 't_junction', '--report', str(tmp_path),
                              '--param', 'watchdog:max_speed:=3.0'])
    plan, profile = run_cmd.build_session(args)
    assert profile.name == 'prototype.yaml'
    assert plan.node('mca').overrides['lp_damping'] == 0.46
    assert plan.node('mca').overrides['lp_time_constant'] == 1.73
    assert plan.node('watchdog').overrides['max_speed'] == '3.0'
    # --report alone records into the report folder
    assert plan.node('recorder').overrides['path'] == str(tmp_path.absolute() / 'session.mcap')
    assert set(plan.node('watchdog').overrides['expected_nodes']) == set(plan.names) - {
        'watchdog'}
