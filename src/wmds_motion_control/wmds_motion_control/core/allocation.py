"""From the CG demand to wheel forces: loads, force split, friction limits (method.md §3 a-d).

Every function works on arrays with any leading shape (one step: ``accel`` of
shape (2,); a whole drive: (N, 2)) and returns arrays with the wheel index as
the last axis but one for vectors (…, 3, 2) or the last axis for scalars (…, 3).
Wheel 1 is the front wheel, 2 the rear left, 3 the rear right.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from wmds_common.core.vehicle import GRAVITY, VehicleParams

from .numeric import ops

__all__ = ['Geometry', 'Allocation', 'wheel_loads', 'translational_forces', 'yaw_forces',
           'wheel_forces', 'friction_demand', 'allocate', 'allocate_one', 'loads_one',
           'forces_one', 'OneAllocation']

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
    points, tangent_points : tuple of 3 (float, float)
        ``positions`` and ``tangents`` as Python floats (the scalar step's).
    """

    positions: FloatArray
    tangents: FloatArray
    mass: float
    weight_share: float
    load_gain: float
    yaw_force_gain: float
    points: tuple[tuple[float, float], ...] = ()
    tangent_points: tuple[tuple[float, float], ...] = ()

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
                   yaw_force_gain=vehicle.yaw_inertia / (math.sqrt(3.0) * vehicle.triangle_edge),
                   points=tuple((float(p[0]), float(p[1])) for p in positions),
                   tangent_points=tuple((float(q[0]), float(q[1])) for q in tangents))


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


def loads_one(ax: Any, ay: Any, geometry: Geometry) -> list[Any]:
    """:func:`wheel_loads` of one demand (floats), or of N (arrays of one shape) [N].

    One entry per wheel; the step calls it with floats, :func:`.control.plan_drive`
    with arrays (:mod:`.numeric`).
    """
    ws, lg = geometry.weight_share, geometry.load_gain
    return [ws - lg * (ax * px + ay * py) for px, py in geometry.points]


def forces_one(ax: Any, ay: Any, yaw: Any, loads: list[Any], geometry: Geometry
               ) -> tuple[list[tuple[Any, Any]], list[Any]]:
    """:func:`wheel_forces` and :func:`friction_demand` of one demand or of N [N], [-].

    Floats or arrays of one shape, as :func:`loads_one`; μ is inf where a wheel lifts.
    """
    m = ops(ax, ay, yaw)
    f_yaw = geometry.yaw_force_gain * yaw
    gx, gy = ax / GRAVITY, ay / GRAVITY
    forces = []
    mu = []
    for fz, (tx, ty) in zip(loads, geometry.tangent_points, strict=True):
        fx = fz * gx + f_yaw * tx
        fy = fz * gy + f_yaw * ty
        forces.append((fx, fy))
        mu.append(m.divide(m.hypot(fx, fy), fz, fz > 0.0, math.inf))
    return forces, mu


def _max_friction_one(scale: Any, ax: Any, ay: Any, yaw: Any, geometry: Geometry) -> Any:
    """Highest friction demand of the demand scaled by ``scale`` [-]."""
    sx, sy = ax * scale, ay * scale
    mu = forces_one(sx, sy, yaw * scale, loads_one(sx, sy, geometry), geometry)[1]
    m = ops(*mu)
    return m.maximum(m.maximum(mu[0], mu[1]), mu[2])


@dataclass(frozen=True, slots=True)
class OneAllocation:
    """:func:`allocate_one`: the limits of one demand (the fields of :class:`Allocation`).

    Floats for one demand, arrays of the demands' shape for N.
    """

    wheel_lift: Any
    friction_limited: Any
    scale: Any
    min_load_demand: Any
    friction_demand_max: Any
    demand: tuple[Any, Any, Any]


def allocate_one(ax: Any, ay: Any, yaw: Any, geometry: Geometry, mu_max: float,
                 min_load_fraction: float = 0.05, iterations: int = 60) -> OneAllocation:
    """The allocation's limits for one demand: the one implementation (:func:`allocate`).

    1. Wheel lift: if the demand gives a load <= 0 to any wheel, the whole demand
       (a_x, a_y, ψ̈) is scaled so that the lowest load is ``min_load_fraction``·m·g/3.
    2. Friction: if any wheel then asks for more than ``mu_max``, the whole demand is
       scaled further, keeping its direction, to the largest factor for which every
       wheel's demand is <= ``mu_max`` (``iterations`` bisection steps, the side that
       keeps the demand inside the limit).

    The demand is three floats (the motion control's step, every cycle) or three
    arrays of one shape (a whole drive, :func:`.control.plan_drive`; each element
    gives the float result bit for bit, :mod:`.numeric`). The friction demand
    reported is the unscaled demand's largest.
    """
    m = ops(ax, ay, yaw)
    loads = loads_one(ax, ay, geometry)
    min_load = m.minimum(m.minimum(loads[0], loads[1]), loads[2])
    lift = min_load <= 0.0
    scale = 1.0
    if m.any(lift):
        target = geometry.weight_share * (1.0 - min_load_fraction)
        s_min = math.inf
        for px, py in geometry.points:
            c = geometry.load_gain * (ax * px + ay * py)
            s_min = m.minimum(s_min, m.divide(target, c, c > 0.0, math.inf))
        scale = m.where(lift, s_min, 1.0)
    mu = forces_one(ax, ay, yaw, loads, geometry)[1]
    mu_demand = m.maximum(m.maximum(mu[0], mu[1]), mu[2])
    over = lift | (mu_demand > mu_max)
    if m.any(over):
        need = over & (_max_friction_one(scale, ax, ay, yaw, geometry) > mu_max)
        if m.any(need):
            def bisect(*a: Any) -> Any:
                return _bisect_friction(*a, geometry, mu_max, iterations)
            scale = m.on_rows(need, bisect, scale, scale, ax, ay, yaw)
        over = lift | need
    return OneAllocation(lift, over, scale, min_load, mu_demand,
                         (ax * scale, ay * scale, yaw * scale))


def _bisect_friction(hi: Any, ax: Any, ay: Any, yaw: Any, geometry: Geometry, mu_max: float,
                     iterations: int) -> Any:
    """Largest factor in [0, ``hi``] that keeps every friction demand <= ``mu_max`` [-]."""
    m = ops(hi, ax, ay, yaw)
    lo = 0.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        inside = _max_friction_one(mid, ax, ay, yaw, geometry) <= mu_max
        lo = m.where(inside, mid, lo)
        hi = m.where(inside, hi, mid)
    return lo


def allocate(accel: ArrayLike, yaw_accel: ArrayLike, geometry: Geometry, mu_max: float,
             min_load_fraction: float = 0.05, iterations: int = 60) -> Allocation:
    """Distribute the demand over the wheels within the wheel-lift and friction limits.

    :func:`allocate_one` on the demands' arrays (the one implementation of the limits;
    the motion control's step calls it with floats), with the loads, forces and
    friction of each limited demand.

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
    shape = yaw.shape
    ax, ay = np.broadcast_to(a[..., 0], shape), np.broadcast_to(a[..., 1], shape)
    with np.errstate(all='ignore'):
        one = allocate_one(ax, ay, yaw, geometry, mu_max, min_load_fraction, iterations)
        sx, sy, sq = (np.broadcast_to(x, shape) for x in one.demand)
        loads = loads_one(sx, sy, geometry)
        forces, mu = forces_one(sx, sy, sq, loads, geometry)
    lift = np.broadcast_to(one.wheel_lift, shape)
    return Allocation(accel=np.stack([sx, sy], axis=-1), yaw_accel=np.array(sq),
                      scale=np.array(np.broadcast_to(one.scale, shape), dtype=np.float64),
                      loads=np.stack(loads, axis=-1),
                      forces=np.stack([np.stack(f, axis=-1) for f in forces], axis=-2),
                      friction=np.stack(mu, axis=-1), wheel_lift=np.array(lift),
                      friction_limited=np.array(np.broadcast_to(one.friction_limited, shape)),
                      min_load_demand=np.array(np.broadcast_to(one.min_load_demand, shape)),
                      friction_demand_max=np.where(lift, np.inf, one.friction_demand_max))
