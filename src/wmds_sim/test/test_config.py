"""The plant's parameter table against the profiles; refused configurations."""

import pytest
from sim_helpers import profile_config
from wmds_common.core.params import ConfigError
from wmds_common.core.profiles import load_profile, PROFILES
from wmds_common.core.vehicle import CAN_SPECS, VEHICLE_SPECS
from wmds_common.node import NODE_SPECS
from wmds_drive_can.core.inverter_config import INVERTER_SPECS
from wmds_safety.core.relay_config import RELAY_SPECS
from wmds_sim.core.config import PLANT_SPECS, RUNTIME_PARAMS, SimConfig

ALL_SPECS = {s.name: s for s in VEHICLE_SPECS + CAN_SPECS + INVERTER_SPECS + RELAY_SPECS
             + PLANT_SPECS + NODE_SPECS}


@pytest.mark.parametrize('profile', PROFILES)
def test_every_profile_has_a_plant_section_that_fits_the_table(profile: str) -> None:
    prof = load_profile(profile)
    section = prof.sections['plant']
    for name, value in section.items():
        assert name in ALL_SPECS, f'{profile}: plant.{name} is not a parameter of the plant'
        if ALL_SPECS[name].kind == 'float':
            assert isinstance(value, float), f'{profile}: plant.{name} must be written as float'
    cfg = SimConfig.from_params(prof.for_node('plant'))
    assert len(cfg.inverters) == 6 and cfg.sensor_period_steps == 5
    assert cfg.plant.vehicle.mass == prof.sections['/**']['mass']


def test_tire_sets_of_the_profiles() -> None:
    assert profile_config('prototype').plant.tire.name == 'press_on_band'
    assert profile_config('mbs_study').plant.tire.name == 'pneumatic'


def test_runtime_hooks_are_the_only_writable_parameters() -> None:
    writable = {s.name for s in PLANT_SPECS if not s.read_only}
    assert writable == set(RUNTIME_PARAMS)


@pytest.mark.parametrize('override, words', [
    ({'sensor_rate': 300.0}, 'sensor_rate = 300 Hz, must divide'),
    ({'inject_error_bits': [0, 0]}, 'inject_error_bits has 2 elements'),
    ({'relay_status_id': 0x181}, 'relay_status_id = 0x181 is also an inverter id'),
    ({'pad_friction': -1.0}, 'pad_friction = -1.0, must be >= 0.05'),
    ({'tire_set': 'slick'}, 'tire_set'),
    ({'mass': None}, 'mass is not set'),
])
def test_bad_configurations_are_refused_naming_the_parameter(override: dict, words: str
                                                             ) -> None:
    values = load_profile('prototype').for_node('plant')
    for k, v in override.items():
        if v is None:
            values.pop(k)
        else:
            values[k] = v
    with pytest.raises(ConfigError) as info:
        SimConfig.from_params(values)
    assert any(words in p for p in info.value.problems), info.value.problems
