"""The plant's parameters (the profile's ``plant:`` section) and the checked configuration.

:data:`PLANT_SPECS` is the node's own table; the node also declares the shared
tables (vehicle, CAN, inverters, relay). :meth:`SimConfig.from_params` checks
every value and the rules that involve several of them, and builds the pure
simulation's configuration, so the node and offline tests use one path.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import math
from typing import Any

from wmds_common.core.can_errors import INJECTABLE
from wmds_common.core.params import ConfigError, ParamSpec, validate_values
from wmds_common.core.vehicle import VehicleParams
from wmds_drive_can.core.inverter_config import INVERTER_ROLES, InverterConfig
from wmds_safety.core.relay_config import RELAY_SPECS

from .brake import PadDropParams
from .dynamics import default_pad_positions, PlantParams
from .inverter import AxisMode, InverterDeviceConfig
from .sensors import SensorParams
from .servo import SteerServoParams
from .tire import tire_set, TIRE_SETS

__all__ = ['PLANT_SPECS', 'RUNTIME_PARAMS', 'SimConfig', 'DT']

#: The plant's fixed integration step [s].
DT = 0.001

#: Parameters that may change while the plant runs (test hooks).
RUNTIME_PARAMS = ('inject_error_bits', 'silent_inverters', 'run_input', 'silent_relay_module',
                  'bus_off', 'inject_error_frame')

PLANT_SPECS: tuple[ParamSpec, ...] = (
    # --- tires and drive train
    ParamSpec('tire_set', 'str', 'tire model: pneumatic (the study) or press_on_band (prototype)',
              default='press_on_band', choices=tuple(TIRE_SETS), read_only=True),
    ParamSpec('tire_friction_scale', 'float',
              "scales the tire set's peak friction (road surface) [-]",
              default=1.0, lower=0.05, upper=3.0, read_only=True),
    ParamSpec('wheel_inertia', 'float',
              'spin inertia of one wheel at the wheel axis, motor rotor × gear² included [kg m²]',
              default=1.1, lower=1e-3, upper=100.0, unit='kg m²', read_only=True),
    ParamSpec('torque_time_constant', 'float',
              'first-order lag of the motor torque (closed current loop) [s]',
              default=0.001, lower=0.0, upper=0.1, unit='s', read_only=True),
    ParamSpec('steer_damping', 'float', 'viscous damping of each steer axis [N m s/rad]',
              default=2.0, lower=0.0, upper=1000.0, unit='N m s/rad', read_only=True),
    ParamSpec('drive_efficiency', 'float', 'η for the battery-side energy (method.md §4) [-]',
              default=0.8, lower=0.05, upper=1.0, read_only=True),
    ParamSpec('recuperation_limit', 'float', 'P_min, largest recuperated power (< 0) [W]',
              default=-29000.0, lower=-1e7, upper=0.0, unit='W', read_only=True),
    # --- steer drives
    ParamSpec('steer_mode', 'str',
              'steer inverters: position (0x6E, internal loop) or torque (0x90 fallback)',
              default='position', choices=('position', 'torque'), read_only=True),
    ParamSpec('steer_bandwidth', 'float',
              'position loop gain K_p of the steer drives, the small-signal bandwidth [1/s]',
              default=120.0, lower=1.0, upper=1000.0, unit='1/s', read_only=True),
    ParamSpec('steer_speed_gain', 'float', 'speed loop gain K_v of the steer drives [1/s]',
              default=400.0, lower=1.0, upper=5000.0, unit='1/s', read_only=True),
    ParamSpec('steer_brake_margin', 'float',
              'share of the steer torque limit the position loop plans braking with [-]',
              default=0.9, lower=0.05, upper=1.0, read_only=True),
    ParamSpec('steer_setpoint_interpolation', 'bool',
              'steer drives take the 0x6E setpoint rate as speed feed-forward',
              default=True, read_only=True),
    ParamSpec('steer_in_position_tolerance', 'float',
              'status bit 13 (position within tolerance) threshold at the steer axis [rad]',
              default=0.01, lower=1e-5, upper=1.0, unit='rad', read_only=True),
    # --- lifting brake
    ParamSpec('release_delay', 'float',
              "relay open → the clamps let go of the springs (the magnets' decay; "
              'then the drop dynamics) [s]',
              default=0.02, lower=0.0, upper=1.0, unit='s', read_only=True),
    ParamSpec('pad_friction', 'float', 'sliding friction coefficient μ_pad of the pads [-]',
              default=0.7, lower=0.05, upper=2.0, read_only=True),
    ParamSpec('pad_edge_fraction', 'float',
              'lifting units sit at this fraction and 1 − it along each triangle edge [-]',
              default=0.25, lower=0.01, upper=0.49, read_only=True),
    # --- the drop of the pads (core/brake.py PadDropParams; required: the profile gives
    # each with its source or as an assumption)
    ParamSpec('pad_units', 'int',
              'lifting units (pads), a multiple of 3: as many on each triangle edge [-]',
              lower=3, upper=12, read_only=True),
    ParamSpec('pad_stroke', 'float', 'stroke of a pad from its rest position [m]',
              lower=0.001, upper=0.5, unit='m', read_only=True),
    ParamSpec('pad_clearance', 'float',
              'ground clearance of the pads in operation, below pad_stroke [m]',
              lower=0.0001, upper=0.5, unit='m', read_only=True),
    ParamSpec('lever_force_start', 'float',
              "one unit's knee-lever force at the pad at the start of the stroke [N]",
              lower=1.0, upper=1e6, unit='N', read_only=True),
    ParamSpec('lever_force_end', 'float',
              "one unit's knee-lever force at the pad at the end of the stroke (linear "
              'between; there the lever locks) [N]',
              lower=1.0, upper=1e6, unit='N', read_only=True),
    ParamSpec('pad_mass', 'float', 'moving mass of one pad unit, part of mass [kg]',
              lower=0.01, upper=1000.0, unit='kg', read_only=True),
    ParamSpec('pad_stiffness', 'float', 'ground contact stiffness of one pad [N/m]',
              lower=1e3, upper=1e9, unit='N/m', read_only=True),
    ParamSpec('pad_damping', 'float', 'ground contact damping of one pad [N s/m]',
              lower=0.0, upper=1e7, unit='N s/m', read_only=True),
    ParamSpec('wheel_stiffness', 'float', 'vertical stiffness of one wheel (tyre) [N/m]',
              lower=1e3, upper=1e9, unit='N/m', read_only=True),
    ParamSpec('wheel_damping', 'float', 'vertical damping of one wheel (tyre) [N s/m]',
              lower=0.0, upper=1e7, unit='N s/m', read_only=True),
    ParamSpec('pad_load_max', 'float',
              'rated load of one pad; a larger dynamic load is reported (WARN pad_overload), '
              'not limited [N]',
              lower=1.0, upper=1e7, unit='N', read_only=True),
    ParamSpec('brake_reset_delay', 'float',
              'relay closed at rest → wheels carry again (clamps re-cocked) [s]',
              default=0.5, lower=0.0, upper=60.0, unit='s', read_only=True),
    ParamSpec('start_on_pads', 'bool',
              'the base starts on its pads (relay open at power-up) rather than on its wheels',
              default=True, read_only=True),
    # --- inverters (device constants and hardware inputs)
    ParamSpec('bus_voltage', 'float', 'DC bus voltage reported by 0xEB [V]',
              default=532.8, lower=0.0, upper=2000.0, unit='V', read_only=True),
    ParamSpec('motor_torque_constant', 'float',
              'motor torque per phase current, for 0x20 [N m/A]',
              default=0.673, lower=0.01, upper=10.0, unit='N m/A', read_only=True),
    ParamSpec('device_current_raw', 'int', 'device constant I_device served as 0xC6 [raw]',
              default=250, lower=1, upper=0xFFFF, read_only=True),
    ParamSpec('current_200pc_raw', 'int', 'device constant I_200% served as 0xD9 [raw]',
              default=3277, lower=1, upper=0xFFFF, read_only=True),
    ParamSpec('motor_temperature_raw', 'int', 'value of 0x49 [raw]',
              default=2500, lower=0, upper=0xFFFF, read_only=True),
    ParamSpec('igbt_temperature_raw', 'int', 'value of 0x4A [raw]',
              default=2500, lower=0, upper=0xFFFF, read_only=True),
    ParamSpec('air_temperature_raw', 'int', 'value of 0x4B [raw]',
              default=2500, lower=0, upper=0xFFFF, read_only=True),
    ParamSpec('boot_can_timeout_ms', 'int',
              'CAN time-out (0xD0) of the inverters at power-up, 65535 = off [ms]',
              default=0xFFFF, lower=0, upper=0xFFFF, unit='ms', read_only=True),
    ParamSpec('run_input', 'bool', 'hard-wired RUN input of all inverters (test hook)',
              default=True),
    ParamSpec('inject_error_bits', 'int[]',
              'test hook: 0x8F bits kept present per inverter (traction 1-3, steer 1-3)',
              default=[0, 0, 0, 0, 0, 0], lower=0, upper=0xFFFFFFFF, min_length=6),
    ParamSpec('silent_inverters', 'bool[]',
              'test hook: inverters cut off the bus (traction 1-3, steer 1-3)',
              default=[False] * 6, min_length=6),
    ParamSpec('silent_relay_module', 'bool',
              'test hook: the relay module cut off the bus (no status; the relay opens)',
              default=False),
    ParamSpec('bus_off', 'bool',
              'test hook: the bus is down (CAN_H/CAN_L shorted): a bus-off error frame to '
              'every node, the devices silent; false: a restarted error frame, back',
              default=False),
    ParamSpec('inject_error_frame', 'str',
              'test hook: each set puts one SocketCAN error frame of this kind on the bus '
              "('' none)", default='',
              choices=('',) + tuple(INJECTABLE)),
    # --- relay module
    ParamSpec('relay_status_period_ms', 'float', 'period of the relay status frame [ms]',
              default=20.0, lower=1.0, upper=1000.0, unit='ms', read_only=True),
    # --- sensors
    ParamSpec('sensor_rate', 'float', 'rate of /wmds/odom and /wmds/imu [Hz]',
              default=200.0, lower=1.0, upper=1000.0, unit='Hz', read_only=True),
    ParamSpec('sensor_seed', 'int', 'seed of the sensor noise [-]',
              default=0, lower=0, upper=2 ** 31 - 1, read_only=True),
    ParamSpec('accel_noise_std', 'float', 'acceleration noise per axis [m/s²]',
              default=0.0, lower=0.0, upper=10.0, unit='m/s²', read_only=True),
    ParamSpec('gyro_noise_std', 'float', 'yaw-rate noise [rad/s]',
              default=0.0, lower=0.0, upper=1.0, unit='rad/s', read_only=True),
    ParamSpec('velocity_noise_std', 'float', 'velocity noise per axis [m/s]',
              default=0.0, lower=0.0, upper=10.0, unit='m/s', read_only=True),
    ParamSpec('position_noise_std', 'float', 'position noise per axis [m]',
              default=0.0, lower=0.0, upper=10.0, unit='m', read_only=True),
    ParamSpec('yaw_noise_std', 'float', 'yaw-angle noise [rad]',
              default=0.0, lower=0.0, upper=1.0, unit='rad', read_only=True),
    ParamSpec('accel_bias', 'float[]', 'bias of a_x, a_y in base_link [m/s²]',
              default=[0.0, 0.0], lower=-10.0, upper=10.0, unit='m/s²', min_length=2,
              read_only=True),
    ParamSpec('gyro_bias', 'float', 'bias of the yaw rate [rad/s]',
              default=0.0, lower=-1.0, upper=1.0, unit='rad/s', read_only=True),
    ParamSpec('sensor_delay', 'float', 'pure delay of the measurement, rounded to 1 ms [s]',
              default=0.0, lower=0.0, upper=0.5, unit='s', read_only=True),
    # --- real-time loop
    ParamSpec('step_timer_rate', 'float',
              'rate of the timer that runs the 1 ms steps due since the last tick [Hz]',
              default=200.0, lower=10.0, upper=1000.0, unit='Hz', read_only=True),
    ParamSpec('max_catch_up', 'float',
              'most simulated time one tick may run; beyond it the plant drops time '
              'and warns [s]',
              default=0.25, lower=0.002, upper=5.0, unit='s', read_only=True),
)


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Everything :class:`wmds_sim.core.simulation.Simulation` needs.

    Attributes
    ----------
    plant : PlantParams
        Dynamics.
    inverters : tuple of InverterDeviceConfig
        The six inverters, in the order of INVERTER_ROLES.
    relay_keepalive_id, relay_status_id : int
        Relay module ids.
    relay_timeout : float
        [s].
    relay_rearm_frames : int
        [-].
    relay_status_period : float
        [s].
    release_delay, brake_reset_delay : float
        [s].
    pad_drop : PadDropParams or None
        The lifting units and the vertical contacts (the drop of the pads); None only
        where a configuration is built by hand (the brake is then the sequence alone).
    start_on_pads : bool
        Initial brake state.
    sensor : SensorParams
        Measurement imperfections.
    sensor_period_steps : int
        Steps between two measurements.
    """

    plant: PlantParams
    inverters: tuple[InverterDeviceConfig, ...]
    relay_keepalive_id: int = 0x0F0
    relay_status_id: int = 0x0F1
    relay_timeout: float = 0.05
    relay_rearm_frames: int = 10
    relay_status_period: float = 0.02
    release_delay: float = 0.02
    brake_reset_delay: float = 0.5
    start_on_pads: bool = True
    pad_drop: PadDropParams | None = None
    sensor: SensorParams = SensorParams()
    sensor_period_steps: int = 5

    @classmethod
    def from_params(cls, values: Mapping[str, Any], source: str = 'the profile') -> SimConfig:
        """Build from parameter values (node parameters or a profile's ``plant`` view).

        Raises
        ------
        ConfigError
            Listing every missing, out-of-range or inconsistent value.
        """
        vehicle, inverters, relay, plant = _checked_sections(values, source)
        try:
            pad_drop = PadDropParams.from_params({**plant, 'mass': vehicle.mass})
        except ValueError as exc:
            raise ConfigError([str(exc)]) from exc
        params = _plant_params(vehicle, plant)
        devices = _inverter_devices(vehicle, inverters, plant)
        sensor = _sensor_params(plant)
        return cls(
            plant=params, inverters=tuple(devices),
            relay_keepalive_id=relay['relay_keepalive_id'],
            relay_status_id=relay['relay_status_id'],
            relay_timeout=relay['relay_timeout_ms'] * 1e-3,
            relay_rearm_frames=relay['relay_rearm_frames'],
            relay_status_period=plant['relay_status_period_ms'] * 1e-3,
            release_delay=plant['release_delay'],
            brake_reset_delay=plant['brake_reset_delay'],
            start_on_pads=plant['start_on_pads'], pad_drop=pad_drop, sensor=sensor,
            sensor_period_steps=int(round(1.0 / (plant['sensor_rate'] * DT))))


def _checked_sections(values: Mapping[str, Any], source: str
                      ) -> tuple[VehicleParams, Any, dict[str, Any], dict[str, Any]]:
    """The vehicle, inverters, relay and plant sections; ConfigError listing every problem."""
    problems: list[str] = []
    sections: list[Any] = []
    for check in (lambda: VehicleParams.from_params(values, source),
                  lambda: InverterConfig.from_params(values, source),
                  lambda: validate_values(RELAY_SPECS, values, source),
                  lambda: validate_values(PLANT_SPECS, values, source)):
        try:
            sections.append(check())
        except ConfigError as exc:
            problems += exc.problems
            sections.append(None)
    if any(x is None for x in sections):
        raise ConfigError(problems)
    vehicle, inverters, relay, plant = sections
    problems += consistency_problems(
        plant, relay, [i for inv in inverters.inverters for i in (inv.rx_id, inv.tx_id)])
    if problems:
        raise ConfigError(problems)
    return vehicle, inverters, relay, plant


def _plant_params(vehicle: VehicleParams, plant: Mapping[str, Any]) -> PlantParams:
    """The base dynamics' parameters: the vehicle, tyres, pads and drive losses."""
    tire = tire_set(plant['tire_set'], plant['tire_friction_scale'])
    return PlantParams(
        vehicle=vehicle, tire=tire, wheel_inertia=plant['wheel_inertia'],
        torque_time_constant=plant['torque_time_constant'],
        steer_damping=plant['steer_damping'], pad_friction=plant['pad_friction'],
        pad_positions=default_pad_positions(vehicle, plant['pad_edge_fraction'],
                                            plant['pad_units'] // 3),
        dt=DT, drive_efficiency=plant['drive_efficiency'],
        recuperation_limit=plant['recuperation_limit'])


def _inverter_devices(vehicle: VehicleParams, inverters: Any, plant: Mapping[str, Any]
                      ) -> list[InverterDeviceConfig]:
    """One emulated inverter per configured drive: traction in torque mode, steer servos."""
    servo = SteerServoParams(
        inertia=vehicle.steer_inertia, torque_max=vehicle.steer_torque_max,
        bandwidth=plant['steer_bandwidth'], speed_gain=plant['steer_speed_gain'],
        brake_margin=plant['steer_brake_margin'])
    devices = []
    for inv in inverters.inverters:
        steer = inv.is_steer
        devices.append(InverterDeviceConfig(
            role=inv.role, rx_id=inv.rx_id, tx_id=inv.tx_id,
            mode=(AxisMode(plant['steer_mode']) if steer else AxisMode.TORQUE),
            torque_full_scale=(inverters.steer_torque_full_scale if steer
                               else inverters.torque_full_scale),
            torque_limit=vehicle.steer_torque_max if steer else vehicle.wheel_torque_max,
            gear_ratio=vehicle.gear_ratio, speed_max_rpm=inverters.speed_max_rpm,
            counts_per_rev=inverters.position_counts_per_rev,
            torque_constant=plant['motor_torque_constant'],
            device_current_raw=plant['device_current_raw'],
            current_200pc_raw=plant['current_200pc_raw'],
            bus_voltage=plant['bus_voltage'],
            bus_voltage_digits_per_volt=inverters.bus_voltage_digits_per_volt,
            temperatures_raw=(plant['motor_temperature_raw'], plant['igbt_temperature_raw'],
                              plant['air_temperature_raw']),
            boot_can_timeout_ms=plant['boot_can_timeout_ms'],
            servo=servo if steer else None,
            setpoint_interpolation=plant['steer_setpoint_interpolation'],
            in_position_tolerance=plant['steer_in_position_tolerance'],
            hold_gain=vehicle.wheel_torque_max / 10.0 if vehicle.wheel_torque_max > 0
            else 1.0))
    return devices


def _sensor_params(plant: Mapping[str, Any]) -> SensorParams:
    """The IMU and odometry emulation: noise, bias and delay."""
    return SensorParams(
        seed=plant['sensor_seed'], accel_noise_std=plant['accel_noise_std'],
        gyro_noise_std=plant['gyro_noise_std'],
        velocity_noise_std=plant['velocity_noise_std'],
        position_noise_std=plant['position_noise_std'],
        yaw_noise_std=plant['yaw_noise_std'],
        accel_bias=(plant['accel_bias'][0], plant['accel_bias'][1]),
        gyro_bias=plant['gyro_bias'], delay_steps=int(round(plant['sensor_delay'] / DT)))


def consistency_problems(plant: Mapping[str, Any], relay: Mapping[str, Any],
                         inverter_ids: list[int]) -> list[str]:
    """Rules between several parameters; one sentence per broken rule.

    Examples
    --------
    >>> consistency_problems({'sensor_rate': 300.0, 'inject_error_bits': [0] * 6,
    ...                       'silent_inverters': [False] * 6, 'pad_units': 6,
    ...                       'pad_stroke': 0.039, 'pad_clearance': 0.01},
    ...                      {'relay_keepalive_id': 240, 'relay_status_id': 241}, [513])
    ['sensor_rate = 300 Hz, must divide the plant rate 1000 Hz (a whole number of 1 ms steps)']
    """
    problems = []
    steps = 1.0 / (plant['sensor_rate'] * DT)
    if abs(steps - round(steps)) > 1e-6:
        problems.append(f'sensor_rate = {plant["sensor_rate"]:g} Hz, must divide the plant '
                        f'rate {1.0 / DT:g} Hz (a whole number of 1 ms steps)')
    for name in ('inject_error_bits', 'silent_inverters'):
        if len(plant[name]) != len(INVERTER_ROLES):
            problems.append(f'{name} has {len(plant[name])} elements, must have exactly '
                            f'{len(INVERTER_ROLES)} ({", ".join(INVERTER_ROLES)})')
    ka, st = relay['relay_keepalive_id'], relay['relay_status_id']
    if ka == st:
        problems.append(f'relay_keepalive_id = relay_status_id = 0x{ka:03X}, must differ')
    for name, can_id in (('relay_keepalive_id', ka), ('relay_status_id', st)):
        if can_id in inverter_ids:
            problems.append(f'{name} = 0x{can_id:03X} is also an inverter id, must differ')
    if plant['pad_units'] % 3:
        problems.append(f'pad_units = {plant["pad_units"]}, must be a multiple of 3 (as many '
                        f'lifting units on each triangle edge)')
    if not plant['pad_clearance'] < plant['pad_stroke']:
        problems.append(f'pad_clearance = {plant["pad_clearance"]:g} m, must be below '
                        f'pad_stroke = {plant["pad_stroke"]:g} m (the pads must reach the '
                        f'ground)')
    if not math.isfinite(plant['sensor_rate']):
        problems.append('sensor_rate must be finite')
    return problems
