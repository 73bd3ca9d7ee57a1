"""The ideal MCA core (wmds_mca.core.mca): properties, discretisation, checks, pre-tuning."""

import doctest
import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from wmds_common.core.params import ConfigError
from wmds_common.core.profiles import load_profile, PROFILES
from wmds_mca.core import maneuvers, mca
from wmds_mca.core.mca import (
    BaseState,
    count_tilt_violations,
    discretize_lowpass,
    earth_to_ds,
    GRAVITY,
    LowPass,
    Mca,
    mca_problems,
    McaParams,
    PerceptionMonitor,
    pretune,
    stability_problems,
    step_response,
    step_response_peaks,
    tilt_angles,
)

STUDY_SETS = [(0.46, 1.73), (0.86, 2.45), (1.34, 1.44), (1.49, 1.60), (1.07, 1.22),
              (1.18, 1.34), (0.86, 1.05), (0.94, 1.15), (1.16, 1.33), (0.93, 1.14)]


def test_doctests() -> None:
    assert doctest.testmod(mca).failed == 0


def make(dt: float = 0.005, **kw: object) -> Mca:
    values: dict[str, object] = {'dt': dt, 'scaling': 1.0, 'lp_damping': 1.49,
                                 'lp_time_constant': 1.6}
    values.update(kw)
    return Mca(McaParams(**values))  # type: ignore[arg-type]


finite = st.floats(-30.0, 30.0, allow_nan=False)
inputs = st.lists(st.tuples(finite, finite, st.floats(-3.0, 3.0)), min_size=1, max_size=300)
bases = st.one_of(st.none(), st.builds(BaseState, st.floats(-200, 200), st.floats(-200, 200),
                                       st.floats(-10, 10), st.floats(-20, 20),
                                       st.floats(-20, 20)))
param_sets = st.fixed_dictionaries({
    'dt': st.sampled_from([0.001, 0.005, 0.01, 0.02]),
    'scaling': st.floats(0.01, 1.0),
    'lp_damping': st.floats(0.05, 5.0),
    'lp_time_constant': st.floats(0.05, 2.0),
    'tilt_rate_limit': st.floats(0.01, 1.0),
    'tilt_max_accel': st.floats(0.0, 8.0),
    'tilt_accel_limiter': st.booleans(),
    'tilt_accel_limit': st.floats(0.01, 5.0),
})


@settings(max_examples=150, deadline=None)
@given(param_sets, inputs, bases)
def test_tilt_plus_wheel_share_is_the_scaled_input_and_the_tilt_rate_stays_limited(
        params: dict, samples: list, base: BaseState | None) -> None:
    m = Mca(McaParams(**params))
    limit = GRAVITY * params['tilt_rate_limit'] * params['dt']
    prev = 0.0, 0.0
    for a_x, a_y, yaw_rate in samples:
        out = m.step(a_x, a_y, yaw_rate, base)
        k = params['scaling']
        assert out.tilt_x + out.accel_x == pytest.approx(k * a_x, abs=1e-12)
        assert out.tilt_y + out.accel_y == pytest.approx(k * a_y, abs=1e-12)
        assert abs(out.tilt_x - prev[0]) <= limit * (1 + 1e-12) + 1e-15
        assert abs(out.tilt_y - prev[1]) <= limit * (1 + 1e-12) + 1e-15
        assert abs(out.tilt_x) <= params['tilt_max_accel'] + 1e-15
        assert abs(out.tilt_y) <= params['tilt_max_accel'] + 1e-15
        assert all(math.isfinite(v) for v in (out.accel_x, out.accel_y, out.roll, out.pitch))
        prev = out.tilt_x, out.tilt_y


def test_the_limiters_do_act_and_the_sum_still_holds() -> None:
    m = make(lp_damping=0.3, lp_time_constant=0.1)   # fast filter: the rate limit must act
    flags = set()
    for k in range(2400):
        a = 8.0 if k < 1200 else -8.0
        out = m.step(a, -a, 0.0, BaseState())
        flags.add((out.rate_limited, out.saturated))
        assert out.tilt_x + out.accel_x == pytest.approx(a, abs=1e-12)
    assert (True, False) in flags and (False, True) in flags
    assert abs(out.tilt_x) <= 0.4 * GRAVITY


@pytest.mark.parametrize('d', [0.05, 0.46, 0.999999, 1.0, 1.000001, 1.49, 5.0])
@pytest.mark.parametrize('dt', [0.001, 0.005, 0.02])
def test_discretisation_is_exact_for_any_d(d: float, dt: float) -> None:
    T = 1.3
    lp = LowPass(d, T, dt)
    n = int(10.0 / dt)
    y = np.array([lp.step(2.5, -1.0) for _ in range(n)])
    t = dt * np.arange(1, n + 1)   # the output of step k is the state at (k + 1) dt
    exact = step_response(1.0, d, T, t)[0]
    assert np.max(np.abs(y[:, 0] - 2.5 * exact)) < 1e-10
    assert np.max(np.abs(y[:, 1] + exact)) < 1e-10


def test_discretisation_matches_python_control_c2d() -> None:
    import control
    Ad, Bd = discretize_lowpass(0.86, 2.45, 0.005)
    sys_d = control.c2d(control.ss([[0, 1], [-1 / 2.45 ** 2, -2 * 0.86 / 2.45]],
                                   [[0], [1 / 2.45 ** 2]], [[1, 0]], [[0]]), 0.005, 'zoh')
    assert np.allclose(Ad, sys_d.A, atol=1e-14) and np.allclose(Bd, sys_d.B[:, 0], atol=1e-14)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.3, 12.0), st.sampled_from([100.0, 200.0, 500.0, 1000.0]),
       st.sampled_from(['step', 'drive']))
def test_pretuned_step_response_stays_within_the_perception_bounds(K: float, rate: float,
                                                                   variant: str) -> None:
    tuning = pretune(K, variant)
    dt = 1.0 / rate
    lp = LowPass(tuning.lp_damping, tuning.lp_time_constant, dt)
    n = int(8.0 * tuning.lp_time_constant * max(1.0, tuning.lp_damping) / dt)
    y = np.concatenate(([0.0, 0.0], [lp.step(K, 0.0)[0] for _ in range(n)]))
    rate_ = np.diff(y) / dt
    accel = np.diff(rate_) / dt
    assert np.max(np.abs(rate_)) <= 1.0 + 1e-9                  # m/s³
    if variant == 'step':
        assert np.max(np.abs(accel)) <= 1.0 + 1e-9              # m/s⁴
    else:
        assert np.max(np.abs(accel)) <= 2.25 + 1e-9             # T / 1.5: 1.5² m/s⁴


@settings(max_examples=30, deadline=None)
@given(st.floats(0.3, 0.4 * GRAVITY))
def test_pretuned_mca_tilt_of_a_step_stays_within_1_mps3_and_1_mps4(K: float) -> None:
    tuning = pretune(K)
    d = tuning.lp_damping
    assume(d >= 0.01)                                  # K just above 1 m/s²: d -> 0
    overshoot = math.exp(-math.pi * d / math.sqrt(1 - d * d)) if d < 1 else 0.0
    assume(K * (1 + overshoot) < 0.4 * GRAVITY)        # below the saturation
    m = make(lp_damping=d, lp_time_constant=tuning.lp_time_constant)
    tilt = [0.0] + [m.step(K, 0.0, 0.0, None).tilt_x for _ in range(int(30.0 / 0.005))]
    rate_ = np.diff(tilt, prepend=0.0) / 0.005
    accel = np.diff(rate_) / 0.005
    assert np.max(np.abs(rate_)) <= 1.0 + 1e-9
    assert np.max(np.abs(accel)) <= 1.0 + 1e-9


def test_pretune_reproduces_the_study() -> None:
    t3, t6 = pretune(3.0), pretune(6.0)
    assert t3.lp_time_constant == pytest.approx(1.73, abs=0.005)
    assert t6.lp_time_constant == pytest.approx(2.45, abs=0.005)
    assert t3.lp_damping == pytest.approx(0.46, abs=0.02)   # the study's rounding: 0.984 m/s³
    assert t6.lp_damping == pytest.approx(0.86, abs=0.01)
    for t in (t3, t6):
        assert t.tilt_rate_max == pytest.approx(1.0, abs=1e-9)
        assert t.tilt_accel_max == pytest.approx(1.0, abs=1e-9)
        assert step_response_peaks(t.K, t.lp_damping, t.lp_time_constant)[0] == \
            pytest.approx(1.0, abs=1e-9)
    drive = pretune(6.0, 'drive')
    assert drive.lp_time_constant == pytest.approx(math.sqrt(6.0) / 1.5)
    # the urban drive's first values (1.49, 1.6) lie on the same T/d
    assert drive.lp_time_constant / drive.lp_damping == pytest.approx(1.6 / 1.49, rel=0.01)


def test_pretune_small_k_and_bad_arguments() -> None:
    small = pretune(0.8)
    assert not small.rate_bound_active and small.lp_damping == 1.0
    assert small.tilt_rate_max < 1.0
    with pytest.raises(ValueError):
        pretune(-1.0)
    with pytest.raises(ValueError):
        pretune(3.0, 'measured')


def test_peak_rate_closed_form_matches_a_dense_evaluation() -> None:
    t = np.linspace(0.0, 60.0, 600001)
    for d in (0.2, 0.46, 1.0, 1.49, 3.0):
        rate, accel = step_response_peaks(2.0, d, 1.6)
        dense = np.max(np.abs(step_response(2.0, d, 1.6, t)[1]))
        assert rate == pytest.approx(dense, rel=1e-6)
        assert accel == pytest.approx(2.0 / 1.6 ** 2, rel=1e-9)


@pytest.mark.parametrize('d, T', STUDY_SETS)
def test_stability_check_accepts_the_study_values(d: float, T: float) -> None:
    assert stability_problems(4.49, 19.77, T, 1.0) == []
    assert stability_problems(4.49, 19.77, T, 0.5) == []
    McaParams(dt=0.005, scaling=1.0, lp_damping=d, lp_time_constant=T, stability_margin_c=0.5)


@pytest.mark.parametrize('tau_v, tau_d, T, c', [
    (4.49, 19.77, 5.0, 1.0), (1.0, 4.0, 1.0, 1.0), (4.49, 19.77, 2.45, 0.25),
    (2.0, 2.0, 1.0, 1.0)])     # the last: equality, refused too
def test_stability_check_refuses_tau_d_tau_v_at_or_below_the_bound(
        tau_v: float, tau_d: float, T: float, c: float) -> None:
    problems = stability_problems(tau_v, tau_d, T, c)
    assert len(problems) == 1
    assert f'tau_d·tau_v = {tau_d:g} s · {tau_v:g} s' in problems[0]
    assert f'4·({T:g} s)²/{c:g}' in problems[0] and 'stability condition [4]' in problems[0]
    with pytest.raises(ConfigError) as err:
        McaParams(dt=0.005, scaling=1.0, lp_damping=1.0, lp_time_constant=T, tau_v=tau_v,
                  tau_d=tau_d, stability_margin_c=c)
    assert 'lp_time_constant' in str(err.value)


def test_range_problems_name_parameter_value_and_rule() -> None:
    values = {'scaling': 1.0, 'lp_damping': -1.0, 'lp_time_constant': 1.6, 'tau_v': 4.49,
              'tau_d': 19.77, 'stability_margin_c': 1.5}
    problems = mca_problems(values)
    assert 'lp_damping = -1.0, must be >= 0.01' in problems
    assert 'stability_margin_c = 1.5, must be <= 1' in problems
    missing = mca_problems({'scaling': 1.0})
    assert any(p.startswith('lp_damping is not set') for p in missing)


@pytest.mark.parametrize('profile', PROFILES)
def test_every_profile_holds_a_valid_mca_section(profile: str) -> None:
    values = load_profile(profile).for_node('mca')
    params = McaParams.from_params(values)
    assert params.dt == pytest.approx(1.0 / 200.0) and not params.bypass
    vehicle_input = load_profile(profile).for_node('vehicle_input')
    assert maneuvers.maneuver_problem(vehicle_input['maneuver']) == ''


def test_washout_uses_displacement_rotated_into_ds_and_velocity_in_ds() -> None:
    m = make(tau_v=4.0, tau_d=20.0)
    base = BaseState(x=10.0, y=0.0, yaw=math.pi / 2, vx=1.0, vy=-2.0)
    out = m.step(0.0, 0.0, 0.0, base)
    # the origin lies 10 m to the right of a base facing +y in E: d_DS = (0, -10)
    assert out.washout_x == pytest.approx(1.0 / 4.0, abs=1e-12)
    assert out.washout_y == pytest.approx(-2.0 / 4.0 - 10.0 / 80.0, abs=1e-12)
    for _ in range(20000):      # 100 s: the tilt settles on the washout demand
        out = m.step(0.0, 0.0, 0.0, base)
    assert out.tilt_y == pytest.approx(out.washout_y, abs=1e-9)
    # the base is pushed towards the origin and against its velocity
    assert out.accel_y > 0.0 and out.accel_x < 0.0
    assert earth_to_ds(0.0, 1.0, math.pi / 2) == pytest.approx((1.0, 0.0))
    assert BaseState.from_earth_velocity(0, 0, math.pi / 2, 0.0, 3.0).vx == pytest.approx(3.0)


def simulate_closed_loop(name: str, d: float, T: float, duration: float = 80.0
                         ) -> tuple[np.ndarray, float]:
    """The MCA on an ideal double integrator (the base): distance from the origin."""
    rate = 200.0
    dt = 1.0 / rate
    series = maneuvers.generate(name, rate)
    m = make(lp_damping=d, lp_time_constant=T)
    x = y = yaw = yaw_rate = vx = vy = 0.0
    distance = []
    for k in range(int(duration * rate)):
        inp = (series.a_x[k], series.a_y[k], series.yaw_rate[k]) if k < series.n else (0, 0, 0)
        out = m.step(*inp, BaseState.from_earth_velocity(x, y, yaw, vx, vy))
        yaw_rate += out.yaw_accel * dt
        yaw += yaw_rate * dt
        c, s = math.cos(yaw), math.sin(yaw)
        vx += (c * out.accel_x - s * out.accel_y) * dt
        vy += (s * out.accel_x + c * out.accel_y) * dt
        x += vx * dt
        y += vy * dt
        distance.append(math.hypot(x, y))
    return np.array(distance), yaw


@pytest.mark.parametrize('name, d, T', [('t_junction', 0.46, 1.73), ('t_junction_6', 0.86, 2.45)])
def test_washout_returns_the_base_to_the_origin_after_the_t_junction(name: str, d: float,
                                                                     T: float) -> None:
    distance, yaw = simulate_closed_loop(name, d, T)
    assert yaw == pytest.approx(math.pi / 2, abs=1e-9)   # the base yaws with the vehicle
    assert np.max(distance) > 50.0
    assert distance[-1] < 0.05 * np.max(distance)


def test_bypass_passes_the_scaled_input_and_ignores_the_washout() -> None:
    m = make(bypass=True, scaling=0.7, yaw_scaling=0.5)
    out = m.step(2.0, -3.0, 0.0, BaseState(x=50.0, vx=3.0))
    assert (out.accel_x, out.accel_y, out.tilt_x, out.tilt_y) == pytest.approx(
        (1.4, -2.1, 0.0, 0.0))
    out = m.step(2.0, -3.0, 0.1, None)
    assert out.yaw_accel == pytest.approx(0.5 * 0.1 / 0.005)


def test_yaw_path_differentiates_the_yaw_rate_and_the_differences_telescope() -> None:
    m = make()
    series = maneuvers.t_junction(3.0, 200.0)
    total = 0.0
    for k in range(series.n):
        total += m.step(series.a_x[k], series.a_y[k], series.yaw_rate[k], None).yaw_accel * m.dt
    assert total == pytest.approx(series.yaw_rate[-1] - 0.0, abs=1e-12)
    assert m.step(0.0, 0.0, 0.0, None, yaw_accel=2.0).yaw_accel == 2.0


def test_tilt_angle_conventions() -> None:
    roll, pitch = tilt_angles(0.4 * GRAVITY, 0.0)
    assert roll == 0.0 and pitch == pytest.approx(-math.asin(0.4))   # nose up for a_x > 0
    roll, pitch = tilt_angles(0.0, 0.2 * GRAVITY)
    assert roll == pytest.approx(math.asin(0.2)) and pitch == 0.0     # left side up for a_y > 0
    assert tilt_angles(1.0, 2.0, 'method_formula') == pytest.approx(
        (-math.asin(2.0 / GRAVITY), math.asin(1.0 / GRAVITY)))
    with pytest.raises(ValueError):
        tilt_angles(0.0, 0.0, 'sae')


def test_violation_counter_counts_episodes() -> None:
    dt = 0.005
    t = np.arange(4000) * dt                       # a smooth 0.3 m/s² wave: never
    quiet = 0.15 * (1.0 - np.cos(2.0 * math.pi * t / 20.0))
    assert count_tilt_violations(quiet, quiet * 0, dt).events == 0
    ramp = np.concatenate((np.zeros(100), np.arange(1, 201) * 1.5 * dt, np.full(200, 1.5)))
    one = count_tilt_violations(ramp, np.zeros_like(ramp), dt)
    assert one.events == 1 and one.rate_max == pytest.approx(1.5)
    two = count_tilt_violations(np.concatenate((ramp, ramp + ramp[-1])), np.zeros(1000), dt)
    assert two.events == 2
    assert two.per_minute == pytest.approx(2 * 60.0 / (1000 * dt))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-4, 4), st.floats(-4, 4)), min_size=1, max_size=200))
def test_streaming_and_batch_violation_counts_agree(samples: list) -> None:
    x = np.array([s[0] for s in samples])
    y = np.array([s[1] for s in samples])
    monitor = PerceptionMonitor(0.01)
    for a, b in samples:
        monitor.update(a, b)
    batch = count_tilt_violations(x, y, 0.01)
    assert monitor.result().events == batch.events
    assert monitor.result().rate_max == pytest.approx(batch.rate_max)


def test_pretuned_urban_drive_violations_per_minute_are_moderate() -> None:
    """The study's target is about 2 violations per minute (tuned sets, measured drives)."""
    series = maneuvers.urban(1, 100.0)
    m = make(dt=0.01, lp_damping=1.49, lp_time_constant=1.6)
    tilt = np.array([(o.tilt_x, o.tilt_y) for o in
                     (m.step(series.a_x[k], series.a_y[k], series.yaw_rate[k], BaseState())
                      for k in range(60000))])
    count = count_tilt_violations(tilt[:, 0], tilt[:, 1], 0.01)
    print(f'urban seed 1, 10 min, d = 1.49, T = 1.6 s: {count.per_minute:.2f} violations/min, '
          f'max rate {count.rate_max:.2f} m/s³, max accel {count.accel_max:.2f} m/s⁴')
    assert count.per_minute < 10.0


def test_step_cost_is_printed() -> None:
    """A benchmark figure (printed, never asserted): one MCA step in pure Python."""
    import time
    m = make()
    base = BaseState(1.0, 2.0, 0.3, 0.1, -0.2)
    n = 20000
    start = time.perf_counter()
    for k in range(n):
        m.step(1.0 if k % 400 < 200 else -1.0, 0.5, 0.1, base)
    cost = (time.perf_counter() - start) / n
    print(f'MCA step: {cost * 1e6:.1f} µs ({cost / 0.005 * 100:.2f} % of a 5 ms period)')
    assert m.steps == n
