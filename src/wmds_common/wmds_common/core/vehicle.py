"""The base's geometry and mass properties (method.md §3, §5), from the profile.

One place for these facts: every node and offline tool that needs the mass, the
triangle or the inertias builds a :class:`VehicleParams` from the profile's
values through :meth:`VehicleParams.from_params`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .params import ConfigError, ParamSpec, validate_values

__all__ = ['GRAVITY', 'VEHICLE_SPECS', 'CAN_SPECS', 'VehicleParams', 'rollover_problems']

#: Standard gravity [m/s²].
GRAVITY = 9.80665

#: Vehicle parameters shared by every node (the profile's ``/**`` section).
VEHICLE_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('mass', 'float', 'total mass m of the base with cabin [kg]',
              lower=1.0, upper=20000.0, unit='kg', read_only=True),
    ParamSpec('cg_height', 'float', 'height h_CG of the centre of gravity [m]',
              lower=0.0, upper=5.0, unit='m', read_only=True),
    ParamSpec('triangle_edge', 'float',
              'edge l_t of the equilateral triangle of the contact patches [m]',
              lower=0.1, upper=20.0, unit='m', read_only=True),
    ParamSpec('yaw_inertia', 'float', 'yaw moment of inertia Θ_zz,DS about the CG [kg m²]',
              lower=1.0, upper=1e6, unit='kg m²', read_only=True),
    ParamSpec('steer_inertia', 'float', 'inertia Θ_steer of one steer axis [kg m²]',
              lower=1e-3, upper=1e3, unit='kg m²', read_only=True),
    ParamSpec('wheel_radius', 'float', 'wheel radius r_w [m]',
              lower=0.01, upper=2.0, unit='m', read_only=True),
    ParamSpec('gear_ratio', 'float', 'gearbox ratio between motor and wheel or steer axis [-]',
              lower=0.1, upper=100.0, read_only=True),
    ParamSpec('wheel_torque_max', 'float', 'traction torque limit at the wheel [N m]',
              lower=0.0, upper=1e5, unit='N m', read_only=True, safety=True),
    ParamSpec('steer_torque_max', 'float', 'steer torque limit at the steer axis [N m]',
              lower=0.0, upper=1e5, unit='N m', read_only=True, safety=True),
    ParamSpec('mu_max', 'float', 'largest friction coefficient the tires may be asked for [-]',
              lower=0.01, upper=3.0, read_only=True, safety=True),
)

#: python-can bus parameters, the same names in every node that opens the bus.
CAN_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('can_interface', 'str',
              'python-can interface: socketcan, wmds_multicast (the simulated bus), '
              'udp_multicast, virtual or any other',
              default='wmds_multicast', read_only=True),
    ParamSpec('can_channel', 'str',
              'python-can channel: can0 on the prototype, a multicast group for wmds_multicast',
              default='239.74.163.2', read_only=True),
    ParamSpec('can_bitrate', 'int', 'CAN bitrate [bit/s] (ignored by virtual buses)',
              default=500000, lower=10000, upper=1000000, unit='bit/s', read_only=True),
)


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Mass, geometry and actuator limits of the base (method.md §5).

    Attributes
    ----------
    mass : float > 0
        Total mass m [kg].
    cg_height : float >= 0
        h_CG [m].
    triangle_edge : float > 0
        l_t [m].
    yaw_inertia : float > 0
        Θ_zz,DS [kg m²].
    steer_inertia : float > 0
        Θ_steer [kg m²].
    wheel_radius : float > 0
        r_w [m].
    gear_ratio : float > 0
        Gearbox ratio (5 for the Neugart PLFN 140) [-].
    wheel_torque_max, steer_torque_max : float >= 0
        Torque limits at the wheel and the steer axis [N m].
    mu_max : float > 0
        Largest friction demand allowed [-].
    """

    mass: float
    cg_height: float
    triangle_edge: float
    yaw_inertia: float
    steer_inertia: float
    wheel_radius: float
    gear_ratio: float
    wheel_torque_max: float
    steer_torque_max: float
    mu_max: float

    @classmethod
    def from_params(cls, values: Mapping[str, Any], source: str = 'the profile'
                    ) -> VehicleParams:
        """Build from parameter values (a node's parameters or a profile section).

        Raises
        ------
        ConfigError
            A value is missing or out of range, or the geometry fails rollover safety.
        """
        checked = validate_values(VEHICLE_SPECS, values, source)
        params = cls(**{spec.name: checked[spec.name] for spec in VEHICLE_SPECS})
        problems = rollover_problems(params)
        if problems:
            raise ConfigError(problems)
        return params

    @property
    def r_drive(self) -> float:
        """Distance r = l_t / sqrt(3) of each contact patch from the yaw axis [m]."""
        return self.triangle_edge / math.sqrt(3.0)

    @property
    def wheel_positions(self) -> NDArray[np.float64]:
        """Contact patch positions p_i from the CG in `DS`, shape (3, 2) [m].

        Row 0 front, row 1 rear left, row 2 rear right (method.md §3).
        """
        r = self.r_drive
        s = math.sqrt(3.0) / 2.0
        return np.array([[r, 0.0], [-0.5 * r, s * r], [-0.5 * r, -s * r]])

    @property
    def rollover_safety_factor(self) -> float:
        """l_t / (2 sqrt(3) μ_max h_CG): above 1 the base cannot tip at μ_max [-]."""
        if self.cg_height == 0.0:
            return math.inf
        return self.triangle_edge / (2.0 * math.sqrt(3.0) * self.mu_max * self.cg_height)


def rollover_problems(params: VehicleParams) -> list[str]:
    """Check the rollover condition l_t > 2 sqrt(3) μ_max h_CG (method.md §5).

    Returns
    -------
    list of str
        Empty when safe, else one sentence naming the values and the rule.

    Examples
    --------
    >>> p = VehicleParams(1302, 0.481, 2.30, 1177, 2.1, 0.15, 5, 1200, 1200, 1.0)
    >>> rollover_problems(p), round(p.rollover_safety_factor, 2)
    ([], 1.38)
    """
    limit = 2.0 * math.sqrt(3.0) * params.mu_max * params.cg_height
    if params.triangle_edge > limit:
        return []
    return [f'triangle_edge = {params.triangle_edge:g} m, must be > 2·sqrt(3)·mu_max·cg_height '
            f'= {limit:.3f} m (mu_max = {params.mu_max:g}, cg_height = {params.cg_height:g} m): '
            f'the base would tip over before the tires slide']
