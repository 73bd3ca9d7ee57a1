r"""Planar dynamics of the wheeled base: rigid body, three drive units, tires, pads.

Model
-----
- **Base**: a planar rigid body (x, y, ψ in `E`; mass m, yaw inertia Θ_zz) with
  its CG at the centre of the wheel triangle (method.md §3).
- **Drive unit i** at p_i: a steer axis (angle δ_i, inertia Θ_steer, viscous
  damping), a wheel (spin ω_i, inertia J at the wheel including the motor rotor
  through the gearbox) and a tire.
- **Motor torque**: the inverters' torque commands reach the shafts through a
  first-order lag of time constant τ_T (the closed current loop of the drive;
  the open-loop electrical time constant L_q/R = 0.18 mH / 19 mΩ ≈ 9.5 ms is
  compensated by the current controller) and are limited to the actuator limits
  (wheel_torque_max, steer_torque_max).
- **Tire**: Magic Formula forces (:mod:`.tire`) from transient slip. Each
  contact patch has a longitudinal and a lateral deflection ξ obeying the
  relaxation-length equations ``ξ̇_x = V_sx − (V_x,ref/σ_x) ξ_x`` and
  ``ξ̇_y = −V_y − (V_y,ref/σ_y) ξ_y`` with ``V_x,ref = max(|V_x|, |V_sx|)``,
  ``V_y,ref = max(|V_x|, |V_y|)``; in steady state ``κ' = ξ_x/σ_x`` and
  ``tan α' = ξ_y/σ_y`` equal the usual slips (κ bounded by ±1, α by ±45° for a
  wheel sliding at standstill). At standstill the patch is a spring (the base
  stands still without creep); a carcass damper (``τ ξ̇``) damps it.
- **Loads**: quasi-static, method.md [6], from the base's acceleration of the
  previous step (one step of lag breaks the algebraic loop). A load that would
  be negative is set to zero (wheel lift, counted in ``wheel_lift_steps``).
- **Rolling resistance**: a moment f_r F_z r_w on each wheel against its spin,
  smoothed by tanh over 0.02 m/s of rolling speed.
- **Lifting brake** (``on_pads=True``): the wheels have no contact; each pad j
  carries m g / n_pads and slides with Coulomb friction μ_pad against its own
  sliding velocity (translation and yaw are braked together). When a step would
  reverse the pads' motion the base is set at rest and stays there: no creep,
  no sign chatter.
- **The drop** (``contact=(W, N)``, while the pads drop: the brake's vertical
  model, :class:`wmds_sim.core.brake.PadDrop`, gives the mean wheel load W and pad
  load N over the step): each tire carries W / 3 (no quasi-static load transfer:
  the pads and the wheels share the pitch moment of the braking, which the
  vertical model leaves out), no wheel contact at W = 0; each pad carries
  N / n_pads and slides as above, so nothing brakes while the base is airborne
  (W = N = 0).

Integrator
----------
Fixed step (1 ms by default), semi-implicit (symplectic) Euler: forces from the
state at the start of the step, then the velocities, then the positions with the
new velocities. The tire deflections and the torque lags are advanced with the
exact solution of their linear equations over the step, the steer damping
implicitly. Work terms are evaluated with the mean of the old and new velocity,
which makes the energy ledger close exactly (up to rounding) for this scheme.

Neglected: pitch and roll, suspension and tire vertical dynamics, the steer
motors' reaction torque on the base, the tires' aligning and bore torques,
aerodynamic drag.

The step updates the state in place (:class:`BaseDynamics`): it runs 1000 times
per simulated second, so it uses plain floats and allocates nothing per step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

from wmds_common.core.vehicle import GRAVITY, VehicleParams

from .tire import combined_forces, TireParams

__all__ = ['PlantParams', 'EnergyLedger', 'BaseState', 'BaseDynamics', 'default_pad_positions',
           'kinetic_energy']


def default_pad_positions(vehicle: VehicleParams, edge_fraction: float = 0.25,
                          per_edge: int = 2) -> tuple[tuple[float, float], ...]:
    """The lifting units, ``per_edge`` on each triangle edge (default six), in `DS` [m].

    Parameters
    ----------
    vehicle : VehicleParams
        Geometry of the triangle.
    edge_fraction : float within (0, 0.5)
        Position of the first pad along each edge from its start corner; the
        last sits at ``1 − edge_fraction``, any others evenly between; a single
        one at the middle [-].
    per_edge : int >= 1
        Units on each edge [-].

    Returns
    -------
    tuple of (x, y)
        Pad positions from the CG [m].

    Examples
    --------
    >>> from wmds_common.core.vehicle import VehicleParams
    >>> v = VehicleParams(1302, 0.481, 2.30, 1177, 2.1, 0.15, 5, 1200, 1200, 1.0)
    >>> len(default_pad_positions(v))
    6
    """
    if not 0.0 < edge_fraction < 0.5:
        raise ValueError(f'pad_edge_fraction = {edge_fraction}, must be within (0, 0.5)')
    if per_edge < 1:
        raise ValueError(f'per_edge = {per_edge}, must be >= 1')
    if per_edge == 1:
        fractions: tuple[float, ...] = (0.5,)
    elif per_edge == 2:
        fractions = (edge_fraction, 1.0 - edge_fraction)
    else:
        span = 1.0 - 2.0 * edge_fraction
        fractions = tuple(edge_fraction + span * j / (per_edge - 1) for j in range(per_edge))
    corners = [tuple(float(c) for c in row) for row in vehicle.wheel_positions]
    pads = []
    for k in range(3):
        (ax, ay), (bx, by) = corners[k], corners[(k + 1) % 3]
        for f in fractions:
            pads.append((ax + f * (bx - ax), ay + f * (by - ay)))
    return tuple(pads)


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Everything the base dynamics needs.

    Attributes
    ----------
    vehicle : VehicleParams
        Mass, geometry, inertias, actuator limits (method.md §5).
    tire : TireParams
        The tire set.
    wheel_inertia : float > 0
        Spin inertia of one wheel at the wheel axis, motor rotor through the
        gearbox included [kg m²].
    torque_time_constant : float >= 0
        First-order lag of the motor torque (traction and steer) [s].
    steer_damping : float >= 0
        Viscous damping of each steer axis (bearings, gearbox) [N m s/rad].
    pad_friction : float > 0
        Sliding friction coefficient μ_pad of the brake pads [-].
    pad_positions : tuple of (x, y)
        Positions of the lifting units from the CG in `DS` [m].
    dt : float > 0
        Integration step [s].
    drive_efficiency : float within (0, 1]
        η of method.md §4 for the electrical energy [-].
    recuperation_limit : float <= 0
        P_min of method.md §4, the largest recuperated power (negative) [W].
    """

    vehicle: VehicleParams
    tire: TireParams
    wheel_inertia: float = 1.1
    torque_time_constant: float = 0.001
    steer_damping: float = 2.0
    pad_friction: float = 0.7
    pad_positions: tuple[tuple[float, float], ...] = ()
    dt: float = 0.001
    drive_efficiency: float = 0.8
    recuperation_limit: float = -29000.0

    def __post_init__(self) -> None:
        problems = []
        for name in ('wheel_inertia', 'pad_friction', 'dt'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                problems.append(f'{name} = {value}, must be > 0')
        for name in ('torque_time_constant', 'steer_damping'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                problems.append(f'{name} = {value}, must be >= 0')
        if not 0.0 < self.drive_efficiency <= 1.0:
            problems.append(f'drive_efficiency = {self.drive_efficiency}, must be within (0, 1]')
        if not self.recuperation_limit <= 0.0:
            problems.append(f'recuperation_limit = {self.recuperation_limit} W, must be <= 0')
        if problems:
            raise ValueError('; '.join(problems))
        if not self.pad_positions:
            object.__setattr__(self, 'pad_positions', default_pad_positions(self.vehicle))


@dataclass(slots=True)
class EnergyLedger:
    """Energy bookkeeping since the start [J].

    The balance ``ΔE_kin = drive_work + steer_work − tire_loss − rolling_loss −
    pad_loss − steer_damping_loss`` holds to rounding (:meth:`residual`).

    Attributes
    ----------
    drive_work, steer_work : float
        Mechanical work of the traction and steer motors (negative = recuperated) [J].
    electrical : float
        Battery-side energy per method.md §4 (η, P_min) [J].
    tire_loss : float
        Work lost in tire slip (includes the small elastic energy of the patch) [J].
    rolling_loss, pad_loss, steer_damping_loss : float
        Rolling resistance, pad friction, steer-axis damping [J].
    kinetic_start : float
        Kinetic energy when the ledger was reset [J].
    """

    drive_work: float = 0.0
    steer_work: float = 0.0
    electrical: float = 0.0
    tire_loss: float = 0.0
    rolling_loss: float = 0.0
    pad_loss: float = 0.0
    steer_damping_loss: float = 0.0
    kinetic_start: float = 0.0

    def residual(self, kinetic_now: float) -> float:
        """Energy balance error: ΔE_kin − (work in − losses) [J]."""
        supplied = (self.drive_work + self.steer_work - self.tire_loss - self.rolling_loss
                    - self.pad_loss - self.steer_damping_loss)
        return (kinetic_now - self.kinetic_start) - supplied


@dataclass(frozen=True, slots=True)
class BaseState:
    """The base's true motion at one instant (what the sensors measure).

    Attributes
    ----------
    t : float
        Time [s].
    x, y, yaw : float
        Pose of the CG in `E` [m, m, rad] (yaw continuous, not wrapped).
    vx, vy : float
        Velocity of the CG in `DS` (base_link) [m/s].
    yaw_rate : float
        ψ̇ [rad/s].
    ax, ay : float
        Acceleration of the CG in `DS` (base_link) over the last step [m/s²].
    """

    t: float
    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    yaw_rate: float
    ax: float
    ay: float


def kinetic_energy(dyn: BaseDynamics) -> float:
    """Kinetic energy of base, wheels and steer axes [J]."""
    p = dyn.params
    v = p.vehicle
    e = 0.5 * v.mass * (dyn.vx * dyn.vx + dyn.vy * dyn.vy) + 0.5 * v.yaw_inertia * dyn.r ** 2
    for i in range(3):
        e += 0.5 * p.wheel_inertia * dyn.omega[i] ** 2
        e += 0.5 * v.steer_inertia * dyn.steer_rate[i] ** 2
    return e


def _relax(xi: float, slip_velocity: float, rate: float, dt: float) -> float:
    """Exact step of ξ̇ = v − rate·ξ for constant v and rate >= 0."""
    a = rate * dt
    if a < 1e-9:
        return xi + slip_velocity * dt
    e = math.exp(-a)
    return xi * e + slip_velocity * (1.0 - e) / rate


class BaseDynamics:
    """State and step of the base (see the module docstring for the model).

    Parameters
    ----------
    params : PlantParams
        The model's parameters.

    Attributes
    ----------
    t : float
        Simulated time [s].
    x, y, psi : float
        Pose in `E` [m, m, rad].
    vx, vy : float
        CG velocity in `E` [m/s].
    r : float
        Yaw rate [rad/s].
    steer, steer_rate : list of 3 floats
        δ_i [rad] (continuous) and δ̇_i [rad/s].
    omega, wheel_angle : list of 3 floats
        Wheel spin [rad/s] and wheel angle [rad].
    drive_torque, steer_torque : list of 3 floats
        Torques acting on the wheel and steer axes after the lag and the limits [N m].
    fz, fx, fy, kappa, alpha : list of 3 floats
        Wheel loads [N], tire forces in wheel axes [N], effective slips [-, rad].
    ax, ay : float
        CG acceleration in `DS` over the last step [m/s²].
    on_pads : bool
        The pads carried the base in the last step.
    resting : bool
        On the pads and at rest.
    energy : EnergyLedger
        Energy bookkeeping.
    wheel_lift_steps : int
        Steps in which a wheel load came out negative (set to 0).
    """

    def __init__(self, params: PlantParams) -> None:
        self.params = params
        v = params.vehicle
        self._pos = [tuple(float(c) for c in row) for row in v.wheel_positions]
        self._pads = list(params.pad_positions)
        self._mg3 = v.mass * GRAVITY / 3.0
        self._transfer = 2.0 * v.mass * v.cg_height / (3.0 * v.r_drive ** 2)
        tau = params.torque_time_constant
        self._lag = 1.0 if tau <= 0.0 else 1.0 - math.exp(-params.dt / tau)
        self.t = 0.0
        self.x = self.y = self.psi = 0.0
        self.vx = self.vy = self.r = 0.0
        self.steer = [0.0, 0.0, 0.0]
        self.steer_rate = [0.0, 0.0, 0.0]
        self.omega = [0.0, 0.0, 0.0]
        self.wheel_angle = [0.0, 0.0, 0.0]
        self.drive_torque = [0.0, 0.0, 0.0]
        self.steer_torque = [0.0, 0.0, 0.0]
        self.xi_x = [0.0, 0.0, 0.0]
        self.xi_y = [0.0, 0.0, 0.0]
        self.fz = [self._mg3] * 3
        self.fx = [0.0, 0.0, 0.0]
        self.fy = [0.0, 0.0, 0.0]
        self.kappa = [0.0, 0.0, 0.0]
        self.alpha = [0.0, 0.0, 0.0]
        self.ax = self.ay = 0.0
        self.on_pads = False
        self.resting = False
        self.wheel_lift_steps = 0
        self.energy = EnergyLedger()

    # ------------------------------------------------------------------ set-up
    def set_motion(self, vx: float = 0.0, vy: float = 0.0, yaw_rate: float = 0.0,
                   steer: Sequence[float] | None = None, rolling: bool = True) -> None:
        """Set the base's velocity (in `DS` = `E` at ψ = 0) and the steer angles.

        With ``rolling`` the wheels spin at the speed of their hub along the
        wheel, so that no tire slips. Resets the energy ledger.
        """
        c, s = math.cos(self.psi), math.sin(self.psi)
        self.vx, self.vy = c * vx - s * vy, s * vx + c * vy
        self.r = float(yaw_rate)
        if steer is not None:
            self.steer = [float(d) for d in steer]
        self.steer_rate = [0.0, 0.0, 0.0]
        rw = self.params.vehicle.wheel_radius
        for i, (px, py) in enumerate(self._pos):
            vwx, vwy = vx - yaw_rate * py, vy + yaw_rate * px
            d = self.steer[i]
            along = math.cos(d) * vwx + math.sin(d) * vwy
            self.omega[i] = along / rw if rolling else 0.0
            self.xi_x[i] = self.xi_y[i] = 0.0
        self.resting = False
        self.reset_energy()

    def reset_energy(self) -> None:
        """Start a new energy ledger from the present kinetic energy."""
        self.energy = EnergyLedger(kinetic_start=kinetic_energy(self))

    # ------------------------------------------------------------------ outputs
    def body_velocity(self) -> tuple[float, float]:
        """CG velocity in `DS` (base_link) [m/s]."""
        c, s = math.cos(self.psi), math.sin(self.psi)
        return c * self.vx + s * self.vy, -s * self.vx + c * self.vy

    def state(self) -> BaseState:
        """The base's true motion now."""
        u, v = self.body_velocity()
        return BaseState(self.t, self.x, self.y, self.psi, u, v, self.r, self.ax, self.ay)

    def speed(self) -> float:
        """Speed of the CG [m/s]."""
        return math.hypot(self.vx, self.vy)

    # ------------------------------------------------------------------ step
    def step(self, drive_cmd: Sequence[float], steer_cmd: Sequence[float],
             on_pads: bool = False, contact: tuple[float, float] | None = None) -> None:
        """Advance one step.

        Per wheel: the traction torque (lag, limit), the tire (:meth:`_tire`:
        load, relaxed slips, forces) or, on the pads, no contact, the wheel spin;
        the steer axis (:meth:`_steer_axis`). Then the base
        (:meth:`_base_step`) and the battery side (:meth:`_battery`).

        Parameters
        ----------
        drive_cmd : sequence of 3 floats
            Traction torque commands at the wheels [N m] (limited to wheel_torque_max).
        steer_cmd : sequence of 3 floats
            Steer torque commands at the steer axes [N m] (limited to steer_torque_max).
        on_pads : bool
            The lifting brake carries the base: wheels without contact, pads sliding.
        contact : (float, float) or None
            The wheel and pad loads over the step [N, N] from the brake's vertical
            model (the means while the pads drop, the static loads once they are
            down); given, it rules and ``on_pads`` is not used. None: ``on_pads``
            decides (the wheels, or the pads, carry m g).
        """
        p = self.params
        veh = p.vehicle
        dt = p.dt
        rw = veh.wheel_radius
        J = p.wheel_inertia
        lag = self._lag
        tmax = veh.wheel_torque_max
        en = self.energy
        pos = self._pos
        drive_torque, omega = self.drive_torque, self.omega

        c, s = math.cos(self.psi), math.sin(self.psi)
        u = c * self.vx + s * self.vy
        v = -s * self.vx + c * self.vy
        r = self.r

        fbx = fby = mz = 0.0
        wheel_work = 0.0
        p_mech = 0.0
        fz_drop = -1.0
        no_wheel_contact = on_pads
        pad_load = 0.0
        if contact is not None:
            fz_drop = contact[0] / 3.0
            pad_load = contact[1]
            no_wheel_contact = fz_drop <= 0.0
        for i in range(3):
            cmd = max(-tmax, min(tmax, float(drive_cmd[i])))
            torque = drive_torque[i] + lag * (cmd - drive_torque[i])
            drive_torque[i] = torque
            w0 = omega[i]
            if no_wheel_contact:
                self.fz[i] = self.fx[i] = self.fy[i] = 0.0
                self.xi_x[i] = self.xi_y[i] = 0.0
                self.kappa[i] = self.alpha[i] = 0.0
                w1 = w0 + dt * torque / J
                m_rr = 0.0
                tire_fx = 0.0
            else:
                tire_fx, m_rr, fxb, fyb = self._tire(i, w0, u, v, r, fz_drop)
                w1 = w0 + dt * (torque - tire_fx * rw - m_rr) / J
                px, py = pos[i]
                fbx += fxb
                fby += fyb
                mz += px * fyb - py * fxb
            omega[i] = w1
            self.wheel_angle[i] += dt * w1
            w_mid = 0.5 * (w0 + w1)
            en.drive_work += torque * w_mid * dt
            en.rolling_loss += m_rr * w_mid * dt
            wheel_work -= tire_fx * rw * w_mid * dt
            p_mech += torque * w_mid
            p_mech += self._steer_axis(i, steer_cmd[i])

        if contact is None:
            self._base_step(fbx, fby, mz, c, s, on_pads, wheel_work)
        else:
            self._drop_step(fbx, fby, mz, c, s, wheel_work, pad_load)
        self._battery(p_mech)

    def _tire(self, i: int, w0: float, u: float, v: float, r: float, fz_drop: float = -1.0
              ) -> tuple[float, float, float, float]:
        """Load, relaxed slips and forces of wheel ``i`` in contact (state updated).

        ``w0`` is the wheel spin [rad/s], (u, v, r) the base's velocity in `DS`
        and yaw rate at the start of the step; ``fz_drop`` >= 0 the wheel's load
        during a drop [N] (< 0: the quasi-static load). Returns the longitudinal tire force
        [N], the rolling-resistance moment [N m] and the tire force in `DS` [N, N].
        """
        p = self.params
        tire = p.tire
        dt = p.dt
        rw = p.vehicle.wheel_radius
        sigma_x, sigma_y = tire.sigma_x, tire.sigma_y
        tau_x, tau_y = tire.tau_x, tire.tau_y
        px, py = self._pos[i]
        if fz_drop < 0.0:
            fz = self._mg3 - self._transfer * (self.ax * px + self.ay * py)
            if fz < 0.0:
                fz = 0.0
                self.wheel_lift_steps += 1
        else:
            fz = fz_drop
        self.fz[i] = fz
        d = self.steer[i]
        cd, sd = math.cos(d), math.sin(d)
        vwx = u - r * py
        vwy = v + r * px
        vlong = cd * vwx + sd * vwy
        vlat = -sd * vwx + cd * vwy
        vsx = w0 * rw - vlong
        xi_x0, xi_y0 = self.xi_x[i], self.xi_y[i]
        # the relaxation lengths: rate = max(|v_long|, |v_slip|) / σ
        ax_ = abs(vlong)
        avsx = abs(vsx)
        xi_x = _relax(xi_x0, vsx, (ax_ if ax_ > avsx else avsx) / sigma_x, dt)
        avlat = abs(vlat)
        xi_y = _relax(xi_y0, -vlat, (ax_ if ax_ > avlat else avlat) / sigma_y, dt)
        self.xi_x[i], self.xi_y[i] = xi_x, xi_y
        kappa = (xi_x + tau_x * (xi_x - xi_x0) / dt) / sigma_x
        alpha = math.atan((xi_y + tau_y * (xi_y - xi_y0) / dt) / sigma_y)
        self.kappa[i], self.alpha[i] = kappa, alpha
        fx, fy = combined_forces(tire, kappa, alpha, fz)
        self.fx[i], self.fy[i] = fx, fy
        m_rr = tire.rolling_resistance * fz * rw * math.tanh(w0 * rw / 0.02)
        return fx, m_rr, cd * fx - sd * fy, sd * fx + cd * fy

    def _steer_axis(self, i: int, command: float) -> float:
        """Steer axis ``i``: torque lag, limit, implicit viscous damping.

        Returns the mechanical power of its drive over the step [W].
        """
        p = self.params
        dt = p.dt
        smax = p.vehicle.steer_torque_max
        k = dt / p.vehicle.steer_inertia
        damping = p.steer_damping
        en = self.energy
        steer_torque, steer_rate = self.steer_torque, self.steer_rate
        scmd = max(-smax, min(smax, float(command)))
        storque = steer_torque[i] + self._lag * (scmd - steer_torque[i])
        steer_torque[i] = storque
        d0 = steer_rate[i]
        d1 = (d0 + k * storque) / (1.0 + k * damping)
        steer_rate[i] = d1
        self.steer[i] += dt * d1
        d_mid = 0.5 * (d0 + d1)
        en.steer_work += storque * d_mid * dt
        en.steer_damping_loss += damping * d1 * d_mid * dt
        return storque * d_mid

    def _base_step(self, fbx: float, fby: float, mz: float, c: float, s: float,
                   on_pads: bool, wheel_work: float) -> None:
        """The base, semi-implicit Euler: tire forces (``fbx``, ``fby`` in `DS`) and ``mz``.

        The forces are turned into `E`; on the pads the pad friction moves the base
        instead (:meth:`_pad_step`). ``wheel_work`` is the tires' work on the wheels
        over the step [J].
        """
        veh = self.params.vehicle
        m = veh.mass
        en = self.energy
        vx0, vy0, r0 = self.vx, self.vy, self.r
        if on_pads:
            ke0 = 0.5 * m * (vx0 * vx0 + vy0 * vy0) + 0.5 * veh.yaw_inertia * r0 * r0
            vx1, vy1, r1 = self._pad_step(vx0, vy0, r0, c, s)
            ke1 = 0.5 * m * (vx1 * vx1 + vy1 * vy1) + 0.5 * veh.yaw_inertia * r1 * r1
            en.pad_loss += ke0 - ke1
        else:
            vx1, vy1, r1 = self._tire_motion(fbx, fby, mz, c, s, wheel_work)
        self.on_pads = on_pads
        self._advance(vx0, vy0, vx1, vy1, r1, c, s)

    def _drop_step(self, fbx: float, fby: float, mz: float, c: float, s: float,
                   wheel_work: float, pad_load: float) -> None:
        """The base while the pads drop: the tire forces, then the pads' friction.

        As :meth:`_base_step` (same arguments), the pads carrying ``pad_load`` [N]
        in all: first the tire forces, then :meth:`_pad_step` on the velocities they
        give; nothing of the pads' while ``pad_load`` is 0 (the base airborne, or
        still on its wheels). A base at rest on its pads stays at rest while they carry.
        """
        veh = self.params.vehicle
        m = veh.mass
        en = self.energy
        vx0, vy0 = self.vx, self.vy
        if self.resting and pad_load > 0.0:
            vx1 = vy1 = r1 = 0.0
            en.tire_loss -= wheel_work
        else:
            vx1, vy1, r1 = self._tire_motion(fbx, fby, mz, c, s, wheel_work)
            if pad_load > 0.0:
                ke0 = 0.5 * m * (vx1 * vx1 + vy1 * vy1) + 0.5 * veh.yaw_inertia * r1 * r1
                vx1, vy1, r1 = self._pad_step(vx1, vy1, r1, c, s, pad_load)
                ke1 = 0.5 * m * (vx1 * vx1 + vy1 * vy1) + 0.5 * veh.yaw_inertia * r1 * r1
                en.pad_loss += ke0 - ke1
        self.on_pads = pad_load > 0.0
        self._advance(vx0, vy0, vx1, vy1, r1, c, s)

    def _tire_motion(self, fbx: float, fby: float, mz: float, c: float, s: float,
                     wheel_work: float) -> tuple[float, float, float]:
        """The velocities after the step under the tire forces alone (semi-implicit Euler).

        ``fbx, fby`` [N] in `DS`, turned into `E` by ``c, s``; ``mz`` [N m]. Books the
        tires' losses (``wheel_work``: their work on the wheels [J]); the base moves.
        """
        veh = self.params.vehicle
        dt = self.params.dt
        m = veh.mass
        vx0, vy0, r0 = self.vx, self.vy, self.r
        self.resting = False
        fX = c * fbx - s * fby
        fY = s * fbx + c * fby
        vx1 = vx0 + dt * fX / m
        vy1 = vy0 + dt * fY / m
        r1 = r0 + dt * mz / veh.yaw_inertia
        body_work = (fX * 0.5 * (vx0 + vx1) + fY * 0.5 * (vy0 + vy1)
                     + mz * 0.5 * (r0 + r1)) * dt
        self.energy.tire_loss -= body_work + wheel_work
        return vx1, vy1, r1

    def _advance(self, vx0: float, vy0: float, vx1: float, vy1: float, r1: float, c: float,
                 s: float) -> None:
        """End a step: the new velocities [m/s, rad/s], the acceleration in DS, the pose.

        ``vx0, vy0`` the earth-frame velocity before the step, ``c, s`` cos and sin of the
        yaw the forces were computed at (the acceleration is given in that frame).
        """
        dt = self.params.dt
        dvx, dvy = (vx1 - vx0) / dt, (vy1 - vy0) / dt
        self.ax = c * dvx + s * dvy
        self.ay = -s * dvx + c * dvy
        self.vx, self.vy, self.r = vx1, vy1, r1
        self.x += dt * vx1
        self.y += dt * vy1
        self.psi += dt * r1
        self.t += dt

    def _battery(self, p_mech: float) -> None:
        """The battery side (method.md §4): electrical energy of ``p_mech`` [W] over the step."""
        p = self.params
        if p_mech > 0.0:
            p_in = p_mech / p.drive_efficiency
        elif p_mech >= p.recuperation_limit:
            p_in = p_mech * p.drive_efficiency
        else:
            p_in = p.recuperation_limit
        self.energy.electrical += p_in * p.dt

    def _pad_step(self, vx: float, vy: float, r: float, c: float, s: float,
                  load: float | None = None) -> tuple[float, float, float]:
        """One step of pad friction on the base; returns the new (vx, vy, r) in `E`.

        The pads carry ``load`` [N] in all, shared equally; None: m g (statically).
        """
        if self.resting:
            return 0.0, 0.0, 0.0
        p = self.params
        veh = p.vehicle
        dt = p.dt
        if load is None:
            n = p.pad_friction * veh.mass * GRAVITY / len(self._pads)
        else:
            n = p.pad_friction * load / len(self._pads)
        fX = fY = mz = 0.0
        rel = []
        for (qx, qy) in self._pads:
            px, py = c * qx - s * qy, s * qx + c * qy
            wx, wy = vx - r * py, vy + r * px
            speed = math.hypot(wx, wy)
            rel.append((px, py, wx, wy))
            if speed > 0.0:
                fx, fy = -n * wx / speed, -n * wy / speed
                fX += fx
                fY += fy
                mz += px * fy - py * fx
        vx1 = vx + dt * fX / veh.mass
        vy1 = vy + dt * fY / veh.mass
        r1 = r + dt * mz / veh.yaw_inertia
        # would the step reverse the pads' sliding (on average)? Then the base stops.
        reverse = 0.0
        for (px, py, wx, wy) in rel:
            reverse += (vx1 - r1 * py) * wx + (vy1 + r1 * px) * wy
        if reverse <= 0.0:
            self.resting = True
            return 0.0, 0.0, 0.0
        return vx1, vy1, r1
