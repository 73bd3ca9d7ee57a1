"""ParamSpec validation and the vehicle profile, without ROS."""

import math

from hypothesis import given, strategies as st
import pytest
from wmds_common.core.params import ConfigError, ParamSpec, validate_value, validate_values
from wmds_common.core.profiles import load_profile, ProfileError, PROFILES
from wmds_common.core.vehicle import GRAVITY, VEHICLE_SPECS, VehicleParams

T_SPEC = ParamSpec('lp_time_constant', 'float', 'T [s]', lower=0.01, upper=30.0, unit='s')


def test_message_names_parameter_value_unit_and_rule() -> None:
    assert validate_value(T_SPEC, -0.2) == 'lp_time_constant = -0.2 s, must be >= 0.01'


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_numbers_are_refused(bad: float) -> None:
    assert 'must be finite' in validate_value(T_SPEC, bad)


@given(st.floats(min_value=0.01, max_value=30.0))
def test_values_inside_the_range_pass(value: float) -> None:
    assert validate_value(T_SPEC, value) == ''


def test_choices_and_arrays() -> None:
    setup = ParamSpec('setup', 'str', 'set-up', default='dynCLC',
                      choices=('kinOLC', 'kinCLC', 'dynOLC', 'dynCLC'))
    assert 'must be one of' in validate_value(setup, 'fooCLC')
    ids = ParamSpec('ids', 'int[]', 'ids', lower=0, upper=0x7FF, min_length=6)
    assert 'at least 6' in validate_value(ids, [1, 2])
    assert 'ids[2] = 4096' in validate_value(ids, [1, 2, 4096, 3, 4, 5])


def test_missing_required_values_are_listed_together() -> None:
    with pytest.raises(ConfigError) as err:
        validate_values(VEHICLE_SPECS, {'mass': 1302.0})
    names = ' '.join(err.value.problems)
    assert 'cg_height is not set' in names and 'triangle_edge is not set' in names
    assert isinstance(err.value, ValueError)


def test_a_bad_default_is_a_programming_error() -> None:
    with pytest.raises(ValueError):
        ParamSpec('x', 'float', 'x', default=-1.0, lower=0.0)


@pytest.mark.parametrize('name', PROFILES)
def test_every_profile_has_a_valid_vehicle(name: str) -> None:
    vehicle = VehicleParams.from_params(load_profile(name).for_node('any'))
    assert vehicle.rollover_safety_factor > 1.0
    loads_sum = vehicle.mass * GRAVITY
    assert loads_sum > 0


def test_prototype_rollover_factor_is_the_studys() -> None:
    vehicle = VehicleParams.from_params(load_profile('prototype').for_node('x'))
    assert vehicle.rollover_safety_factor == pytest.approx(1.38, abs=0.005)
    assert vehicle.r_drive == pytest.approx(2.30 / math.sqrt(3))


def test_rollover_unsafe_geometry_is_refused() -> None:
    values = load_profile('prototype').for_node('x') | {'cg_height': 1.0}
    with pytest.raises(ConfigError, match='tip over'):
        VehicleParams.from_params(values)


def test_wheel_positions_are_at_the_triangle_corners() -> None:
    vehicle = VehicleParams.from_params(load_profile('prototype').for_node('x'))
    p = vehicle.wheel_positions
    assert p.sum(axis=0) == pytest.approx([0.0, 0.0], abs=1e-12)
    edges = [math.dist(p[i], p[(i + 1) % 3]) for i in range(3)]
    assert edges == pytest.approx([2.30] * 3)


def test_unknown_profile_names_the_shipped_ones() -> None:
    with pytest.raises(ProfileError, match='prototype'):
        load_profile('no_such_profile')
