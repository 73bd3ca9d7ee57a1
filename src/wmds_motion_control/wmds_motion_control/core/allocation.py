"""From the CG demand to wheel forces: loads, force split, friction limits (method.md §3 a-d).

Every function works on arrays with any leading shape (one step: ``accel`` of
shape (2,); a whole drive: (N, 2)) and returns arrays with the wheel index as
the last axis but one for vectors (…, 3, 2) or the last axis for scalars (…, 3).
Wheel 1 is the front wheel, 2 the rear left, 3 the rear right.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from wmds_common.core.vehicle import GRAVITY, VehicleParams

__all__ = ['Geometry', 'Allocation', 'wheel_loads', 'translational_forces', 'yaw_forces',
           'wheel_forces', 'friction_demand', 'allocate']

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class Geometry:
    """Constants of the force distribution, computed once from :class:`VehicleParams`.

    Attributes
    ----------
    positions : ndarray, shape (3, 2)
        Contact patches p_i from the CG in `DS` [m].
    tangents : ndarray, shape (3, 2)
        Unit vectors perpendicular to p_i, pointing in the direction of positive yaw [-].
    mass : float
        m [kg].
    weight_share : float
        m·g/3, the static load of each wheel [N].
    load_gain : float
        2·m·h_CG / (3·r²) of [6] [kg/m].
    yaw_force_gain : float
        Θ_zz / (sqrt(3)·l_t) of [7] [kg m].
    """

    positions: FloatArray
    tangents: FloatArray
    mass: float
    weight_share: float
    load_gain: float
    yaw_force_gain: float

    @classmethod
    def from_vehicle(cls, vehicle: VehicleParams) -> Geometry:
        """Precompute the constants of ``vehicle``."""
        positions = vehicle.wheel_positions
        r = vehicle.r_drive
        tangents = np.stack([-positions[:, 1], positions[:, 0]], axis=1) / r
        positions.setflags(write=False)
        tangents.setflags(write=False)
        return cls(positions=positions, tangents=tangents, mass=vehicle.mass,
                   weight_share=vehicle.mass * GRAVITY / 3.0,
                   load_gain=2.0 * vehicle.mass * vehicle.cg_height / (3.0 * r * r),
                   yaw_force_gain=vehicle.yaw_inertia / (math.sqrt(3.0) * vehicle.triangle_edge))


def wheel_loads(accel: ArrayLike, geometry: Geometry) -> FloatArray:
    """Dynamic wheel loads [6]: F_z,i = m·g/3 − 2·m·h_CG/(3·r²) · (a · p_i).

    Parameters
    ----------
    accel : array_like, shape (..., 2)
        Translational acceleration of the base in `DS` [m/s²].
    geometry : Geometry
        The base.

    Returns
    -------
    ndarray, shape (..., 3)
        Vertical loads [N]; they sum to m·g, and Σ F_z,i·p_i = −m·h_CG·a balances the
        tilting moment of the inertia force. A load <= 0 means wheel lift.

    Examples
    --------
    >>> from wmds_common.core.vehicle import VehicleParams
    >>> g = Geometry.from_vehicle(VehicleParams(1302, 0.481, 2.3, 1177, 2.1, 0.15, 5, 1200,
    ...                                         1200, 1.0))
    >>> wheel_loads([2.0, 0.0], g).round(1)  # accelerating forward unloads the front wheel
    array([3627.3, 4570.5, 4570.5])
    """
    a = np.asarray(accel, dtype=np.float64)
    return geometry.weight_share - geometry.load_gain * (a @ geometry.positions.T)


def translational_forces(accel: ArrayLike, loads: ArrayLike) -> FloatArray:
    """Load-proportional translational split (method.md §3 b).

    F_trans,i = μ_trans·F_z,i along the total force, μ_trans = |m·a| / (m·g), i.e.
    F_trans,i = F_z,i · a / g. Because the loads balance the tilting moment, this
    split produces no yaw moment about the CG.

    Parameters
    ----------
    accel : array_like, shape (..., 2)
        [m/s²].
    loads : array_like, shape (..., 3)
        [N].

    Returns
    -------
    ndarray, shape (..., 3, 2)
        Horizontal force of each wheel in `DS` [N].
    """
    a = np.asarray(accel, dtype=np.float64)
    fz = np.asarray(loads, dtype=np.float64)
    return fz[..., :, None] * (a[..., None, :] / GRAVITY)


def yaw_forces(yaw_accel: ArrayLike, geometry: Geometry) -> FloatArray:
    """Equal tangential yaw forces [7]: F_yaw = Θ_zz·ψ̈ / (sqrt(3)·l_t) on every wheel.

    Parameters
    ----------
    yaw_accel : array_like, shape (...)
        Yaw acceleration ψ̈ [rad/s²].
    geometry : Geometry
        The base.

    Returns
    -------
    ndarray, shape (..., 3, 2)
        Forces in `DS` [N]: wheel 1 (0, F), wheel 2 (−sqrt(3)/2·F, −F/2), wheel 3
        (sqrt(3)/2·F, −F/2). They sum to zero and their moment is Θ_zz·ψ̈.
    """
    f = geometry.yaw_force_gain * np.asarray(yaw_accel, dtype=np.float64)
    return f[..., None, None] * geometry.tangents


def wheel_forces(accel: ArrayLike, yaw_accel: ArrayLike, loads: ArrayLike,
                 geometry: Geometry) -> FloatArray:
    """Wheel force vectors F_w,i = F_trans,i + F_yaw,i (method.md §3 d), shape (..., 3, 2) [N]."""
    return translational_forces(accel, loads) + yaw_forces(yaw_accel, geometry)


def friction_demand(forces: ArrayLike, loads: ArrayLike) -> FloatArray:
    """Friction demand μ_i = |F_w,i| / F_z,i, shape (..., 3) [-]; +inf where a wheel lifts."""
    f = np.asarray(forces, dtype=np.float64)
    fz = np.asarray(loads, dtype=np.float64)
    mag = np.hypot(f[..., 0], f[..., 1])
    return np.divide(mag, fz, out=np.full(mag.shape, np.inf), where=fz > 0.0)


@dataclass(frozen=True, slots=True)
class Allocation:
    """Result of :func:`allocate`: the demand actually distributed and its wheel forces.

    Attributes
    ----------
    accel : ndarray, shape (..., 2)
        Translational demand after the limits [m/s²].
    yaw_accel : ndarray, shape (...)
        Yaw demand after the limits [rad/s²].
    scale : ndarray, shape (...)
        Common factor in [0, 1] applied to the whole demand (a_x, a_y, ψ̈) [-]; 1 when
        no limit acts.
    loads : ndarray, shape (..., 3)
        Wheel loads of the limited demand [N].
    forces : ndarray, shape (..., 3, 2)
        Wheel force vectors of the limited demand in `DS` [N].
    friction : ndarray, shape (..., 3)
        Friction demand of the limited demand [-].
    wheel_lift : ndarray of bool, shape (...)
        The unlimited demand would lift a wheel (a load <= 0).
    friction_limited : ndarray of bool, shape (...)
        The demand was scaled because a wheel asked for more than μ_max (or lifted).
    min_load_demand : ndarray, shape (...)
        Lowest wheel load the unlimited demand would give [N].
    friction_demand_max : ndarray, shape (...)
        Highest friction demand of the unlimited demand [-] (inf when a wheel lifts).
    """

    accel: FloatArray
    yaw_accel: FloatArray
    scale: FloatArray
    loads: FloatArray
    forces: FloatArray
    friction: FloatArray
    wheel_lift: BoolArray
    friction_limited: BoolArray
    min_load_demand: FloatArray
    friction_demand_max: FloatArray


def _max_friction(scale: FloatArray, a: FloatArray, yaw: FloatArray, geometry: Geometry
                  ) -> FloatArray:
    """Highest friction demand of the demand scaled by ``scale``, shape of ``scale``."""
    sa = a * scale[..., None]
    loads = wheel_loads(sa, geometry)
    mu = friction_demand(wheel_forces(sa, yaw * scale, loads, geometry), loads)
    return np.max(mu, axis=-1)


def allocate(accel: ArrayLike, yaw_accel: ArrayLike, geometry: Geometry, mu_max: float,
             min_load_fraction: float = 0.05, iterations: int = 60) -> Allocation:
    """Distribute the demand over the wheels within the wheel-lift and friction limits.

    1. Wheel lift: if the demand gives a load <= 0 to any wheel, the whole demand
       (a_x, a_y, ψ̈) is scaled so that the lowest load is ``min_load_fraction``·m·g/3
       (``wheel_lift`` is set: an ERROR for the node).
    2. Friction: if any wheel then asks for more than ``mu_max``, the whole demand is
       scaled further, keeping its direction, to the largest factor for which every
       wheel's demand is <= ``mu_max`` (bisection to below 1e-15 in the factor, taking
       the side that keeps the demand inside the limit; ``friction_limited`` is set).

    Parameters
    ----------
    accel : array_like, shape (..., 2)
        Translational demand in `DS` [m/s²].
    yaw_accel : array_like, shape (...)
        Yaw demand [rad/s²].
    geometry : Geometry
        The base.
    mu_max : float > 0
        Largest friction demand allowed [-].
    min_load_fraction : float in [0, 1)
        Target of the lift limiting, as a fraction of the static load [-].
    iterations : int > 0
        Bisection steps of the friction limit.

    Returns
    -------
    Allocation

    Raises
    ------
    ValueError
        A demand is not finite.
    """
    a = np.asarray(accel, dtype=np.float64)
    yaw = np.asarray(yaw_accel, dtype=np.float64)
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(yaw))):
        raise ValueError('motion demand is not finite (NaN or inf in a_x, a_y or yaw_accel)')
    loads = wheel_loads(a, geometry)
    min_load = np.min(loads, axis=-1)
    lift = min_load <= 0.0
    scale = np.ones(yaw.shape)
    if np.any(lift):
        # F_z,i(s) = L − s·c_i; the largest s with every load >= the target.
        c = geometry.load_gain * (a @ geometry.positions.T)
        target = geometry.weight_share * (1.0 - min_load_fraction)
        with np.errstate(divide='ignore', invalid='ignore'):
            s_i = np.where(c > 0.0, target / c, np.inf)
        scale = np.where(lift, np.min(s_i, axis=-1), scale)
    mu_unlimited = friction_demand(wheel_forces(a, yaw, loads, geometry), loads)
    mu_demand = np.max(mu_unlimited, axis=-1)
    over = lift | (mu_demand > mu_max)
    if np.any(over):
        mu_at = _max_friction(scale, a, yaw, geometry)
        need = over & (mu_at > mu_max)
        if np.any(need):
            lo = np.zeros(scale.shape)
            hi = scale.copy()
            for _ in range(iterations):
                mid = 0.5 * (lo + hi)
                ok = _max_friction(mid, a, yaw, geometry) <= mu_max
                lo = np.where(need & ok, mid, lo)
                hi = np.where(need & ~ok, mid, hi)
            scale = np.where(need, lo, scale)
        over = lift | need
    sa = a * scale[..., None]
    syaw = yaw * scale
    final_loads = wheel_loads(sa, geometry)
    forces = wheel_forces(sa, syaw, final_loads, geometry)
    return Allocation(accel=sa, yaw_accel=syaw, scale=scale, loads=final_loads, forces=forces,
                      friction=friction_demand(forces, final_loads), wheel_lift=lift,
                      friction_limited=over, min_load_demand=min_load,
                      friction_demand_max=np.where(lift, np.inf, mu_demand))
