"""Steer angles: kinematic model, slip-angle estimation, modulo-π unwrapping (method.md §3 e, f).

Conventions
-----------
- δ_travel,i = atan2(v_w,y,i, v_w,x,i) is the direction of travel of hub i in `DS`
  (full circle). The wheel's axis may point along it or against it: the commanded
  steer angle is chosen modulo π, as close as possible to the previous command, so
  that a wheel never turns by more than π/2 in one step and may roll backwards
  (its torque then changes sign by itself, see :mod:`.control`).
- Slip [8] is solved with the direction of travel:
  c_α·α = |F_w|·sin(ρ − δ_travel − α). Written with the flipped axis
  δ_travel + π of a wheel rolling backwards, the same root is the solution of [8]
  with the sign of α flipped; so the lateral slip force always opposes the lateral
  slip velocity and slip never produces power (tested).
- Standstill: below ``standstill_speed`` of its hub a wheel is oriented along its
  force demand ρ_i (modulo π); below ``standstill_force`` as well, it keeps its
  angle. Such a re-orientation is still a step of at most π/2, and the steer-rate
  limit spreads it over several steps.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .allocation import Geometry

__all__ = ['SteerTargets', 'hub_velocities', 'hub_accelerations', 'travel_direction_rate',
           'wrap_angle', 'wrap_half_turn', 'solve_slip_angle', 'slip_residual',
           'steer_targets', 'unwrap_step', 'unwrap_series', 'rate_limit_series',
           'SLIP_TOLERANCE', 'TIE_MARGIN']

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Absolute residual the slip solver reaches [N] (the tests ask for < 1e-9 N).
SLIP_TOLERANCE = 1e-10


def hub_velocities(velocity: ArrayLike, yaw_rate: ArrayLike, geometry: Geometry) -> FloatArray:
    """Hub velocities v_w,i = v_DS + ψ̇ × p_i in `DS`.

    Parameters
    ----------
    velocity : array_like, shape (..., 2)
        Velocity of the CG in `DS` [m/s].
    yaw_rate : array_like, shape (...)
        ψ̇ [rad/s].
    geometry : Geometry
        The base.

    Returns
    -------
    ndarray, shape (..., 3, 2)
        [m/s].
    """
    v = np.asarray(velocity, dtype=np.float64)
    r = np.asarray(yaw_rate, dtype=np.float64)
    p = geometry.positions
    out = np.empty(v.shape[:-1] + (3, 2))
    out[..., 0] = v[..., None, 0] - r[..., None] * p[:, 1]
    out[..., 1] = v[..., None, 1] + r[..., None] * p[:, 0]
    return out


def hub_accelerations(accel: ArrayLike, velocity: ArrayLike, yaw_rate: ArrayLike,
                      yaw_accel: ArrayLike, geometry: Geometry) -> FloatArray:
    """Time derivative of the hub velocities as seen in the rotating `DS` frame.

    d/dt v_w,i = a − ψ̇ × v_DS + ψ̈ × p_i (a: inertial acceleration in `DS`).

    Returns
    -------
    ndarray, shape (..., 3, 2)
        [m/s²].
    """
    a = np.asarray(accel, dtype=np.float64)
    v = np.asarray(velocity, dtype=np.float64)
    r = np.asarray(yaw_rate, dtype=np.float64)
    q = np.asarray(yaw_accel, dtype=np.float64)
    p = geometry.positions
    out = np.empty(a.shape[:-1] + (3, 2))
    out[..., 0] = (a[..., 0] + r * v[..., 1])[..., None] - q[..., None] * p[:, 1]
    out[..., 1] = (a[..., 1] - r * v[..., 0])[..., None] + q[..., None] * p[:, 0]
    return out


def travel_direction_rate(hub_velocity: ArrayLike, hub_acceleration: ArrayLike,
                          moving: ArrayLike) -> FloatArray:
    """Rate of the direction of travel d/dt atan2(v_y, v_x), zero where not ``moving`` [rad/s]."""
    v = np.asarray(hub_velocity, dtype=np.float64)
    dv = np.asarray(hub_acceleration, dtype=np.float64)
    speed2 = v[..., 0] ** 2 + v[..., 1] ** 2
    m = np.asarray(moving, dtype=bool)
    with np.errstate(divide='ignore', invalid='ignore'):
        rate = (v[..., 0] * dv[..., 1] - v[..., 1] * dv[..., 0]) / speed2
    return np.where(m, rate, 0.0)


def wrap_angle(x: ArrayLike) -> FloatArray:
    """Wrap angles into [−π, π) [rad]."""
    return (np.asarray(x, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


#: Half-width of the tie zone of :func:`wrap_half_turn` [rad].
TIE_MARGIN = 1e-9


def wrap_half_turn(x: ArrayLike) -> FloatArray:
    """Wrap angle differences modulo π into (−π/2 + ε, π/2 + ε] [rad], ε = 1e-9.

    A quarter-turn tie (a target exactly 90° from the wheel, as when a standing
    wheel 1 pointing along x gets a pure yaw demand) always turns positive, so that
    rounding in the last bit cannot choose the side.
    """
    xa = np.asarray(x, dtype=np.float64)
    w = xa - np.pi * np.round(xa / np.pi)
    return np.where(w <= -0.5 * np.pi + TIE_MARGIN, w + np.pi, w)


def slip_residual(alpha: ArrayLike, force: ArrayLike, phi: ArrayLike, c_alpha: float
                  ) -> FloatArray:
    """Residual c_α·α − |F|·sin(φ − α) of the slip equation [8] [N]."""
    a = np.asarray(alpha, dtype=np.float64)
    return c_alpha * a - np.asarray(force) * np.sin(np.asarray(phi) - a)


def solve_slip_angle(force: ArrayLike, phi: ArrayLike, c_alpha: float,
                     tolerance: float = SLIP_TOLERANCE, max_iterations: int = 60
                     ) -> FloatArray:
    """Solve the slip equation [8] c_α·α = |F|·sin(φ − α) for α, to machine precision.

    Safeguarded Newton iteration, vectorised: the root lies in the bracket
    [−|F|/c_α, |F|/c_α] (the residual is <= 0 at the lower end and >= 0 at the upper
    one); it is unique when c_α > |F| (the residual then rises strictly), which
    :func:`.config.config_problems` guarantees. The start value is the root of the
    equation linearised in α; a Newton step that leaves the bracket is replaced by
    bisection.

    Parameters
    ----------
    force : array_like, shape (...)
        |F_w,i| [N], >= 0.
    phi : array_like, shape (...)
        ρ_i − δ_travel,i, the angle of the force demand relative to the direction of
        travel [rad].
    c_alpha : float > 0
        Cornering stiffness [N/rad].
    tolerance : float > 0
        Absolute residual to reach [N].
    max_iterations : int
        Upper bound on the iterations.

    Returns
    -------
    ndarray, shape (...)
        α [rad].

    Examples
    --------
    >>> a = solve_slip_angle(4000.0, np.pi / 2, 67000.0)
    >>> abs(float(slip_residual(a, 4000.0, np.pi / 2, 67000.0))) < 1e-9
    True
    """
    f = np.asarray(force, dtype=np.float64)
    ph = np.broadcast_to(np.asarray(phi, dtype=np.float64), f.shape)
    if np.any(f < 0.0):
        raise ValueError('slip equation: |F| must be >= 0')
    bound = f / c_alpha
    lo = -bound
    hi = bound.copy()
    s0, c0 = np.sin(ph), np.cos(ph)
    alpha = np.clip(f * s0 / (c_alpha + f * c0), lo, hi)
    for _ in range(max_iterations):
        sin_, cos_ = np.sin(ph - alpha), np.cos(ph - alpha)
        res = c_alpha * alpha - f * sin_
        if np.all(np.abs(res) <= tolerance):
            break
        hi = np.where(res > 0.0, alpha, hi)
        lo = np.where(res < 0.0, alpha, lo)
        step = res / (c_alpha + f * cos_)
        new = alpha - step
        outside = (new < lo) | (new > hi) | ~np.isfinite(new)
        alpha = np.where(outside, 0.5 * (lo + hi), new)
    return alpha


@dataclass(frozen=True, slots=True)
class SteerTargets:
    """Where each wheel should point (before modulo-π unwrapping).

    Attributes
    ----------
    angle : ndarray, shape (..., 3)
        Target steer angle, meaningful modulo π [rad]; δ_travel + α when moving, the
        force direction at standstill.
    slip_angle : ndarray, shape (..., 3)
        α [rad] (zero unless moving with the dynamic model).
    travel : ndarray, shape (..., 3)
        δ_travel [rad].
    moving : ndarray of bool, shape (..., 3)
        The hub is faster than ``standstill_speed``.
    hold : ndarray of bool, shape (..., 3)
        Standing and (almost) no force: keep the previous angle.
    """

    angle: FloatArray
    slip_angle: FloatArray
    travel: FloatArray
    moving: BoolArray
    hold: BoolArray


def steer_targets(hub_velocity: ArrayLike, forces: ArrayLike, c_alpha: float | None,
                  standstill_speed: float, standstill_force: float) -> SteerTargets:
    """Target steer angles of the kinematic (``c_alpha`` None) or dynamic model [8], [9].

    Parameters
    ----------
    hub_velocity : array_like, shape (..., 3, 2)
        [m/s].
    forces : array_like, shape (..., 3, 2)
        Wheel force demands F_w,i in `DS` [N].
    c_alpha : float > 0 or None
        Cornering stiffness [N/rad]; None for the kinematic model (α = 0).
    standstill_speed : float > 0
        [m/s].
    standstill_force : float >= 0
        [N].

    Returns
    -------
    SteerTargets
    """
    v = np.asarray(hub_velocity, dtype=np.float64)
    f = np.asarray(forces, dtype=np.float64)
    speed = np.hypot(v[..., 0], v[..., 1])
    travel = np.arctan2(v[..., 1], v[..., 0])
    fmag = np.hypot(f[..., 0], f[..., 1])
    rho = np.arctan2(f[..., 1], f[..., 0])
    moving = speed >= standstill_speed
    hold = ~moving & (fmag < max(standstill_force, 1e-12))
    if c_alpha is None:
        alpha = np.zeros_like(travel)
    else:
        alpha = np.where(moving, solve_slip_angle(fmag, wrap_angle(rho - travel), c_alpha), 0.0)
    angle = np.where(moving, travel + alpha, rho)
    return SteerTargets(angle=angle, slip_angle=alpha, travel=travel, moving=moving, hold=hold)


def unwrap_step(target: ArrayLike, hold: ArrayLike, previous: ArrayLike,
                max_change: float = math.inf) -> tuple[FloatArray, BoolArray]:
    """One step of the continuous steer command: modulo π, nearest to ``previous``.

    δ_k = δ_k−1 + clip(wrap_π(target − δ_k−1), ±max_change); δ_k = δ_k−1 where ``hold``.

    Returns
    -------
    angle : ndarray, shape (3,)
        Commanded, unwrapped steer angles [rad].
    limited : ndarray of bool, shape (3,)
        The step was cut by ``max_change`` (the steer-rate limit).
    """
    prev = np.asarray(previous, dtype=np.float64)
    step = np.where(hold, 0.0, wrap_half_turn(np.asarray(target) - prev))
    limited = np.abs(step) > max_change
    return prev + np.clip(step, -max_change, max_change), limited


def unwrap_series(target: ArrayLike, hold: ArrayLike, initial: ArrayLike) -> FloatArray:
    """Continuous steer angles of a whole series, without a rate limit (vectorised).

    Equals :func:`unwrap_step` applied step by step from ``initial`` (up to rounding):
    the held targets are forward-filled, then the modulo-π increments are summed.

    Parameters
    ----------
    target : array_like, shape (N, 3)
        [rad].
    hold : array_like of bool, shape (N, 3)
    initial : array_like, shape (3,)
        Steer angles before the first sample [rad].

    Returns
    -------
    ndarray, shape (N, 3)
        [rad].
    """
    tgt = np.asarray(target, dtype=np.float64)
    h = np.asarray(hold, dtype=bool)
    init = np.asarray(initial, dtype=np.float64)
    n = tgt.shape[0]
    full = np.concatenate([init[None, :], tgt], axis=0)
    valid = np.concatenate([np.ones((1, 3), dtype=bool), ~h], axis=0)
    idx = np.where(valid, np.arange(n + 1)[:, None], 0)
    np.maximum.accumulate(idx, axis=0, out=idx)
    filled = np.take_along_axis(full, idx, axis=0)
    steps = wrap_half_turn(np.diff(filled, axis=0))
    return init + np.cumsum(steps, axis=0)


def rate_limit_series(target: ArrayLike, hold: ArrayLike, initial: ArrayLike,
                      max_change: ArrayLike) -> tuple[FloatArray, BoolArray]:
    """Continuous steer angles of a series with the steer-rate limit (step by step).

    Parameters
    ----------
    target : array_like, shape (N, 3)
        [rad].
    hold : array_like of bool, shape (N, 3)
    initial : array_like, shape (3,)
        [rad].
    max_change : array_like, shape (N,) or scalar
        Largest change of each step, steer_rate_max·dt [rad].

    Returns
    -------
    angle : ndarray, shape (N, 3)
        [rad].
    limited : ndarray of bool, shape (N, 3)
        Where the rate limit cut the step.
    """
    tgt = np.asarray(target, dtype=np.float64)
    h = np.asarray(hold, dtype=bool)
    n = tgt.shape[0]
    limit = np.broadcast_to(np.asarray(max_change, dtype=np.float64), (n,))
    out = np.empty_like(tgt)
    limited = np.zeros(tgt.shape, dtype=bool)
    prev = np.array(initial, dtype=np.float64)
    for k in range(n):
        prev, limited[k] = unwrap_step(tgt[k], h[k], prev, float(limit[k]))
        out[k] = prev
    return out, limited
