r"""The lifting brake (method.md §6): its sequence, and the drop of its pads.

The clamps hold pre-loaded springs while the relay powers them. States and
transitions (the table is :data:`TRANSITIONS`):

``PADS_UP``
    Normal operation: the wheels carry the base. Relay opens → ``DROPPING``.
``DROPPING``
    The clamps let go ``release_delay`` after the relay opened (the magnets'
    decay; default 20 ms); then the knee levers push the pads down and the
    vertical motion of the base is integrated (:class:`PadDrop`): the wheels and
    the pads carry whatever their contacts carry at that instant, possibly
    nothing (the base is thrown off every contact patch). Once released the
    springs finish the stroke whatever the relay does: when the drop has settled
    on the pads (:attr:`PadDrop.settled`) → ``PADS_DOWN``. Without a drop model
    (``drop=None``, the sequence alone) the pads carry at once after the delay.
``PADS_DOWN``
    The pads carry the base statically and brake it by sliding friction; the
    wheels have no contact. Relay closed and the base at rest → ``LIFTING``.
``LIFTING``
    The clamps are re-cocked (assumed: by an actuator, ``reset_delay``,
    default 0.5 s; the prototype may need a manual reset). Relay opens →
    ``PADS_DOWN``; after the delay → ``PADS_UP`` (the vertical state is put back
    at the ride height on the wheels; the re-cocking itself is not modelled).

The plant starts in ``PADS_DOWN`` (relay open at power-up) unless told otherwise.

The drop (issue 15, item 5): :class:`PadDrop` is the one implementation of the
vertical dynamics of the base when the springs release (their energy can throw the
base off every contact patch for a short time before the pads take hold) and of the
*dynamic* pad load; the plant sub-steps it at :data:`DROP_DT` while a drop is in
progress (:meth:`LiftingBrake.contact`) and :func:`simulate_stop` runs it alone with
a straight slide. Parameters in :class:`PadDropParams` (the profile's ``plant``
section), the published ones and the assumptions named.

Examples
--------
>>> b = LiftingBrake(release_delay=0.02, reset_delay=0.5, state=BrakeState.PADS_UP)
>>> b.update(0.0, relay_closed=False, at_rest=False)
<BrakeState.DROPPING: 'dropping'>
>>> b.update(0.0195, False, False), b.update(0.02, False, False)
(<BrakeState.DROPPING: 'dropping'>, <BrakeState.PADS_DOWN: 'pads_down'>)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
import enum
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ['BrakeState', 'TRANSITIONS', 'LiftingBrake', 'DROP_DT', 'PadDropParams', 'PadDrop',
           'StopResult', 'simulate_stop']

FloatArray = NDArray[np.float64]

#: Step of the vertical drop dynamics [s] (the plant runs 20 of them per 1 ms step while
#: a drop is in progress; the light pad on its ground contact needs it).
DROP_DT = 5e-5

#: Standard gravity [m/s²] (the value of wmds_common.core.vehicle.GRAVITY).
_G = 9.80665


class BrakeState(enum.Enum):
    """States of the lifting brake."""

    PADS_UP = 'pads_up'
    DROPPING = 'dropping'
    PADS_DOWN = 'pads_down'
    LIFTING = 'lifting'

    @property
    def on_pads(self) -> bool:
        """The pads carry the base statically (the wheels have no contact)."""
        return self in (BrakeState.PADS_DOWN, BrakeState.LIFTING)


#: (state, event) → next state. Events: relay_open, relay_closed_at_rest, delay_over
#: (from DROPPING: the drop has settled on the pads).
TRANSITIONS: dict[tuple[BrakeState, str], BrakeState] = {
    (BrakeState.PADS_UP, 'relay_open'): BrakeState.DROPPING,
    (BrakeState.DROPPING, 'delay_over'): BrakeState.PADS_DOWN,
    (BrakeState.PADS_DOWN, 'relay_closed_at_rest'): BrakeState.LIFTING,
    (BrakeState.LIFTING, 'relay_open'): BrakeState.PADS_DOWN,
    (BrakeState.LIFTING, 'delay_over'): BrakeState.PADS_UP,
}


# --------------------------------------------------------------------------------------
# The drop of the pads: vertical dynamics, dynamic pad load (issue 15 item 5)


@dataclass(frozen=True, slots=True)
class PadDropParams:
    """The lifting units and the vertical contacts (the profile's ``plant`` section).

    Published (method.md §5, §6): ``pad_stroke`` 39 mm, ``pad_clearance`` 10 mm in
    operation, six ``pad_units``, ``pad_load_max`` 8688 N per pad, ``pad_friction``
    0.7-1.0, the band tyres' ``wheel_stiffness`` 1036 N/mm. **Assumptions** (no
    source; to be measured on the prototype): the knee lever's force at the pad over
    the stroke (``lever_force_start`` → ``lever_force_end``, linear; the springs relax
    while the lever's advantage grows), the moving mass of a pad unit, the pad contact
    stiffness and damping, the tyre damping. With the defaults the six units push
    24 kN → 15 kN against the prototype's 12.8 kN weight and store 0.76 kJ, of which
    0.37 kJ lift the base by the 29 mm left after the clearance: the rest throws it up
    off every contact patch for a short time, as the hardware test showed ("a short
    jump of the base").

    Attributes
    ----------
    mass : float > 0
        Total mass of the base, the pad units included [kg] (the profile's ``mass``).
    pad_units : int >= 1
        Lifting units (pads) [-].
    pad_stroke, pad_clearance : float > 0
        Pad stroke and ground clearance of the pads in operation [m]; clearance < stroke.
    lever_force_start, lever_force_end : float > 0
        Force of one unit's knee lever at the pad, at the start and at the end of the
        stroke [N]; at the end the lever locks (over centre) and carries the load.
    pad_mass : float > 0
        Moving mass of one pad unit [kg]; ``pad_units`` × it below ``mass``.
    pad_stiffness, pad_damping : float > 0, >= 0
        Contact of one pad with the ground [N/m], [N s/m].
    wheel_stiffness, wheel_damping : float > 0, >= 0
        Vertical contact of one of the three wheels [N/m], [N s/m].
    pad_friction : float > 0
        Sliding friction μ_pad [-]; the braking force is μ_pad times the *dynamic*
        pad load.
    pad_load_max : float > 0
        Largest load of one pad [N] (reported when exceeded, not limited).
    """

    mass: float
    pad_units: int = 6
    pad_stroke: float = 0.039
    pad_clearance: float = 0.010
    lever_force_start: float = 4000.0
    lever_force_end: float = 2500.0
    pad_mass: float = 1.5
    pad_stiffness: float = 1.0e6
    pad_damping: float = 3000.0
    wheel_stiffness: float = 1.036e6
    wheel_damping: float = 2000.0
    pad_friction: float = 0.7
    pad_load_max: float = 8688.0

    def __post_init__(self) -> None:
        problems = []
        for name in ('mass', 'pad_stroke', 'pad_clearance', 'lever_force_start',
                     'lever_force_end', 'pad_mass', 'pad_stiffness', 'wheel_stiffness',
                     'pad_friction', 'pad_load_max'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                problems.append(f'{name} = {value}, must be a finite number > 0')
        for name in ('pad_damping', 'wheel_damping'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                problems.append(f'{name} = {value}, must be a finite number >= 0')
        if isinstance(self.pad_units, bool) or not isinstance(self.pad_units, int) \
                or self.pad_units < 1:
            problems.append(f'pad_units = {self.pad_units}, must be an integer >= 1')
        if problems:
            raise ValueError('; '.join(problems))
        if not self.pad_clearance < self.pad_stroke:
            raise ValueError(f'pad_clearance = {self.pad_clearance} m must be below '
                             f'pad_stroke = {self.pad_stroke} m (the pads must reach the '
                             f'ground)')
        if not self.pad_units * self.pad_mass < self.mass:
            raise ValueError(f'pad_units × pad_mass = {self.pad_units * self.pad_mass:g} kg '
                             f'must be below the mass {self.mass:g} kg (the pads are part '
                             f'of it)')

    @classmethod
    def from_params(cls, values: Mapping[str, Any]) -> PadDropParams:
        """Build from parameter values named as the fields (checked values of the profile)."""
        return cls(**{f.name: values[f.name] for f in fields(cls)})

    def lever_force(self, x: float) -> float:
        """Force of one knee lever at the pad at extension ``x`` in [0, pad_stroke] [N]."""
        f = min(max(x / self.pad_stroke, 0.0), 1.0)
        return self.lever_force_start + (self.lever_force_end - self.lever_force_start) * f

    @property
    def spring_energy(self) -> float:
        """Energy the units release over the whole stroke [J]."""
        return (self.pad_units * 0.5 * (self.lever_force_start + self.lever_force_end)
                * self.pad_stroke)


class PadDrop:
    r"""The vertical state of the base and its pad units, and its step.

    The one implementation of the drop's dynamics: the plant's brake
    (:meth:`LiftingBrake.contact`) and :func:`simulate_stop` step it.

    Model (semi-implicit Euler, :meth:`step`): the base (the mass less the pad units;
    height z, velocity w, upwards positive) on three wheel contacts W = 3 (k_w·δ +
    c_w·δ̇) (δ > 0 the tyres' compression, W >= 0); each pad unit of mass m_p at
    extension x below the base, pushed down by its knee lever F(x) and up by its
    ground contact N = k_p·δ + c_p·δ̇ (δ > 0 its penetration, N >= 0), the base pushed
    up by the units. At the end of the stroke the lever locks: the pads move with the
    base (a plastic impact: momentum kept) and the whole mass rides on the pad
    contacts.

    Parameters
    ----------
    params : PadDropParams
    gravity : float > 0
        [m/s²].

    Attributes
    ----------
    z, w : float
        Base height [m] (0 where the unloaded tyres touch) and vertical velocity [m/s].
    x, xd : float
        Pad extension below the base [m] and its rate [m/s].
    locked : bool
        The knee levers are over centre (end of the stroke).
    pad_load, wheel_load : float
        Total pad and wheel contact loads of the last step (the forces it used) [N].
    touched : bool
        A pad has touched the ground since the release.
    airborne : float
        Time with no load on any contact patch since a pad first touched [s].
    airborne_phases : int
        Separate such phases [-].
    pad_load_peak : float
        Largest load of one pad since the release [N].
    """

    __slots__ = ('params', 'gravity', 'm_base', 'z_ride', '_kw3', '_cw3', 'z', 'w', 'x', 'xd',
                 'locked', 'pad_load', 'wheel_load', 'touched', 'airborne', 'airborne_phases',
                 'pad_load_peak', '_flying')

    def __init__(self, params: PadDropParams, gravity: float = _G) -> None:
        if not (math.isfinite(gravity) and gravity > 0.0):
            raise ValueError(f'gravity = {gravity} m/s², must be > 0')
        self.params = params
        self.gravity = gravity
        self.m_base = params.mass - params.pad_units * params.pad_mass
        self._kw3 = 3.0 * params.wheel_stiffness
        self._cw3 = 3.0 * params.wheel_damping
        #: static ride height on the wheels [m]
        self.z_ride = -params.mass * gravity / self._kw3
        self.begin()

    def begin(self) -> None:
        """A new drop: on the wheels (:meth:`reset_on_wheels`), its figures cleared."""
        self.reset_on_wheels()
        self.touched = self._flying = False
        self.airborne = 0.0
        self.airborne_phases = 0
        self.pad_load_peak = 0.0

    def reset_on_wheels(self) -> None:
        """At rest at the ride height, the pads up and cocked (the last drop's figures kept)."""
        self.z = self.z_ride
        self.w = self.x = self.xd = 0.0
        self.locked = False
        self.pad_load = 0.0
        self.wheel_load = self.params.mass * self.gravity
        self._flying = False

    def reset_on_pads(self) -> None:
        """At rest on the locked pads, statically loaded (the last drop's figures kept)."""
        p = self.params
        self.reset_on_wheels()
        squeeze = p.mass * self.gravity / (p.pad_units * p.pad_stiffness)
        self.z = self.z_ride + p.pad_stroke - p.pad_clearance - squeeze
        self.x = p.pad_stroke
        self.locked = True
        self.pad_load = p.mass * self.gravity
        self.wheel_load = 0.0

    @property
    def height(self) -> float:
        """Base height above its ride height on the wheels [m]."""
        return self.z - self.z_ride

    @property
    def settled(self) -> bool:
        """The pads are down and the vertical motion has died out.

        A pad has touched; the base and the pads move less than 1 mm/s; the contacts
        carry the weight within 1 %. Usually on the locked levers, the wheels off the
        ground; levers too weak to lock settle with the wheels still carrying a share.
        """
        weight = self.params.mass * self.gravity
        return (self.touched and abs(self.w) < 1e-3 and abs(self.xd) < 1e-3
                and abs(self.pad_load + self.wheel_load - weight) < 1e-2 * weight)

    def settle(self) -> None:
        """Put the settled drop at its static state: the loads carry the weight exactly.

        On locked levers: :meth:`reset_on_pads` (the figures of the drop kept); else
        the wheel and pad loads scaled to the weight, the motion stopped.
        """
        weight = self.params.mass * self.gravity
        if self.locked:
            self.reset_on_pads()
        else:
            f = weight / (self.pad_load + self.wheel_load)
            self.pad_load *= f
            self.wheel_load *= f
            self.w = self.xd = 0.0
        self._flying = False

    def step(self, dt: float) -> None:
        """Advance ``dt`` [s]: contact forces from the state now, then velocities, positions."""
        p = self.params
        n_u = p.pad_units
        z, w, x, xd = self.z, self.w, self.x, self.xd
        gap = p.pad_clearance + (z - self.z_ride) - x        # pad bottom above the ground
        n1 = 0.0
        if gap < 0.0:
            n1 = -p.pad_stiffness * gap - p.pad_damping * (w - xd)
            if n1 < 0.0:
                n1 = 0.0
            self.touched = True
        wl = 0.0
        if z < 0.0:
            wl = -self._kw3 * z - self._cw3 * w
            if wl < 0.0:
                wl = 0.0
        g = self.gravity
        if self.locked:
            w += ((n_u * n1 + wl) / p.mass - g) * dt
            z += w * dt
        else:
            f = p.lever_force(x)
            acc_base = (n_u * f + wl) / self.m_base - g
            acc_pad = (n1 - f) / p.pad_mass - g                # absolute, upwards positive
            w_new = w + acc_base * dt
            pad_vel = (w - xd) + acc_pad * dt
            xd = w_new - pad_vel
            w = w_new
            z += w * dt
            x += xd * dt
            if x >= p.pad_stroke:                             # the knee lever locks
                x = p.pad_stroke
                w = (self.m_base * w + n_u * p.pad_mass * (w - xd)) / p.mass
                xd = 0.0
                self.locked = True
        self.z, self.w, self.x, self.xd = z, w, x, xd
        self.pad_load = n_u * n1
        self.wheel_load = wl
        if n1 > self.pad_load_peak:
            self.pad_load_peak = n1
        flying = self.touched and n1 == 0.0 and wl == 0.0
        if flying:
            self.airborne += dt
            if not self._flying:
                self.airborne_phases += 1
        self._flying = flying

    def advance(self, duration: float, steps: int) -> tuple[float, float]:
        """``steps`` steps over ``duration`` [s]; return the mean (wheel, pad) load [N].

        The means keep the impulses ∫W dt and ∫N dt of the sub-steps, so a slide
        braked with μ·mean N over ``duration`` loses the momentum the sub-steps give.
        """
        h = duration / steps
        wheel = pad = 0.0
        for _ in range(steps):
            self.step(h)
            wheel += self.wheel_load
            pad += self.pad_load
        return wheel / steps, pad / steps


class LiftingBrake:
    """The brake's state over time, and its drop.

    Parameters
    ----------
    release_delay : float >= 0
        From the relay opening to the clamps letting go of the springs [s].
    reset_delay : float >= 0
        From the relay closing (base at rest) to the wheels carrying again [s].
    state : BrakeState
        Initial state.
    drop : PadDrop or None
        The vertical dynamics of the drop; None: the sequence alone (the pads carry
        at once after ``release_delay``).
    drop_dt : float > 0
        Step of the drop dynamics [s].

    Attributes
    ----------
    state : BrakeState
        The present state.
    since : float
        When the present state was entered [s].
    relay_opened_at : float or None
        When the relay last opened while the pads were up [s].
    pads_down_at : float or None
        When the pads last took the load statically (the drop settled) [s].
    drop : PadDrop or None
        The vertical state (its figures: ``airborne``, ``pad_load_peak``, ...).
    """

    def __init__(self, release_delay: float = 0.02, reset_delay: float = 0.5,
                 state: BrakeState = BrakeState.PADS_DOWN, drop: PadDrop | None = None,
                 drop_dt: float = DROP_DT) -> None:
        for name, value in (('release_delay', release_delay), ('reset_delay', reset_delay)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} = {value} s, must be >= 0')
        if not (math.isfinite(drop_dt) and drop_dt > 0.0):
            raise ValueError(f'drop_dt = {drop_dt} s, must be > 0')
        self.release_delay = release_delay
        self.reset_delay = reset_delay
        self.state = state
        self.since = 0.0
        self.relay_opened_at: float | None = None
        self.pads_down_at: float | None = None
        self.drop = drop
        self.drop_dt = drop_dt
        self._t = 0.0
        if drop is not None:
            if state.on_pads:
                drop.reset_on_pads()
            else:
                drop.reset_on_wheels()

    def _go(self, event: str, t: float) -> None:
        nxt = TRANSITIONS[(self.state, event)]
        self.state = nxt
        self.since = t
        if nxt is BrakeState.DROPPING:
            self.relay_opened_at = t
            if self.drop is not None:
                self.drop.begin()
        elif nxt is BrakeState.PADS_DOWN and event == 'delay_over':
            self.pads_down_at = t
            if self.drop is not None:
                self.drop.settle()
        elif nxt is BrakeState.PADS_UP and self.drop is not None:
            self.drop.reset_on_wheels()

    @property
    def released(self) -> bool:
        """Dropping, and the clamps have let go (the drop dynamics run)."""
        return (self.state is BrakeState.DROPPING
                and self._t - self.since >= self.release_delay - 1e-9)

    def update(self, t: float, relay_closed: bool, at_rest: bool) -> BrakeState:
        """Advance to time ``t`` [s] with the relay's state; return the new state."""
        self._t = t
        s = self.state
        if s is BrakeState.PADS_UP and not relay_closed:
            self._go('relay_open', t)
        if self.state is BrakeState.DROPPING:
            if self.released and (self.drop is None or self.drop.settled):
                self._go('delay_over', t)
        elif self.state is BrakeState.PADS_DOWN and relay_closed and at_rest:
            self._go('relay_closed_at_rest', t)
        elif self.state is BrakeState.LIFTING:
            if not relay_closed:
                self._go('relay_open', t)
            elif t - self.since >= self.reset_delay - 1e-9:
                self._go('delay_over', t)
        return self.state

    def contact(self, dt: float) -> tuple[float, float] | None:
        """The (wheel, pad) loads over the coming ``dt`` [s] [N], or None.

        While the drop is in progress: their means over ``dt``, the drop sub-stepped
        at about ``drop_dt``. With the pads down (``PADS_DOWN``, ``LIFTING``): the
        settled drop's static loads. None while the wheels carry the base statically
        (``PADS_UP``, the release delay) or without a drop model.
        """
        drop = self.drop
        if drop is None or self.state is BrakeState.PADS_UP:
            return None
        if self.state is BrakeState.DROPPING:
            if not self.released:
                return None
            return drop.advance(dt, max(1, int(round(dt / self.drop_dt))))
        return drop.wheel_load, drop.pad_load


# --------------------------------------------------------------------------------------
# The stop on the drop model alone


@dataclass(frozen=True, slots=True)
class StopResult:
    """An emergency stop from the relay opening (t = 0) to standstill.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    speed, height, pad_load, wheel_load : ndarray, shape (N,)
        Horizontal speed [m/s]; base height above its ride height [m]; total pad and
        wheel load [N].
    stop_time : float
        Relay open to standstill [s] (inf if not reached within the horizon).
    stop_distance : float
        Distance slid [m].
    decel_mean, decel_peak : float
        v0 / stop_time and the largest μ·pad load / mass [m/s²].
    airborne : float
        Time with no load on any contact patch (no pad, no wheel carries: the base
        flies, or rises faster than the pad contacts relax) after the pads first
        touched [s].
    pad_overload : bool
        A pad load above ``pad_load_max`` occurred.
    pad_load_peak : float
        Largest load of one pad [N].
    """

    t: FloatArray
    speed: FloatArray
    height: FloatArray
    pad_load: FloatArray
    wheel_load: FloatArray
    stop_time: float
    stop_distance: float
    decel_mean: float
    decel_peak: float
    airborne: float
    pad_overload: bool
    pad_load_peak: float


def simulate_stop(params: PadDropParams, speed: float, dt: float = DROP_DT,
                  horizon: float = 3.0, gravity: float = _G,
                  release_delay: float = 0.0) -> StopResult:
    """Drop the pads while the base rolls straight at ``speed``; run to rest.

    The relay opens at t = 0; the clamps let go at ``release_delay``; from then the
    vertical dynamics are :class:`PadDrop`'s, stepped at ``dt``. Horizontally the
    base and the pads slide at μ_pad·N (the dynamic pad load); the wheels roll freely
    (the drive train is decoupled), so nothing brakes while the base flies.

    Parameters
    ----------
    params : PadDropParams
    speed : float >= 0
        Speed when the relay opens [m/s].
    dt : float > 0
        Integration step [s].
    horizon : float > 0
        Longest time simulated [s].
    gravity : float > 0
        [m/s²].
    release_delay : float >= 0
        Relay open → the clamps let go (the profile's ``release_delay``) [s].

    Returns
    -------
    StopResult
    """
    if not (math.isfinite(speed) and speed >= 0.0):
        raise ValueError(f'speed = {speed} m/s, must be >= 0')
    if not (dt > 0.0 and horizon > dt):
        raise ValueError(f'dt = {dt} s, horizon = {horizon} s: need 0 < dt < horizon')
    if not (math.isfinite(release_delay) and release_delay >= 0.0):
        raise ValueError(f'release_delay = {release_delay} s, must be >= 0')
    p = params
    drop = PadDrop(p, gravity)
    m = p.mass
    u = speed
    s = 0.0
    coast = int(round(release_delay / dt))
    steps = int(math.ceil(horizon / dt))
    every = max(1, int(round(1e-3 / dt)))
    rec_t, rec_u, rec_z, rec_n, rec_w = [], [], [], [], []
    decel_peak = 0.0
    stop_time = math.inf
    for k in range(steps):
        if k >= coast:
            drop.step(dt)
        n = drop.pad_load
        if u > 0.0:
            decel = p.pad_friction * n / m
            decel_peak = max(decel_peak, decel)
            u_new = max(0.0, u - decel * dt)
            s += 0.5 * (u + u_new) * dt
            u = u_new
            if u == 0.0:
                stop_time = (k + 1) * dt
        if k % every == 0:
            rec_t.append(k * dt)
            rec_u.append(u)
            rec_z.append(drop.height)
            rec_n.append(n)
            rec_w.append(drop.wheel_load)
        if u == 0.0 and (k - coast) * dt > 0.5 and drop.settled:
            break                                       # at rest on the pads, settled
    return StopResult(t=np.array(rec_t), speed=np.array(rec_u), height=np.array(rec_z),
                      pad_load=np.array(rec_n), wheel_load=np.array(rec_w),
                      stop_time=stop_time, stop_distance=s,
                      decel_mean=speed / stop_time if stop_time > 0 else 0.0,
                      decel_peak=decel_peak, airborne=drop.airborne,
                      pad_overload=drop.pad_load_peak > p.pad_load_max,
                      pad_load_peak=drop.pad_load_peak)
