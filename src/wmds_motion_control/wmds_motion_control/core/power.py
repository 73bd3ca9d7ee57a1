"""Power and energy of the drive units and the battery (method.md §4, [10]).

Pure functions on arrays (a whole drive at once) and a small stateful
:class:`PowerMeter` for a node that wants the figures step by step. Both give the
same numbers for the same series.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .numeric import ops

__all__ = ['traction_power', 'steer_rates', 'steer_power', 'battery_power', 'energy',
           'PowerSeries', 'power_series', 'PowerMeter']

FloatArray = NDArray[np.float64]


def traction_power(wheel_torque: ArrayLike, wheel_speed: ArrayLike) -> FloatArray:
    """P_traction,i = v_long,i·F_long,i = T_i·ω_i (ω_i = v_long,i / r_w) [W]."""
    return np.asarray(wheel_torque, dtype=np.float64) * np.asarray(wheel_speed, dtype=np.float64)


def steer_rates(steer_angle: ArrayLike, dt: float) -> tuple[FloatArray, FloatArray]:
    """Steer rate and acceleration of commanded angles by backward differences.

    δ̇_k = (δ_k − δ_k−1)/dt and δ̈_k = (δ̇_k − δ̇_k−1)/dt, both zero before the first
    sample (the wheels stand still before the drive). For step inputs the steer
    power therefore scales with 1/dt³: report ``dt`` with it.

    Parameters
    ----------
    steer_angle : array_like, shape (N, 3)
        Continuous steer angles [rad].
    dt : float > 0
        Sample interval [s].

    Returns
    -------
    rate : ndarray, shape (N, 3)
        [rad/s].
    accel : ndarray, shape (N, 3)
        [rad/s²].
    """
    d = np.asarray(steer_angle, dtype=np.float64)
    rate = np.diff(d, axis=0, prepend=d[:1]) / dt
    acc = np.diff(rate, axis=0, prepend=np.zeros_like(rate[:1])) / dt
    return rate, acc


def steer_power(steer_rate: ArrayLike, steer_accel: ArrayLike, steer_inertia: float
                ) -> FloatArray:
    """P_steer,i = δ̇_i·δ̈_i·Θ_steer (inertia only, the drill moment is ignored) [W]."""
    return (np.asarray(steer_rate, dtype=np.float64) * np.asarray(steer_accel, dtype=np.float64)
            * steer_inertia)


def battery_power(power: ArrayLike, efficiency: float = 0.8, power_min: float = -29000.0
                  ) -> FloatArray:
    """Battery power P_in of [10] from the mechanical power P [W].

    P/η for P > 0 (drawing), max(P·η, P_min) for P <= 0 (recuperating, at most
    |P_min| into the battery). [10] writes the limit as "P_min for P < P_min"; read
    literally that jumps from P_min·η to P_min at P = P_min. We apply P_min, the
    maximum recuperation, to the battery side, which is continuous; the two readings
    differ only for P_min/η < P < P_min.

    Examples
    --------
    >>> battery_power([8000.0, -10000.0, -50000.0]).tolist()
    [10000.0, -8000.0, -29000.0]
    """
    p = np.asarray(power, dtype=np.float64)
    return np.where(p > 0.0, p / efficiency, np.maximum(p * efficiency, power_min))


def energy(p_in: ArrayLike, dt: float) -> float:
    """E = ∫ P_in dt with P_in held over each step (zero-order hold) [J]."""
    return float(np.sum(np.asarray(p_in, dtype=np.float64)) * dt)


@dataclass(frozen=True, slots=True)
class PowerSeries:
    """Power of a drive, per sample.

    Attributes
    ----------
    traction : ndarray, shape (N, 3)
        Per-wheel traction power [W].
    steer : ndarray, shape (N, 3)
        Per-wheel steer power [W].
    total : ndarray, shape (N,)
        P = Σ traction + Σ steer [W].
    battery : ndarray, shape (N,)
        P_in [W].
    energy : float
        E [J].
    mean_input_power : float
        E / Δt [W].
    """

    traction: FloatArray
    steer: FloatArray
    total: FloatArray
    battery: FloatArray
    energy: float
    mean_input_power: float


def power_series(wheel_torque: ArrayLike, wheel_speed: ArrayLike, steer_angle: ArrayLike,
                 dt: float, steer_inertia: float, efficiency: float = 0.8,
                 power_min: float = -29000.0) -> PowerSeries:
    """Every figure of [10] for a drive sampled at ``dt``: :class:`PowerMeter`'s over it.

    One implementation: the meter's powers (``_powers``, the node's on floats) on the
    whole series' arrays, the steer rates of :func:`steer_rates` (the meter's
    backward differences); the energy is :func:`energy` of the battery series.

    Parameters
    ----------
    wheel_torque, wheel_speed : array_like, shape (N, 3)
        T_i [N m] and ω_i [rad/s].
    steer_angle : array_like, shape (N, 3)
        Commanded continuous steer angles [rad].
    dt : float > 0
        [s].
    steer_inertia : float > 0
        Θ_steer [kg m²].
    efficiency, power_min : float
        η [-] and P_min [W].
    """
    torque = np.asarray(wheel_torque, dtype=np.float64).reshape(-1, 3).T
    speed = np.asarray(wheel_speed, dtype=np.float64).reshape(-1, 3).T
    angle = np.asarray(steer_angle, dtype=np.float64).reshape(-1, 3).T
    n = angle.shape[1]
    if dt > 0.0 and n:
        rate, accel = (x.T for x in steer_rates(angle.T, dt))
    else:
        rate = accel = np.zeros((3, n))   # the meter's rule for dt <= 0
    traction, steer, total, p_in = _powers(list(torque), list(speed), list(rate), list(accel),
                                           steer_inertia, efficiency, power_min)
    e = energy(p_in, dt)
    span = dt * n
    return PowerSeries(traction=np.stack(traction, axis=1), steer=np.stack(steer, axis=1),
                       total=total, battery=p_in, energy=e,
                       mean_input_power=e / span if span > 0 else 0.0)


def _powers(torque: list[Any], speed: list[Any], rate: list[Any], accel: list[Any],
            inertia: float, efficiency: float, power_min: float
            ) -> tuple[list[Any], list[Any], Any, Any]:
    """Traction, steer, total and battery power of one sample or of N, per wheel lists.

    Floats (:meth:`PowerMeter.sample`) or arrays of one shape (:func:`power_series`),
    element by element the same (:mod:`.numeric`): :func:`traction_power`,
    :func:`steer_power`, their sum and :func:`battery_power` [W].
    """
    m = ops(torque[0], rate[0])
    traction = [torque[i] * speed[i] for i in range(3)]
    steer = [rate[i] * accel[i] * inertia for i in range(3)]
    p = (traction[0] + traction[1] + traction[2]) + (steer[0] + steer[1] + steer[2])
    return traction, steer, p, m.where(p > 0.0, p / efficiency,
                                       m.maximum(p * efficiency, power_min))


class PowerMeter:
    """Step-by-step power and energy: the one implementation of the series of [10].

    The steer rate and acceleration are backward differences of the commanded
    angles, zero at the first sample (:func:`steer_rates`); the powers those of
    :func:`traction_power`, :func:`steer_power` and :func:`battery_power`, in scalar
    arithmetic (three wheels; the node calls it every cycle). :func:`power_series`
    runs the same powers on a whole drive's arrays (the same numbers, tested).

    Parameters
    ----------
    steer_inertia : float > 0
        Θ_steer [kg m²].
    efficiency, power_min : float
        η [-] and P_min [W].
    """

    def __init__(self, steer_inertia: float, efficiency: float = 0.8,
                 power_min: float = -29000.0) -> None:
        self.steer_inertia = steer_inertia
        self.efficiency = efficiency
        self.power_min = power_min
        self._angle = [0.0, 0.0, 0.0]
        self._rate = [0.0, 0.0, 0.0]
        self._started = False
        self.energy = 0.0
        self.duration = 0.0
        self.battery = 0.0

    def reset(self) -> None:
        """Forget the steer history (the energy stays)."""
        self._started = False
        self._rate = [0.0, 0.0, 0.0]

    def step(self, wheel_torque: Sequence[float] | FloatArray,
             wheel_speed: Sequence[float] | FloatArray,
             steer_angle: Sequence[float] | FloatArray, dt: float) -> float:
        """Add one sample held for ``dt`` [s]; return P_in [W]."""
        return self.sample(wheel_torque, wheel_speed, steer_angle, dt)[3]

    def sample(self, wheel_torque: Sequence[float] | FloatArray,
               wheel_speed: Sequence[float] | FloatArray,
               steer_angle: Sequence[float] | FloatArray, dt: float
               ) -> tuple[tuple[float, float, float], tuple[float, float, float], float, float]:
        """Add one sample held for ``dt`` [s]; return all its figures.

        Returns
        -------
        tuple
            (traction power per wheel [W], steer power per wheel [W], their sum P [W],
            P_in [W]).
        """
        angle = [float(x) for x in steer_angle]
        if not self._started or dt <= 0.0:
            rate = [0.0, 0.0, 0.0]
            self._started = True
        else:
            prev = self._angle
            rate = [(angle[i] - prev[i]) / dt for i in range(3)]
        if dt > 0.0:
            last = self._rate
            acc = [(rate[i] - last[i]) / dt for i in range(3)]
        else:
            acc = [0.0, 0.0, 0.0]
        self._angle = angle
        self._rate = rate
        traction, steer, p, self.battery = _powers(
            [float(x) for x in wheel_torque], [float(x) for x in wheel_speed], rate, acc,
            self.steer_inertia, self.efficiency, self.power_min)
        if dt > 0.0:
            self.energy += self.battery * dt
            self.duration += dt
        return tuple(traction), tuple(steer), p, self.battery
