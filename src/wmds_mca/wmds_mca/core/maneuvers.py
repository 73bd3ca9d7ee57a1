"""Vehicle-input manoeuvres of method.md §7 as plain functions (no ROS, no clock).

The vehicle_input node plays these series on /vehicle/imu; ``wmds analyze`` runs
them offline through the MCA and the motion control. Every series is in the
vehicle frame `V` (ISO 8855: x forward, y left, yaw counter-clockwise).

API
---
``generate(name, rate_hz=200.0, seed=1) -> ManeuverSeries``
    Any manoeuvre by its name (:data:`MANEUVERS`, ``csv:PATH``, ``mcap:PATH``) on
    the uniform grid ``t_k = k / rate_hz``, ready to be played sample by sample.
``sample(series, t) -> (a_x, a_y, yaw_rate)``
    The input at any time ``t`` [s]: zero-order hold for generated series, linear
    interpolation for raw logs; zero before ``t = 0`` and after the end (the
    vehicle stands).
``resample(series, rate_hz) -> ManeuverSeries``
    A series on another uniform grid (cell averages of a held series, linear
    interpolation of a log).
``study_tuning(maneuver, scaling) -> (d, T) | None``
    The low-pass tuning the study used for this manoeuvre (method.md §2.1).
``t_junction(K)``, ``eight_track(speed)``, ``urban(seed)``, ``load_csv(path)``,
``load_mcap(path)``
    The individual generators and loaders.

Sampling of generated series
----------------------------
Sample ``k`` holds the *cell average* of the continuous signal over
``[t_k, t_k + dt)``. Integrals are therefore exact on the grid: a held series
reproduces the manoeuvre's speed and heading changes exactly at every sample time
whatever the rate (the T-junction turns by exactly 90°), and ideal steps that fall
between two samples are split in proportion. ``yaw_accel`` is the cell average of
the yaw acceleration, i.e. the difference of the continuous yaw rate at the cell
ends divided by ``dt`` (where the manoeuvre defines it; ``None`` for logs).

Manoeuvres
----------
``t_junction`` / ``t_junction_6``
    Exactly method.md §7 with K = 3 / 6 m/s²: at t = 0 the vehicle drives at
    50 km/h and brakes at K (ideal step) to v_c = sqrt(K R), R = 10 m; a 90° left
    turn at v_c with a_y = K (ideal step); the yaw rate ramps linearly over 60 ms
    at corner entry and exit, both ramps inside the turn, its plateau scaled so
    that the heading changes by exactly π/2; then it re-accelerates at K to
    50 km/h. K = 3: events at 2.804 s, 5.672 s, 8.476 s (the study quotes 2.80,
    5.66, 8.46 s: each phase rounded down to its 20 ms step); K = 6: end 4.076 s.
``eight_track`` / ``eight_track_slow``
    Two tangent circles of R = 25 m at 12.2 / 7.1 m/s (a_y = ±5.95 / ±2.02 m/s²).
    "Two loops" is read as two laps of the eight: left circle, right circle, left,
    right. The base must be at speed, so the series starts with a straight run-up
    from standstill at 2 m/s² and ends with a straight braking at 2 m/s² to
    standstill (events mark the circle part). Transients: every curvature change
    is an ideal step convolved with a Hann window, a smooth S-curve (continuous
    jerk) whose integral equals the step's, so each circle still turns by exactly
    2π. The sign change (±a_y) takes 1.0 s (mean lateral jerk Δa_y / 1 s =
    11.9 m/s³, peak twice that at 12.2 m/s), entry and exit of the circles 0.5 s,
    the run-up and braking onsets 0.5 s.
``urban``
    A synthetic, seeded one-hour drive of 21 km composed of the situations of
    method.md §7 in a random order: 5 simple T-junctions, 4 general T-junctions
    (60-120° turns), 3 side-road crossings, 4 major-road crossings (traffic
    lights), 5 curves, 4 lane splits (lane changes), 1 merge. (The listed counts
    sum to 26, the method's text says 25 situations; the counts are generated as
    listed.) Normal drivers' levels: acceleration 1-2 m/s², braking 1.5-2.9 m/s²,
    junction turns on R = 8-12 m at 2-2.9 m/s² lateral, curves on R = 40-150 m at
    1-2.5 m/s²; 12 % of these manoeuvres are brisker, between 0.3 g and 5.5 m/s²
    (normal drivers stay within ±0.3 g in 85-90 % of their driving and rarely
    exceed 6 m/s²). Jerk-limited onsets (Hann blends of 0.6-2 s), cruising at
    25-45 km/h with traffic speed changes (5.5-13.9 m/s), stops at junctions and
    lights, a small lane-keeping yaw noise while moving (about 0.08 m/s² rms).
    Standstills pad the drive to exactly 3600 s.
``csv:PATH``
    A log with a header naming the columns ``t, a_x, a_y, yaw_rate`` (any order,
    ``yaw_accel`` and other columns are allowed and ignored), time strictly
    increasing, every value finite, |a_x|, |a_y| <= 30 m/s², |yaw_rate| <= 3 rad/s
    (the MCA's plausibility limits). Blank lines and lines starting with ``#`` are
    skipped. Time is shifted to start at 0. Errors name the file and the line.
``mcap:PATH``
    The /vehicle/imu messages of a bag (an ``.mcap`` file, or a rosbag2 folder
    holding one), decoded with mcap_ros2; time from the header stamps (log time
    when a stamp is zero), shifted to start at 0; the same checks as for CSV,
    errors name the message.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
import math
import os
from pathlib import Path
import struct

import numpy as np
from wmds_common.core.params import ParamSpec

from .types import FloatArray

__all__ = [
    'MANEUVERS', 'STUDY_TUNINGS', 'VEHICLE_INPUT_SPECS', 'ACCEL_LIMIT', 'YAW_RATE_LIMIT',
    'Event', 'ManeuverError', 'ManeuverSeries', 'generate', 'sample', 'resample',
    'study_tuning', 'maneuver_problem', 't_junction', 'eight_track', 'urban', 'load_csv',
    'load_mcap', 'from_arrays',
]

#: The generated manoeuvres (interfaces.md); logs are ``csv:PATH`` and ``mcap:PATH``.
MANEUVERS = ('t_junction', 't_junction_6', 'eight_track', 'eight_track_slow', 'urban')

#: Plausibility limit on each horizontal acceleration component of the input [m/s²].
ACCEL_LIMIT = 30.0
#: Plausibility limit on the input yaw rate [rad/s].
YAW_RATE_LIMIT = 3.0

#: Approach and exit speed of the T-junction, 50 km/h [m/s].
T_JUNCTION_SPEED = 50.0 / 3.6
#: Turn radius of the T-junction [m].
T_JUNCTION_RADIUS = 10.0
#: Duration of the linear yaw-rate ramps at corner entry and exit [s].
T_JUNCTION_YAW_RAMP = 0.060

#: The study's low-pass tunings (method.md §2.1): (manoeuvre, scaling) → (d, T [s]).
STUDY_TUNINGS: dict[tuple[str, float], tuple[float, float]] = {
    ('t_junction', 1.0): (0.46, 1.73),
    ('t_junction_6', 1.0): (0.86, 2.45),
    ('urban', 1.0): (1.49, 1.6),
    ('urban', 0.7): (1.16, 1.33),
    ('urban', 0.5): (0.93, 1.14),
}

#: Parameters of the vehicle_input node.
VEHICLE_INPUT_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('maneuver', 'str',
              'manoeuvre: t_junction, t_junction_6, eight_track, eight_track_slow, urban, '
              'csv:PATH or mcap:PATH', default='t_junction', read_only=True),
    ParamSpec('rate', 'float', 'publication rate of /vehicle/imu [Hz]', default=200.0,
              lower=1.0, upper=2000.0, unit='Hz', read_only=True),
    ParamSpec('autostart', 'bool',
              'start once /vehicle/imu has a subscriber (false: wait for ~/start)',
              default=True, read_only=True),
    ParamSpec('seed', 'int', 'seed of the synthetic urban drive [-]', default=1, lower=0,
              upper=2 ** 31 - 1, read_only=True),
)


class ManeuverError(ValueError):
    """A manoeuvre name is unknown, or a log file cannot be used (the message says where)."""


@dataclass(frozen=True, slots=True)
class Event:
    """A labelled instant of a manoeuvre (corner entry, stop, situation start).

    Attributes
    ----------
    t : float
        Time from the start of the series [s].
    label : str
        What happens.
    """

    t: float
    label: str


@dataclass(frozen=True, slots=True)
class ManeuverSeries:
    """A time series of vehicle motion cues in `V`.

    Attributes
    ----------
    name : str
        The manoeuvre's name as given to :func:`generate`.
    t : ndarray, shape (n,)
        Sample times, ``t[0] = 0``, strictly increasing [s].
    a_x, a_y : ndarray, shape (n,)
        Longitudinal and lateral acceleration [m/s²].
    yaw_rate : ndarray, shape (n,)
        Yaw rate [rad/s].
    yaw_accel : ndarray, shape (n,), or None
        Yaw acceleration [rad/s²] where the manoeuvre defines it.
    end_time : float
        End of the manoeuvre [s]; after it the vehicle input is zero.
    rate_hz : float or None
        Sample rate of a uniform grid [Hz]; None for a raw log.
    interpolation : str
        ``'hold'`` (sample k holds on [t_k, t_k+1)) or ``'linear'`` (a log).
    events : tuple of Event
        Labelled instants (manoeuvre phases, situations).
    """

    name: str
    t: FloatArray
    a_x: FloatArray
    a_y: FloatArray
    yaw_rate: FloatArray
    yaw_accel: FloatArray | None
    end_time: float
    rate_hz: float | None = None
    interpolation: str = 'hold'
    events: tuple[Event, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        arrays = [self.t, self.a_x, self.a_y, self.yaw_rate]
        if self.yaw_accel is not None:
            arrays.append(self.yaw_accel)
        if any(a.shape != (n,) for a in arrays):
            raise ValueError(f'{self.name}: t, a_x, a_y, yaw_rate (and yaw_accel) must be '
                             f'1-D arrays of the same length')
        if n < 1 or self.t[0] != 0.0 or (n > 1 and not np.all(np.diff(self.t) > 0.0)):
            raise ValueError(f'{self.name}: t must start at 0 and increase strictly')
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise ValueError(f'{self.name}: every value must be finite')
        if self.interpolation not in ('hold', 'linear'):
            raise ValueError(f'{self.name}: interpolation must be hold or linear')
        if not self.end_time >= self.t[-1]:
            raise ValueError(f'{self.name}: end_time {self.end_time} s before the last sample')
        for a in arrays:
            a.flags.writeable = False

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    @property
    def dt(self) -> float | None:
        """Sample period of a uniform grid [s] (None for a raw log)."""
        return None if self.rate_hz is None else 1.0 / self.rate_hz

    @property
    def hold_end(self) -> float:
        """End of the last sample's cell [s]: ``t[-1] + dt`` (``end_time`` without a grid)."""
        if self.rate_hz is None or self.interpolation != 'hold':
            return self.end_time
        return float(self.t[-1]) + 1.0 / self.rate_hz

    @property
    def peak_accel(self) -> float:
        """Largest horizontal acceleration magnitude |a| of the series [m/s²]."""
        return float(np.max(np.hypot(self.a_x, self.a_y)))

    def event_time(self, label_start: str) -> float:
        """Time of the first event whose label starts with ``label_start`` [s].

        Raises
        ------
        KeyError
            No such event.
        """
        for ev in self.events:
            if ev.label.startswith(label_start):
                return ev.t
        raise KeyError(f'{self.name} has no event {label_start!r}')


def from_arrays(name: str, t: Sequence[float] | FloatArray, a_x: Sequence[float] | FloatArray,
                a_y: Sequence[float] | FloatArray, yaw_rate: Sequence[float] | FloatArray,
                interpolation: str = 'linear') -> ManeuverSeries:
    """Build a series from arrays (time shifted to start at 0), e.g. for tests and tools."""
    tt = np.asarray(t, dtype=np.float64)
    tt = tt - tt[0]
    return ManeuverSeries(name=name, t=tt, a_x=np.array(a_x, dtype=np.float64),
                          a_y=np.array(a_y, dtype=np.float64),
                          yaw_rate=np.array(yaw_rate, dtype=np.float64), yaw_accel=None,
                          end_time=float(tt[-1]), interpolation=interpolation)


# --------------------------------------------------------------------------------------
# Sampling


def sample(series: ManeuverSeries, t: float) -> tuple[float, float, float]:
    """Return the input (a_x [m/s²], a_y [m/s²], yaw_rate [rad/s]) at time ``t`` [s].

    Zero before the start and from the end on (the vehicle stands).

    Examples
    --------
    >>> s = t_junction(3.0, rate_hz=100.0)
    >>> round(sample(s, 1.0)[0], 9), sample(s, -1.0), sample(s, 100.0)
    (-3.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    """
    if series.interpolation == 'hold':
        if t < 0.0 or t >= series.hold_end:
            return 0.0, 0.0, 0.0
        i = int(np.searchsorted(series.t, t, side='right')) - 1
        return float(series.a_x[i]), float(series.a_y[i]), float(series.yaw_rate[i])
    if t < 0.0 or t > series.end_time:
        return 0.0, 0.0, 0.0
    return (float(np.interp(t, series.t, series.a_x)), float(np.interp(t, series.t, series.a_y)),
            float(np.interp(t, series.t, series.yaw_rate)))


def _uniform_grid(duration: float, rate_hz: float) -> FloatArray:
    """Sample times k / rate_hz covering [0, duration) (at least one sample)."""
    n = max(1, int(math.ceil(duration * rate_hz - 1e-9)))
    return np.arange(n, dtype=np.float64) / rate_hz


def resample(series: ManeuverSeries, rate_hz: float) -> ManeuverSeries:
    """Return ``series`` on the uniform grid of ``rate_hz`` [Hz], as a held series.

    A held series is cell-averaged onto the new grid (integrals stay exact); a log
    is linearly interpolated. The yaw acceleration of a held series is resampled
    the same way.
    """
    if not rate_hz > 0.0:
        raise ValueError(f'rate_hz = {rate_hz} Hz, must be > 0')
    if series.interpolation == 'hold':
        knots = np.append(series.t, series.hold_end)
        grid = _uniform_grid(series.hold_end, rate_hz)
        edges = np.append(grid, grid[-1] + 1.0 / rate_hz)

        def cells(values: FloatArray) -> FloatArray:
            integral = np.concatenate(([0.0], np.cumsum(values * np.diff(knots))))
            at = np.interp(edges, knots, integral)
            return np.diff(at) * rate_hz

        yaw_accel = None if series.yaw_accel is None else cells(series.yaw_accel)
        return ManeuverSeries(series.name, grid, cells(series.a_x), cells(series.a_y),
                              cells(series.yaw_rate), yaw_accel,
                              max(series.end_time, float(grid[-1])), rate_hz, 'hold',
                              series.events)
    n = int(math.floor(series.t[-1] * rate_hz + 1e-9)) + 1
    grid = np.arange(n, dtype=np.float64) / rate_hz
    return ManeuverSeries(series.name, grid, np.interp(grid, series.t, series.a_x),
                          np.interp(grid, series.t, series.a_y),
                          np.interp(grid, series.t, series.yaw_rate), None, n / rate_hz,
                          rate_hz, 'hold', series.events)


# --------------------------------------------------------------------------------------
# Smoothed steps: signals built from ideal steps, each convolved with a kernel, with
# exact values and integrals (so cell averages are exact).


@dataclass(frozen=True, slots=True)
class _Step:
    """A step of height ``dy`` at ``t`` [s], smoothed over ``width`` [s] by ``kernel``."""

    t: float
    dy: float
    width: float = 0.0
    kernel: str = 'hann'


def _cdf(u: FloatArray, w: float, kernel: str) -> FloatArray:
    """Smoothed unit step at u (inside the window |u| <= w/2)."""
    if kernel == 'box':
        return np.clip(u / w + 0.5, 0.0, 1.0)
    return u / w + 0.5 + np.sin(2.0 * math.pi * u / w) / (2.0 * math.pi)


def _cdf_integral(u: FloatArray, w: float, kernel: str) -> FloatArray:
    """Integral from -inf to u of the smoothed unit step (inside the window)."""
    if kernel == 'box':
        return (u + 0.5 * w) ** 2 / (2.0 * w)
    return (u * u / (2.0 * w) + 0.5 * u + w / 8.0
            - w * (1.0 + np.cos(2.0 * math.pi * u / w)) / (4.0 * math.pi ** 2))


class _StepSignal:
    """A sum of smoothed steps; value and integral at sorted times, in O(n + steps)."""

    def __init__(self, steps: Sequence[_Step] = ()) -> None:
        self.steps: list[_Step] = list(steps)

    def add(self, t: float, dy: float, width: float = 0.0, kernel: str = 'hann') -> None:
        if dy != 0.0:
            self.steps.append(_Step(t, dy, width, kernel))

    def _eval(self, t: FloatArray, integral: bool) -> FloatArray:
        out = np.zeros_like(t)
        d_slope = np.zeros(t.shape[0] + 1)
        d_const = np.zeros(t.shape[0] + 1)
        for s in self.steps:
            half = 0.5 * s.width
            i0 = int(np.searchsorted(t, s.t - half, side='left'))
            i1 = int(np.searchsorted(t, s.t + half, side='right')) if half > 0 else i0
            if half > 0 and i1 > i0:
                u = t[i0:i1] - s.t
                out[i0:i1] += s.dy * (_cdf_integral(u, s.width, s.kernel) if integral
                                      else _cdf(u, s.width, s.kernel))
            if integral:
                d_slope[i1] += s.dy
                d_const[i1] -= s.dy * s.t
            else:
                d_const[i1] += s.dy
        out += np.cumsum(d_slope)[:-1] * t + np.cumsum(d_const)[:-1]
        return out

    def value(self, t: FloatArray) -> FloatArray:
        """The signal at the (sorted) times ``t``."""
        return self._eval(t, integral=False)

    def integral(self, t: FloatArray) -> FloatArray:
        """Its integral from -inf to each of the (sorted) times ``t``."""
        return self._eval(t, integral=True)

    def cell_average(self, grid: FloatArray, dt: float) -> FloatArray:
        """Averages over [t_k, t_k + dt) of a uniform grid."""
        edges = np.append(grid, grid[-1] + dt)
        return np.diff(self.integral(edges)) / dt


def _series_from_steps(name: str, end_time: float, rate_hz: float, a_x: _StepSignal,
                       a_y: _StepSignal, yaw_rate: _StepSignal,
                       events: Sequence[Event]) -> ManeuverSeries:
    """Cell-average three step signals onto the grid of ``rate_hz``."""
    if not rate_hz > 0.0:
        raise ValueError(f'rate_hz = {rate_hz} Hz, must be > 0')
    dt = 1.0 / rate_hz
    grid = _uniform_grid(end_time, rate_hz)
    edges = np.append(grid, grid[-1] + dt)
    yaw_accel = np.diff(yaw_rate.value(edges)) / dt
    return ManeuverSeries(name, grid, a_x.cell_average(grid, dt), a_y.cell_average(grid, dt),
                          yaw_rate.cell_average(grid, dt), yaw_accel, end_time, rate_hz,
                          'hold', tuple(events))


# --------------------------------------------------------------------------------------
# T-junction


def t_junction(K: float = 3.0, rate_hz: float = 200.0, speed: float = T_JUNCTION_SPEED,
               radius: float = T_JUNCTION_RADIUS, yaw_ramp: float = T_JUNCTION_YAW_RAMP,
               name: str | None = None) -> ManeuverSeries:
    """The T-junction of method.md §7.

    Parameters
    ----------
    K : float > 0
        Braking, lateral and re-acceleration level [m/s²] (3, or 6 for the demanding
        variant).
    rate_hz : float > 0
        Sample rate [Hz].
    speed : float > 0
        Approach and exit speed [m/s] (50 km/h).
    radius : float > 0
        Turn radius R [m]; the corner speed is v_c = sqrt(K R).
    yaw_ramp : float >= 0
        Duration of the linear yaw-rate ramps at corner entry and exit [s].
    name : str or None
        Name of the series (default ``t_junction`` or ``t_junction_6``).

    Returns
    -------
    ManeuverSeries
        Events ``brake``, ``turn``, ``accelerate``, ``end``.

    Examples
    --------
    >>> s = t_junction(3.0)
    >>> [round(e.t, 2) for e in s.events]
    [0.0, 2.8, 5.67, 8.48]
    >>> round(float(s.yaw_rate.sum() / s.rate_hz), 12) == round(math.pi / 2, 12)
    True
    """
    if not K > 0.0 or not radius > 0.0 or not speed > 0.0:
        raise ValueError('K, radius and speed must be > 0')
    v_c = math.sqrt(K * radius)
    if v_c >= speed:
        raise ValueError(f'corner speed sqrt(K R) = {v_c:.2f} m/s must be below {speed} m/s')
    t1 = (speed - v_c) / K
    turn = 0.5 * math.pi * radius / v_c
    if not 0.0 <= 2.0 * yaw_ramp < turn:
        raise ValueError(f'yaw_ramp = {yaw_ramp} s must be shorter than half the turn')
    t2 = t1 + turn
    t3 = t2 + (speed - v_c) / K
    a_x, a_y, yaw = _StepSignal(), _StepSignal(), _StepSignal()
    a_x.add(0.0, -K)
    a_x.add(t1, K)
    a_x.add(t2, K)
    a_x.add(t3, -K)
    a_y.add(t1, K)
    a_y.add(t2, -K)
    plateau = 0.5 * math.pi / (turn - yaw_ramp)
    yaw.add(t1 + 0.5 * yaw_ramp, plateau, yaw_ramp, 'box')
    yaw.add(t2 - 0.5 * yaw_ramp, -plateau, yaw_ramp, 'box')
    events = (Event(0.0, f'brake at {K:g} m/s² from {speed * 3.6:.0f} km/h'),
              Event(t1, f'turn left 90° on R = {radius:g} m at {v_c:.2f} m/s'),
              Event(t2, f'accelerate at {K:g} m/s²'),
              Event(t3, 'end'))
    default = 't_junction' if K == 3.0 else 't_junction_6' if K == 6.0 else f't_junction_K{K:g}'
    return _series_from_steps(name or default, t3, rate_hz, a_x, a_y, yaw, events)


# --------------------------------------------------------------------------------------
# 8-track


def eight_track(speed: float = 12.2, rate_hz: float = 200.0, radius: float = 25.0,
                laps: int = 2, sign_change: float = 1.0, entry: float = 0.5,
                run_up_accel: float = 2.0, name: str | None = None) -> ManeuverSeries:
    """Two tangent circles driven at constant speed (method.md §7), with run-up and stop.

    Parameters
    ----------
    speed : float > 0
        Speed on the circles [m/s] (12.2, or 7.1 for the slow variant).
    rate_hz : float > 0
        Sample rate [Hz].
    radius : float > 0
        Circle radius [m].
    laps : int >= 1
        Laps of the eight (each: left circle, then right circle).
    sign_change : float > 0
        Duration of the Hann-smoothed change from +a_y to -a_y and back [s].
    entry : float > 0
        Duration of the smoothed entry into and exit from the circles, and of the
        onsets of the run-up and braking [s].
    run_up_accel : float > 0
        Acceleration of the straight run-up and deceleration of the final stop [m/s²].
    name : str or None
        Name of the series.

    Returns
    -------
    ManeuverSeries
        Events ``run-up``, ``enter left circle``, ``change to right circle`` ...,
        ``exit``, ``brake``, ``end``.
    """
    if laps < 1 or not speed > 0.0 or not radius > 0.0:
        raise ValueError('laps >= 1, speed > 0 and radius > 0 required')
    a_x, a_y, yaw = _StepSignal(), _StepSignal(), _StepSignal()
    t_acc = speed / run_up_accel
    a_x.add(0.5 * entry, run_up_accel, entry)
    a_x.add(0.5 * entry + t_acc, -run_up_accel, entry)
    events = [Event(0.0, f'run-up at {run_up_accel:g} m/s² to {speed:g} m/s')]
    t = entry + t_acc + 1.0 + 0.5 * entry          # 1 s straight at speed, then the circles
    period = 2.0 * math.pi * radius / speed
    kappa = 1.0 / radius
    side = 1.0
    events.append(Event(t, 'enter left circle'))
    a_y.add(t, speed ** 2 * kappa, entry)
    yaw.add(t, speed * kappa, entry)
    for _ in range(2 * laps - 1):
        t += period
        side = -side
        events.append(Event(t, 'change to ' + ('left' if side > 0 else 'right') + ' circle'))
        a_y.add(t, 2.0 * side * speed ** 2 * kappa, sign_change)
        yaw.add(t, 2.0 * side * speed * kappa, sign_change)
    t += period
    events.append(Event(t, 'exit'))
    a_y.add(t, -side * speed ** 2 * kappa, entry)
    yaw.add(t, -side * speed * kappa, entry)
    t += 0.5 * entry + 1.0
    events.append(Event(t, f'brake at {run_up_accel:g} m/s²'))
    a_x.add(t + 0.5 * entry, -run_up_accel, entry)
    a_x.add(t + 0.5 * entry + t_acc, run_up_accel, entry)
    t_end = t + entry + t_acc
    events.append(Event(t_end, 'end'))
    default = 'eight_track' if speed == 12.2 else 'eight_track_slow' if speed == 7.1 else \
        f'eight_track_{speed:g}'
    return _series_from_steps(name or default, t_end, rate_hz, a_x, a_y, yaw, events)


# --------------------------------------------------------------------------------------
# Urban drive


#: Situations of the urban circuit (method.md §7) and how many of each.
URBAN_SITUATIONS: tuple[tuple[str, int], ...] = (
    ('simple T-junction', 5), ('general T-junction', 4), ('side-road crossing', 3),
    ('major-road crossing', 4), ('curve', 5), ('lane split', 4), ('merge', 1),
)
URBAN_DURATION = 3600.0
URBAN_DISTANCE = 21000.0
#: Share of the urban manoeuvres driven above 0.3 g, and their largest level [m/s²].
URBAN_BRISK_SHARE = 0.12
URBAN_PEAK_MAX = 5.5


class _Drive:
    """Builds an urban drive as smoothed steps of a_x and yaw rate, phase by phase.

    ``extra_waits`` lengthens the k-th standstill by ``extra_waits[k]`` seconds
    without drawing random numbers, so a second build with the same seed pads the
    drive to its nominal duration.
    """

    def __init__(self, rng: np.random.Generator, extra_waits: Sequence[float] = ()) -> None:
        self.rng = rng
        self.t = 0.0
        self.v = 0.0
        self.a_x = _StepSignal()
        self.yaw = _StepSignal()
        self.lane_changes: list[tuple[float, float, float]] = []  # t0, duration, width
        self.events: list[Event] = []
        self.n_stops = 0
        self._extra = [float(x) for x in extra_waits]

    def uniform(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def level(self, lo: float, hi: float) -> float:
        """A driver's acceleration level [m/s²]: mostly in [lo, hi], brisk now and then.

        With probability :data:`URBAN_BRISK_SHARE` the level lies between 0.3 g and
        :data:`URBAN_PEAK_MAX` (normal drivers exceed 0.3 g in 10-15 % of their
        manoeuvres and rarely 6 m/s²).
        """
        if self.rng.random() < URBAN_BRISK_SHARE:
            return self.uniform(0.3 * 9.80665, URBAN_PEAK_MAX)
        return self.uniform(lo, hi)

    def event(self, label: str) -> None:
        self.events.append(Event(self.t, label))

    def speed_to(self, v1: float, accel: float, onset: float | None = None) -> None:
        """Change speed to v1 [m/s] at |accel| [m/s²] with Hann onsets [s]."""
        dv = v1 - self.v
        if abs(dv) < 1e-9:
            return
        a = math.copysign(abs(accel), dv)
        plateau = abs(dv) / abs(accel)
        w = onset if onset is not None else self.uniform(0.6, 1.2)
        w = min(w, plateau)
        self.a_x.add(self.t + 0.5 * w, a, w)
        self.a_x.add(self.t + 0.5 * w + plateau, -a, w)
        self.t += plateau + w
        self.v = v1

    def hold(self, duration: float) -> None:
        """Constant speed (or standstill, padded by its extra wait) for ``duration`` [s]."""
        if self.v == 0.0:
            if self.n_stops < len(self._extra):
                duration += self._extra[self.n_stops]
            self.n_stops += 1
        self.t += duration

    def stop(self, decel: float, wait: float) -> None:
        self.speed_to(0.0, decel)
        self.hold(wait)

    def turn(self, angle: float, radius: float) -> None:
        """Turn by ``angle`` [rad] (> 0 left) on ``radius`` [m] at the current speed."""
        rate = math.copysign(self.v / radius, angle)
        plateau = abs(angle) / abs(rate)
        w = min(self.uniform(1.0, 2.0), plateau)
        self.yaw.add(self.t + 0.5 * w, rate, w)
        self.yaw.add(self.t + 0.5 * w + plateau, -rate, w)
        self.t += plateau + w

    def lane_change(self, width: float, duration: float) -> None:
        """A lateral S of ``width`` [m] (> 0 to the left) over ``duration`` [s]."""
        self.lane_changes.append((self.t, duration, width))
        self.t += duration

    def cruise(self, distance: float, v_cruise: float) -> None:
        """Drive about ``distance`` [m] around ``v_cruise`` with traffic speed changes."""
        self.speed_to(v_cruise, self.uniform(1.0, 2.0))
        left = distance
        while left > 0.0:
            chunk = min(left, self.uniform(150.0, 400.0))
            self.hold(chunk / max(self.v, 1.0))
            left -= chunk
            if left > 0.0 and self.rng.random() < 0.5:
                v_new = float(np.clip(self.v + self.uniform(-2.5, 2.5), 5.5, 13.9))
                self.speed_to(v_new, self.uniform(0.5, 1.0))


def _junction_turn(drive: _Drive, angle: float, stop_prob: float, wait: tuple[float, float],
                   v_cruise: float) -> str:
    """Approach, maybe stop, turn on R = 8-12 m at 2-3.5 m/s² lateral, leave."""
    radius = drive.uniform(8.0, 12.0)
    v_turn = math.sqrt(drive.level(2.0, 2.9) * radius)
    stopped = drive.rng.random() < stop_prob
    if stopped:
        drive.stop(drive.level(1.5, 2.9), drive.uniform(*wait))
        drive.speed_to(v_turn, drive.level(1.0, 2.0))
    else:
        drive.speed_to(min(v_turn, drive.v), drive.level(1.5, 2.9))
    drive.turn(angle, radius)
    drive.speed_to(v_cruise, drive.level(1.0, 2.0))
    side = 'left' if angle > 0 else 'right'
    return (f'{"stop, " if stopped else ""}{side} turn {math.degrees(abs(angle)):.0f}° on '
            f'R = {radius:.1f} m at {v_turn:.1f} m/s')


def _situation(drive: _Drive, kind: str, v_cruise: float) -> str:
    """Drive one situation of the urban circuit; return its description."""
    rng = drive.rng
    left = rng.random() < 0.5
    sign = 1.0 if left else -1.0
    if kind == 'simple T-junction':
        return _junction_turn(drive, sign * 0.5 * math.pi, 0.5, (1.0, 8.0), v_cruise)
    if kind == 'general T-junction':
        angle = math.radians(drive.uniform(60.0, 120.0))
        return _junction_turn(drive, sign * angle, 0.5, (1.0, 10.0), v_cruise)
    if kind == 'side-road crossing':
        if rng.random() < 0.25:
            drive.stop(drive.uniform(1.5, 2.5), drive.uniform(1.0, 5.0))
            text = 'stop, straight on'
        else:
            drive.speed_to(min(drive.v, drive.uniform(5.5, 8.0)), drive.uniform(1.0, 2.0))
            drive.hold(drive.uniform(2.0, 4.0))
            text = 'slow down, straight on'
        drive.speed_to(v_cruise, drive.uniform(1.0, 2.0))
        return text
    if kind == 'major-road crossing':
        red = rng.random() < 0.6
        choice = str(rng.choice(['straight', 'left', 'right']))
        light = 'red light, ' if red else 'green light, '
        if choice == 'straight':
            if red:
                drive.stop(drive.level(1.5, 2.9), drive.uniform(10.0, 45.0))
            drive.speed_to(v_cruise, drive.level(1.2, 2.0))
            return light + 'straight on'
        angle = (0.5 if choice == 'left' else -0.5) * math.pi
        return light + _junction_turn(drive, angle, 1.0 if red else 0.0, (10.0, 45.0),
                                      v_cruise)
    if kind == 'curve':
        radius = drive.uniform(40.0, 150.0)
        v_curve = min(drive.v, math.sqrt(drive.level(1.0, 2.5) * radius))
        drive.speed_to(v_curve, drive.level(1.0, 2.0))
        angle = math.radians(drive.uniform(30.0, 90.0))
        drive.turn(sign * angle, radius)
        drive.speed_to(v_cruise, drive.uniform(1.0, 1.8))
        return (f'{"left" if left else "right"} curve {math.degrees(angle):.0f}° on '
                f'R = {radius:.0f} m at {v_curve:.1f} m/s')
    if kind == 'lane split':
        width = drive.uniform(3.0, 3.5)
        drive.lane_change(sign * width, drive.uniform(4.0, 6.0))
        return f'lane change {"left" if left else "right"} by {width:.1f} m'
    if kind == 'merge':
        drive.speed_to(drive.uniform(7.0, 8.5), drive.uniform(1.5, 2.5))
        drive.hold(drive.uniform(3.0, 6.0))
        drive.speed_to(13.9, drive.level(1.5, 2.5))
        drive.lane_change(-drive.uniform(3.0, 3.5), drive.uniform(4.0, 5.0))
        return 'accelerate to 50 km/h and change lane into the traffic'
    raise ValueError(kind)


def _build_urban(seed: int, extra_waits: Sequence[float] = ()) -> _Drive:
    """Draw and lay out the urban drive of ``seed`` (see :func:`urban`)."""
    rng = np.random.default_rng(seed)
    kinds = [kind for kind, count in URBAN_SITUATIONS for _ in range(count)]
    order = [kinds[i] for i in rng.permutation(len(kinds))]
    drive = _Drive(rng, extra_waits)
    drive.event('start')
    drive.hold(5.0)
    gaps = rng.dirichlet(np.full(len(order) + 1, 4.0))
    # the situations take roughly 120 m each; cruising between them covers the rest
    cruise_total = URBAN_DISTANCE - 120.0 * len(order)
    for i, kind in enumerate(order):
        v_cruise = drive.uniform(6.5, 12.0)
        drive.cruise(cruise_total * float(gaps[i]), v_cruise)
        t0 = drive.t
        text = _situation(drive, kind, v_cruise)
        drive.events.append(Event(t0, f'situation {i + 1}: {kind}: {text}'))
    drive.cruise(cruise_total * float(gaps[-1]), drive.uniform(6.5, 12.0))
    drive.event('final stop')
    drive.stop(drive.uniform(1.5, 2.5), 5.0)
    return drive


def urban(seed: int = 1, rate_hz: float = 200.0, name: str = 'urban') -> ManeuverSeries:
    """A synthetic, seeded one-hour urban drive (see the module docstring).

    Parameters
    ----------
    seed : int >= 0
        Seed of the random choices; the same seed gives the same drive at any rate.
    rate_hz : float > 0
        Sample rate [Hz].
    name : str
        Name of the series.

    Returns
    -------
    ManeuverSeries
        Lasting exactly 3600 s; one event per situation (``situation N: kind: ...``),
        plus ``start``, ``final stop`` and ``end``.
    """
    if not rate_hz > 0.0:
        raise ValueError(f'rate_hz = {rate_hz} Hz, must be > 0')
    first = _build_urban(seed)
    spare = URBAN_DURATION - first.t
    if spare < 0.0:
        raise ValueError(f'the urban drive of seed {seed} lasts {first.t:.0f} s > 3600 s')
    weights = np.random.default_rng([seed, 1]).dirichlet(np.full(first.n_stops, 2.0))
    drive = _build_urban(seed, [float(w) * spare for w in weights])
    dt = 1.0 / rate_hz
    grid = _uniform_grid(URBAN_DURATION, rate_hz)
    mid = grid + 0.5 * dt
    speed = np.maximum(drive.a_x.integral(mid), 0.0)
    moving = speed > 1e-6
    yaw = drive.yaw.value(mid)
    for t0, duration, width in drive.lane_changes:
        i0, i1 = np.searchsorted(mid, [t0, t0 + duration])
        tau = (mid[i0:i1] - t0) / duration
        lateral = 2.0 * math.pi * width / duration ** 2 * np.sin(2.0 * math.pi * tau)
        yaw[i0:i1] += lateral / np.maximum(speed[i0:i1], 1.0)
    # lane keeping: a small lateral noise (about 0.08 m/s² rms) while moving
    noise_rng = np.random.default_rng([seed, 2])
    lateral_noise = np.zeros_like(mid)
    for _ in range(5):
        period = noise_rng.uniform(3.0, 15.0)
        lateral_noise += noise_rng.uniform(0.02, 0.05) * np.sin(
            2.0 * math.pi * mid / period + noise_rng.uniform(0.0, 2.0 * math.pi))
    fade = np.minimum(speed / 5.0, 1.0)
    yaw += lateral_noise * fade / np.maximum(speed, 1.0)
    yaw[~moving] = 0.0
    a_y = speed * yaw
    a_x = drive.a_x.cell_average(grid, dt)
    yaw_accel = np.gradient(yaw, dt)
    events = tuple(drive.events) + (Event(URBAN_DURATION, 'end'),)
    return ManeuverSeries(name, grid, a_x, a_y, yaw, yaw_accel, URBAN_DURATION, rate_hz,
                          'hold', events)


# --------------------------------------------------------------------------------------
# Logs


def _check_row(where: str, values: dict[str, float]) -> None:
    """Raise ManeuverError when a value of one sample is non-finite or implausible."""
    for key in ('t', 'a_x', 'a_y', 'yaw_rate'):
        if not math.isfinite(values[key]):
            raise ManeuverError(f'{where}: {key} = {values[key]}, must be finite')
    for key in ('a_x', 'a_y'):
        if abs(values[key]) > ACCEL_LIMIT:
            raise ManeuverError(f'{where}: {key} = {values[key]:g} m/s², must be within '
                                f'±{ACCEL_LIMIT:g} m/s² (plausibility limit)')
    if abs(values['yaw_rate']) > YAW_RATE_LIMIT:
        raise ManeuverError(f'{where}: yaw_rate = {values["yaw_rate"]:g} rad/s, must be within '
                            f'±{YAW_RATE_LIMIT:g} rad/s (plausibility limit)')


def load_csv(path: str | os.PathLike[str]) -> ManeuverSeries:
    """Read a log with the columns t, a_x, a_y, yaw_rate (see the module docstring).

    Parameters
    ----------
    path : path
        The CSV file.

    Returns
    -------
    ManeuverSeries
        A raw log (``interpolation='linear'``), time shifted to start at 0.

    Raises
    ------
    ManeuverError
        Naming the file and the line: missing file, bad header, wrong number of
        values, a value that is not a number, not finite or implausible, time not
        increasing, fewer than two samples.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise ManeuverError(f'{path}: no such file') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ManeuverError(f'{path}: cannot be read as text: {exc}') from exc
    header: list[str] | None = None
    header_line = 0
    columns: dict[str, int] = {}
    rows: list[tuple[float, float, float, float]] = []
    previous_t = -math.inf
    previous_line = 0
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith('#'):
            continue
        fields = [f.strip() for f in line.split(',')]
        where = f'{path} line {number}'
        if header is None:
            header, header_line = fields, number
            missing = [c for c in ('t', 'a_x', 'a_y', 'yaw_rate') if c not in fields]
            if missing:
                raise ManeuverError(f'{where}: header must name the columns t, a_x, a_y, '
                                    f'yaw_rate (missing {", ".join(missing)}; got {line!r})')
            duplicates = sorted({c for c in fields if fields.count(c) > 1})
            if duplicates:
                raise ManeuverError(f'{where}: header names {", ".join(duplicates)} twice')
            columns = {c: fields.index(c) for c in ('t', 'a_x', 'a_y', 'yaw_rate')}
            continue
        if len(fields) != len(header):
            raise ManeuverError(f'{where}: {len(fields)} values, the header (line '
                                f'{header_line}) names {len(header)} columns')
        values: dict[str, float] = {}
        for key, index in columns.items():
            try:
                values[key] = float(fields[index])
            except ValueError:
                raise ManeuverError(f'{where}: {key} = {fields[index]!r} is not a number') \
                    from None
        _check_row(where, values)
        if values['t'] <= previous_t:
            raise ManeuverError(f'{where}: t = {values["t"]:g} s is not after t = '
                                f'{previous_t:g} s of line {previous_line}; time must increase')
        previous_t, previous_line = values['t'], number
        rows.append((values['t'], values['a_x'], values['a_y'], values['yaw_rate']))
    if header is None:
        raise ManeuverError(f'{path} line 1: empty file, expected a header t,a_x,a_y,yaw_rate')
    if len(rows) < 2:
        raise ManeuverError(f'{path}: {len(rows)} samples after the header (line '
                            f'{header_line}), need at least 2')
    data = np.array(rows)
    return from_arrays(f'csv:{path}', data[:, 0], data[:, 1], data[:, 2], data[:, 3])


def _mcap_file(path: Path) -> Path:
    """The .mcap file of a path (a file, or a rosbag2 folder holding one)."""
    if path.is_dir():
        found = sorted(path.glob('*.mcap'))
        if not found:
            raise ManeuverError(f'{path}: folder holds no .mcap file')
        return found[0]
    if not path.is_file():
        raise ManeuverError(f'{path}: no such file')
    return path


def load_mcap(path: str | os.PathLike[str], topic: str = '/vehicle/imu') -> ManeuverSeries:
    """Read the vehicle input recorded on ``topic`` of an MCAP bag.

    The file is read linearly, record by record, so a bag whose recorder crashed
    (no summary, a torn last chunk) is replayed up to the crash; the series then
    carries an event ``bag truncated after message N``.

    Parameters
    ----------
    path : path
        An ``.mcap`` file or a rosbag2 folder.
    topic : str
        The topic to replay (an Imu: linear_acceleration x, y, angular_velocity z).

    Returns
    -------
    ManeuverSeries
        A raw log (``interpolation='linear'``), time shifted to start at 0.

    Raises
    ------
    ManeuverError
        Naming the file and the message: unreadable bag, no such topic, a value not
        finite or implausible, stamps not increasing, fewer than two messages.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    file = _mcap_file(Path(path))
    rows: list[tuple[float, float, float, float]] = []
    previous_t = -math.inf
    topics: set[str] = set()
    truncated = ''
    factory = DecoderFactory()
    schemas: dict[int, Schema] = {}
    decoders: dict[int, Callable[[bytes], object]] = {}
    try:
        with file.open('rb') as stream:
            try:
                for record in StreamReader(stream).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        topics.add(record.topic)
                        if record.topic == topic:
                            decoder = factory.decoder_for(record.message_encoding,
                                                          schemas.get(record.schema_id))
                            if decoder is None:
                                raise ManeuverError(f'{file}: {topic} has no ROS 2 schema '
                                                    f'({record.message_encoding})')
                            decoders[record.id] = decoder
                    elif isinstance(record, Message) and record.channel_id in decoders:
                        index = len(rows)
                        where = (f'{file} message {index} of {topic} (log time '
                                 f'{record.log_time} ns)')
                        msg: object = decoders[record.channel_id](record.data)
                        stamp = msg.header.stamp  # type: ignore[attr-defined]
                        t = stamp.sec + stamp.nanosec * 1e-9
                        if t <= 0.0:
                            t = record.log_time * 1e-9
                        acc = msg.linear_acceleration  # type: ignore[attr-defined]
                        values = {'t': t, 'a_x': float(acc.x), 'a_y': float(acc.y),
                                  'yaw_rate': float(msg.angular_velocity.z)}  # type: ignore
                        _check_row(where, values)
                        if t <= previous_t:
                            raise ManeuverError(f'{where}: stamp {t:.9f} s is not after the '
                                                f'previous {previous_t:.9f} s; time must '
                                                'increase')
                        previous_t = t
                        rows.append((t, values['a_x'], values['a_y'], values['yaw_rate']))
            except (McapError, struct.error, EOFError) as exc:
                if not rows:
                    raise
                truncated = f'bag truncated after message {len(rows) - 1} ({exc or "torn"})'
    except ManeuverError:
        raise
    except (McapError, OSError, ValueError, AttributeError, KeyError, struct.error,
            EOFError) as exc:
        raise ManeuverError(f'{file}: cannot be read as an MCAP bag with {topic}: '
                            f'{type(exc).__name__} {exc}') from exc
    if not rows and topic not in topics:
        raise ManeuverError(f'{file}: no {topic} messages (topics: '
                            f'{", ".join(sorted(topics)) or "none"})')
    if len(rows) < 2:
        raise ManeuverError(f'{file}: {len(rows)} {topic} messages, need at least 2')
    data = np.array(rows)
    series = from_arrays(f'mcap:{path}', data[:, 0], data[:, 1], data[:, 2], data[:, 3])
    if truncated:
        series = replace(series, events=(Event(float(series.t[-1]), truncated),))
    return series


# --------------------------------------------------------------------------------------
# By name


_GENERATORS: dict[str, Callable[[float, int], ManeuverSeries]] = {
    't_junction': lambda rate, seed: t_junction(3.0, rate, name='t_junction'),
    't_junction_6': lambda rate, seed: t_junction(6.0, rate, name='t_junction_6'),
    'eight_track': lambda rate, seed: eight_track(12.2, rate, name='eight_track'),
    'eight_track_slow': lambda rate, seed: eight_track(7.1, rate, name='eight_track_slow'),
    'urban': lambda rate, seed: urban(seed, rate),
}


def maneuver_problem(name: str) -> str:
    """Return ``''`` when ``name`` names a manoeuvre, else a sentence saying why not.

    Only the form is checked here; a log file is checked when it is loaded.
    """
    if name in MANEUVERS:
        return ''
    for prefix in ('csv:', 'mcap:'):
        if name.startswith(prefix):
            return '' if name[len(prefix):] else f'maneuver = {name!r}, {prefix} needs a path'
    return f'maneuver = {name!r}, must be one of {", ".join(MANEUVERS)}, csv:PATH or mcap:PATH'


def generate(name: str, rate_hz: float = 200.0, seed: int = 1) -> ManeuverSeries:
    """Return the manoeuvre ``name`` on the uniform grid of ``rate_hz`` [Hz].

    Parameters
    ----------
    name : str
        One of :data:`MANEUVERS`, ``csv:PATH`` or ``mcap:PATH``.
    rate_hz : float > 0
        Sample rate [Hz].
    seed : int
        Seed of the urban drive (ignored otherwise).

    Raises
    ------
    ManeuverError
        Unknown name, or a log that cannot be used (the message names the line).
    """
    problem = maneuver_problem(name)
    if problem:
        raise ManeuverError(problem)
    if not rate_hz > 0.0:
        raise ManeuverError(f'rate = {rate_hz} Hz, must be > 0')
    if name.startswith('csv:'):
        return resample(load_csv(name[4:]), rate_hz)
    if name.startswith('mcap:'):
        return resample(load_mcap(name[5:]), rate_hz)
    return _GENERATORS[name](rate_hz, seed)


def study_tuning(maneuver: str, scaling: float) -> tuple[float, float] | None:
    """The low-pass tuning (d [-], T [s]) the study used, or None (method.md §2.1).

    The T-junction variants at scaling 1 and the urban drive at scaling 1, 0.7 and
    0.5 have one; every other combination (the 8-track, logs, other scalings) runs
    with the profile's values.

    Examples
    --------
    >>> study_tuning('t_junction', 1.0), study_tuning('urban', 0.7)
    ((0.46, 1.73), (1.16, 1.33))
    >>> study_tuning('eight_track', 1.0) is None
    True
    """
    for (name, k), tuning in STUDY_TUNINGS.items():
        if name == maneuver and math.isclose(k, scaling, abs_tol=1e-9):
            return tuning
    return None
