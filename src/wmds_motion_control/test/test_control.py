"""The motion controller: set-ups, PI with anti-windup, limits, desired state, batch plan."""

import dataclasses
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from wmds_common.core.vehicle import VehicleParams
from wmds_motion_control.core.config import MotionControlConfig, Setup
from wmds_motion_control.core.control import (
    Level,
    limit_messages,
    MeasuredState,
    MotionController,
    plan_drive,
    YawAccelEstimator,
)

PROTOTYPE = VehicleParams(1302.0, 0.481, 2.30, 1177.0, 2.1, 0.15, 5.0, 1200.0, 1200.0, 1.0)


def ideal_drive(ref: np.ndarray, dt: float, controller: MotionController | None = None
                ) -> tuple[np.ndarray, np.ndarray, list]:
    """Integrate the reference ideally (the base follows it), stepping a controller."""
    v_e = np.zeros(2)
    r = psi = 0.0
    vel, rates, results = [], [], []
    for k in range(len(ref)):
        c, s = math.cos(psi), math.sin(psi)
        v_ds = np.array([c * v_e[0] + s * v_e[1], -s * v_e[0] + c * v_e[1]])
        vel.append(v_ds)
        rates.append(r)
        if controller is not None:
            state = MeasuredState(v_ds[0], v_ds[1], r, psi, ref[k, 0], ref[k, 1], ref[k, 2])
            results.append(controller.step(k * dt, ref[k], state))
        v_e = v_e + np.array([c * ref[k, 0] - s * ref[k, 1], s * ref[k, 0] + c * ref[k, 1]]) * dt
        psi += r * dt + 0.5 * ref[k, 2] * dt * dt
        r += ref[k, 2] * dt
    return np.array(vel), np.array(rates), results


def reference_series(n: int, dt: float) -> np.ndarray:
    """Accelerate, change lane, brake to standstill, spin, reverse, stop (every branch)."""
    t = (np.arange(n) + 0.5) * dt
    ref = np.zeros((n, 3))
    ref[:, 0] = np.select([t < 2, (t > 4) & (t < 6), (t > 7) & (t < 9), (t > 9) & (t < 11)],
                          [2.0, -2.0, -1.0, 1.0], 0.0)
    ref[:, 1] = np.select([(t > 2) & (t < 3), (t > 3) & (t < 4)], [1.5, -1.5], 0.0)
    ref[:, 2] = np.select([(t > 6) & (t < 6.5), (t > 6.5) & (t < 7)], [1.0, -1.0], 0.0)
    return ref


@pytest.mark.parametrize('setup', list(Setup))
def test_plan_drive_equals_the_step_object(setup: Setup) -> None:
    dt = 0.01
    ref = reference_series(1200, dt)
    cfg = MotionControlConfig(setup=setup)
    mc = MotionController(PROTOTYPE, cfg)
    vel, rates, results = ideal_drive(ref, dt, mc)
    plan = plan_drive(ref, vel, rates, dt, PROTOTYPE, cfg)
    for name in ('steer_angle', 'steer_rate', 'wheel_torque', 'wheel_speed', 'wheel_load',
                 'friction', 'slip_angle'):
        stepped = np.array([getattr(x, name) for x in results])
        np.testing.assert_allclose(stepped, getattr(plan, name), atol=1e-8, err_msg=name)
    backward = np.array([x.backward for x in results])
    assert backward.any(), 'the series should contain backward rolling'
    assert plan.steer_rate_limited.any(), 'and the re-orientation for the spin'
    assert not any(x.flags.friction_limited or x.flags.torque_limited for x in results)


@pytest.mark.parametrize('setup', list(Setup))
@pytest.mark.parametrize('gain', [1.0, 10.0])
def test_plan_drive_equals_the_step_objects_distribution_bit_for_bit(
        setup: Setup, gain: float) -> None:
    """One implementation: the plan runs the step's stages on arrays, the same numbers.

    Each sample of the plan equals MotionController._distribute (the step after its
    desired state and PI) given the same demand, state and limits, exactly; gain 10
    (20 m/s², lower friction and torque limits) drives the wheel-lift, friction,
    torque and steer-rate limits.
    """
    dt = 0.01
    ref = reference_series(1200, dt) * gain
    vel, rates, _ = ideal_drive(ref, dt)
    cfg = MotionControlConfig(setup=setup)
    vehicle = PROTOTYPE if gain == 1.0 else dataclasses.replace(PROTOTYPE, mu_max=0.6,
                                                                wheel_torque_max=300.0)
    plan = plan_drive(ref, vel, rates, dt, vehicle, cfg, initial_steer=(0.3, -0.2, 1.0))
    mc = MotionController(vehicle, cfg, initial_steer=(0.3, -0.2, 1.0))
    srm = cfg.steer_rate_max
    rows = [mc._distribute(ref[k].tolist(), ref[k].tolist(), float(vel[k, 0]),
                           float(vel[k, 1]), float(rates[k]), dt if k else 0.0,
                           srm * (dt if k else cfg.max_step), srm)
            for k in range(len(ref))]
    for name, field in (('steer_angle', 'steer'), ('steer_rate', 'rate'),
                        ('wheel_torque', 'torque'), ('wheel_speed', 'speed'),
                        ('wheel_load', 'loads'), ('friction', 'friction'),
                        ('slip_angle', 'slip'), ('wheel_force', 'forces'),
                        ('hub_velocity', 'hub'), ('demand_scale', 'scale'),
                        ('wheel_lift', 'lift'), ('friction_limited', 'over'),
                        ('torque_limited', 'torque_limited'),
                        ('steer_rate_limited', 'limited')):
        stepped = np.array([getattr(d, field) for d in rows])
        np.testing.assert_array_equal(getattr(plan, name), stepped, err_msg=name)
    if gain > 1.0:
        assert plan.friction_limited.any() and plan.torque_limited.any()
        assert plan.wheel_lift.any() and plan.steer_rate_limited.any()


def test_four_setups_agree_when_slip_and_error_are_zero() -> None:
    dt = 0.01
    ref = reference_series(1200, dt)
    outputs = {}
    for setup in Setup:
        # A stiff tire (no slip) and a base that follows its demand (no error).
        cfg = MotionControlConfig(setup=setup, cornering_stiffness=1e13)
        _, _, results = ideal_drive(ref, dt, MotionController(PROTOTYPE, cfg))
        outputs[setup] = (np.array([x.steer_angle for x in results]),
                          np.array([x.wheel_torque for x in results]))
    base = outputs[Setup.KIN_OLC]
    for setup, (steer, torque) in outputs.items():
        np.testing.assert_allclose(steer, base[0], atol=1e-7, err_msg=setup.value)
        np.testing.assert_allclose(torque, base[1], atol=1e-5, err_msg=setup.value)


def test_dynamic_setup_adds_slip_into_the_turn() -> None:
    dt = 0.01
    ref = reference_series(400, dt)
    kin = ideal_drive(ref, dt, MotionController(PROTOTYPE, MotionControlConfig(
        setup=Setup.KIN_OLC)))[2]
    dyn = ideal_drive(ref, dt, MotionController(PROTOTYPE, MotionControlConfig(
        setup=Setup.DYN_OLC)))[2]
    k = 250  # in the lane change, a_y = 1.5 m/s²
    assert np.all(dyn[k].slip_angle > 0)  # the wheels steer further into the turn
    np.testing.assert_allclose(dyn[k].steer_angle - kin[k].steer_angle, dyn[k].slip_angle,
                               atol=1e-9)


def test_closed_loop_integrates_the_error_and_open_loop_does_not() -> None:
    dt = 0.005
    state = MeasuredState(velocity_x=5.0)  # measured acceleration stays zero
    clc = MotionController(PROTOTYPE, MotionControlConfig(setup=Setup.DYN_CLC))
    olc = MotionController(PROTOTYPE, MotionControlConfig(setup=Setup.DYN_OLC))
    for k in range(41):
        rc = clc.step(k * dt, [0.5, 0.0, 0.0], state)
        ro = olc.step(k * dt, [0.5, 0.0, 0.0], state)
    # KI = 5 1/s, error 0.5 m/s² for 0.2 s: I = 0.5 m/s².
    assert rc.correction[0] == pytest.approx(5.0 * 0.5 * 0.2, rel=1e-9)
    assert rc.demand[0] == pytest.approx(1.0, rel=1e-9)
    assert ro.demand[0] == 0.5 and ro.correction[0] == 0.0


@settings(max_examples=15, deadline=None)
@given(st.floats(-8.0, 8.0), st.floats(-8.0, 8.0), st.floats(-5.0, 5.0))
def test_anti_windup_bounds_the_integrator(ex: float, ey: float, eq: float) -> None:
    cfg = MotionControlConfig(setup=Setup.KIN_CLC, integrator_limit=(0.7, 0.7, 0.4))
    mc = MotionController(PROTOTYPE, cfg)
    clamped = limited = False
    for k in range(200):
        res = mc.step(k * 0.01, [ex, ey, eq], MeasuredState(velocity_x=3.0))
        assert np.all(np.abs(mc.integral) <= np.array([0.7, 0.7, 0.4]) + 1e-12)
        clamped = clamped or res.flags.integrator_clamped
        limited = limited or res.flags.friction_limited
    if max(abs(ex) * 5 * 2, abs(ey) * 5 * 2) > 0.7 or abs(eq) * 5 * 2 > 0.4:
        assert clamped or limited


def test_integrator_does_not_wind_up_against_the_friction_limit() -> None:
    cfg = MotionControlConfig(setup=Setup.KIN_CLC)
    mc = MotionController(PROTOTYPE, cfg)
    # 12 m/s² asked, μ_max = 1: the demand is limited; the base reaches only ~9.8.
    for k in range(200):
        res = mc.step(k * 0.01, [12.0, 0.0, 0.0], MeasuredState(velocity_x=3.0, accel_x=9.5))
        assert res.flags.friction_limited
    assert mc.integral[0] == 0.0  # frozen while the demand is limited
    assert np.max(res.friction) <= 1.0 + 1e-12


def test_integrators_reset() -> None:
    mc = MotionController(PROTOTYPE, MotionControlConfig(setup=Setup.DYN_CLC))
    for k in range(10):
        mc.step(k * 0.01, [1.0, 0.0, 0.0], MeasuredState())
    assert mc.integral[0] > 0
    mc.reset_integrators()
    assert not np.any(mc.integral)


def test_limits_raise_their_flags_and_messages() -> None:
    weak = dataclasses.replace(PROTOTYPE, wheel_torque_max=100.0)
    cfg = MotionControlConfig(setup=Setup.KIN_OLC, steer_rate_max=1.0)
    mc = MotionController(weak, cfg)
    mc.step(0.0, [0.0, 0.0, 0.0], MeasuredState(velocity_x=5.0))
    res = mc.step(0.01, [3.0, 0.0, 0.0], MeasuredState(velocity_x=5.0))
    assert res.flags.torque_limited and not res.flags.friction_limited
    assert np.max(np.abs(res.wheel_torque)) == pytest.approx(100.0)
    assert res.flags.torque_demand > 100.0
    # Standing, a sideways demand asks for a 90° re-orientation in 10 ms.
    standing = MotionController(weak, cfg)
    standing.step(0.02, [0.0, 0.0, 0.0], MeasuredState())
    res = standing.step(0.03, [0.0, 0.5, 0.0], MeasuredState())
    assert res.flags.steer_rate_limited
    np.testing.assert_allclose(np.abs(res.steer_angle), 0.01 * 1.0)
    assert res.flags.steer_rate_demand == pytest.approx(math.pi / 2 / 0.01)
    assert 'steer_rate_limit' in {m.key for m in limit_messages(res.flags, weak, cfg)}
    res = mc.step(0.04, [25.0, 0.0, 0.0], MeasuredState(velocity_x=5.0))
    assert res.flags.wheel_lift and res.flags.friction_limited
    msgs = {m.key: m for m in limit_messages(res.flags, weak, cfg)}
    assert msgs['wheel_lift'].level == Level.ERROR
    assert 'lift' in msgs['wheel_lift'].text and ' N ' in msgs['wheel_lift'].text
    res = mc.step(0.05, [0.0, 11.0, 0.0], MeasuredState(velocity_x=5.0))
    msgs = {m.key: m for m in limit_messages(res.flags, weak, cfg)}
    assert res.flags.friction_limited and not res.flags.wheel_lift
    assert msgs['friction_limit'].level == Level.WARN
    assert 'mu_max = 1' in msgs['friction_limit'].text
    res = mc.step(0.06, [3.0, 0.0, 0.0], MeasuredState(velocity_x=5.0))
    msgs = {m.key: m for m in limit_messages(res.flags, weak, cfg)}
    assert msgs['torque_limit'].level == Level.WARN
    assert 'wheel_torque_max = 100 N m' in msgs['torque_limit'].text


def test_backward_rolling_negates_the_torque() -> None:
    cfg = MotionControlConfig(setup=Setup.DYN_OLC)
    mc = MotionController(PROTOTYPE, cfg)
    reversing = MeasuredState(velocity_x=-2.0)
    res = mc.step(0.0, [1.0, 0.0, 0.0], reversing)  # braking while reversing
    assert np.all(res.backward)
    np.testing.assert_allclose(res.steer_angle, 0.0, atol=1e-12)  # no 180° turn
    assert np.all(res.wheel_torque > 0) and np.all(res.wheel_speed < 0)
    res = mc.step(0.01, [-1.0, 0.0, 0.0], reversing)
    assert np.all(res.wheel_torque < 0)


def test_standstill_orients_along_the_demand() -> None:
    mc = MotionController(PROTOTYPE, MotionControlConfig(setup=Setup.DYN_CLC))
    res = mc.step(0.0, [0.0, 1.0, 0.0], MeasuredState())
    np.testing.assert_allclose(np.abs(res.steer_angle), math.pi / 2, atol=1e-12)
    np.testing.assert_allclose(np.abs(res.wheel_torque),
                               res.wheel_load * 1.0 / 9.80665 * PROTOTYPE.wheel_radius)
    res = mc.step(0.01, [0.0, 0.0, 0.0], MeasuredState())
    np.testing.assert_allclose(np.abs(res.steer_angle), math.pi / 2, atol=1e-12)  # held
    assert not np.any(res.wheel_torque)


def test_desired_state_is_pulled_towards_the_measured_state() -> None:
    cfg = MotionControlConfig(setup=Setup.KIN_OLC, desired_state_time_constant=0.5)
    mc = MotionController(PROTOTYPE, cfg)
    mc.step(0.0, [0.0, 0.0, 0.0], MeasuredState(velocity_x=0.0))
    for k in range(1, 51):
        res = mc.step(k * 0.01, [0.0, 0.0, 0.0], MeasuredState(velocity_x=2.0))
    # After 0.5 s = τ the desired velocity has covered 1 − 1/e of the gap.
    assert res.desired_velocity[0] == pytest.approx(2.0 * (1 - math.exp(-1.0)), rel=1e-9)


def test_a_gap_restarts_the_desired_state() -> None:
    cfg = MotionControlConfig(setup=Setup.DYN_CLC)
    mc = MotionController(PROTOTYPE, cfg)
    mc.step(0.0, [1.0, 0.0, 0.0], MeasuredState())
    mc.step(0.01, [1.0, 0.0, 0.0], MeasuredState())
    assert mc.integral[0] > 0
    res = mc.step(1.0, [0.0, 0.0, 0.0], MeasuredState(velocity_x=3.0))
    assert res.desired_velocity[0] == 3.0 and mc.integral[0] == 0.0


def test_bad_input_is_refused() -> None:
    mc = MotionController(PROTOTYPE, MotionControlConfig())
    with pytest.raises(ValueError, match='not finite'):
        mc.step(0.0, [math.nan, 0.0, 0.0], MeasuredState())
    with pytest.raises(ValueError, match='not finite'):
        mc.step(0.0, [0.0, 0.0, 0.0], MeasuredState(yaw=math.inf))
    mc.step(1.0, [0.0, 0.0, 0.0], MeasuredState())
    with pytest.raises(ValueError, match='before the previous'):
        mc.step(0.5, [0.0, 0.0, 0.0], MeasuredState())


def test_yaw_accel_estimator_follows_a_ramp() -> None:
    est = YawAccelEstimator(0.02)
    for k in range(200):
        value = est.update(k * 0.005, 0.3 * k * 0.005)
    assert value == pytest.approx(0.3, rel=1e-6)
    assert est.update(0.995, 0.0) == value  # time going backwards is ignored
    est2 = YawAccelEstimator(0.0)
    est2.update(0.0, 0.0)
    assert est2.update(0.01, 0.01) == pytest.approx(1.0)
