"""The can_bridge's parameters: the spec table, the checked set and the rules between them.

- :data:`BRIDGE_SPECS`: every parameter of the bridge (name, default, unit, range).
- :class:`BridgeConfig`: the checked parameters, with the inverters' shared set
  (:class:`~.inverter_config.InverterConfig`).
- :func:`bridge_problems`: the rules that involve several parameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from wmds_common.core.params import ConfigError, ParamSpec, validate_values

from . import bamocar
from .bamocar import Reg
from .inverter_config import InverterConfig

__all__ = ['DEFAULT_FEEDBACK', 'DEFAULT_PERIODS_MS', 'DEFAULT_POLL', 'BRIDGE_SPECS',
           'BridgeConfig', 'bridge_problems']

#: Cyclic feedback at start-up: speed, position, applied torque, current, status,
#: errors, bus voltage, motor temperature (at most 8 cyclic requests per inverter).
DEFAULT_FEEDBACK = (Reg.ACTUAL_SPEED, Reg.ACTUAL_POSITION, Reg.TORQUE_ACTUAL,
                    Reg.ACTUAL_CURRENT, Reg.STATUS, Reg.ERRORS, Reg.BUS_VOLTAGE,
                    Reg.MOTOR_TEMPERATURE)
DEFAULT_PERIODS_MS = (20, 20, 20, 100, 50, 50, 100, 200)
#: Read once, in turn, every ``poll_period``: IGBT and air temperature.
DEFAULT_POLL = (Reg.IGBT_TEMPERATURE, Reg.AIR_TEMPERATURE)

BRIDGE_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('min_rate', 'float',
              'rate at which the last setpoints are repeated when no wheel_cmd comes [Hz]',
              default=100.0, lower=10.0, upper=1000.0, unit='Hz', read_only=True),
    ParamSpec('cmd_timeout', 'float',
              'largest age of a wheel_cmd (from its stamp) before torques go to zero [s]',
              default=0.05, lower=0.001, upper=1.0, unit='s', read_only=True, safety=True),
    ParamSpec('reply_timeout', 'float',
              'largest silence of an inverter before ERROR [s]',
              default=0.05, lower=0.005, upper=5.0, unit='s', read_only=True, safety=True),
    ParamSpec('startup_grace', 'float',
              'time after start-up during which a missing first reply is only a warning [s]',
              default=1.0, lower=0.0, upper=30.0, unit='s', read_only=True),
    ParamSpec('steer_mode', 'str',
              'steer inverters: position (setpoint 0x6E, drive loop) or torque (bridge loop)',
              default='position', choices=('position', 'torque'), read_only=True),
    ParamSpec('steer_kp', 'float', 'steer position loop gain in torque mode [N m/rad]',
              default=15000.0, lower=0.0, upper=1e7, unit='N m/rad', read_only=True),
    ParamSpec('steer_kd', 'float', 'steer rate gain in torque mode [N m s/rad]',
              default=300.0, lower=0.0, upper=1e6, unit='N m s/rad', read_only=True),
    ParamSpec('config_write_interval', 'float',
              'pause between two configuration writes to one inverter [s]',
              default=0.01, lower=0.001, upper=1.0, unit='s', read_only=True),
    ParamSpec('enable_reply_timeout', 'float',
              'wait for the reply to a read of 0xE2 / 0xE8 during enabling [s]',
              default=0.2, lower=0.01, upper=5.0, unit='s', read_only=True),
    ParamSpec('enable_confirm_timeout', 'float',
              'wait for status bit 0 (enabled) after the enable write [s]',
              default=0.3, lower=0.01, upper=5.0, unit='s', read_only=True),
    ParamSpec('enable_retry_interval', 'float',
              'pause before a failed enable sequence is tried again [s]',
              default=2.0, lower=0.1, upper=60.0, unit='s', read_only=True),
    ParamSpec('feedback_registers', 'int[]',
              'registers requested cyclically at start-up (at most 8) [REGID]',
              default=[int(r) for r in DEFAULT_FEEDBACK], lower=0, upper=255, min_length=1,
              read_only=True),
    ParamSpec('feedback_periods_ms', 'int[]',
              'cyclic period of each feedback register [ms]',
              default=list(DEFAULT_PERIODS_MS), lower=1, upper=254, min_length=1, unit='ms',
              read_only=True),
    ParamSpec('poll_registers', 'int[]',
              'registers read once, in turn, every poll_period [REGID]',
              default=[int(r) for r in DEFAULT_POLL], lower=0, upper=255, read_only=True),
    ParamSpec('poll_period', 'float', 'interval of the one-off reads of poll_registers [s]',
              default=0.5, lower=0.01, upper=60.0, unit='s', read_only=True),
    ParamSpec('inverter_signs', 'int[]',
              'direction of each inverter (traction 1-3, steer 1-3): +1 or -1 [-]',
              default=[1, 1, 1, 1, 1, 1], lower=-1, upper=1, min_length=6, read_only=True),
    ParamSpec('steer_angle_offsets', 'float[]',
              'steer angle at position count 0 of each steer axis [rad]',
              default=[0.0, 0.0, 0.0], lower=-10.0, upper=10.0, min_length=3, unit='rad',
              read_only=True),
    ParamSpec('status_rate', 'float',
              'rate of the regular /drive/status and the latency figures (a change of a '
              "level, enabled flag, error or warning bits is sent at once); the watchdog's "
              'drive_status_timeout should be at least 3 periods [Hz]',
              default=10.0, lower=1.0, upper=200.0, unit='Hz', read_only=True),
    ParamSpec('joint_state_rate', 'float', 'rate of /drive/joint_states [Hz]',
              default=100.0, lower=1.0, upper=1000.0, unit='Hz', read_only=True),
    ParamSpec('latency_window', 'int', 'commands in the latency percentile window [-]',
              default=2000, lower=10, upper=1000000, read_only=True),
    ParamSpec('bus_retry_min', 'float', 'first back-off after a CAN send failure [s]',
              default=0.01, lower=0.001, upper=10.0, unit='s', read_only=True),
    ParamSpec('bus_retry_max', 'float', 'longest back-off after repeated failures [s]',
              default=1.0, lower=0.001, upper=60.0, unit='s', read_only=True),
)


@dataclass(frozen=True, slots=True)
class BridgeConfig:
    """The checked parameters of the bridge (see :data:`BRIDGE_SPECS`).

    Attributes
    ----------
    inverters : InverterConfig
        Identifiers and scalings shared with the plant.
    gear_ratio : float > 0
        Motor revolutions per wheel or steer-axis revolution [-].
    wheel_torque_max, steer_torque_max : float >= 0
        Torque limits at the wheel and the steer axis [N m].
    values : mapping
        The bridge's own parameters by name (units as in :data:`BRIDGE_SPECS`).
    """

    inverters: InverterConfig
    gear_ratio: float
    wheel_torque_max: float
    steer_torque_max: float
    values: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_params(cls, values: Mapping[str, Any], source: str = 'the profile'
                    ) -> BridgeConfig:
        """Build from the node's parameter values.

        Raises
        ------
        ConfigError
            A value is missing or out of range, or the set is inconsistent.
        """
        problems: list[str] = []
        inverters: InverterConfig | None = None
        try:
            inverters = InverterConfig.from_params(values, source)
        except ConfigError as exc:
            problems.extend(exc.problems)
        try:
            own = validate_values(BRIDGE_SPECS, values, source)
        except ConfigError as exc:
            problems.extend(exc.problems)
            own = {}
        for name in ('gear_ratio', 'wheel_torque_max', 'steer_torque_max'):
            if name not in values:
                problems.append(f'{name} is not set: give it in {source}')
        if problems or inverters is None:
            raise ConfigError(problems)
        cfg = cls(inverters, float(values['gear_ratio']), float(values['wheel_torque_max']),
                  float(values['steer_torque_max']), own)
        problems = bridge_problems(cfg)
        if problems:
            raise ConfigError(problems)
        return cfg

    def __getitem__(self, name: str) -> Any:
        return self.values[name]


def bridge_problems(cfg: BridgeConfig) -> list[str]:
    """Rules between parameters; an empty list when the set is consistent."""
    v = cfg.values
    problems = []
    regs, periods = list(v['feedback_registers']), list(v['feedback_periods_ms'])
    if len(regs) != len(periods):
        problems.append(f'feedback_registers has {len(regs)} elements and feedback_periods_ms '
                        f'{len(periods)}, they must have the same length')
    if len(regs) > 8:
        problems.append(f'feedback_registers has {len(regs)} elements, at most 8 cyclic '
                        f'requests per inverter (bamocar.md)')
    if len(set(regs)) != len(regs):
        problems.append('feedback_registers lists a register twice')
    for name in ('feedback_registers', 'poll_registers'):
        for reg in v[name]:
            if reg not in bamocar.REGISTERS:
                problems.append(f'{name}: 0x{reg:02X} is not a register of bamocar.md')
    for needed in (Reg.ACTUAL_SPEED, Reg.ACTUAL_POSITION, Reg.STATUS, Reg.ERRORS):
        if needed not in regs:
            problems.append(f'feedback_registers must include 0x{int(needed):02X} '
                            f'({needed.name})')
    if len(v['inverter_signs']) != 6 or any(s not in (-1, 1) for s in v['inverter_signs']):
        problems.append(f'inverter_signs = {list(v["inverter_signs"])}, must be six of +1/-1')
    if len(v['steer_angle_offsets']) != 3:
        problems.append(f'steer_angle_offsets has {len(v["steer_angle_offsets"])} elements, '
                        f'must have 3')
    period = 1.0 / v['min_rate']
    timeout = cfg.inverters.can_timeout_ms * 1e-3
    if 2.0 * period > timeout:
        problems.append(f'min_rate = {v["min_rate"]:g} Hz repeats every {period * 1e3:.1f} ms, '
                        f'must be at least twice within inverter_can_timeout_ms = '
                        f'{cfg.inverters.can_timeout_ms} ms')
    if v['bus_retry_min'] > v['bus_retry_max']:
        problems.append(f'bus_retry_min = {v["bus_retry_min"]:g} s, must be <= bus_retry_max '
                        f'= {v["bus_retry_max"]:g} s')
    return problems
