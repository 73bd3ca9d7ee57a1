"""Parameters of the motion control (method.md §3, §4), declared once, as data.

:data:`MOTION_CONTROL_SPECS` is the node's parameter table (the ``motion_control:``
section of every profile); :class:`MotionControlConfig` is the checked, typed
set the pure core works with, built by :meth:`MotionControlConfig.from_params`
from the same values, so that the node and ``wmds analyze`` read a profile the
same way.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import enum
from typing import Any

from wmds_common.core.params import ConfigError, ParamSpec, validate_values
from wmds_common.core.vehicle import GRAVITY, VehicleParams

__all__ = ['Setup', 'SETUPS', 'MOTION_CONTROL_SPECS', 'MotionControlConfig', 'config_problems',
           'check_config']


class Setup(enum.Enum):
    """The four control set-ups of method.md §3 (tire model × loop)."""

    KIN_OLC = 'kinOLC'
    KIN_CLC = 'kinCLC'
    DYN_OLC = 'dynOLC'
    DYN_CLC = 'dynCLC'

    @property
    def dynamic(self) -> bool:
        """True with the linear tire model (slip-angle estimation [8], [9])."""
        return self in (Setup.DYN_OLC, Setup.DYN_CLC)

    @property
    def closed_loop(self) -> bool:
        """True with the PI loop on the accelerations."""
        return self in (Setup.KIN_CLC, Setup.DYN_CLC)


#: The names of the set-ups, as the ``setup`` parameter takes them.
SETUPS: tuple[str, ...] = tuple(s.value for s in Setup)

#: The ``motion_control`` node's parameters (the vehicle's come from VEHICLE_SPECS).
MOTION_CONTROL_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('setup', 'str', 'control set-up: kinOLC, kinCLC, dynOLC or dynCLC '
              '(changes only while /safety/stop is true)', default='dynCLC', choices=SETUPS),
    ParamSpec('cornering_stiffness', 'float',
              'cornering stiffness c_α of the linear tire model, per wheel [N/rad]',
              default=67000.0, lower=100.0, upper=1e7, unit='N/rad'),
    ParamSpec('pi_kp_translation', 'float', 'proportional gain KP of the a_x, a_y loop [-]',
              default=0.0, lower=0.0, upper=10.0),
    ParamSpec('pi_ki_translation', 'float', 'integral gain KI of the a_x, a_y loop [1/s]',
              default=5.0, lower=0.0, upper=1000.0, unit='1/s'),
    ParamSpec('pi_kp_yaw', 'float', 'proportional gain KP of the yaw-acceleration loop [-]',
              default=0.0, lower=0.0, upper=10.0),
    ParamSpec('pi_ki_yaw', 'float', 'integral gain KI of the yaw-acceleration loop [1/s]',
              default=5.0, lower=0.0, upper=1000.0, unit='1/s'),
    ParamSpec('pi_integrator_limit_translation', 'float',
              'anti-windup clamp of the a_x, a_y integrators [m/s²]',
              default=2.0, lower=0.0, upper=20.0, unit='m/s²'),
    ParamSpec('pi_integrator_limit_yaw', 'float',
              'anti-windup clamp of the yaw-acceleration integrator [rad/s²]',
              default=2.0, lower=0.0, upper=20.0, unit='rad/s²'),
    ParamSpec('yaw_accel_filter_time_constant', 'float',
              'time constant of the filtered differentiator that turns the measured yaw rate '
              'into the yaw acceleration [s]', default=0.02, lower=0.0, upper=1.0, unit='s'),
    ParamSpec('desired_state_time_constant', 'float',
              'time constant with which the integrated desired velocity and yaw rate are '
              'pulled towards the measured state [s]', default=2.0, lower=0.01, upper=1000.0,
              unit='s'),
    ParamSpec('standstill_speed', 'float',
              'hub speed below which a wheel is oriented along its force demand instead of '
              'its velocity [m/s]', default=0.1, lower=1e-4, upper=2.0, unit='m/s'),
    ParamSpec('standstill_blend', 'float',
              'speed band above standstill_speed in which the steer target blends from the '
              'force direction to the direction of travel [m/s]', default=0.1, lower=0.0,
              upper=2.0, unit='m/s'),
    ParamSpec('standstill_force', 'float',
              'wheel force from which a standing wheel fully follows its force direction; a '
              'weaker force turns it proportionally less, none keeps its angle [N]',
              default=50.0, lower=0.0, upper=5000.0, unit='N'),
    ParamSpec('steer_rate_max', 'float', 'steer-rate limit of the commanded steer angles [rad/s]',
              default=20.0, lower=0.1, upper=200.0, unit='rad/s'),
    ParamSpec('min_wheel_load_fraction', 'float',
              'when a wheel would lift (load <= 0), the demand is scaled until the lowest load '
              'is this fraction of m·g/3 [-]', default=0.05, lower=0.0, upper=0.9),
    ParamSpec('state_timeout', 'float',
              'largest age of the measured state (/wmds/odom, /wmds/imu) before torque goes '
              'to zero [s]', default=0.05, lower=0.001, upper=1.0, unit='s'),
    ParamSpec('max_step', 'float',
              'largest interval between two demands that is integrated; a longer gap restarts '
              'the desired state from the measured one [s]', default=0.1, lower=0.001,
              upper=1.0, unit='s'),
    ParamSpec('drive_efficiency', 'float',
              'efficiency η between battery and wheels for the power model [-]',
              default=0.8, lower=0.01, upper=1.0),
    ParamSpec('recuperation_power_min', 'float',
              'most negative battery power, maximum recuperation P_min [W]',
              default=-29000.0, lower=-1e7, upper=0.0, unit='W'),
)


@dataclass(frozen=True, slots=True)
class MotionControlConfig:
    """Checked values of :data:`MOTION_CONTROL_SPECS` (see each spec for its meaning).

    Attributes
    ----------
    setup : Setup
        The control set-up.
    cornering_stiffness : float > 0
        c_α [N/rad].
    kp, ki : tuple of 3 float >= 0
        PI gains for (a_x, a_y, ψ̈) [-], [1/s].
    integrator_limit : tuple of 3 float >= 0
        Clamp of the integrators [m/s², m/s², rad/s²].
    yaw_accel_filter_time_constant, desired_state_time_constant : float
        [s].
    standstill_speed : float > 0
        [m/s].
    standstill_blend : float >= 0
        [m/s].
    standstill_force : float >= 0
        [N].
    steer_rate_max : float > 0
        [rad/s].
    min_wheel_load_fraction : float in [0, 0.9]
        [-].
    state_timeout, max_step : float > 0
        [s].
    drive_efficiency : float in (0, 1]
        η [-].
    recuperation_power_min : float <= 0
        P_min [W].
    """

    setup: Setup = Setup.DYN_CLC
    cornering_stiffness: float = 67000.0
    kp: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ki: tuple[float, float, float] = (5.0, 5.0, 5.0)
    integrator_limit: tuple[float, float, float] = (2.0, 2.0, 2.0)
    yaw_accel_filter_time_constant: float = 0.02
    desired_state_time_constant: float = 2.0
    standstill_speed: float = 0.1
    standstill_blend: float = 0.1
    standstill_force: float = 50.0
    steer_rate_max: float = 20.0
    min_wheel_load_fraction: float = 0.05
    state_timeout: float = 0.05
    max_step: float = 0.1
    drive_efficiency: float = 0.8
    recuperation_power_min: float = -29000.0

    def __post_init__(self) -> None:
        if not isinstance(self.setup, Setup):
            raise ValueError(f'setup = {self.setup!r}, must be one of {", ".join(SETUPS)}')
        if self.cornering_stiffness <= 0.0:
            raise ValueError(f'cornering_stiffness = {self.cornering_stiffness:g} N/rad, '
                             'must be > 0')
        if self.standstill_speed <= 0.0 or self.steer_rate_max <= 0.0:
            raise ValueError('standstill_speed and steer_rate_max must be > 0')

    @classmethod
    def from_params(cls, values: Mapping[str, Any], source: str = 'the profile'
                    ) -> MotionControlConfig:
        """Build from parameter values (the node's parameters or a profile section).

        Raises
        ------
        ConfigError
            A value is missing or out of range.
        """
        v = validate_values(MOTION_CONTROL_SPECS, values, source)
        return cls(
            setup=Setup(v['setup']),
            cornering_stiffness=v['cornering_stiffness'],
            kp=(v['pi_kp_translation'], v['pi_kp_translation'], v['pi_kp_yaw']),
            ki=(v['pi_ki_translation'], v['pi_ki_translation'], v['pi_ki_yaw']),
            integrator_limit=(v['pi_integrator_limit_translation'],
                              v['pi_integrator_limit_translation'],
                              v['pi_integrator_limit_yaw']),
            yaw_accel_filter_time_constant=v['yaw_accel_filter_time_constant'],
            desired_state_time_constant=v['desired_state_time_constant'],
            standstill_speed=v['standstill_speed'],
            standstill_blend=v['standstill_blend'],
            standstill_force=v['standstill_force'],
            steer_rate_max=v['steer_rate_max'],
            min_wheel_load_fraction=v['min_wheel_load_fraction'],
            state_timeout=v['state_timeout'],
            max_step=v['max_step'],
            drive_efficiency=v['drive_efficiency'],
            recuperation_power_min=v['recuperation_power_min'],
        )

    def with_setup(self, setup: Setup | str) -> MotionControlConfig:
        """A copy with another set-up."""
        values = {name: getattr(self, name) for name in self.__slots__}
        values['setup'] = Setup(setup)
        return MotionControlConfig(**values)


def config_problems(vehicle: VehicleParams, config: MotionControlConfig) -> list[str]:
    """Rules that involve several parameters; empty when the set is consistent.

    The slip equation [8] has exactly one root when c_α is larger than every wheel
    force it can meet; a wheel force never exceeds μ_max·m·g (the whole weight on
    one wheel at the friction limit), so c_α > μ_max·m·g is required.

    Examples
    --------
    >>> v = VehicleParams(1302, 0.481, 2.30, 1177, 2.1, 0.15, 5, 1200, 1200, 1.0)
    >>> config_problems(v, MotionControlConfig())
    []
    """
    problems = []
    bound = vehicle.mu_max * vehicle.mass * GRAVITY
    if config.cornering_stiffness <= bound:
        problems.append(
            f'cornering_stiffness = {config.cornering_stiffness:g} N/rad, must be > '
            f'mu_max·mass·g = {bound:.0f} N (otherwise the slip equation may have several '
            'roots)')
    return problems


def check_config(vehicle: VehicleParams, config: MotionControlConfig) -> None:
    """Raise :class:`ConfigError` when :func:`config_problems` finds any."""
    problems = config_problems(vehicle, config)
    if problems:
        raise ConfigError(problems)
