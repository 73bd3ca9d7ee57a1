"""The "ideal", frequency-independent motion cueing algorithm of method.md §2.

Per horizontal axis of `DS`, every step of length ``dt``:

1. scale: ``a_s = k · a_V``;
2. washout demand from the measured base state, ``a_wo = v / τ_v + d / (τ_v τ_d)``,
   with the displacement ``d`` from the origin taken in `E` and rotated into `DS`
   by the base's yaw, and the velocity ``v`` in `DS`;
3. tilt share ``a_tilt = sat(ratelimit(LP(a_s + a_wo)))``: the second-order
   low-pass ``G_LP(s) = 1 / (1 + 2 d T s + T² s²)`` [1], discretised exactly for a
   zero-order-held input (matrix exponential of the augmented system, computed
   once at construction, valid for any d > 0, including d = 1), then a rate
   limiter ``|ȧ_tilt| <= g · tilt_rate_limit`` and a saturation per axis
   ``|a_tilt| <= tilt_max_accel``; an optional second-order limiter (off by
   default) also bounds ``|ä_tilt| <= g · tilt_accel_limit``;
4. translational share ``a_DS,ref = a_s - a_tilt``: tilt share + translational
   share = a_s at every step, whatever the limiters do;
5. tilt angles (see :func:`tilt_angles` for the sign convention).

Yaw path: ``ψ̈_DS,ref = yaw_scaling · ψ̈_V``, with ψ̈_V given or the backward
difference of the yaw rate over the nominal step (the differences telescope, so
the base's yaw rate change equals the vehicle's whatever samples are dropped).
``bypass``: no tilt, no washout, output = scaled input (the 8-track uses it).

Choices where the method is silent
----------------------------------
- The filter output of a step is the state at the *end* of the held interval,
  ``y_k = y((k + 1) dt)``: the tilt reacts in the same step as its input (no
  dead time; the step response is sampled exactly at ``(k + 1) dt``).
- The limiters act on the tilt share's own previous value (the limiter state is
  the output), and the low-pass output is clipped to the saturation first: after
  a saturated phase the tilt leaves the saturation as soon as the filter does.
- The rate limit acts on a_tilt (the method's linearisation [2],
  ``a = g sin θ ≈ g θ``); the angle rate is ``ȧ / (g cos θ)``, at most
  1/cos θ_max (9 % at 0.4 g) above the limit.
- The second-order limiter is an approximate time-optimal tracker (it brakes
  the rate so that the remaining error can be reached at the acceleration limit);
  it lags and changes the cue and the workspace, hence off by default.

Pre-tuning (method.md §2.1)
---------------------------
:func:`pretune` maps the step height K to (T, d): T = sqrt(K · 1 s⁴/m) makes the
initial tilt acceleration of the step response exactly 1 m/s⁴ (its maximum for
any d > 0), and d solves max|ẏ| = 1 m/s³ numerically for any d > 0, through the
closed form ``max|ẏ| = (K / T) exp(-φ(d))`` with ``φ(d) = d acos(d) / sqrt(1 - d²)``
(d < 1), 1 (d = 1), ``d acosh(d) / sqrt(d² - 1)`` (d > 1); the ``variant='drive'``
uses T = sqrt(K · 1 s⁴/m) / 1.5 for measured drives. :func:`scale_tuning` varies
(d, T) at a constant T/d.

Perception violations
---------------------
:class:`PerceptionMonitor` (streaming) and :func:`count_tilt_violations` (batch)
count the episodes in which the tilt rate exceeds 0.1 rad/s · g or the tilt
acceleration 0.1 rad/s² · g on either axis ([2]), i.e. the number of rising
edges of the violation condition; per minute this is
``tilt_rate_violations_per_min``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq
from wmds_common.core.params import ConfigError, ParamSpec, validate_values
from wmds_common.core.vehicle import GRAVITY

from .types import FloatArray

__all__ = [
    'GRAVITY', 'PERCEPTION_TILT_RATE', 'PERCEPTION_TILT_ACCEL', 'TILT_CONVENTIONS', 'MCA_SPECS',
    'MCA_INPUT_SPECS', 'MCA_NODE_SPECS', 'input_problem',
    'McaParams', 'BaseState', 'McaOutput', 'Mca', 'LowPass', 'LpTuning', 'ViolationCount',
    'PerceptionMonitor', 'stability_problems', 'mca_problems', 'discretize_lowpass',
    'tilt_angles', 'earth_to_ds', 'pretune', 'scale_tuning', 'step_response',
    'step_response_peaks', 'count_tilt_violations',
]

#: Perception threshold of the tilt rate used by the study, 6 °/s ≈ 0.1 rad/s [rad/s].
PERCEPTION_TILT_RATE = 0.1
#: Perception threshold of the tilt acceleration, 6 °/s² ≈ 0.1 rad/s² [rad/s²].
PERCEPTION_TILT_ACCEL = 0.1
#: Sign conventions of the published tilt angles (see :func:`tilt_angles`).
TILT_CONVENTIONS = ('cabin_attitude', 'method_formula')

_SIX_DEG = math.radians(6.0)

#: Parameters of the mca node (interfaces.md names; the rest are this package's).
MCA_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('scaling', 'float', 'scaling factor k of the vehicle accelerations [-]',
              lower=0.01, upper=1.0, read_only=True),
    ParamSpec('yaw_scaling', 'float', 'scaling factor of the yaw acceleration [-]',
              default=1.0, lower=0.0, upper=1.0, read_only=True),
    ParamSpec('lp_damping', 'float', 'damping d of the tilt low-pass G_LP [-]',
              lower=0.01, upper=20.0, read_only=True),
    ParamSpec('lp_time_constant', 'float', 'time constant T of the tilt low-pass G_LP [s]',
              lower=0.01, upper=30.0, unit='s', read_only=True),
    ParamSpec('tau_v', 'float', 'washout velocity time constant τ_v [s]',
              lower=0.1, upper=1000.0, unit='s', read_only=True),
    ParamSpec('tau_d', 'float', 'washout displacement time constant τ_d [s]',
              lower=0.1, upper=1000.0, unit='s', read_only=True),
    ParamSpec('stability_margin_c', 'float',
              'stability margin c of the washout condition τ_d·τ_v > 4 T²/c [-]',
              lower=0.01, upper=1.0, read_only=True),
    ParamSpec('tilt_rate_limit', 'float',
              'tilt rate limit; |d a_tilt/dt| <= g · tilt_rate_limit [rad/s] (6 °/s)',
              default=_SIX_DEG, lower=0.001, upper=1.0, unit='rad/s',
              read_only=True),
    ParamSpec('tilt_max_accel', 'float', 'saturation of the tilt share per axis [m/s²] (0.4 g)',
              default=0.4 * GRAVITY, lower=0.0, upper=0.9 * GRAVITY, unit='m/s²',
              read_only=True),
    ParamSpec('bypass', 'bool', 'no tilt, no washout: output = scaled input', default=False,
              read_only=True),
    ParamSpec('tilt_accel_limiter', 'bool',
              'second-order limiter on the tilt acceleration (changes the cue)', default=False,
              read_only=True),
    ParamSpec('tilt_accel_limit', 'float',
              'tilt acceleration limit of the optional limiter; g · limit [rad/s²] (6 °/s²)',
              default=_SIX_DEG, lower=0.001, upper=10.0, unit='rad/s²',
              read_only=True),
    ParamSpec('tilt_convention', 'str',
              'sign convention of /mca/tilt: cabin_attitude (ISO 8855 roll/pitch of the cabin) '
              'or method_formula (pitch = asin(a_x/g), roll = -asin(a_y/g))',
              default='cabin_attitude', choices=TILT_CONVENTIONS, read_only=True),
    ParamSpec('input_rate', 'float',
              'nominal rate of /vehicle/imu; the low-pass is discretised for 1/input_rate [Hz]',
              default=200.0, lower=1.0, upper=2000.0, unit='Hz', read_only=True),
)


#: Input checks of the mca node (issue 2 item 7); not part of the algorithm.
MCA_INPUT_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('input_max_age', 'float',
              '/vehicle/imu samples with a stamp older than this (or as far ahead) are '
              'dropped [s]', default=0.1, lower=0.001, upper=10.0, unit='s', read_only=True),
    ParamSpec('input_accel_max', 'float',
              'samples with a larger |a_x| or |a_y| are dropped [m/s²]', default=30.0,
              lower=1.0, upper=100.0, unit='m/s²', read_only=True),
    ParamSpec('input_yaw_rate_max', 'float', 'samples with a larger |yaw rate| are dropped '
              '[rad/s]', default=3.0, lower=0.1, upper=20.0, unit='rad/s', read_only=True),
    ParamSpec('odom_timeout', 'float',
              'no /wmds/odom for longer is an ERROR: the washout cannot work [s]', default=0.1,
              lower=0.005, upper=10.0, unit='s', read_only=True),
)

#: Every parameter of the mca node.
MCA_NODE_SPECS: tuple[ParamSpec, ...] = MCA_SPECS + MCA_INPUT_SPECS


def input_problem(a_x: float, a_y: float, yaw_rate: float, stamp: float, now: float,
                  last_stamp: float | None, max_age: float = 0.1, accel_max: float = 30.0,
                  yaw_rate_max: float = 3.0, source: str = '/vehicle/imu') -> str:
    """Why an input sample must be dropped (issue 2 item 7), or ``''``.

    Parameters
    ----------
    a_x, a_y : float
        linear_acceleration x, y [m/s²].
    yaw_rate : float
        angular_velocity z [rad/s].
    stamp : float
        The sample's header stamp [s].
    now : float
        The receiver's time [s] (passed in: the core reads no clock).
    last_stamp : float or None
        Stamp of the previous accepted sample [s].
    max_age : float > 0
        Largest age of the stamp, and largest lead into the future [s].
    accel_max, yaw_rate_max : float > 0
        Plausibility limits [m/s²], [rad/s].
    source : str
        Topic name for the message.

    Examples
    --------
    >>> input_problem(float('nan'), 0.0, 0.0, 10.0, 10.0, None)
    '/vehicle/imu linear_acceleration.x = nan m/s², must be finite'
    >>> input_problem(0.0, 0.0, 0.0, 9.8, 10.0, None)
    '/vehicle/imu stamp 200 ms old, must be at most 100 ms (input_max_age)'
    >>> input_problem(0.0, 0.0, 0.0, 10.0, 10.0, 10.0)[:44]
    '/vehicle/imu stamp 10.000000 s is not after '
    """
    for name, value, unit in (('linear_acceleration.x', a_x, 'm/s²'),
                              ('linear_acceleration.y', a_y, 'm/s²'),
                              ('angular_velocity.z (yaw rate)', yaw_rate, 'rad/s')):
        if not math.isfinite(value):
            return f'{source} {name} = {value} {unit}, must be finite'
    for name, value in (('linear_acceleration.x', a_x), ('linear_acceleration.y', a_y)):
        if abs(value) > accel_max:
            return (f'{source} {name} = {value:g} m/s², must be within ±{accel_max:g} m/s² '
                    f'(input_accel_max)')
    if abs(yaw_rate) > yaw_rate_max:
        return (f'{source} angular_velocity.z (yaw rate) = {yaw_rate:g} rad/s, must be within '
                f'±{yaw_rate_max:g} rad/s (input_yaw_rate_max)')
    if not math.isfinite(stamp):
        return f'{source} stamp {stamp} s, must be finite'
    age = now - stamp
    if age > max_age:
        return (f'{source} stamp {age * 1e3:.0f} ms old, must be at most {max_age * 1e3:g} ms '
                f'(input_max_age)')
    if age < -max_age:
        return (f'{source} stamp {-age * 1e3:.0f} ms in the future, must be at most '
                f'{max_age * 1e3:g} ms ahead (input_max_age; clocks out of step?)')
    if last_stamp is not None and stamp <= last_stamp:
        return (f'{source} stamp {stamp:.6f} s is not after the previous sample at '
                f'{last_stamp:.6f} s: time must not go backwards')
    return ''


def stability_problems(tau_v: float, tau_d: float, lp_time_constant: float,
                       stability_margin_c: float) -> list[str]:
    """Check the washout stability condition τ_d · τ_v > 4 T² / c ([4], method.md §2).

    Returns
    -------
    list of str
        Empty when the condition holds, else one sentence naming the values and the rule.

    Examples
    --------
    >>> stability_problems(4.49, 19.77, 1.6, 1.0)
    []
    >>> stability_problems(4.49, 19.77, 5.0, 1.0)[0][:60]
    'tau_d·tau_v = 19.77 s · 4.49 s = 88.77 s², must be > 4·lp_ti'
    """
    product = tau_d * tau_v
    bound = 4.0 * lp_time_constant ** 2 / stability_margin_c
    if product > bound:
        return []
    return [f'tau_d·tau_v = {tau_d:g} s · {tau_v:g} s = {product:.2f} s², must be > '
            f'4·lp_time_constant²/stability_margin_c = 4·({lp_time_constant:g} s)²/'
            f'{stability_margin_c:g} = {bound:.2f} s² (washout stability condition [4], '
            f'method.md §2)']


def mca_problems(values: Mapping[str, Any], source: str = 'the profile') -> list[str]:
    """All problems of an mca parameter set: missing values, ranges, stability [4]."""
    try:
        checked = validate_values(MCA_SPECS, values, source)
    except ConfigError as exc:
        return exc.problems
    if checked['bypass']:
        return []
    return stability_problems(checked['tau_v'], checked['tau_d'], checked['lp_time_constant'],
                              checked['stability_margin_c'])


@dataclass(frozen=True, slots=True)
class McaParams:
    """A checked MCA parameter set (names as the node parameters, SI units).

    Attributes
    ----------
    dt : float > 0
        Nominal step [s] (1 / input_rate).
    scaling : float in (0, 1]
        k [-].
    yaw_scaling : float in [0, 1]
        [-].
    lp_damping : float > 0
        d [-].
    lp_time_constant : float > 0
        T [s].
    tau_v, tau_d : float > 0
        Washout time constants [s].
    stability_margin_c : float in (0, 1]
        c [-].
    tilt_rate_limit : float > 0
        [rad/s].
    tilt_max_accel : float >= 0
        [m/s²].
    bypass : bool
    tilt_accel_limiter : bool
    tilt_accel_limit : float > 0
        [rad/s²].
    tilt_convention : str
        One of :data:`TILT_CONVENTIONS`.

    Raises
    ------
    ConfigError
        On construction, naming each bad value and the stability rule [4].
    """

    dt: float
    scaling: float
    lp_damping: float
    lp_time_constant: float
    tau_v: float = 4.49
    tau_d: float = 19.77
    stability_margin_c: float = 1.0
    yaw_scaling: float = 1.0
    tilt_rate_limit: float = _SIX_DEG
    tilt_max_accel: float = 0.4 * GRAVITY
    bypass: bool = False
    tilt_accel_limiter: bool = False
    tilt_accel_limit: float = _SIX_DEG
    tilt_convention: str = 'cabin_attitude'

    def __post_init__(self) -> None:
        values = {name: getattr(self, name) for name in self.__slots__ if name != 'dt'}
        values['input_rate'] = 1.0 / self.dt if self.dt > 0 else 0.0
        problems = [] if self.dt > 0.0 else [f'dt = {self.dt} s, must be > 0']
        problems += mca_problems(values, source='McaParams')
        if problems:
            raise ConfigError(problems)

    @classmethod
    def from_params(cls, values: Mapping[str, Any], source: str = 'the profile') -> McaParams:
        """Build from node parameters or a profile section (``input_rate`` gives dt).

        Raises
        ------
        ConfigError
            Missing or out-of-range values, or the stability condition [4] broken.
        """
        problems = mca_problems(values, source)
        if problems:
            raise ConfigError(problems)
        checked = validate_values(MCA_SPECS, values, source)
        rate = checked.pop('input_rate')
        return cls(dt=1.0 / rate, **checked)


@dataclass(frozen=True, slots=True)
class BaseState:
    """The measured base state the washout needs.

    Attributes
    ----------
    x, y : float
        Position of the CG in `E` (the ``odom`` frame), origin = start [m].
    yaw : float
        Yaw angle ψ_DS of the base in `E` [rad].
    vx, vy : float
        Velocity of the CG in `DS` (``base_link``, the odometry twist) [m/s].
    """

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    vx: float = 0.0
    vy: float = 0.0

    @classmethod
    def from_earth_velocity(cls, x: float, y: float, yaw: float, vx_e: float, vy_e: float
                            ) -> BaseState:
        """Build from a velocity given in `E` [m/s] (rotated into `DS` by ``yaw``)."""
        vx, vy = earth_to_ds(vx_e, vy_e, yaw)
        return cls(x, y, yaw, vx, vy)

    def displacement_ds(self) -> tuple[float, float]:
        """Displacement from the origin rotated into `DS` [m]."""
        return earth_to_ds(self.x, self.y, self.yaw)


def earth_to_ds(x_e: float, y_e: float, yaw: float) -> tuple[float, float]:
    """Rotate a vector from `E` into `DS` (the base yawed by ``yaw`` [rad]).

    Examples
    --------
    >>> [round(v, 12) for v in earth_to_ds(1.0, 0.0, math.pi / 2)]
    [0.0, -1.0]
    """
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x_e + s * y_e, -s * x_e + c * y_e


def tilt_angles(a_tilt_x: float, a_tilt_y: float, convention: str = 'cabin_attitude'
                ) -> tuple[float, float]:
    """Tilt angles (roll φ, pitch θ) [rad] that show the tilt shares [m/s²].

    ``'cabin_attitude'`` (default) gives the cabin's attitude relative to
    ``base_link`` as ISO 8855 right-handed rotations: the driver feels the specific
    force ``g (-sin θ, sin φ cos θ, ...)`` in the cabin, so a forward share a_x
    needs ``θ = -asin(a_x / g)`` (nose up: pressed into the seat back) and a
    leftward share a_y needs ``φ = +asin(a_y / g)`` (left side up: pressed to the
    right, as in a left turn). ``'method_formula'`` gives method.md §2's
    expressions ``θ = asin(a_x / g)``, ``φ = -asin(a_y / g)``: the same magnitudes
    with both signs opposite (the rotation of the apparent gravity vector seen
    from the cabin, i.e. the inverse rotation).

    Examples
    --------
    >>> [round(math.degrees(v), 3) for v in tilt_angles(1.0, 2.0)]
    [11.768, -5.853]
    >>> [round(math.degrees(v), 3) for v in tilt_angles(1.0, 2.0, 'method_formula')]
    [-11.768, 5.853]
    """
    tx = math.asin(max(-1.0, min(1.0, a_tilt_x / GRAVITY)))
    ty = math.asin(max(-1.0, min(1.0, a_tilt_y / GRAVITY)))
    if convention == 'cabin_attitude':
        return ty, -tx
    if convention == 'method_formula':
        return -ty, tx
    raise ValueError(f'tilt_convention = {convention!r}, must be one of '
                     f'{", ".join(TILT_CONVENTIONS)}')


def discretize_lowpass(lp_damping: float, lp_time_constant: float, dt: float
                       ) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of G_LP = 1 / (1 + 2 d T s + T² s²).

    State x = (y, ẏ); continuous ẋ = A x + B u with A = [[0, 1], [-1/T², -2d/T]],
    B = [0, 1/T²]. Returns (Ad, Bd) with x_{k+1} = Ad x_k + Bd u_k, from the matrix
    exponential of the augmented system [[A, B], [0, 0]] dt (any d > 0).

    Parameters
    ----------
    lp_damping : float > 0
        d [-].
    lp_time_constant : float > 0
        T [s].
    dt : float > 0
        Step [s].

    Returns
    -------
    Ad : ndarray, shape (2, 2)
    Bd : ndarray, shape (2,)
    """
    if not (lp_damping > 0.0 and lp_time_constant > 0.0 and dt > 0.0):
        raise ValueError('lp_damping, lp_time_constant and dt must be > 0')
    T = lp_time_constant
    M = np.zeros((3, 3))
    M[0, 1] = 1.0
    M[1, 0] = -1.0 / T ** 2
    M[1, 1] = -2.0 * lp_damping / T
    M[1, 2] = 1.0 / T ** 2
    E = expm(M * dt)
    return E[:2, :2].copy(), E[:2, 2].copy()


class LowPass:
    """Two independent channels (x, y) of the discretised G_LP, with scalar state.

    Parameters
    ----------
    lp_damping, lp_time_constant, dt : float > 0
        d [-], T [s], step [s].
    """

    __slots__ = ('a11', 'a12', 'a21', 'a22', 'b1', 'b2', 'state')

    def __init__(self, lp_damping: float, lp_time_constant: float, dt: float) -> None:
        Ad, Bd = discretize_lowpass(lp_damping, lp_time_constant, dt)
        self.a11, self.a12 = float(Ad[0, 0]), float(Ad[0, 1])
        self.a21, self.a22 = float(Ad[1, 0]), float(Ad[1, 1])
        self.b1, self.b2 = float(Bd[0]), float(Bd[1])
        self.state = [0.0, 0.0, 0.0, 0.0]   # y_x, ẏ_x, y_y, ẏ_y

    def reset(self) -> None:
        """Zero the state."""
        self.state[:] = [0.0, 0.0, 0.0, 0.0]

    def step(self, u_x: float, u_y: float) -> tuple[float, float]:
        """Advance one step with the held inputs; return the outputs at its end."""
        s = self.state
        y, v = s[0], s[1]
        s[0] = self.a11 * y + self.a12 * v + self.b1 * u_x
        s[1] = self.a21 * y + self.a22 * v + self.b2 * u_x
        y, v = s[2], s[3]
        s[2] = self.a11 * y + self.a12 * v + self.b1 * u_y
        s[3] = self.a21 * y + self.a22 * v + self.b2 * u_y
        return s[0], s[2]


@dataclass(frozen=True, slots=True)
class McaOutput:
    """One MCA step's result.

    Attributes
    ----------
    accel_x, accel_y : float
        a_DS,ref, the translational share in `DS` [m/s²].
    yaw_accel : float
        ψ̈_DS,ref [rad/s²].
    tilt_x, tilt_y : float
        a_tilt, the tilt share [m/s²]; accel + tilt = scaled input.
    roll, pitch : float
        Tilt angles [rad] in the configured convention.
    scaled_x, scaled_y : float
        a_s = k · a_V [m/s²].
    washout_x, washout_y : float
        a_wo, the washout demand [m/s²].
    rate_limited, saturated : bool
        The rate (or second-order) limiter / the saturation acted on an axis.
    """

    accel_x: float
    accel_y: float
    yaw_accel: float
    tilt_x: float
    tilt_y: float
    roll: float
    pitch: float
    scaled_x: float
    scaled_y: float
    washout_x: float
    washout_y: float
    rate_limited: bool
    saturated: bool


class Mca:
    """The ideal MCA as a step object (module docstring); state preallocated.

    Parameters
    ----------
    params : McaParams
        The checked parameter set; the low-pass is discretised here, once.

    Examples
    --------
    >>> mca = Mca(McaParams(dt=0.005, scaling=1.0, lp_damping=1.49, lp_time_constant=1.6))
    >>> out = mca.step(2.0, 0.0, 0.0, BaseState())
    >>> round(out.accel_x + out.tilt_x, 12), out.accel_x > 1.99
    (2.0, True)
    """

    def __init__(self, params: McaParams) -> None:
        self.params = params
        self.dt = params.dt
        self.lowpass = LowPass(params.lp_damping, params.lp_time_constant, params.dt)
        self._rate_step = GRAVITY * params.tilt_rate_limit * params.dt
        self._accel = GRAVITY * params.tilt_accel_limit
        self._inv_tv = 1.0 / params.tau_v
        self._inv_tvtd = 1.0 / (params.tau_v * params.tau_d)
        self._tilt = [0.0, 0.0]
        self._tilt_rate = [0.0, 0.0]
        self._yaw_rate_prev: float | None = None
        self.steps = 0

    def reset(self) -> None:
        """Back to rest: zero filter, limiter and yaw-difference state."""
        self.lowpass.reset()
        self._tilt[:] = [0.0, 0.0]
        self._tilt_rate[:] = [0.0, 0.0]
        self._yaw_rate_prev = None
        self.steps = 0

    def _limit(self, axis: int, target: float) -> tuple[float, bool]:
        """Rate (and optionally acceleration) limit towards ``target`` on one axis."""
        prev = self._tilt[axis]
        dt = self.dt
        value = target
        if self.params.tilt_accel_limiter:
            rate = self._tilt_rate[axis]
            error = target - prev
            # brake so that the remaining error can be closed at the acceleration limit
            reach = math.sqrt(2.0 * self._accel * abs(error))
            desired = math.copysign(min(abs(error) / dt, reach), error)
            desired = max(rate - self._accel * dt, min(rate + self._accel * dt, desired))
            value = prev + desired * dt
        step = self._rate_step
        value = max(prev - step, min(prev + step, value))
        amax = self.params.tilt_max_accel
        value = max(-amax, min(amax, value))
        self._tilt_rate[axis] = (value - prev) / dt
        self._tilt[axis] = value
        return value, value != target

    def step(self, a_x: float, a_y: float, yaw_rate: float, base: BaseState | None,
             yaw_accel: float | None = None) -> McaOutput:
        """Advance one nominal step.

        Parameters
        ----------
        a_x, a_y : float
            Vehicle accelerations in `V` [m/s²].
        yaw_rate : float
            Vehicle yaw rate ψ̇_V [rad/s].
        base : BaseState or None
            Measured base state; None: no washout (not measured yet, or bypass).
        yaw_accel : float or None
            ψ̈_V [rad/s²] when known; else the backward difference of ``yaw_rate``
            (0 on the first step).

        Returns
        -------
        McaOutput
        """
        p = self.params
        k = p.scaling
        sx, sy = k * a_x, k * a_y
        if yaw_accel is None:
            prev = self._yaw_rate_prev
            yaw_accel = 0.0 if prev is None else (yaw_rate - prev) / self.dt
        self._yaw_rate_prev = yaw_rate
        yaw_ref = p.yaw_scaling * yaw_accel
        self.steps += 1
        if p.bypass:
            return McaOutput(sx, sy, yaw_ref, 0.0, 0.0, 0.0, 0.0, sx, sy, 0.0, 0.0, False, False)
        wx = wy = 0.0
        if base is not None:
            dx, dy = base.displacement_ds()
            wx = base.vx * self._inv_tv + dx * self._inv_tvtd
            wy = base.vy * self._inv_tv + dy * self._inv_tvtd
        lx, ly = self.lowpass.step(sx + wx, sy + wy)
        amax = p.tilt_max_accel
        cx = min(amax, max(-amax, lx))
        cy = min(amax, max(-amax, ly))
        tx, limited_x = self._limit(0, cx)
        ty, limited_y = self._limit(1, cy)
        roll, pitch = tilt_angles(tx, ty, p.tilt_convention)
        return McaOutput(sx - tx, sy - ty, yaw_ref, tx, ty, roll, pitch, sx, sy, wx, wy,
                         limited_x or limited_y, cx != lx or cy != ly)


# --------------------------------------------------------------------------------------
# Pre-tuning


def _phi(d: float) -> float:
    """φ(d) with max|ẏ| = (K/T) e^(-φ(d)) for the step response of G_LP (any d > 0)."""
    if abs(d - 1.0) < 1e-9:
        return 1.0
    if d < 1.0:
        return d * math.acos(d) / math.sqrt(1.0 - d * d)
    return d * math.acosh(d) / math.sqrt(d * d - 1.0)


def step_response(K: float, lp_damping: float, lp_time_constant: float,
                  t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Continuous step response of K · G_LP: y, ẏ, ÿ at times ``t`` [s].

    Parameters
    ----------
    K : float
        Step height [m/s²].
    lp_damping : float > 0
        d [-].
    lp_time_constant : float > 0
        T [s].
    t : ndarray
        Times >= 0 [s].

    Returns
    -------
    y [m/s²], ẏ [m/s³], ÿ [m/s⁴] : ndarray, like ``t``
    """
    t = np.asarray(t, dtype=np.float64)
    d, w = lp_damping, 1.0 / lp_time_constant
    if abs(d - 1.0) < 1e-7:
        e = np.exp(-w * t)
        return (K * (1.0 - (1.0 + w * t) * e), K * w * w * t * e,
                K * w * w * (1.0 - w * t) * e)
    root = np.sqrt(complex(d * d - 1.0))
    p1, p2 = w * (-d + root), w * (-d - root)
    e1, e2 = np.exp(p1 * t), np.exp(p2 * t)
    y = K * (1.0 + (p2 * e1 - p1 * e2) / (p1 - p2))
    yd = K * p1 * p2 * (e1 - e2) / (p1 - p2)
    ydd = K * p1 * p2 * (p1 * e1 - p2 * e2) / (p1 - p2)
    return y.real, yd.real, ydd.real


def step_response_peaks(K: float, lp_damping: float, lp_time_constant: float
                        ) -> tuple[float, float]:
    """Largest |ẏ| [m/s³] and |ÿ| [m/s⁴] of the step response of K · G_LP.

    |ẏ| from the closed form (K/T) e^(-φ(d)); |ÿ| numerically on a dense grid (it
    is K/T² at t = 0+ for every d > 0).
    """
    T = lp_time_constant
    rate = abs(K) / T * math.exp(-_phi(lp_damping))
    horizon = 20.0 * T * max(1.0, lp_damping, 1.0 / lp_damping)
    t = np.linspace(0.0, horizon, 200001)
    accel = float(np.max(np.abs(step_response(K, lp_damping, T, t)[2])))
    return rate, accel


@dataclass(frozen=True, slots=True)
class LpTuning:
    """A pre-tuned low-pass (method.md §2.1).

    Attributes
    ----------
    K : float
        Step height a_max,V · k [m/s²].
    lp_damping : float
        d [-].
    lp_time_constant : float
        T [s].
    tilt_rate_max : float
        Achieved max|ẏ| of the step response [m/s³].
    tilt_accel_max : float
        Achieved max|ÿ| of the step response [m/s⁴].
    variant : str
        ``'step'`` (T = sqrt(K)) or ``'drive'`` (T = sqrt(K)/1.5).
    rate_bound_active : bool
        False when no d > 0 reaches the rate bound (small K): d = 1 is returned.
    """

    K: float
    lp_damping: float
    lp_time_constant: float
    tilt_rate_max: float
    tilt_accel_max: float
    variant: str
    rate_bound_active: bool


def pretune(K: float, variant: str = 'step', rate_limit: float = 1.0,
            accel_limit: float = 1.0) -> LpTuning:
    """Pre-tune G_LP for a step of height K (method.md §2.1).

    Parameters
    ----------
    K : float > 0
        Step height: peak vehicle acceleration times scaling [m/s²].
    variant : {'step', 'drive'}
        ``'step'``: T = sqrt(K / accel_limit); ``'drive'``: that T / 1.5 (measured drives).
    rate_limit : float > 0
        Bound on the tilt rate of the step response [m/s³] (0.1 rad/s · g ≈ 1).
    accel_limit : float > 0
        Bound on the tilt acceleration [m/s⁴] (0.1 rad/s² · g ≈ 1).

    Returns
    -------
    LpTuning
        d solves max|ẏ| = rate_limit; when no d > 0 can (K/T <= rate_limit), d = 1.

    The study quotes d = 0.46 for K = 3 (its max|ẏ| is 0.984 m/s³) and 0.86 for
    K = 6 (0.85 here); the ``'drive'`` variant gives T = 1.63 s, d = 1.52 for K = 6, the urban
    drive's T/d of 1.6 s / 1.49.

    Examples
    --------
    >>> t = pretune(3.0)
    >>> round(t.lp_time_constant, 2), round(t.lp_damping, 2), round(t.tilt_rate_max, 9)
    (1.73, 0.44, 1.0)
    >>> round(pretune(6.0).lp_damping, 2)
    0.85
    """
    if not K > 0.0 or not rate_limit > 0.0 or not accel_limit > 0.0:
        raise ValueError(f'K = {K} m/s², rate_limit and accel_limit must be > 0')
    if variant not in ('step', 'drive'):
        raise ValueError(f'variant = {variant!r}, must be step or drive')
    T = math.sqrt(K / accel_limit) / (1.5 if variant == 'drive' else 1.0)
    target = math.log(K / (T * rate_limit))
    if target <= 0.0:
        d, active = 1.0, False
    else:
        hi = 2.0
        while _phi(hi) < target:
            hi *= 2.0
        d = brentq(lambda x: _phi(x) - target, 1e-9, hi, xtol=1e-14, rtol=1e-15)
        active = True
    rate, accel = step_response_peaks(K, d, T)
    return LpTuning(K, float(d), T, rate, accel, variant, active)


def scale_tuning(lp_damping: float, lp_time_constant: float, factor: float
                 ) -> tuple[float, float]:
    """Scale (d, T) by ``factor`` at constant T/d (the study's workspace trade-off)."""
    return lp_damping * factor, lp_time_constant * factor


# --------------------------------------------------------------------------------------
# Perception-threshold violations


@dataclass(frozen=True, slots=True)
class ViolationCount:
    """Perception-threshold violations of a tilt history.

    Attributes
    ----------
    events : int
        Episodes (rising edges) with tilt rate or acceleration above the threshold.
    per_minute : float
        events / duration [1/min].
    duration : float
        Evaluated time [s].
    rate_max : float
        Largest |ȧ_tilt| over both axes [m/s³].
    accel_max : float
        Largest |ä_tilt| over both axes [m/s⁴].
    """

    events: int
    per_minute: float
    duration: float
    rate_max: float
    accel_max: float


class PerceptionMonitor:
    """Streaming count of tilt perception-threshold violations (module docstring).

    Parameters
    ----------
    dt : float > 0
        Step [s].
    rate_threshold : float
        Tilt rate threshold [rad/s] (0.1), compared as ``g · threshold`` on ȧ_tilt.
    accel_threshold : float
        Tilt acceleration threshold [rad/s²] (0.1), as ``g · threshold`` on ä_tilt.
    """

    __slots__ = ('dt', 'rate_limit', 'accel_limit', 'events', 'samples', 'rate_max',
                 'accel_max', '_prev', '_rate', '_violating', '_started')

    def __init__(self, dt: float, rate_threshold: float = PERCEPTION_TILT_RATE,
                 accel_threshold: float = PERCEPTION_TILT_ACCEL) -> None:
        self.dt = dt
        self.rate_limit = GRAVITY * rate_threshold
        self.accel_limit = GRAVITY * accel_threshold
        self.events = 0
        self.samples = 0
        self.rate_max = 0.0
        self.accel_max = 0.0
        self._prev = [0.0, 0.0]
        self._rate = [0.0, 0.0]
        self._violating = False
        self._started = False

    def update(self, tilt_x: float, tilt_y: float) -> bool:
        """Add one sample of the tilt shares [m/s²]; True while violating."""
        violating = False
        if not self._started:
            self._prev[:] = [tilt_x, tilt_y]
            self._started = True
        for axis, value in ((0, tilt_x), (1, tilt_y)):
            rate = (value - self._prev[axis]) / self.dt
            accel = (rate - self._rate[axis]) / self.dt
            self._prev[axis], self._rate[axis] = value, rate
            self.rate_max = max(self.rate_max, abs(rate))
            self.accel_max = max(self.accel_max, abs(accel))
            if abs(rate) > self.rate_limit or abs(accel) > self.accel_limit:
                violating = True
        if violating and not self._violating:
            self.events += 1
        self._violating = violating
        self.samples += 1
        return violating

    def result(self) -> ViolationCount:
        """The count so far."""
        duration = self.samples * self.dt
        per_minute = 60.0 * self.events / duration if duration > 0.0 else 0.0
        return ViolationCount(self.events, per_minute, duration, self.rate_max, self.accel_max)


def count_tilt_violations(tilt_x: FloatArray, tilt_y: FloatArray, dt: float,
                          rate_threshold: float = PERCEPTION_TILT_RATE,
                          accel_threshold: float = PERCEPTION_TILT_ACCEL) -> ViolationCount:
    """Count perception violations of a sampled tilt history (see :class:`PerceptionMonitor`).

    Parameters
    ----------
    tilt_x, tilt_y : ndarray, shape (n,)
        Tilt shares a_tilt [m/s²], sampled every ``dt``, starting at rest.
    dt : float > 0
        Step [s].
    rate_threshold, accel_threshold : float
        [rad/s], [rad/s²].

    Returns
    -------
    ViolationCount
    """
    x = np.asarray(tilt_x, dtype=np.float64)
    y = np.asarray(tilt_y, dtype=np.float64)
    if x.size == 0:
        return ViolationCount(0, 0.0, 0.0, 0.0, 0.0)
    violating = np.zeros(x.shape[0], dtype=bool)
    rate_max = accel_max = 0.0
    for a in (x, y):
        rate = np.diff(a, prepend=a[0]) / dt
        accel = np.diff(rate, prepend=0.0) / dt
        rate_max = max(rate_max, float(np.max(np.abs(rate))))
        accel_max = max(accel_max, float(np.max(np.abs(accel))))
        violating |= (np.abs(rate) > GRAVITY * rate_threshold) | (
            np.abs(accel) > GRAVITY * accel_threshold)
    events = int(np.count_nonzero(violating[1:] & ~violating[:-1]) + int(violating[0]))
    duration = x.shape[0] * dt
    return ViolationCount(events, 60.0 * events / duration, duration, rate_max, accel_max)
