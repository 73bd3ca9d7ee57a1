"""The watchdog's parameter table, its timing rules and the four profiles."""

import doctest

import pytest
from wmds_common.core.params import validate_values
from wmds_common.core.profiles import load_profile, PROFILES
from wmds_common.node import NODE_SPECS
from wmds_safety.core import watchdog_config as wc
from wmds_safety.watchdog_node import SPECS


def test_doctests() -> None:
    result = doctest.testmod(wc)
    assert result.failed == 0 and result.attempted > 0


#: What the watchdog node declares: its own table and every node's (heartbeat_period).
NODE_TABLE = SPECS + NODE_SPECS


def _values(**kw: object) -> dict:
    values = validate_values(NODE_TABLE, load_profile('prototype').for_node('watchdog'))
    values.update(kw)
    return values


@pytest.mark.parametrize('profile', PROFILES)
def test_every_profile_sets_a_valid_watchdog(profile: str) -> None:
    section = load_profile(profile).sections['watchdog']
    names = {spec.name for spec in NODE_TABLE}
    assert set(section) <= names, f'unknown keys {set(section) - names}'
    values = validate_values(NODE_TABLE, load_profile(profile).for_node('watchdog'))
    assert wc.config_problems(values) == []
    for key, value in section.items():
        if isinstance(value, float):
            assert isinstance(values[key], float)


def test_interface_names_and_defaults() -> None:
    specs = {spec.name: spec for spec in SPECS}
    for name in ('workspace_polygon', 'stop_deceleration', 'heartbeat_timeout', 'max_speed'):
        assert specs[name].safety
    assert specs['heartbeat_timeout'].default == 0.05
    assert 6.0 <= specs['stop_deceleration'].default <= 7.0  # method.md §6: ~7 m/s² measured
    assert specs['workspace_polygon'].required
    assert specs['relay_driver'].choices == ('can_keepalive', 'gpio', 'none')
    assert specs['relay_driver'].read_only and specs['loop_period'].read_only
    assert set(wc.DEFAULT_EXPECTED_NODES) == {'vehicle_input', 'mca', 'motion_control',
                                              'can_bridge', 'plant', 'recorder'}


@pytest.mark.parametrize('change, rule', [
    ({'heartbeat_timeout': 0.02}, '2·loop_period'),
    ({'heartbeat_timeout': 0.05, 'heartbeat_period': 0.03},
     'heartbeat_timeout = 0.05 s, must be > heartbeat_period + 2·loop_period = 0.05 s'),
    ({'loop_overrun': 0.01}, 'loop_overrun = 0.01 s, must be > loop_period'),
    ({'loop_overrun': 0.04}, 'a late loop must still feed the module'),
    ({'relay_feedback_grace': 0.2}, 'time the module needs to close'),
    ({'expected_nodes': ['mca', 'mca']}, 'twice'),
    ({'expected_nodes': ['watchdog']}, 'itself'),
    ({'workspace_polygon': [0.0, 0.0, 2.0, 2.0, 2.0, 0.0, 0.0, 1.0]}, 'simple polygon'),
])
def test_timing_and_polygon_rules(change: dict, rule: str) -> None:
    problems = wc.config_problems(_values(**change))
    assert any(rule in p for p in problems), problems


def test_feedback_rules_apply_to_the_can_driver_only() -> None:
    assert wc.config_problems(_values(relay_driver='none', relay_feedback_grace=0.0,
                                      loop_overrun=0.09)) == []


def test_supervision_config_follows_the_parameters() -> None:
    cfg = wc.make_supervision_config(_values(expected_nodes=['mca']))
    assert cfg.expected_nodes == ('mca',) and not cfg.require_drive_status
    assert cfg.relay_feedback
    cfg = wc.make_supervision_config(_values(relay_driver='gpio'))
    assert cfg.require_drive_status and not cfg.relay_feedback
