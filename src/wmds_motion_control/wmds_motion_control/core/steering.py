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
- Standstill and low speed. Two weights, w_v = clip((|v_w| − v_0)/b, 0, 1) of the
  direction of travel (v_0 = ``standstill_speed``, b = ``standstill_blend``; a
  step at v_0 if b = 0) and w_F = clip(|F_w| / F_0, 0, 1) of the force demand
  (F_0 = ``standstill_force``), make the target from the previous angle δ_k−1:

      w_f = (1 − w_v)·w_F,   w = w_v + w_f,   d = wrap_π(ρ − δ_travel − α)
      β = δ_travel + α + (w_f / w)·d
      τ = δ_k−1 + w·wrap_π(β − δ_k−1)

  (interpolation along the shorter way modulo π; where force and travel are
  perpendicular the shorter way changes side, the one remaining switch). So a
  moving wheel follows its travel, a standing wheel turns towards its force
  demand (the direction the base is about to move in), a fading force leaves the
  wheel where it is instead of chasing the direction of a vanishing vector, and a
  base creeping through the threshold turns the wheel gradually instead of
  switching between two directions. A standing wheel with a force re-orients by
  at most π/2 (modulo π), spread over several steps by the steer-rate limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .allocation import Geometry
from .numeric import ops

__all__ = ['SteerTargets', 'hub_velocities', 'hub_accelerations', 'travel_direction_rate',
           'wrap_angle', 'wrap_half_turn', 'solve_slip_angle', 'slip_residual',
           'steer_targets', 'SteerSequence', 'steer_sequence', 'solve_slip', 'steer_target',
           'steer_step', 'steer_series', 'SLIP_TOLERANCE', 'TIE_MARGIN']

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
    cross = v[..., 0] * dv[..., 1] - v[..., 1] * dv[..., 0]
    return np.divide(cross, speed2, out=np.zeros(cross.shape), where=m & (speed2 > 0.0))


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
    ph = np.asarray(phi, dtype=np.float64)
    if ph.shape != f.shape:
        ph = np.broadcast_to(ph, f.shape)
    if np.any(f < 0.0):
        raise ValueError('slip equation: |F| must be >= 0')
    return np.asarray(solve_slip(f, ph, c_alpha, tolerance, max_iterations),
                      dtype=np.float64)


def solve_slip(f: Any, phi: Any, c_alpha: float, tolerance: float = SLIP_TOLERANCE,
               max_iterations: int = 60) -> Any:
    """The slip equation [8] for one wheel: the one solver (:func:`solve_slip_angle`).

    Safeguarded Newton iteration: the bracket [−|F|/c_α, |F|/c_α], the linearised
    root as the start, bisection where a Newton step leaves the bracket; it stops
    at the residual ``tolerance`` [N]. Floats (the motion control's step, every
    wheel) or arrays of one shape: each element iterates until its own residual is
    reached, and gives the float result bit for bit (:mod:`.numeric`).
    """
    m = ops(f, phi)
    sin, cos, where = m.sin, m.cos, m.where
    hi = f / c_alpha
    lo = -hi
    alpha = m.minimum(m.maximum(f * sin(phi) / (c_alpha + f * cos(phi)), lo), hi)
    active = True
    for _ in range(max_iterations):
        res = c_alpha * alpha - f * sin(phi - alpha)
        active = active & (abs(res) > tolerance)
        if not m.any(active):
            break
        hi = where(active & (res > 0.0), alpha, hi)
        lo = where(active & (res < 0.0), alpha, lo)
        new = alpha - res / (c_alpha + f * cos(phi - alpha))
        inside = (new >= lo) & (new <= hi)      # False for NaN
        alpha = where(active, where(inside, new, 0.5 * (lo + hi)), alpha)
    return alpha


def steer_target(hx: Any, hy: Any, fx: Any, fy: Any, c_alpha: float | None,
                 standstill_speed: float, standstill_force: float, standstill_blend: float
                 ) -> tuple[Any, Any, Any, Any, Any, Any]:
    """Target direction and weights of one wheel (module notes): the one implementation.

    Floats (the step) or arrays of one shape (a whole drive, :func:`steer_targets`,
    :func:`.control.plan_drive`), element by element the same (:mod:`.numeric`).

    Parameters
    ----------
    hx, hy : float or ndarray
        Hub velocity in `DS` [m/s].
    fx, fy : float or ndarray
        Force demand in `DS` [N].
    c_alpha : float or None
        Cornering stiffness [N/rad]; None: kinematic (α = 0).
    standstill_speed, standstill_force, standstill_blend : float
        v_0 [m/s], F_0 [N], b [m/s].

    Returns
    -------
    tuple
        (δ_travel [rad], ρ [rad], α [rad], w_v, w_F, moving).
    """
    m = ops(hx, hy, fx, fy)
    v0, f0, blend = standstill_speed, standstill_force, standstill_blend
    hub_speed = m.hypot(hx, hy)
    travel = m.atan2(hy, hx)
    fmag = m.hypot(fx, fy)
    rho = m.atan2(fy, fx)
    moving = hub_speed >= v0
    alpha = 0.0
    if c_alpha is not None and m.any(moving):
        phi = (rho - travel + math.pi) % (2.0 * math.pi) - math.pi
        alpha = m.on_rows(moving, lambda f, p: solve_slip(f, p, c_alpha), 0.0, fmag, phi)
    if blend > 0.0:
        w_t = m.minimum(m.maximum((hub_speed - v0) / blend, 0.0), 1.0)
    else:
        w_t = m.where(moving, 1.0, 0.0)
    if f0 > 0.0:
        w_f = m.minimum(m.maximum(fmag / f0, 0.0), 1.0)
    else:
        w_f = m.where(fmag > 0.0, 1.0, 0.0)
    return travel, rho, alpha, w_t, w_f, moving


def steer_step(p: float, roll_angle: float, rho: float, w_t: float, w_f: float,
               max_change: float) -> tuple[float, bool, float]:
    """The new steer angle from the previous ``p`` (module notes): the one implementation.

    A rolling wheel (w_t = 1) targets its travel plus slip ``roll_angle``; otherwise
    the target lies between the force direction ``rho`` and the travel, weighted,
    the shorter way modulo π (no weight at all: the wheel holds). The step is cut
    to ±``max_change``.

    Returns
    -------
    (float, bool, float)
        The new angle [rad], whether the rate limit cut the step, the step wanted
        before the cut [rad] (0 when holding).
    """
    if w_t >= 1.0:
        tgt = roll_angle
    else:
        w_f *= 1.0 - w_t
        w = w_t + w_f
        if w <= 0.0:
            return p, False, 0.0           # hold
        base = roll_angle + (w_f / w) * _half_turn(rho - roll_angle)
        tgt = p + w * _half_turn(base - p)
    wanted = st = _half_turn(tgt - p)
    limited = False
    if st > max_change:
        st = max_change
        limited = True
    elif st < -max_change:
        st = -max_change
        limited = True
    return p + st, limited, wanted


@dataclass(frozen=True, slots=True)
class SteerTargets:
    """What each wheel should point along, before the modulo-π sequence.

    Attributes
    ----------
    rolling_angle : ndarray, shape (..., 3)
        δ_travel + α [rad].
    force_angle : ndarray, shape (..., 3)
        ρ, direction of the force demand [rad].
    travel : ndarray, shape (..., 3)
        δ_travel [rad].
    slip_angle : ndarray, shape (..., 3)
        α [rad] (zero unless moving with the dynamic model).
    travel_weight : ndarray, shape (..., 3)
        w_v in [0, 1].
    force_weight : ndarray, shape (..., 3)
        w_F in [0, 1].
    moving : ndarray of bool, shape (..., 3)
        The hub is at least ``standstill_speed`` fast (slip is estimated).
    rolling : ndarray of bool, shape (..., 3)
        w_v = 1: the target is the direction of travel alone.
    """

    rolling_angle: FloatArray
    force_angle: FloatArray
    travel: FloatArray
    slip_angle: FloatArray
    travel_weight: FloatArray
    force_weight: FloatArray
    moving: BoolArray
    rolling: BoolArray


def steer_targets(hub_velocity: ArrayLike, forces: ArrayLike, c_alpha: float | None,
                  standstill_speed: float, standstill_force: float,
                  standstill_blend: float = 0.0) -> SteerTargets:
    """Target directions and weights of the kinematic (``c_alpha`` None) or dynamic model.

    Parameters
    ----------
    hub_velocity : array_like, shape (..., 3, 2)
        [m/s].
    forces : array_like, shape (..., 3, 2)
        Wheel force demands F_w,i in `DS` [N].
    c_alpha : float > 0 or None
        Cornering stiffness [N/rad]; None for the kinematic model (α = 0).
    standstill_speed : float > 0
        v_0 [m/s].
    standstill_force : float >= 0
        F_0 [N].
    standstill_blend : float >= 0
        b [m/s].

    Returns
    -------
    SteerTargets
    """
    v = np.asarray(hub_velocity, dtype=np.float64)
    f = np.asarray(forces, dtype=np.float64)
    shape = v.shape[:-1]
    travel, rho, alpha, w_v, w_f, moving = steer_target(
        v[..., 0], v[..., 1], f[..., 0], f[..., 1], c_alpha, standstill_speed,
        standstill_force, standstill_blend)
    alpha = np.broadcast_to(alpha, shape)
    return SteerTargets(rolling_angle=travel + alpha, force_angle=rho, travel=travel,
                        slip_angle=alpha, travel_weight=w_v,
                        force_weight=np.broadcast_to(w_f, shape),
                        moving=np.broadcast_to(moving, shape), rolling=w_v >= 1.0)


@dataclass(frozen=True, slots=True)
class SteerSequence:
    """Commanded steer angles of :func:`steer_sequence`.

    Attributes
    ----------
    angle : ndarray, shape (N, 3)
        Continuous (unwrapped) steer angles [rad].
    limited : ndarray of bool, shape (N, 3)
        The steer-rate limit cut the step.
    wanted : ndarray, shape (N, 3)
        The step asked for before the rate limit [rad].
    """

    angle: FloatArray
    limited: BoolArray
    wanted: FloatArray


def _half_turn(x: float) -> float:
    """Scalar :func:`wrap_half_turn`."""
    w = x - math.pi * round(x / math.pi)
    return w + math.pi if w <= -0.5 * math.pi + TIE_MARGIN else w


def steer_series(initial: float, roll: Sequence[float], rho: Sequence[float],
                 w_t: Sequence[float], w_f: Sequence[float], change: Sequence[float]
                 ) -> tuple[list[float], list[bool], list[float]]:
    """One wheel's steer commands over N steps: :func:`steer_step` in sequence.

    Parameters
    ----------
    initial : float
        The angle before the first step [rad].
    roll, rho, w_t, w_f, change : sequence of N float
        The arguments of :func:`steer_step` at each step (``change``: max_change).

    Returns
    -------
    (list, list, list)
        Angles [rad], whether the rate limit cut the step, |step wanted| [rad].
    """
    p = initial
    angles, limited, wanted = [], [], []
    for k in range(len(roll)):
        p, cut, step = steer_step(p, roll[k], rho[k], w_t[k], w_f[k], change[k])
        angles.append(p)
        limited.append(cut)
        wanted.append(step)
    return angles, limited, wanted


def _sequence_loop(targets: SteerTargets, lo: int, hi: int, prev: list[float],
                   limit: FloatArray, out: FloatArray, limited: BoolArray, wanted: FloatArray
                   ) -> list[float]:
    """Rows lo..hi of :func:`steer_sequence`, step by step; returns the last angles."""
    lim = limit[lo:hi].tolist()
    columns = [np.asarray(x)[lo:hi].T.tolist() for x in (
        targets.rolling_angle, targets.force_angle, targets.travel_weight,
        targets.force_weight)]
    for i in range(3):
        angles, cut, step = steer_series(prev[i], *(c[i] for c in columns), lim)
        out[lo:hi, i], limited[lo:hi, i], wanted[lo:hi, i] = angles, cut, step
        prev[i] = angles[-1]
    return prev


def steer_sequence(targets: SteerTargets, initial: ArrayLike, max_change: ArrayLike,
                   vectorise: bool = True) -> SteerSequence:
    """Continuous steer commands of N steps from their targets (module notes).

    δ_k = δ_k−1 + clip(wrap_π(τ_k − δ_k−1), ±max_change_k), where τ_k is the target
    made from δ_k−1, the force and the travel directions with the targets' weights.
    Rows where every wheel rolls (w_v = 1) do not depend on the previous angle: a
    run of such rows whose steps all stay within the rate limit is computed
    vectorised (a cumulative sum of modulo-π increments from the angle before the
    run); every other row step by step. Both give the same angles (tested).

    Parameters
    ----------
    targets : SteerTargets
        Shape (N, 3) arrays.
    initial : array_like, shape (3,)
        Steer angles before the first step [rad].
    max_change : array_like, shape (N,) or scalar
        steer_rate_max·dt of each step [rad].
    vectorise : bool
        Allow the vectorised runs (False: always step by step, for tests).

    Returns
    -------
    SteerSequence
    """
    roll = np.asarray(targets.rolling_angle, dtype=np.float64)
    n = roll.shape[0]
    init = np.asarray(initial, dtype=np.float64)
    limit = np.ascontiguousarray(np.broadcast_to(np.asarray(max_change, dtype=np.float64),
                                                 (n,)))
    out = np.empty((n, 3))
    limited = np.zeros((n, 3), dtype=bool)
    wanted = np.zeros((n, 3))
    if not vectorise:
        _sequence_loop(targets, 0, n, init.tolist(), limit, out, limited, wanted)
        return SteerSequence(angle=out, limited=limited, wanted=wanted)
    rows = np.all(np.asarray(targets.rolling), axis=1)
    edges = np.flatnonzero(np.diff(rows.astype(np.int8))) + 1
    starts = np.concatenate([[0], edges]).astype(int).tolist()
    ends = np.concatenate([edges, [n]]).astype(int).tolist()
    prev = init.tolist()
    for lo, hi in zip(starts, ends, strict=True):
        if hi <= lo:
            continue
        if rows[lo]:
            base = np.array(prev)
            steps = wrap_half_turn(np.diff(np.concatenate([base[None, :], roll[lo:hi]]),
                                           axis=0))
            if not np.any(np.abs(steps) > limit[lo:hi, None]):
                out[lo:hi] = base + np.cumsum(steps, axis=0)
                wanted[lo:hi] = steps
                prev = out[hi - 1].tolist()
                continue
        prev = _sequence_loop(targets, lo, hi, prev, limit, out, limited, wanted)
    return SteerSequence(angle=out, limited=limited, wanted=wanted)
