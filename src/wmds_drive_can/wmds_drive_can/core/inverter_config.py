"""Parameters of the six BAMOCAR-D3 inverters shared by the bridge and the plant.

They sit in the profile's ``/**`` section, so that the can_bridge and the plant's
emulation use the same identifiers and scalings (bamocar.md).
"""

from wmds_common.core.params import ParamSpec

__all__ = ['INVERTER_SPECS', 'INVERTER_ROLES']

#: Inverter order in every per-inverter list: three traction, then three steer.
INVERTER_ROLES = ('traction_1', 'traction_2', 'traction_3', 'steer_1', 'steer_2', 'steer_3')

INVERTER_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('inverter_rx_ids', 'int[]',
              'CAN ids the six inverters receive on (traction 1-3, steer 1-3) [11-bit id]',
              lower=0, upper=0x7FF, min_length=6, read_only=True),
    ParamSpec('inverter_tx_ids', 'int[]',
              'CAN ids the six inverters transmit on (traction 1-3, steer 1-3) [11-bit id]',
              lower=0, upper=0x7FF, min_length=6, read_only=True),
    ParamSpec('torque_full_scale', 'float',
              'wheel torque at torque setpoint 32767 (register 0x90) [N m]',
              lower=1.0, upper=1e5, unit='N m', read_only=True),
    ParamSpec('steer_torque_full_scale', 'float',
              'steer-axis torque at torque setpoint 32767 (register 0x90) [N m]',
              lower=1.0, upper=1e5, unit='N m', read_only=True),
    ParamSpec('speed_max_rpm', 'float',
              'motor speed N_max at speed value 32767 (register 0xC8) [rpm]',
              lower=100.0, upper=30000.0, unit='rpm', read_only=True),
    ParamSpec('position_counts_per_rev', 'int',
              'position counts per motor revolution (registers 0x6D, 0x6E) [counts]',
              default=65536, lower=1, upper=2 ** 24, read_only=True),
    ParamSpec('inverter_can_timeout_ms', 'int',
              'CAN time-out written to register 0xD0 at start-up [ms]',
              lower=1, upper=0xFFFE, unit='ms', read_only=True),
)
