"""Wheel loads, force split and friction/lift limits (method.md §3 a-d)."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from wmds_common.core.vehicle import GRAVITY, VehicleParams
from wmds_motion_control.core.allocation import (
    allocate,
    friction_demand,
    Geometry,
    translational_forces,
    wheel_forces,
    wheel_loads,
    yaw_forces,
)

PROTOTYPE = VehicleParams(1302.0, 0.481, 2.30, 1177.0, 2.1, 0.15, 5.0, 1200.0, 1200.0, 1.0)
WORST = VehicleParams(2272.0, 0.67, 3.22, 1648.0, 2.94, 0.15, 5.0, 1200.0, 1200.0, 1.0)

vehicles = st.sampled_from([PROTOTYPE, WORST])
accel = st.floats(-8.0, 8.0)
yaw_acc = st.floats(-3.0, 3.0)


def cross(p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Z component of p × f for arrays of shape (..., 2)."""
    return p[..., 0] * f[..., 1] - p[..., 1] * f[..., 0]


@settings(deadline=None)
@given(vehicles, accel, accel)
def test_loads_sum_to_weight_and_balance_the_tilting_moment(v: VehicleParams, ax: float,
                                                            ay: float) -> None:
    g = Geometry.from_vehicle(v)
    a = np.array([ax, ay])
    fz = wheel_loads(a, g)
    assert fz.sum() == pytest.approx(v.mass * GRAVITY, rel=1e-12)
    # Moment of the loads about the CG's ground point equals the tilting moment m·h·a.
    moment = (fz[:, None] * g.positions).sum(axis=0)
    np.testing.assert_allclose(moment, -v.mass * v.cg_height * a, atol=1e-8)


def test_load_formula_of_the_method_for_the_front_wheel() -> None:
    g = Geometry.from_vehicle(PROTOTYPE)
    ax = 3.0
    expected = (PROTOTYPE.mass * GRAVITY / 3.0 - 2.0 * PROTOTYPE.mass * ax * PROTOTYPE.cg_height
                / (math.sqrt(3.0) * PROTOTYPE.triangle_edge))
    assert wheel_loads([ax, 0.0], g)[0] == pytest.approx(expected, rel=1e-12)


@settings(deadline=None)
@given(vehicles, accel, accel)
def test_translational_forces_produce_no_yaw_moment(v: VehicleParams, ax: float,
                                                    ay: float) -> None:
    g = Geometry.from_vehicle(v)
    a = np.array([ax, ay])
    f = translational_forces(a, wheel_loads(a, g))
    assert abs(cross(g.positions, f).sum()) < 1e-8
    np.testing.assert_allclose(f.sum(axis=0), v.mass * a, atol=1e-8)


@settings(deadline=None)
@given(vehicles, yaw_acc)
def test_yaw_forces_are_equal_tangential_and_give_the_yaw_moment(v: VehicleParams,
                                                                 q: float) -> None:
    g = Geometry.from_vehicle(v)
    f = yaw_forces(q, g)
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-9)
    assert cross(g.positions, f).sum() == pytest.approx(v.yaw_inertia * q, abs=1e-8)
    mags = np.hypot(f[:, 0], f[:, 1])
    np.testing.assert_allclose(mags, abs(q) * v.yaw_inertia
                               / (math.sqrt(3.0) * v.triangle_edge), atol=1e-9)
    # Wheel 1 pushes in +y for positive yaw (method.md §3 c).
    if q > 0:
        assert f[0, 1] > 0 and abs(f[0, 0]) < 1e-12


@settings(deadline=None)
@given(vehicles, accel, accel, yaw_acc)
def test_wheel_forces_sum_to_m_a_and_their_moment_to_theta_yaw_accel(
        v: VehicleParams, ax: float, ay: float, q: float) -> None:
    g = Geometry.from_vehicle(v)
    al = allocate([ax, ay], q, g, mu_max=10.0)
    if bool(al.friction_limited) or bool(al.wheel_lift):
        return  # only without a limit
    assert float(al.scale) == 1.0
    np.testing.assert_allclose(al.forces.sum(axis=0), v.mass * np.array([ax, ay]), atol=1e-7)
    assert cross(g.positions, al.forces).sum() == pytest.approx(v.yaw_inertia * q, abs=1e-7)
    f = wheel_forces([ax, ay], q, wheel_loads([ax, ay], g), g)
    np.testing.assert_allclose(al.forces, f)


@settings(deadline=None, max_examples=200)
@given(vehicles, st.floats(-20.0, 20.0), st.floats(-20.0, 20.0), st.floats(-10.0, 10.0),
       st.floats(0.3, 1.2))
def test_friction_limit_keeps_direction_and_bound(v: VehicleParams, ax: float, ay: float,
                                                  q: float, mu_max: float) -> None:
    g = Geometry.from_vehicle(v)
    al = allocate([ax, ay], q, g, mu_max=mu_max)
    assert np.all(al.friction <= mu_max * (1 + 1e-12))
    assert np.all(al.loads > 0.0)
    s = float(al.scale)
    assert 0.0 <= s <= 1.0
    np.testing.assert_allclose(al.accel, s * np.array([ax, ay]))
    assert float(al.yaw_accel) == pytest.approx(s * q)
    unlimited = friction_demand(wheel_forces([ax, ay], q, wheel_loads([ax, ay], g), g),
                                wheel_loads([ax, ay], g))
    limited = bool(np.max(unlimited) > mu_max)
    assert bool(al.friction_limited) == limited
    if limited and not al.wheel_lift:
        # The factor is the largest one: the limit is reached, not undershot.
        assert np.max(al.friction) == pytest.approx(mu_max, rel=1e-9)


def test_wheel_lift_is_flagged_and_the_demand_limited() -> None:
    g = Geometry.from_vehicle(PROTOTYPE)
    # 20 m/s² forward would lift the front wheel (limit about 13.5 m/s²).
    assert wheel_loads([20.0, 0.0], g)[0] < 0
    al = allocate([20.0, 0.0], 0.0, g, mu_max=PROTOTYPE.mu_max)
    assert bool(al.wheel_lift)
    assert bool(al.friction_limited)
    assert float(al.min_load_demand) < 0
    assert np.all(al.loads > 0.0)
    assert np.all(al.friction <= PROTOTYPE.mu_max * (1 + 1e-12))
    # Even a very permissive μ_max keeps the loads above the margin.
    al2 = allocate([20.0, 0.0], 0.0, g, mu_max=3.0, min_load_fraction=0.05)
    assert bool(al2.wheel_lift)
    assert np.min(al2.loads) >= 0.05 * g.weight_share * (1 - 1e-9)


def test_allocation_refuses_non_finite_demand() -> None:
    g = Geometry.from_vehicle(PROTOTYPE)
    with pytest.raises(ValueError, match='not finite'):
        allocate([math.nan, 0.0], 0.0, g, 1.0)


def test_vectorised_equals_single_steps() -> None:
    g = Geometry.from_vehicle(PROTOTYPE)
    rng = np.random.default_rng(1)
    a = rng.uniform(-15, 15, (50, 2))
    q = rng.uniform(-6, 6, 50)
    batch = allocate(a, q, g, 1.0)
    for k in range(50):
        one = allocate(a[k], q[k], g, 1.0)
        np.testing.assert_allclose(one.forces, batch.forces[k], atol=1e-9)
        assert bool(one.friction_limited) == bool(batch.friction_limited[k])
