r"""Position loop of a steer inverter (the drive's internal cascade), as a pure function.

The emulated BAMOCAR in position mode runs a cascade as servo drives do: a
position loop gives a speed reference, a speed loop gives the torque, limited
to the steer torque limit. The position loop is linear near the target (gain
``bandwidth`` [1/s], the small-signal bandwidth of the closed position loop)
and follows the braking curve of the available torque far from it, so large
steps run close to the bang-bang time ``2 sqrt(θ Θ / T_max)``:

    v_ref = v_ff + sign(e) · (sqrt(2 a_b |e| + (a_b/K_p)²) − a_b/K_p),
    a_b = margin · T_max / Θ,
    T = clamp(Θ · K_v · (v_ref − δ̇), ±T_max)

(``v_ref ≈ K_p e`` for small e, ``≈ sqrt(2 a_b |e|)`` for large e). v_ff is the
rate of the setpoint (from its increments, see :mod:`.inverter`).

Examples
--------
>>> sp = SteerServoParams(inertia=2.1, torque_max=1200.0)
>>> steer_servo_torque(sp, error=1.0, speed=0.0)
1200.0
>>> round(steer_servo_torque(sp, error=0.0, speed=0.0), 6)
0.0
"""

from __future__ import annotations

from dataclasses import dataclass
import math

__all__ = ['SteerServoParams', 'steer_servo_torque', 'bang_bang_time']


@dataclass(frozen=True, slots=True)
class SteerServoParams:
    """Tuning of the steer position loop.

    Attributes
    ----------
    inertia : float > 0
        Θ_steer of the axis the drive is tuned for [kg m²].
    torque_max : float > 0
        Torque limit at the steer axis [N m].
    bandwidth : float > 0
        Position loop gain K_p, the small-signal bandwidth [1/s].
    speed_gain : float > 0
        Speed loop gain K_v [1/s] (well above ``bandwidth``).
    brake_margin : float within (0, 1]
        Share of the torque limit the braking curve plans with [-].
    """

    inertia: float
    torque_max: float
    bandwidth: float = 120.0
    speed_gain: float = 400.0
    brake_margin: float = 0.85

    def __post_init__(self) -> None:
        for name in ('inertia', 'torque_max', 'bandwidth', 'speed_gain'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'steer servo {name} = {value}, must be > 0')
        if not 0.0 < self.brake_margin <= 1.0:
            raise ValueError(f'steer servo brake_margin = {self.brake_margin}, '
                             f'must be within (0, 1]')


def steer_servo_torque(params: SteerServoParams, error: float, speed: float,
                       speed_ff: float = 0.0) -> float:
    """Torque command of the steer drive.

    Parameters
    ----------
    params : SteerServoParams
        Tuning.
    error : float
        Position error, setpoint − actual, at the steer axis [rad].
    speed : float
        Actual steer rate [rad/s].
    speed_ff : float
        Rate of the setpoint (feed-forward) [rad/s].

    Returns
    -------
    float
        Torque at the steer axis, within ±torque_max [N m].
    """
    a_b = params.brake_margin * params.torque_max / params.inertia
    knee = a_b / params.bandwidth
    mag = math.sqrt(2.0 * a_b * abs(error) + knee * knee) - knee
    v_ref = speed_ff + math.copysign(mag, error)
    torque = params.inertia * params.speed_gain * (v_ref - speed)
    return max(-params.torque_max, min(params.torque_max, torque))


def bang_bang_time(angle: float, inertia: float, torque_max: float) -> float:
    """Shortest time to turn an axis by ``angle`` from rest to rest (bang-bang) [s].

    ``t = 2 sqrt(|angle| Θ / T_max)`` (method.md §3 writes it for 90° as
    ``2 sqrt(2 (π/4) Θ / T_max)``).

    Examples
    --------
    >>> round(bang_bang_time(math.pi / 2, 2.1, 1200.0), 4)
    0.1049
    """
    return 2.0 * math.sqrt(abs(angle) * inertia / torque_max)
