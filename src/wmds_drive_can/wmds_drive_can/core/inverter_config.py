"""Parameters of the six BAMOCAR-D3 inverters shared by the bridge and the plant.

They sit in the profile's ``/**`` section, so that the can_bridge and the plant's
emulation use the same identifiers and scalings (bamocar.md).
:meth:`InverterConfig.from_params` builds the checked set, including the rules
that involve several parameters (ids unique, no id used in both directions).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wmds_common.core.params import ConfigError, ParamSpec, validate_values

__all__ = ['INVERTER_SPECS', 'INVERTER_ROLES', 'Inverter', 'InverterConfig', 'id_problems']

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
    ParamSpec('bus_voltage_digits_per_volt', 'float',
              'DC bus voltage scaling of register 0xEB (D3-700: about 31.5) [1/V]',
              default=31.5, lower=0.1, upper=1000.0, unit='1/V', read_only=True),
)


@dataclass(frozen=True, slots=True)
class Inverter:
    """One inverter on the bus.

    Attributes
    ----------
    role : str
        One of :data:`INVERTER_ROLES`.
    rx_id : int within [0, 0x7FF]
        The id it receives commands on [11-bit id].
    tx_id : int within [0, 0x7FF]
        The id it sends replies on [11-bit id].
    """

    role: str
    rx_id: int
    tx_id: int

    @property
    def is_steer(self) -> bool:
        """True for a steer inverter."""
        return self.role.startswith('steer')

    @property
    def index(self) -> int:
        """Position in :data:`INVERTER_ROLES` (and in the joint order of wheel_cmd)."""
        return INVERTER_ROLES.index(self.role)


def id_problems(rx_ids: list[int], tx_ids: list[int]) -> list[str]:
    """Check the identifier lists: six each, all twelve ids distinct.

    Returns
    -------
    list of str
        Empty when consistent, else one sentence per broken rule.

    Examples
    --------
    >>> id_problems([513, 514, 515, 529, 530, 531], [385, 386, 387, 401, 402, 403])
    []
    >>> id_problems([513, 513, 515, 529, 530, 531], [385, 386, 387, 401, 402, 403])
    ['inverter_rx_ids: id 0x201 is used by traction_1 and traction_2, ids must be distinct']
    """
    problems = []
    for name, ids in (('inverter_rx_ids', rx_ids), ('inverter_tx_ids', tx_ids)):
        if len(ids) != len(INVERTER_ROLES):
            problems.append(f'{name} has {len(ids)} elements, must have exactly '
                            f'{len(INVERTER_ROLES)} ({", ".join(INVERTER_ROLES)})')
    if problems:
        return problems
    seen: dict[int, str] = {}
    for name, ids in (('inverter_rx_ids', rx_ids), ('inverter_tx_ids', tx_ids)):
        for role, can_id in zip(INVERTER_ROLES, ids, strict=True):
            other = seen.get(can_id)
            if other is not None:
                problems.append(f'{name}: id 0x{can_id:03X} is used by {other} and {role}, '
                                f'ids must be distinct')
            seen[can_id] = role
    return problems


@dataclass(frozen=True, slots=True)
class InverterConfig:
    """The six inverters' identifiers and the scalings shared with the plant.

    Attributes
    ----------
    inverters : tuple of Inverter
        In the order of :data:`INVERTER_ROLES`.
    torque_full_scale : float > 0
        Wheel torque at digit 32767 [N m].
    steer_torque_full_scale : float > 0
        Steer-axis torque at digit 32767 [N m].
    speed_max_rpm : float > 0
        N_max [rpm].
    position_counts_per_rev : int > 0
        Counts per motor revolution [counts].
    can_timeout_ms : int
        Value written to register 0xD0 [ms].
    bus_voltage_digits_per_volt : float > 0
        Scaling of register 0xEB [1/V].
    """

    inverters: tuple[Inverter, ...]
    torque_full_scale: float
    steer_torque_full_scale: float
    speed_max_rpm: float
    position_counts_per_rev: int
    can_timeout_ms: int
    bus_voltage_digits_per_volt: float

    @classmethod
    def from_params(cls, values: Mapping[str, Any], source: str = 'the profile'
                    ) -> InverterConfig:
        """Build from parameter values (a node's parameters or a profile section).

        Raises
        ------
        ConfigError
            A value is missing or out of range, or the ids are not distinct.
        """
        v = validate_values(INVERTER_SPECS, values, source)
        problems = id_problems(list(v['inverter_rx_ids']), list(v['inverter_tx_ids']))
        if problems:
            raise ConfigError(problems)
        inverters = tuple(Inverter(role, int(rx), int(tx)) for role, rx, tx in zip(
            INVERTER_ROLES, v['inverter_rx_ids'], v['inverter_tx_ids'], strict=True))
        return cls(inverters=inverters, torque_full_scale=v['torque_full_scale'],
                   steer_torque_full_scale=v['steer_torque_full_scale'],
                   speed_max_rpm=v['speed_max_rpm'],
                   position_counts_per_rev=v['position_counts_per_rev'],
                   can_timeout_ms=v['inverter_can_timeout_ms'],
                   bus_voltage_digits_per_volt=v['bus_voltage_digits_per_volt'])

    def by_tx_id(self) -> dict[int, Inverter]:
        """Map reply id to inverter."""
        return {inv.tx_id: inv for inv in self.inverters}

    def by_rx_id(self) -> dict[int, Inverter]:
        """Map command id to inverter."""
        return {inv.rx_id: inv for inv in self.inverters}
