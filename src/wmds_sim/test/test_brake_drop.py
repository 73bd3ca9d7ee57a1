"""The drop of the lifting brake's pads and the stop (core.brake.simulate_stop).

Independent figures: the static load of the base on its pads (m·g) and its height
(stroke − clearance, less the pads' compression); the braking impulse μ·∫N dt equal
to the momentum lost; no braking while no contact patch touches the ground; with
levers that only just lift the base, the slide of v²/(2 μ g) after the pads touch.
"""

import math

import numpy as np
import pytest
from wmds_sim.core.brake import PadDropParams, simulate_stop

G = 9.80665


def test_the_base_settles_on_its_pads_at_their_stroke() -> None:
    p = PadDropParams(mass=1302.0)
    r = simulate_stop(p, 0.0, horizon=2.0)
    # (the run ends once settled: the contacts carry the weight within 1 %)
    assert r.pad_load[-1] == pytest.approx(p.mass * G, rel=0.02)   # the pads carry the base
    assert r.wheel_load[-1] == 0.0
    squeeze = p.mass * G / (p.pad_units * p.pad_stiffness)
    assert r.height[-1] == pytest.approx(p.pad_stroke - p.pad_clearance - squeeze, abs=2e-4)


def test_the_default_prototype_jumps_and_nothing_brakes_in_the_air() -> None:
    p = PadDropParams(mass=1302.0)
    r = simulate_stop(p, 2.4)
    assert r.airborne > 0.02                     # a short jump off every contact patch
    flying = (r.pad_load == 0.0) & (r.wheel_load == 0.0) & (r.t > 0.005)
    i = np.flatnonzero(flying[:-1] & flying[1:])
    assert i.size and np.all(r.speed[i + 1] == r.speed[i])   # no contact, no braking
    # the braking impulse of the dynamic pad load equals the momentum lost
    moving = r.speed > 0.0
    impulse = p.pad_friction * np.sum(r.pad_load[moving]) * 1e-3   # 1 ms records
    assert impulse == pytest.approx(p.mass * 2.4, rel=0.08)        # the mass, pads included
    assert r.decel_peak > r.decel_mean > 0.0
    assert r.stop_time < math.inf and r.stop_distance > 0.0


def test_gentle_levers_slide_the_textbook_distance() -> None:
    m = 2272.0
    weight = m * G / 6                           # levers that only just reach the lock
    p = PadDropParams(mass=m, lever_force_start=1.05 * weight, lever_force_end=0.98 * weight,
                      pad_damping=20000.0)
    v0 = 2.4
    r = simulate_stop(p, v0)
    assert r.airborne < 0.05                     # at most a hop at the lock
    touch = r.t[np.argmax(r.pad_load > 0.0)]
    slide = v0 ** 2 / (2 * p.pad_friction * G)
    expected = v0 * (touch + r.airborne) + slide
    # (a few per cent short: while the pads lift the base they carry more than m·g)
    assert r.stop_distance == pytest.approx(expected, rel=0.08)
    assert r.stop_distance < expected


def test_bad_parameters_are_refused_naming_them() -> None:
    with pytest.raises(ValueError, match='pad_clearance = 0.05 m must be below pad_stroke'):
        PadDropParams(mass=1000.0, pad_clearance=0.05)
    with pytest.raises(ValueError, match='pad_friction = 0.0, must be'):
        PadDropParams(mass=1000.0, pad_friction=0.0)
    with pytest.raises(ValueError, match='pad_damping = -1.0, must be'):
        PadDropParams(mass=1000.0, pad_damping=-1.0)
    with pytest.raises(ValueError, match='pad_units = 0, must be an integer'):
        PadDropParams(mass=1000.0, pad_units=0)
    with pytest.raises(ValueError, match='pad_units × pad_mass = 1200 kg must be below the mass'):
        PadDropParams(mass=1000.0, pad_mass=200.0)
    with pytest.raises(ValueError, match='speed'):
        simulate_stop(PadDropParams(mass=1000.0), -1.0)
    with pytest.raises(ValueError, match='release_delay'):
        simulate_stop(PadDropParams(mass=1000.0), 1.0, release_delay=-0.1)


def test_the_release_delay_only_adds_the_coast() -> None:
    p = PadDropParams(mass=1302.0)
    r0, r1 = simulate_stop(p, 2.4), simulate_stop(p, 2.4, release_delay=0.02)
    assert r1.stop_distance == pytest.approx(r0.stop_distance + 2.4 * 0.02, abs=1e-9)
    assert r1.stop_time == pytest.approx(r0.stop_time + 0.02, abs=1e-9)
    assert r1.airborne == r0.airborne
