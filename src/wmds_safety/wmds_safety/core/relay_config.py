"""Parameters of the clamp relay module shared by the watchdog and the plant.

They sit in the profile's ``/**`` section (bamocar.md, "Clamp relay module").
"""

from wmds_common.core.params import ParamSpec

__all__ = ['RELAY_SPECS']

RELAY_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('relay_keepalive_id', 'int',
              'CAN id of the keep-alive and open command to the relay module [11-bit id]',
              default=0x0F0, lower=0, upper=0x7FF, read_only=True),
    ParamSpec('relay_status_id', 'int',
              'CAN id of the relay module status frame [11-bit id]',
              default=0x0F1, lower=0, upper=0x7FF, read_only=True),
    ParamSpec('relay_timeout_ms', 'float',
              'the module opens the relay when no valid keep-alive came for this long [ms]',
              default=50.0, lower=1.0, upper=1000.0, unit='ms', read_only=True),
    ParamSpec('relay_rearm_frames', 'int',
              'consecutive valid keep-alives the module needs before it closes again [-]',
              default=10, lower=1, upper=255, read_only=True),
    ParamSpec('relay_keepalive_period_ms', 'float',
              'period of the watchdog keep-alive [ms]',
              default=20.0, lower=1.0, upper=500.0, unit='ms', read_only=True),
)
