"""The motion control: from the CG demand to wheel torques and steer angles (method.md §3).

- :class:`MotionController`: the step object of the node. Each step takes the
  MCA's reference (a_x, a_y, ψ̈ in `DS`) and the measured state, and returns a
  :class:`MotionResult` (steer angles, steer-rate and wheel-speed feed-forward,
  wheel torques, loads, friction demand, slip angles, limit flags).
- :func:`plan_drive`: the same computation for a whole drive at once (the same
  functions on arrays),
  for the offline requirement analysis, where the base follows its demand exactly
  (desired state = measured state, no acceleration error).
- :func:`limit_messages`: the diagnostic sentence for every active limit.

Desired state (method.md §3 e). The reference accelerations are integrated, in
the earth frame `E`, to the desired velocity and yaw rate of the base; every step
they are pulled towards the measured state by a first-order lag with time
constant ``desired_state_time_constant`` (τ): x_d += (1 − exp(−dt/τ))·(x − x_d).
The steer angles come from this desired state. It starts from the measured state,
and restarts from it after a gap longer than ``max_step``.

PI loop (method.md §3 g, closed-loop set-ups). e = (a_x, a_y, ψ̈)_ref − measured;
I += KI·e·dt; demand = ref + KP·e + I. Anti-windup: (1) conditional integration:
while the previous demand was cut by a limit (friction, wheel lift, torque), a
component does not integrate in the direction that would push the demand further
into the limit; (2) clamping: |I_j| <= ``pi_integrator_limit_*``. The measured
yaw acceleration comes from the measured yaw rate through
:class:`YawAccelEstimator`.

Torques (method.md §3 f, [9]). T_i = r_w·F_w,i·e(δ_i), the force demand projected
on the commanded wheel axis e(δ_i) = (cos δ_i, sin δ_i); with the dynamic model
δ_i = δ_travel + α_i and this is r_w·|F|·cos(ρ − δ_travel − α). A wheel rolling
backwards (axis flipped by π) gets the negated torque this way. If any |T_i|
exceeds ``wheel_torque_max``, all three torques are scaled by one factor (their
ratios kept) and the flag is raised.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import enum
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from wmds_common.core.vehicle import VehicleParams

from .allocation import allocate_one, forces_one, Geometry, loads_one
from .config import MotionControlConfig, Setup
from .numeric import ops
from .steering import steer_series, steer_step, steer_target

__all__ = ['Level', 'LimitFlags', 'LimitMessage', 'MeasuredState', 'MotionResult',
           'MotionController', 'YawAccelEstimator', 'DrivePlan', 'plan_drive',
           'limit_messages', 'LIMIT_KEYS']

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class Level(enum.IntEnum):
    """Severity of a limit (the values of the /diagnostics levels WARN and ERROR)."""

    WARN = 1
    ERROR = 2


@dataclass(frozen=True, slots=True)
class LimitFlags:
    """Which limits acted in one step, with the values that broke them.

    Attributes
    ----------
    wheel_lift : bool
        The demand would have lifted a wheel (ERROR); it was limited.
    friction_limited : bool
        The demand was scaled to keep every friction demand <= μ_max (WARN).
    torque_limited : bool
        The torques were scaled to ``wheel_torque_max`` (WARN).
    steer_rate_limited : bool
        A steer angle was cut by ``steer_rate_max`` (WARN).
    integrator_clamped : bool
        A PI integrator sits at its clamp (WARN).
    demand_scale : float
        Factor applied to the demand (a_x, a_y, ψ̈) [-].
    min_load_demand : float
        Lowest wheel load of the unlimited demand [N].
    friction_demand : float
        Highest friction demand of the unlimited demand [-].
    torque_demand : float
        Largest |T_i| before the torque limit [N m].
    steer_rate_demand : float
        Largest steer rate asked for before the rate limit [rad/s].
    """

    wheel_lift: bool = False
    friction_limited: bool = False
    torque_limited: bool = False
    steer_rate_limited: bool = False
    integrator_clamped: bool = False
    demand_scale: float = 1.0
    min_load_demand: float = math.nan
    friction_demand: float = 0.0
    torque_demand: float = 0.0
    steer_rate_demand: float = 0.0

    @property
    def active(self) -> bool:
        """True when any limit acted."""
        return (self.wheel_lift or self.friction_limited or self.torque_limited
                or self.steer_rate_limited or self.integrator_clamped)


@dataclass(frozen=True, slots=True)
class LimitMessage:
    """One active limit for /diagnostics: condition key, level and the sentence."""

    key: str
    level: Level
    text: str


#: Condition keys of :func:`limit_messages`, for a node that clears them.
LIMIT_KEYS = ('wheel_lift', 'friction_limit', 'torque_limit', 'steer_rate_limit',
              'integrator_clamp')


def limit_messages(flags: LimitFlags, vehicle: VehicleParams, config: MotionControlConfig
                   ) -> list[LimitMessage]:
    """Sentences naming the quantity, its value with unit and the rule, per active limit."""
    out: list[LimitMessage] = []
    if flags.wheel_lift:
        out.append(LimitMessage('wheel_lift', Level.ERROR, (
            f'wheel load {flags.min_load_demand:.0f} N <= 0: the demand would lift a wheel '
            f'(rollover); demand scaled by {flags.demand_scale:.3f}')))
    if flags.friction_limited and not flags.wheel_lift:
        out.append(LimitMessage('friction_limit', Level.WARN, (
            f'friction demand {flags.friction_demand:.3f} > mu_max = {vehicle.mu_max:g}: '
            f'demand scaled by {flags.demand_scale:.3f}, direction kept')))
    if flags.torque_limited:
        out.append(LimitMessage('torque_limit', Level.WARN, (
            f'wheel torque {flags.torque_demand:.0f} N m > wheel_torque_max = '
            f'{vehicle.wheel_torque_max:g} N m: the three torques scaled to the limit')))
    if flags.steer_rate_limited:
        out.append(LimitMessage('steer_rate_limit', Level.WARN, (
            f'steer rate {flags.steer_rate_demand:.1f} rad/s > steer_rate_max = '
            f'{config.steer_rate_max:g} rad/s: steer command rate-limited')))
    if flags.integrator_clamped:
        out.append(LimitMessage('integrator_clamp', Level.WARN, (
            'PI integrator at its clamp (pi_integrator_limit_translation = '
            f'{config.integrator_limit[0]:g} m/s², pi_integrator_limit_yaw = '
            f'{config.integrator_limit[2]:g} rad/s²): the acceleration error persists')))
    return out


@dataclass(frozen=True, slots=True)
class MeasuredState:
    """The measured base state used by one step.

    Attributes
    ----------
    velocity_x, velocity_y : float
        Velocity of the CG in `DS` [m/s].
    yaw_rate : float
        ψ̇ [rad/s].
    yaw : float
        ψ in `E` [rad].
    accel_x, accel_y : float
        Measured acceleration in `DS` [m/s²] (closed loop).
    yaw_accel : float
        Measured (estimated) yaw acceleration [rad/s²] (closed loop).
    """

    velocity_x: float = 0.0
    velocity_y: float = 0.0
    yaw_rate: float = 0.0
    yaw: float = 0.0
    accel_x: float = 0.0
    accel_y: float = 0.0
    yaw_accel: float = 0.0

    def finite(self) -> bool:
        """True when every field is a finite number."""
        values = (self.velocity_x, self.velocity_y, self.yaw_rate, self.yaw, self.accel_x,
                  self.accel_y, self.yaw_accel)
        return all(math.isfinite(x) for x in values)


@dataclass(frozen=True, slots=True)
class MotionResult:
    """Output of one :meth:`MotionController.step`; arrays have one entry per wheel.

    Attributes
    ----------
    steer_angle : ndarray, shape (3,)
        Commanded continuous steer angles δ_i [rad].
    steer_rate : ndarray, shape (3,)
        Steer-rate feed-forward [rad/s].
    wheel_torque : ndarray, shape (3,)
        Traction torques T_i [N m].
    wheel_speed : ndarray, shape (3,)
        Wheel-speed feed-forward ω_i = v_long,i / r_w [rad/s].
    wheel_load : ndarray, shape (3,)
        F_z,i [N].
    friction : ndarray, shape (3,)
        μ_i [-].
    slip_angle : ndarray, shape (3,)
        α_i [rad].
    wheel_force : ndarray, shape (3, 2)
        F_w,i in `DS` [N].
    demand : ndarray, shape (3,)
        (a_x, a_y, ψ̈) distributed after the PI and the limits [m/s², rad/s²].
    correction : ndarray, shape (3,)
        PI output KP·e + I [m/s², rad/s²].
    error : ndarray, shape (3,)
        Reference minus measured acceleration [m/s², rad/s²] (zero in open loop).
    desired_velocity : ndarray, shape (2,)
        Desired velocity in `DS` [m/s].
    desired_yaw_rate : float
        [rad/s].
    backward : ndarray of bool, shape (3,)
        The wheel rolls backwards (its axis points against its travel).
    flags : LimitFlags
    """

    steer_angle: FloatArray
    steer_rate: FloatArray
    wheel_torque: FloatArray
    wheel_speed: FloatArray
    wheel_load: FloatArray
    friction: FloatArray
    slip_angle: FloatArray
    wheel_force: FloatArray
    demand: FloatArray
    correction: FloatArray
    error: FloatArray
    desired_velocity: FloatArray
    desired_yaw_rate: float
    backward: BoolArray
    flags: LimitFlags


class YawAccelEstimator:
    """Yaw acceleration from the measured yaw rate: a filtered differentiator.

    ψ̈_raw = (ψ̇_k − ψ̇_k−1)/dt, then a first-order low-pass with time constant τ,
    discretised exactly: y += (1 − exp(−dt/τ))·(ψ̈_raw − y) (τ = 0: no filter).
    Its delay is about τ + dt/2. Samples with a non-increasing time are ignored;
    after a gap longer than ``max_gap`` it restarts (output 0).

    Parameters
    ----------
    time_constant : float >= 0
        τ [s].
    max_gap : float > 0
        [s].
    """

    def __init__(self, time_constant: float, max_gap: float = 0.1) -> None:
        self.time_constant = time_constant
        self.max_gap = max_gap
        self._t: float | None = None
        self._rate = 0.0
        self.value = 0.0

    def reset(self) -> None:
        """Forget the history."""
        self._t = None
        self.value = 0.0

    def update(self, t: float, yaw_rate: float) -> float:
        """Add the sample (t [s], ψ̇ [rad/s]); return the estimate [rad/s²]."""
        if self._t is None or t - self._t > self.max_gap:
            self._t, self._rate, self.value = t, yaw_rate, 0.0
            return self.value
        dt = t - self._t
        if dt <= 0.0:
            return self.value
        raw = (yaw_rate - self._rate) / dt
        k = 1.0 if self.time_constant <= 0.0 else -math.expm1(-dt / self.time_constant)
        self.value += k * (raw - self.value)
        self._t, self._rate = t, yaw_rate
        return self.value


@dataclass(slots=True)
class _Distribution:
    """What :meth:`MotionController._distribute` found for one demand (per wheel: lists)."""

    lift: bool
    over: bool
    scale: float
    min_load: float
    mu_demand: float
    scaled: tuple[float, float, float]
    loads: list[float]
    forces: list[tuple[float, float]]
    friction: list[float]
    steer: list[float]
    rate: list[float]
    torque: list[float]
    speed: list[float]
    slip: list[float]
    moving: list[bool]
    travel: list[float]
    limited: list[bool]
    wanted: list[float]
    hub: list[tuple[float, float]]
    torque_demand: float
    torque_limited: bool


def _rotate(x: float, y: float, angle: float) -> tuple[float, float]:
    c, s = math.cos(angle), math.sin(angle)
    return c * x - s * y, s * x + c * y


class MotionController:
    """The step object of the motion control (method.md §3); see the module notes.

    The step calls the stage functions with floats (three wheels, no numpy per
    operation); :func:`plan_drive` calls the same functions with arrays
    (:mod:`.numeric`). test_golden.py holds the step to the results of the original
    numpy step.

    Parameters
    ----------
    vehicle : VehicleParams
        Geometry, mass, inertias and limits.
    config : MotionControlConfig
        Set-up, tire model, PI and limits.
    initial_steer : array_like, shape (3,)
        Steer angles the wheels stand at [rad].
    """

    def __init__(self, vehicle: VehicleParams, config: MotionControlConfig,
                 initial_steer: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self.vehicle = vehicle
        self.geometry = Geometry.from_vehicle(vehicle)
        g = self.geometry
        self._pos = g.points
        self._steer = [float(x) for x in np.asarray(initial_steer, dtype=np.float64)]
        self._alpha = [0.0, 0.0, 0.0]
        self._rolling = [False, False, False]
        self._integral = [0.0, 0.0, 0.0]
        self._last_demand = [0.0, 0.0, 0.0]
        self._last_limited = False
        self._t: float | None = None
        self._vd_e = [0.0, 0.0]
        self._rd = 0.0
        self._ref_e = (0.0, 0.0)
        self._ref_yaw = 0.0
        self.set_config(config)

    @property
    def setup(self) -> Setup:
        """The active set-up."""
        return self.config.setup

    @property
    def steer_angle(self) -> FloatArray:
        """The last commanded steer angles (a copy) [rad]."""
        return np.array(self._steer)

    @property
    def integral(self) -> FloatArray:
        """The PI integrators (a copy) [m/s², m/s², rad/s²]."""
        return np.array(self._integral)

    def set_config(self, config: MotionControlConfig) -> None:
        """Use another configuration from the next step on (the state is kept)."""
        self.config = config
        self._ki = tuple(float(x) for x in config.ki)
        self._kp = tuple(float(x) for x in config.kp)
        self._ilim = tuple(float(x) for x in config.integrator_limit)
        self._target_constants = _target_constants(config)
        if not config.setup.closed_loop:
            self.reset_integrators()

    def reset_integrators(self) -> None:
        """Zero the PI integrators (while stopped, after a set-up change)."""
        self._integral = [0.0, 0.0, 0.0]
        self._last_limited = False

    def reset(self) -> None:
        """Restart: integrators zero, desired state taken from the next measurement.

        The steer angles are kept: the wheels stay where they are.
        """
        self.reset_integrators()
        self._t = None
        self._rolling = [False, False, False]
        self._alpha = [0.0, 0.0, 0.0]

    def step(self, t: float, reference: Sequence[float] | FloatArray, state: MeasuredState
             ) -> MotionResult:
        """Compute the wheel tasks for one demand.

        The stages of method.md §3, each a method of its own: the desired state
        (:meth:`_desired_state`), the PI on the accelerations (:meth:`_pi`), the
        allocation (:meth:`_allocate`), then per wheel the steer target and the
        wheel task (:meth:`_wheel_task`), last the torque limit.

        Parameters
        ----------
        t : float
            Time of the demand [s] (the stamp of the input it was computed from).
        reference : sequence of 3 float or ndarray, shape (3,)
            (a_x, a_y, ψ̈) reference of the MCA in `DS` [m/s², m/s², rad/s²].
        state : MeasuredState
            The measured base state.

        Returns
        -------
        MotionResult

        Raises
        ------
        ValueError
            Non-finite input, or ``t`` earlier than the previous step's.
        """
        cfg = self.config
        isfinite = math.isfinite
        r0, r1, r2 = (float(x) for x in reference)
        if not (isfinite(r0) and isfinite(r1) and isfinite(r2) and state.finite()
                and isfinite(t)):
            raise ValueError('motion control input is not finite (NaN or inf in the '
                             'reference or the measured state)')
        if self._t is not None and t < self._t:
            raise ValueError(f'demand time {t:.6f} s is before the previous one '
                             f'{self._t:.6f} s')
        dt, vd0, vd1, rd = self._desired_state(t, r0, r1, r2, state)
        ref = (r0, r1, r2)
        error, correction, clamped = self._pi(dt, ref, state)
        demand = [ref[j] + correction[j] for j in range(3)]
        step_dt = dt if dt > 0.0 else cfg.max_step
        d = self._distribute(demand, ref, vd0, vd1, rd, dt, cfg.steer_rate_max * step_dt,
                             cfg.steer_rate_max)
        self._last_demand = demand
        self._last_limited = d.over or d.torque_limited
        backward = [d.moving[i] and math.cos(d.steer[i] - d.travel[i]) < 0.0
                    for i in range(3)]
        flags = LimitFlags(
            wheel_lift=d.lift, friction_limited=d.over, torque_limited=d.torque_limited,
            steer_rate_limited=any(d.limited), integrator_clamped=clamped,
            demand_scale=d.scale, min_load_demand=d.min_load,
            friction_demand=math.inf if d.lift else d.mu_demand,
            torque_demand=d.torque_demand, steer_rate_demand=max(0.0, *d.wanted) / step_dt)
        array = np.array
        return MotionResult(
            steer_angle=array(d.steer), steer_rate=array(d.rate), wheel_torque=array(d.torque),
            wheel_speed=array(d.speed), wheel_load=array(d.loads), friction=array(d.friction),
            slip_angle=array(d.slip), wheel_force=array(d.forces), demand=array(d.scaled),
            correction=array(correction), error=array(error), desired_velocity=array((vd0, vd1)),
            desired_yaw_rate=rd, backward=array(backward), flags=flags)

    def _distribute(self, demand: Sequence[float], ref: Sequence[float], vd0: float,
                    vd1: float, rd: float, dt: float, max_change: float, rate_bound: float
                    ) -> _Distribution:
        """Allocation, steer targets and sequence, wheel tasks, torque limit: one step.

        The one implementation of method.md §3 b-d, f after the desired state and the
        PI (:meth:`step` and :func:`plan_drive` both call it). It advances the steer
        state (angles, slip, rolling) to the new command.

        Parameters
        ----------
        demand : (a_x, a_y, ψ̈)
            Demand to distribute (reference plus PI correction).
        ref : (a_x, a_y, ψ̈)
            The reference, for the hubs' accelerations (steer-rate feed-forward).
        vd0, vd1, rd : float
            Desired velocity in `DS` [m/s] and yaw rate [rad/s].
        dt : float >= 0
            Time since the previous step [s] (0: the first, no rate from differences).
        max_change : float >= 0
            Largest steer change of this step [rad].
        rate_bound : float >= 0
            Bound of the steer-rate feed-forward [rad/s].
        """
        g = self.geometry
        one = allocate_one(demand[0], demand[1], demand[2], g, self.vehicle.mu_max,
                           self.config.min_wheel_load_fraction)
        sx, sy, sq = scaled = one.demand
        loads = loads_one(sx, sy, g)
        forces, friction = forces_one(sx, sy, sq, loads, g)
        a0, a1 = ref[0] + rd * vd1, ref[1] - rd * vd0  # hub_accelerations, common part
        wheels = [self._wheel_task(i, forces[i], vd0, vd1, rd, a0, a1, ref[2], dt, max_change,
                                   rate_bound) for i in range(3)]
        steer = [w[0] for w in wheels]
        torque, torque_demand, torque_limited = _torque_limit(
            [w[2] for w in wheels], self.vehicle.wheel_torque_max)
        slip = [w[4] for w in wheels]
        self._steer = steer
        self._alpha = slip
        self._rolling = [w[7] for w in wheels]
        return _Distribution(one.wheel_lift, one.friction_limited, one.scale,
                             one.min_load_demand, one.friction_demand_max, scaled, loads,
                             forces, friction, steer, [w[1] for w in wheels], torque,
                             [w[3] for w in wheels], slip, [w[5] for w in wheels],
                             [w[6] for w in wheels], [w[8] for w in wheels],
                             [w[9] for w in wheels], [w[10] for w in wheels], torque_demand,
                             torque_limited)

    def _desired_state(self, t: float, r0: float, r1: float, r2: float, state: MeasuredState
                       ) -> tuple[float, float, float, float]:
        """Advance the desired velocity and yaw rate to ``t``; return (dt, v_d in DS, r_d).

        The desired state integrates the previous reference (in `ES`) and is pulled
        towards the measurement with ``desired_state_time_constant``; the first
        step, and a gap longer than ``max_step``, take the measurement (and a gap
        zeroes the integrators). ``dt`` is 0 then.
        """
        cfg = self.config
        psi = state.yaw
        v_me = _rotate(state.velocity_x, state.velocity_y, psi)
        dt = 0.0 if self._t is None else t - self._t
        vd_e = self._vd_e
        if self._t is None or dt > cfg.max_step:
            vd_e[0], vd_e[1] = v_me
            self._rd = state.yaw_rate
            if self._t is not None:
                self.reset_integrators()
            dt = 0.0
        elif dt > 0.0:
            vd_e[0] += self._ref_e[0] * dt
            vd_e[1] += self._ref_e[1] * dt
            self._rd += self._ref_yaw * dt
            k = -math.expm1(-dt / cfg.desired_state_time_constant)
            vd_e[0] += k * (v_me[0] - vd_e[0])
            vd_e[1] += k * (v_me[1] - vd_e[1])
            self._rd += k * (state.yaw_rate - self._rd)
        self._t = t
        self._ref_e = _rotate(r0, r1, psi)
        self._ref_yaw = r2
        vd0, vd1 = _rotate(vd_e[0], vd_e[1], -psi)
        return dt, vd0, vd1, self._rd

    def _pi(self, dt: float, ref: tuple[float, float, float], state: MeasuredState
            ) -> tuple[list[float], list[float], bool]:
        """The PI on the accelerations: (error, correction, integrator clamped).

        Anti-windup: an integrator does not grow in the direction of the last
        demand while the last step was limited, and stays within its limit.
        Open loop: no error, no correction.
        """
        cfg = self.config
        r0, r1, r2 = ref
        clamped = False
        if cfg.setup.closed_loop:
            error = [r0 - state.accel_x, r1 - state.accel_y, r2 - state.yaw_accel]
            integral = self._integral
            if dt > 0.0:
                last = self._last_demand
                for j in range(3):
                    grow = self._ki[j] * error[j] * dt
                    if self._last_limited and grow * last[j] > 0.0:
                        grow = 0.0
                    value = integral[j] + grow
                    lim = self._ilim[j]
                    if abs(value) > lim:
                        clamped = True
                    integral[j] = min(max(value, -lim), lim)
            correction = [self._kp[j] * error[j] + integral[j] for j in range(3)]
        else:
            error = [0.0, 0.0, 0.0]
            correction = [0.0, 0.0, 0.0]
        return error, correction, clamped

    def _wheel_task(self, i: int, force: tuple[float, float], vd0: float, vd1: float,
                    rd: float, a0: float, a1: float, r2: float, dt: float, max_change: float,
                    srm: float) -> tuple[float, float, float, float, float, bool, float, bool,
                                         bool, float, tuple[float, float]]:
        """Steer target, steer rate and wheel task of wheel ``i`` (steering.steer_targets).

        ``srm`` bounds the steer-rate feed-forward [rad/s].

        Returns
        -------
        tuple
            (steer angle [rad], steer rate [rad/s], torque before the torque limit
            [N m], wheel speed [rad/s], slip angle [rad], moving, travel direction
            [rad], rolling, steer rate limited, the steer step wanted [rad], hub
            velocity [m/s]).
        """
        c_alpha, v0, f0, blend = self._target_constants
        px, py = self._pos[i]
        hx, hy = vd0 - rd * py, vd1 + rd * px
        fx, fy = force
        travel, rho, alpha, w_t, w_f, moving = steer_target(hx, hy, fx, fy, c_alpha, v0, f0,
                                                            blend)
        rolling = w_t >= 1.0
        p = self._steer[i]
        new, limited, step = steer_step(p, travel + alpha, rho, w_t, w_f, max_change)
        rate, torque, speed = _feed_forward(
            (px, py), (hx, hy), force, (a0, a1, r2), new, p, limited, alpha,
            self._alpha[i], rolling, self._rolling[i], dt, srm, self.vehicle.wheel_radius)
        return (new, rate, torque, speed, alpha, moving, travel, rolling, limited, abs(step),
                (hx, hy))


def _feed_forward(point: tuple[float, float], hub: tuple[Any, Any], force: tuple[Any, Any],
                  accel: tuple[Any, Any, Any], new: Any, previous: Any, limited: Any,
                  alpha: Any, previous_alpha: Any, rolling: Any, previous_rolling: Any,
                  dt: Any, rate_bound: Any, wheel_radius: float) -> tuple[Any, Any, Any]:
    """Steer-rate feed-forward, torque and wheel speed of one wheel (module notes).

    Floats (the step) or arrays of one shape (:func:`plan_drive`), element by element
    the same (:mod:`.numeric`).

    Parameters
    ----------
    point : (float, float)
        The wheel's contact point p_i in `DS` [m].
    hub : (hx, hy)
        Hub velocity in `DS` [m/s].
    force : (fx, fy)
        Force demand in `DS` [N].
    accel : (a0, a1, ψ̈)
        The hubs' common acceleration a − ψ̇ × v [m/s²] and the yaw demand [rad/s²].
    new, previous : float or ndarray
        The steer command and the one before [rad].
    limited : bool or ndarray
        The rate limit cut the step.
    alpha, previous_alpha : float or ndarray
        Slip angle now and at the previous step [rad].
    rolling, previous_rolling : bool or ndarray
        w_v = 1 now and at the previous step.
    dt : float or ndarray
        Time since the previous step [s] (0: the first, no rate from differences).
    rate_bound : float or ndarray
        Bound of the steer rate [rad/s].
    wheel_radius : float
        r_w [m].

    Returns
    -------
    tuple
        (steer rate [rad/s], torque before the torque limit [N m], wheel speed [rad/s]).
    """
    px, py = point
    hx, hy = hub
    fx, fy = force
    a0, a1, r2 = accel
    m = ops(hx, hy, new, dt)
    where = m.where
    # Steer rate: travel_direction_rate + Δα/dt, or the limited step's rate.
    qx = a0 - r2 * py
    qy = a1 + r2 * px
    speed2 = hx * hx + hy * hy   # a product rounds once; a float ** 2 goes through pow()
    rt = m.divide(hx * qy - hy * qx, speed2, rolling & (speed2 > 0.0), 0.0)
    positive = dt > 0.0
    step_dt = where(positive, dt, 1.0)
    rt = where(positive & rolling & previous_rolling, rt + (alpha - previous_alpha) / step_dt,
               rt)
    rt = where(positive & limited, (new - previous) / step_dt, rt)
    rt = m.minimum(m.maximum(rt, -rate_bound), rate_bound)
    c, s = m.cos(new), m.sin(new)
    return rt, wheel_radius * (fx * c + fy * s), (hx * c + hy * s) / wheel_radius


def _torque_limit(torque: list[Any], torque_max: float) -> tuple[list[Any], Any, Any]:
    """Scale the three torques by one factor to ``torque_max`` where one exceeds it.

    Returns
    -------
    tuple
        (the torques [N m], the largest |T_i| before the limit [N m], limited).
    """
    m = ops(*torque)
    demand = m.maximum(m.maximum(abs(torque[0]), abs(torque[1])), abs(torque[2]))
    limited = demand > torque_max
    factor = torque_max / m.where(limited, demand, torque_max)
    return [m.where(limited, x * factor, x) for x in torque], demand, limited


@dataclass(frozen=True, slots=True)
class DrivePlan:
    """Wheel tasks of a whole drive (:func:`plan_drive`); N samples, 3 wheels.

    Attributes
    ----------
    steer_angle, steer_rate, wheel_torque, wheel_speed : ndarray, shape (N, 3)
        As in :class:`MotionResult` [rad], [rad/s], [N m], [rad/s].
    wheel_load, friction, slip_angle : ndarray, shape (N, 3)
        [N], [-], [rad].
    wheel_force : ndarray, shape (N, 3, 2)
        [N].
    hub_velocity : ndarray, shape (N, 3, 2)
        [m/s].
    demand_scale : ndarray, shape (N,)
        [-].
    wheel_lift, friction_limited, torque_limited : ndarray of bool, shape (N,)
    steer_rate_limited : ndarray of bool, shape (N, 3)
    """

    steer_angle: FloatArray
    steer_rate: FloatArray
    wheel_torque: FloatArray
    wheel_speed: FloatArray
    wheel_load: FloatArray
    friction: FloatArray
    slip_angle: FloatArray
    wheel_force: FloatArray
    hub_velocity: FloatArray
    demand_scale: FloatArray
    wheel_lift: BoolArray
    friction_limited: BoolArray
    torque_limited: BoolArray
    steer_rate_limited: BoolArray


def plan_drive(reference: ArrayLike, velocity: ArrayLike, yaw_rate: ArrayLike, dt: float,
               vehicle: VehicleParams, config: MotionControlConfig,
               initial_steer: ArrayLike = (0.0, 0.0, 0.0),
               max_change: ArrayLike | None = None) -> DrivePlan:
    """Wheel tasks of a whole drive at once, the base following its demand exactly.

    The offline requirement analysis: the measured state is the ideal integration
    of the reference, so the desired state equals it and the acceleration errors
    are zero (open and closed loop give the same result). Each sample is
    :meth:`MotionController._distribute`, the controller's own step after its
    desired state and PI: one implementation (the result equals the controller
    stepped over the same samples, tested).

    Parameters
    ----------
    reference : array_like, shape (N, 3)
        (a_x, a_y, ψ̈) in `DS` [m/s², m/s², rad/s²].
    velocity : array_like, shape (N, 2)
        Base velocity in `DS` at each sample [m/s].
    yaw_rate : array_like, shape (N,)
        [rad/s].
    dt : float > 0
        Sample interval [s].
    vehicle : VehicleParams
    config : MotionControlConfig
    initial_steer : array_like, shape (3,)
        [rad].
    max_change : array_like, shape (N,), optional
        Largest steer change of each step [rad], a steer-rate limit per row (the
        requirement analysis lifts it where the manoeuvre, not the controller, sets
        the demand). Default: ``steer_rate_max·dt``, the first step
        ``steer_rate_max·max_step`` (the controller's limit).

    Returns
    -------
    DrivePlan
    """
    ref = np.asarray(reference, dtype=np.float64)
    v = np.asarray(velocity, dtype=np.float64)
    r = np.asarray(yaw_rate, dtype=np.float64)
    n = ref.shape[0]
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(r))):
        raise ValueError('base state is not finite')
    if not np.all(np.isfinite(ref)):
        raise ValueError('motion demand is not finite (NaN or inf in a_x, a_y or yaw_accel)')
    change, bound = _plan_steer_limits(n, dt, config, max_change)
    with np.errstate(all='ignore'):
        return _plan(ref, v, r, dt, vehicle, config, initial_steer, change, bound)


def _plan(ref: FloatArray, v: FloatArray, r: FloatArray, dt: float, vehicle: VehicleParams,
          config: MotionControlConfig, initial_steer: ArrayLike, change: list[float],
          bound: list[float]) -> DrivePlan:
    """:func:`plan_drive` on checked arrays: the step's stages, each on all samples."""
    n = ref.shape[0]
    g = Geometry.from_vehicle(vehicle)
    ax, ay, q = ref[:, 0], ref[:, 1], ref[:, 2]
    vx, vy = v[:, 0], v[:, 1]
    one = allocate_one(ax, ay, q, g, vehicle.mu_max, config.min_wheel_load_fraction)
    sx, sy, sq = (np.broadcast_to(x, (n,)) for x in one.demand)
    loads = loads_one(sx, sy, g)
    forces, friction = forces_one(sx, sy, sq, loads, g)
    accel = (ax + r * vy, ay - r * vx, q)
    steps = np.full(n, dt)
    steps[:1] = 0.0
    c_alpha, v0, f0, blend = _target_constants(config)
    wheels = []
    for i, (px, py) in enumerate(g.points):
        hub = (vx - r * py, vy + r * px)
        target = steer_target(*hub, *forces[i], c_alpha, v0, f0, blend)
        travel, rho, alpha, w_t, w_f, _ = (np.broadcast_to(x, (n,)) for x in target)
        rolling = w_t >= 1.0
        first = float(np.asarray(initial_steer, dtype=np.float64)[i])
        angles, cut, _ = steer_series(first, (travel + alpha).tolist(), rho.tolist(),
                                      w_t.tolist(), w_f.tolist(), change)
        new, limited = np.array(angles), np.array(cut, dtype=bool)
        previous = np.concatenate(([first], new[:-1]))
        rate, torque, speed = _feed_forward(
            (px, py), hub, forces[i], accel, new, previous, limited, alpha,
            np.concatenate(([0.0], alpha[:-1])), rolling,
            np.concatenate(([False], rolling[:-1])), steps, np.asarray(bound),
            vehicle.wheel_radius)
        wheels.append((new, rate, torque, speed, alpha, limited, hub))
    torque, _, torque_limited = _torque_limit([w[2] for w in wheels], vehicle.wheel_torque_max)

    def stack(j: int) -> FloatArray:
        return np.stack([w[j] for w in wheels], axis=1)

    return DrivePlan(
        steer_angle=stack(0), steer_rate=stack(1), wheel_torque=np.stack(torque, axis=1),
        wheel_speed=stack(3), wheel_load=np.stack(loads, axis=1),
        friction=np.stack(friction, axis=1), slip_angle=stack(4),
        wheel_force=np.stack([np.stack(f, axis=1) for f in forces], axis=1),
        hub_velocity=np.stack([np.stack(w[6], axis=1) for w in wheels], axis=1),
        demand_scale=np.array(np.broadcast_to(one.scale, (n,)), dtype=np.float64),
        wheel_lift=np.array(np.broadcast_to(one.wheel_lift, (n,)), dtype=bool),
        friction_limited=np.array(np.broadcast_to(one.friction_limited, (n,)), dtype=bool),
        torque_limited=np.array(np.broadcast_to(torque_limited, (n,)), dtype=bool),
        steer_rate_limited=stack(5).astype(bool))


def _target_constants(config: MotionControlConfig) -> tuple[float | None, float, float, float]:
    """c_α (None: kinematic), v_0, F_0 and b of :func:`.steering.steer_target`."""
    c_alpha = config.cornering_stiffness if config.setup.dynamic else None
    return c_alpha, config.standstill_speed, config.standstill_force, config.standstill_blend


def _plan_steer_limits(n: int, dt: float, config: MotionControlConfig,
                       max_change: ArrayLike | None) -> tuple[list[float], list[float]]:
    """Largest steer change [rad] and steer-rate bound [rad/s] of each step of a plan.

    Default: the controller's, ``steer_rate_max·dt`` and ``steer_rate_max`` (the first
    step ``steer_rate_max·max_step``); given changes set the bound to change/dt (the
    first to change/max_step).
    """
    srm = config.steer_rate_max
    if max_change is None:
        change = [srm * dt] * n
        if n:
            change[0] = srm * config.max_step
        return change, [srm] * n
    given = np.broadcast_to(np.asarray(max_change, dtype=np.float64), (n,))
    change = given.tolist()
    bound = (given / dt).tolist()
    if n and config.max_step > 0:
        bound[0] = change[0] / config.max_step
    return change, bound
