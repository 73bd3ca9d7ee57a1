"""Steer axis: the 90° step with the prototype's limits (method.md §3)."""

import math

import pytest
from sim_helpers import profile_config
from wmds_common.core.profiles import load_profile
from wmds_common.core.vehicle import VehicleParams
from wmds_sim.core.dynamics import BaseDynamics, PlantParams
from wmds_sim.core.servo import bang_bang_time, steer_servo_torque, SteerServoParams
from wmds_sim.core.tire import TIRE_SETS


def _step_time(profile: str, angle: float = math.pi / 2, tol: float = math.radians(1.0)
               ) -> tuple[float, float]:
    """Time until every steer axis is within ``tol`` of the target for good, and overshoot."""
    cfg = profile_config(profile)
    servo = cfg.inverters[3].servo
    assert servo is not None
    dyn = BaseDynamics(cfg.plant)
    settled = None
    overshoot = 0.0
    for _ in range(400):
        cmd = [steer_servo_torque(servo, angle - dyn.steer[i], dyn.steer_rate[i])
               for i in range(3)]
        dyn.step([0.0] * 3, cmd)
        err = max(abs(angle - d) for d in dyn.steer)
        overshoot = max(overshoot, max(d - angle for d in dyn.steer))
        if err > tol:
            settled = None
        elif settled is None:
            settled = dyn.t
    assert settled is not None
    return settled, overshoot


def test_90_degree_step_with_the_prototype_limits_runs_near_the_bang_bang_bound() -> None:
    v = VehicleParams.from_params(load_profile('prototype').for_node('plant'))
    bound = bang_bang_time(math.pi / 2, v.steer_inertia, v.steer_torque_max)
    # method.md's own formula: 2·sqrt(2·(π/4)·2.1 kg m²/1200 N m) = 0.105 s, not < 0.1 s
    assert bound == pytest.approx(0.1049, abs=1e-4)
    t, overshoot = _step_time('prototype')
    assert bound < t <= 1.15 * bound
    assert overshoot < math.radians(0.5)


def test_90_degree_step_takes_under_100_ms_with_the_mbs_steer_inertia() -> None:
    t, overshoot = _step_time('mbs_study')
    assert t < 0.1
    assert overshoot < math.radians(0.5)


def test_small_steps_follow_the_position_bandwidth() -> None:
    sp = SteerServoParams(inertia=2.1, torque_max=1200.0, bandwidth=120.0, speed_gain=400.0)
    v = VehicleParams(1302, 0.481, 2.30, 1177, 2.1, 0.15, 5, 1200, 1200, 1.0)
    dyn = BaseDynamics(PlantParams(v, TIRE_SETS['press_on_band'], steer_damping=0.0))
    target = 0.01
    for _ in range(int(round(1.0 / 120.0 / 0.001)) + 3):  # one time constant (+ lag)
        dyn.step([0.0] * 3, [steer_servo_torque(sp, target - d, r)
                             for d, r in zip(dyn.steer, dyn.steer_rate, strict=True)])
    # first-order response: about 1 − 1/e of the step after one time constant
    assert 0.55 * target < dyn.steer[0] < 0.8 * target
    with pytest.raises(ValueError, match='bandwidth'):
        SteerServoParams(2.1, 1200.0, bandwidth=0.0)
