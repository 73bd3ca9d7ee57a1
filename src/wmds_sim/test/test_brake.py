"""Lifting brake: release delay, stopping distance and time, yaw braking, rest without chatter."""

from collections.abc import Callable
import math
from typing import Any

import pytest
from sim_helpers import Armed, keepalive, profile_config
from wmds_common.core.vehicle import GRAVITY
from wmds_sim.core.brake import BrakeState, LiftingBrake, TRANSITIONS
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


def _stop(a: Armed, v0: float, how: str) -> tuple[float, float, float, float]:
    """Coast at v0, trip the relay; return (trip time, stop time, distance, relay open time)."""
    sim = a.sim
    sim.dyn.set_motion(v0, 0.0, 0.0, [0.0] * 3)
    x0 = sim.dyn.x
    t_trip = sim.t
    a.keepalive = False  # on a trip the watchdog stops the keep-alive ...
    if how == 'open_command':  # ... after sending the open command
        a.step([CanFrame(0x0F0, b'\x00')])
    t_rest = None
    positions = []
    while sim.t < t_trip + 5.0:
        a.step()
        positions.append(sim.dyn.x)
        if sim.dyn.resting:
            t_rest = sim.t
            break
    assert t_rest is not None, 'the base did not come to rest'
    for _ in range(500):  # at rest: no creep, no chatter
        a.step()
        assert sim.dyn.x == positions[-1] and sim.dyn.speed() == 0.0
    assert sim.relay.opened_at is not None and sim.brake.pads_down_at is not None
    return t_trip, t_rest, sim.dyn.x - x0, sim.relay.opened_at


@pytest.mark.parametrize('v0', [2.4, 10.0])
@pytest.mark.parametrize('how', ['open_command', 'missing_keepalive'])
def test_emergency_stop_distance_and_time_match_the_pad_friction(armed, v0: float,
                                                                 how: str) -> None:
    a = armed('prototype')
    mu, delay = 0.7, 0.02
    t_trip, t_rest, distance, t_open = _stop(a, v0, how)
    decel = mu * GRAVITY
    if how == 'open_command':
        assert t_open == pytest.approx(t_trip, abs=1e-9)
    else:  # the last keep-alive came before the trip; the module waits > 50 ms
        assert 0.030 < t_open - t_trip <= 0.051 + 1e-9
    assert a.sim.brake.pads_down_at == pytest.approx(t_open + delay, abs=1e-9)
    # the base coasts during the release delay, then slides on the pads
    coast = v0 * (t_open - t_trip + delay)
    assert distance == pytest.approx(coast + v0 ** 2 / (2 * decel), rel=0.005, abs=0.005)
    assert t_rest - t_open == pytest.approx(delay + v0 / decel, abs=0.002)


def test_pads_brake_the_yaw_too(armed) -> None:
    a = armed('prototype')
    sim = a.sim
    sim.dyn.set_motion(0.0, 0.0, 2.0, [math.atan2(px, -py) for px, py in
                                       sim.config.plant.vehicle.wheel_positions])
    a.keepalive = False
    a.step([CanFrame(0x0F0, b'\x00')])
    a.run(0.02)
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
    a.run(0.05)
    assert sim.brake.state is BrakeState.PADS_DOWN
    x = sim.dyn.x
    for _ in range(500):
        sim.dyn.step([1200.0] * 3, [0.0] * 3, on_pads=True)
    assert sim.dyn.x == x and sim.dyn.omega[0] > 100.0  # the wheels spin in the air


def test_rearm_lifts_the_base_off_the_pads_after_the_reset_delay(armed) -> None:
    a = armed('prototype')
    sim = a.sim
    a.keepalive = False
    a.step([CanFrame(0x0F0, b'\x00')])
    a.run(0.1)
    assert sim.brake.state is BrakeState.PADS_DOWN and not sim.relay.closed
    a.keepalive = True                     # armed again: 10 valid frames re-arm
    a.run(0.25)
    assert sim.relay.closed and sim.brake.state is BrakeState.LIFTING
    a.run(0.5)
    assert sim.brake.state is BrakeState.PADS_UP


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


def test_power_up_on_the_pads_with_the_relay_open() -> None:
    sim = Simulation(profile_config('prototype'))
    assert sim.brake.state is BrakeState.PADS_DOWN and not sim.relay.closed
    out = sim.run(0.2, [keepalive(1)])
    assert sim.brake.state is BrakeState.PADS_DOWN  # one keep-alive does not re-arm
    status = [f.data for f in out if f.arbitration_id == 0x0F1]
    assert status and all(d == b'\x00\x00' for d in status)
