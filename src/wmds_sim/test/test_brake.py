"""Lifting brake: the plant's drop against the model, the pad force, yaw, rest, sequence.

The plant's stop against simulate_stop, the pad force following the dynamic load,
yaw braking, rest without chatter, the brake's table with and without a drop.
"""

from collections.abc import Callable
import math
from typing import Any

import numpy as np
import pytest
from sim_helpers import Armed, keepalive, profile_config
from wmds_common.core.vehicle import GRAVITY
from wmds_sim.core.brake import (
    BrakeState,
    LiftingBrake,
    PadDrop,
    PadDropParams,
    simulate_stop,
    TRANSITIONS,
)
from wmds_sim.core.simulation import Simulation
from wmds_sim.core.types import CanFrame


@pytest.fixture
def armed() -> Callable[..., Armed]:
    """Build a simulation, close its relay and wait until the wheels carry the base."""

    def make(profile: str = 'prototype', **overrides: Any) -> Armed:
        sim = Simulation(profile_config(profile, **overrides))
        a = Armed(sim)
        a.run(0.3)
        assert sim.relay.closed
        a.run(sim.config.brake_reset_delay + 0.01)
        assert not sim.brake.state.on_pads
        return a

    return make


def _stop(a: Armed, v0: float, how: str) -> tuple[float, float, float, float, list[float]]:
    """Coast at v0, trip the relay; return (trip time, rest time, distance, relay open, speeds).

    ``speeds``: the speed after each step from the trip on.
    """
    sim = a.sim
    sim.dyn.set_motion(v0, 0.0, 0.0, [0.0] * 3)
    x0 = sim.dyn.x
    t_trip = sim.t
    a.keepalive = False  # on a trip the watchdog stops the keep-alive ...
    if how == 'open_command':  # ... after sending the open command
        a.step([CanFrame(0x0F0, b'\x00')])
    t_rest = None
    positions = []
    speeds = [sim.dyn.speed()]
    while sim.t < t_trip + 5.0:
        a.step()
        positions.append(sim.dyn.x)
        speeds.append(sim.dyn.speed())
        if sim.dyn.resting:
            t_rest = sim.t
            break
    assert t_rest is not None, 'the base did not come to rest'
    for _ in range(500):  # at rest: no creep, no chatter (the drop still going on)
        a.step()
        assert sim.dyn.x == positions[-1] and sim.dyn.speed() == 0.0
    assert sim.relay.opened_at is not None
    return t_trip, t_rest, sim.dyn.x - x0, sim.relay.opened_at, speeds


def _time_below(t0: float, dt: float, speeds: list[float] | np.ndarray, below: float) -> float:
    """Time from ``t0`` of the first of ``speeds`` (one per ``dt``) under ``below``."""
    return t0 + dt * int(np.flatnonzero(np.asarray(speeds) < below)[0])


@pytest.mark.parametrize('v0', [2.4, 10.0])
@pytest.mark.parametrize('how', ['open_command', 'missing_keepalive'])
def test_the_plants_emergency_stop_agrees_with_the_drop_model(armed, v0: float,
                                                              how: str) -> None:
    """Distance within 2 %, time to < 0.01 m/s within 10 ms, airborne time within 1 ms.

    The drop model (simulate_stop) has no tires: on the plant the wheels, still
    spinning while they touch in the first ~25 ms, push the base a little (their
    inertia), which leaves the prototype ~1 % more distance from 2.4 m/s.
    """
    a = armed('prototype')
    cfg = a.sim.config
    t_trip, t_rest, distance, t_open, speeds = _stop(a, v0, how)
    if how == 'open_command':
        assert t_open == pytest.approx(t_trip, abs=1e-9)
    else:  # the last keep-alive came before the trip; the module waits > 50 ms
        assert 0.030 < t_open - t_trip <= 0.051 + 1e-9
    model = simulate_stop(cfg.pad_drop, v0, release_delay=cfg.release_delay)
    coast = v0 * (t_open - t_trip)                 # before the relay opened
    assert distance == pytest.approx(coast + model.stop_distance, rel=0.02)
    dt = a.sim.dt
    t_plant = _time_below(t_trip, dt, speeds, 0.01) - t_open
    t_model = _time_below(0.0, 1e-3, model.speed, 0.01)
    assert t_plant == pytest.approx(t_model, abs=0.01)
    assert t_rest - t_open == pytest.approx(model.stop_time, abs=0.04)  # the last creep
    drop = a.sim.brake.drop
    assert drop is not None and model.airborne > 0.1
    assert drop.airborne == pytest.approx(model.airborne, abs=1e-3)
    # the drop settles on the pads later: then PADS_DOWN, the pads carry m g
    a.run(1.5)
    assert a.sim.brake.state is BrakeState.PADS_DOWN
    assert a.sim.brake.contact(dt) == (0.0, pytest.approx(cfg.plant.vehicle.mass * GRAVITY))


def test_the_pad_force_follows_the_dynamic_pad_load(armed) -> None:
    """Step by step: no braking while airborne, μ·N/m·dt with N the mean pad load."""
    a = armed('prototype')
    sim = a.sim
    cfg = sim.config
    m, mu = cfg.plant.vehicle.mass, cfg.plant.pad_friction
    sim.dyn.set_motion(2.4, 0.0, 0.0, [0.0] * 3)
    a.keepalive = False
    a.step([CanFrame(0x0F0, b'\x00')])
    assert sim.brake.state is BrakeState.DROPPING
    twin = PadDrop(cfg.pad_drop)                   # the same drop, followed alongside
    while not sim.brake.released:                 # the step that releases runs the drop
        a.step()
    twin.advance(sim.dt, 20)
    airborne_steps = braked = 0
    peak = (0.0, 0.0)                              # (mean pad load, Δv) of the hardest step
    while not sim.dyn.resting:
        wheel, pad = twin.advance(sim.dt, 20)
        u0 = sim.dyn.vx
        a.step()
        dv = u0 - sim.dyn.vx
        if sim.dyn.resting:
            break
        if wheel == 0.0 and pad == 0.0:            # airborne: nothing brakes
            assert dv == 0.0
            airborne_steps += 1
        elif wheel == 0.0:                         # on the pads alone: μ N / m
            assert dv == pytest.approx(mu * pad / m * sim.dt, rel=1e-9)
            braked += 1
            peak = max(peak, (pad, dv))
    assert airborne_steps > 100 and braked > 50
    assert sim.brake.drop is not None
    assert twin.airborne == pytest.approx(sim.brake.drop.airborne, abs=1e-12)
    # at the impact peak the pads brake far harder than the static μ m g
    assert peak[0] > 2.0 * m * GRAVITY
    assert peak[1] > 2.0 * mu * GRAVITY * sim.dt


def test_pads_brake_the_yaw_too(armed) -> None:
    a = armed('prototype')
    sim = a.sim
    a.keepalive = False
    a.step([CanFrame(0x0F0, b'\x00')])
    a.run(1.5)                                     # the drop at rest, settled
    assert sim.brake.state is BrakeState.PADS_DOWN
    sim.dyn.set_motion(0.0, 0.0, 2.0, [math.atan2(px, -py) for px, py in
                                       sim.config.plant.vehicle.wheel_positions])
    psi0 = sim.dyn.psi
    a.run(1.0)
    assert sim.dyn.resting and sim.dyn.r == 0.0
    pads = sim.config.plant.pad_positions
    n = 0.7 * sim.config.plant.vehicle.mass * GRAVITY / len(pads)
    moment = n * sum(math.hypot(x, y) for x, y in pads)
    decel = moment / sim.config.plant.vehicle.yaw_inertia
    assert sim.dyn.psi - psi0 == pytest.approx(2.0 ** 2 / (2 * decel), rel=0.02)


def test_drive_torque_no_longer_acts_on_the_pads(armed) -> None:
    a = armed('prototype')
    sim = a.sim
    a.keepalive = False
    a.step([CanFrame(0x0F0, b'\x00')])
    a.run(1.5)
    assert sim.brake.state is BrakeState.PADS_DOWN
    x = sim.dyn.x
    for _ in range(500):
        sim.dyn.step([1200.0] * 3, [0.0] * 3, contact=sim.brake.contact(sim.dt))
    assert sim.dyn.x == x and sim.dyn.omega[0] > 100.0  # the wheels spin in the air


def test_rearm_lifts_the_base_off_the_pads_after_the_reset_delay(armed) -> None:
    a = armed('prototype')
    sim = a.sim
    a.keepalive = False
    a.step([CanFrame(0x0F0, b'\x00')])
    a.run(0.1)
    assert sim.brake.state is BrakeState.DROPPING and not sim.relay.closed
    a.keepalive = True                     # armed again: 10 valid frames re-arm
    a.run(0.25)
    assert sim.relay.closed and sim.brake.state is BrakeState.DROPPING  # the drop goes on
    a.run(1.0)
    assert sim.brake.state is BrakeState.LIFTING
    a.run(0.5)
    assert sim.brake.state is BrakeState.PADS_UP
    assert sim.brake.contact(sim.dt) is None and sim.brake.drop is not None
    assert sim.brake.drop.height == 0.0    # back at the ride height on the wheels


def test_the_brake_table_one_way_in_and_out_of_every_state() -> None:
    states = {s for s, _ in TRANSITIONS} | set(TRANSITIONS.values())
    assert states == set(BrakeState)
    b = LiftingBrake(0.02, 0.5, BrakeState.PADS_UP)
    assert b.update(0.0, relay_closed=True, at_rest=True) is BrakeState.PADS_UP
    assert b.update(1.0, False, False) is BrakeState.DROPPING
    assert b.update(1.01, True, False) is BrakeState.DROPPING   # the springs finish the stroke
    assert b.update(1.02, True, False) is BrakeState.PADS_DOWN
    assert b.update(1.5, True, False) is BrakeState.PADS_DOWN   # not at rest: stays down
    assert b.update(2.0, True, True) is BrakeState.LIFTING
    assert b.update(2.2, False, True) is BrakeState.PADS_DOWN   # relay lost while lifting
    with pytest.raises(ValueError, match='release_delay'):
        LiftingBrake(-1.0)


def test_with_a_drop_the_pads_are_down_once_it_has_settled() -> None:
    drop = PadDrop(PadDropParams(mass=1302.0))
    b = LiftingBrake(0.02, 0.5, BrakeState.PADS_UP, drop)
    assert b.update(1.0, False, False) is BrakeState.DROPPING
    assert b.contact(1e-3) is None                          # the clamps still hold
    assert b.update(1.02, True, False) is BrakeState.DROPPING
    t = 1.02
    while b.update(t, True, False) is BrakeState.DROPPING:  # relay closed: no matter
        b.contact(1e-3)
        t += 1e-3
        assert t < 3.0
    assert drop.touched and drop.locked and b.pads_down_at == pytest.approx(t)
    assert b.contact(1e-3) == (0.0, pytest.approx(1302.0 * GRAVITY))
    assert b.update(t + 0.1, True, True) is BrakeState.LIFTING
    assert b.update(t + 0.6, True, True) is BrakeState.PADS_UP
    assert drop.height == 0.0 and not drop.locked and b.contact(1e-3) is None


def test_power_up_on_the_pads_with_the_relay_open() -> None:
    sim = Simulation(profile_config('prototype'))
    assert sim.brake.state is BrakeState.PADS_DOWN and not sim.relay.closed
    out = sim.run(0.2, [keepalive(1)])
    assert sim.brake.state is BrakeState.PADS_DOWN  # one keep-alive does not re-arm
    status = [f.data for f in out if f.arbitration_id == 0x0F1]
    assert status and all(d == b'\x00\x00' for d in status)
