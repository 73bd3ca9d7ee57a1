"""Kinematic steer, slip equation, modulo-π unwrapping (method.md §3 e, f)."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.typing import ArrayLike
import pytest
from wmds_common.core.vehicle import VehicleParams
from wmds_motion_control.core.allocation import Geometry
from wmds_motion_control.core.steering import (
    hub_velocities,
    slip_residual,
    solve_slip_angle,
    steer_sequence,
    steer_targets,
    SteerTargets,
    TIE_MARGIN,
    wrap_angle,
)

PROTOTYPE = VehicleParams(1302.0, 0.481, 2.30, 1177.0, 2.1, 0.15, 5.0, 1200.0, 1200.0, 1.0)
G = Geometry.from_vehicle(PROTOTYPE)
C_ALPHA = 67000.0


@settings(deadline=None, max_examples=500)
@given(st.floats(0.0, 12000.0), st.floats(-math.pi, math.pi), st.floats(13000.0, 5e5))
def test_slip_equation_residual_below_1e_9(force: float, phi: float, c: float) -> None:
    alpha = solve_slip_angle(force, phi, c)
    assert abs(float(slip_residual(alpha, force, phi, c))) < 1e-9
    assert abs(float(alpha)) <= force / c + 1e-15


def test_slip_solver_vectorised() -> None:
    rng = np.random.default_rng(3)
    f = rng.uniform(0, 12000, (1000, 3))
    phi = rng.uniform(-math.pi, math.pi, (1000, 3))
    alpha = solve_slip_angle(f, phi, C_ALPHA)
    assert np.max(np.abs(slip_residual(alpha, f, phi, C_ALPHA))) < 1e-9


def test_slip_equals_closed_form_of_the_small_angle_case() -> None:
    # Pure lateral force: c·α = F·cos(α) ≈ F for small α.
    alpha = float(solve_slip_angle(1000.0, math.pi / 2, C_ALPHA))
    assert alpha == pytest.approx(1000.0 / C_ALPHA, rel=1e-3)
    assert C_ALPHA * alpha == pytest.approx(1000.0 * math.cos(alpha), abs=1e-9)


def one(targets: SteerTargets) -> SteerTargets:
    """Targets of a single step as a batch of one."""
    return SteerTargets(*(np.asarray(getattr(targets, f))[None] for f in SteerTargets.__slots__))


def command(hub: np.ndarray, forces: np.ndarray, previous: ArrayLike, c: float | None = C_ALPHA,
            max_change: float = math.inf) -> tuple[np.ndarray, SteerTargets]:
    """One step of the steer command for 3 wheels (or 1 wheel given as shape (1, 2))."""
    tg = steer_targets(hub, forces, c, 0.05, 5.0, 0.05)
    k = len(np.atleast_1d(previous))
    prev = np.zeros(3)
    prev[:k] = previous
    pad = SteerTargets(*(np.resize(np.asarray(getattr(tg, f)), 3) for f in SteerTargets.__slots__))
    seq = steer_sequence(one(pad), prev, max_change)
    return seq.angle[0][:k], tg


def _lateral_slip_power(speed: float, travel: float, force_dir: float, force: float,
                        initial: float) -> tuple[float, bool]:
    """Power of the lateral tire force on the lateral slip velocity, for one wheel."""
    v = np.array([speed * math.cos(travel), speed * math.sin(travel)])
    f = np.array([force * math.cos(force_dir), force * math.sin(force_dir)])
    delta, _ = command(v[None, :], f[None, :], [initial])
    d = float(delta[0])
    n = np.array([-math.sin(d), math.cos(d)])  # wheel lateral axis
    backward = math.cos(d - travel) < 0
    return float((f @ n) * (v @ n)), backward


@settings(deadline=None)
@given(st.floats(0.5, 20.0), st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi),
       st.floats(10.0, 8000.0), st.floats(-10.0, 10.0))
def test_slip_never_produces_power_forward_or_backward(speed: float, travel: float,
                                                       force_dir: float, force: float,
                                                       initial: float) -> None:
    power, _ = _lateral_slip_power(speed, travel, force_dir, force, initial)
    assert power <= 1e-9


def test_backward_rolling_flips_the_slip_sign_relative_to_the_flipped_axis() -> None:
    # Travel along +x; the previous angle near π makes the wheel roll backwards.
    speed, travel, force_dir, force = 5.0, 0.0, math.pi / 2, 3000.0
    p_fwd, back_fwd = _lateral_slip_power(speed, travel, force_dir, force, 0.0)
    p_bwd, back_bwd = _lateral_slip_power(speed, travel, force_dir, force, math.pi)
    assert not back_fwd and back_bwd
    assert p_fwd < 0 and p_bwd < 0
    v = np.array([[speed, 0.0]])
    f = np.array([[0.0, force]])
    back, tg = command(v, f, [math.pi])
    alpha = float(tg.slip_angle[0])
    # Flipped axis δ_kin' = π: [8] written on it has the root −α.
    axis = math.pi
    assert float(back[0]) - axis == pytest.approx(alpha)
    flipped_root = float(solve_slip_angle(force, wrap_angle(force_dir - axis), C_ALPHA))
    assert flipped_root == pytest.approx(-alpha)


def test_kinematic_steer_points_each_hub_along_its_velocity() -> None:
    hub = hub_velocities([0.0, 0.0], 1.0, G)  # pure yaw: tangential hubs
    delta, tg = command(hub, np.zeros((3, 2)), np.zeros(3), c=None)
    expected = np.arctan2(G.tangents[:, 1], G.tangents[:, 0])
    np.testing.assert_allclose(np.cos(2 * (delta - expected)), 1.0)
    assert not np.any(tg.slip_angle)


def test_standstill_orients_along_the_force_and_holds_without_force() -> None:
    hub = np.zeros((3, 2))
    forces = np.array([[0.0, 100.0], [100.0, 0.0], [0.0, 0.0]])
    delta, tg = command(hub, forces, [0.0, 0.3, 0.7])
    assert delta[0] == pytest.approx(math.pi / 2)
    assert delta[1] == pytest.approx(0.0)
    assert delta[2] == 0.7  # no force: the wheel keeps its angle
    assert list(tg.rolling) == [False] * 3


def test_a_weak_force_at_standstill_turns_the_wheel_partly() -> None:
    # F_0 = 5 N: a force of 2.5 N at 60° moves a standing wheel halfway (modulo π).
    f = np.tile([2.5 * math.cos(math.pi / 3), 2.5 * math.sin(math.pi / 3)], (3, 1))
    delta, _ = command(np.zeros((3, 2)), f, np.zeros(3))
    np.testing.assert_allclose(delta, math.pi / 6)
    delta, _ = command(np.zeros((3, 2)), 0 * f, np.full(3, 0.4))
    np.testing.assert_allclose(delta, 0.4)


def test_a_creeping_hub_blends_instead_of_switching() -> None:
    # Travel along y at speeds rising through the band, force 60° away from it.
    force = np.tile([200.0 * math.cos(math.pi / 6), 200.0 * math.sin(math.pi / 6)], (3, 1))
    prev = np.zeros(3)
    steps = []
    for speed in np.linspace(0.0, 0.15, 31):
        hub = np.tile([0.0, speed], (3, 1))
        new, _ = command(hub, force, prev, c=None)
        steps.append(abs(new[0] - prev[0]))
        prev = new
    assert prev[0] == pytest.approx(math.pi / 2)  # above the band: along the travel
    assert steps[0] == pytest.approx(math.pi / 6)  # standing: along the force
    assert max(steps[1:]) < 0.25  # then gradual: 60° over the 0.05 m/s band (10 steps)


steps = st.lists(st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0), st.floats(-2.0, 2.0),
                           st.floats(-3000.0, 3000.0), st.floats(-3000.0, 3000.0)),
                 min_size=2, max_size=60)


@settings(deadline=None, max_examples=200)
@given(steps, st.sampled_from([None, C_ALPHA]))
def test_steer_angles_never_jump_more_than_a_quarter_turn(seq: list, c: float | None) -> None:
    """Any sequence of states, standstill re-orientations included: |Δδ| <= π/2."""
    prev = np.zeros(3)
    for vx, vy, r, fx, fy in seq:
        hub = hub_velocities([vx, vy], r, G)
        forces = np.tile([fx, fy], (3, 1))
        delta, tg = command(hub, forces, prev, c)
        assert np.all(np.abs(delta - prev) <= math.pi / 2 + TIE_MARGIN)
        # A rolling wheel is on its target modulo π.
        err = np.sin(delta - tg.rolling_angle)
        assert np.all(np.abs(err[tg.rolling]) < 1e-9)
        prev = delta


def rolling_targets(angles: np.ndarray) -> SteerTargets:
    ones = np.ones(angles.shape)
    return SteerTargets(rolling_angle=angles, force_angle=np.zeros(angles.shape),
                        travel=angles, slip_angle=np.zeros(angles.shape), travel_weight=ones,
                        force_weight=0 * ones, moving=ones > 0, rolling=ones > 0)


def test_unwrapped_output_is_continuous_over_many_turns() -> None:
    # The base spins: the direction of travel of each hub turns through many turns.
    t = np.linspace(0, 20, 2001)
    target = np.stack([3.0 * t] * 3, axis=1)
    delta = steer_sequence(rolling_targets(target), np.zeros(3), math.inf).angle
    assert np.max(np.abs(np.diff(delta, axis=0))) < 0.05
    np.testing.assert_allclose(np.sin(delta - target), 0.0, atol=1e-9)
    assert delta[-1, 0] == pytest.approx(60.0, abs=1e-6)


def test_vectorised_sequence_equals_steps_and_rate_limit() -> None:
    rng = np.random.default_rng(5)
    target = np.cumsum(rng.normal(0, 0.3, (400, 3)), axis=0)
    init = [0.1, -0.2, 0.3]
    fast = steer_sequence(rolling_targets(target), init, math.inf)
    slow = steer_sequence(rolling_targets(target), init, math.inf, vectorise=False)
    np.testing.assert_allclose(fast.angle, slow.angle, atol=1e-9)
    np.testing.assert_allclose(fast.wanted, slow.wanted, atol=1e-9)
    limited = steer_sequence(rolling_targets(target), init, 0.1)
    assert np.max(np.abs(np.diff(limited.angle, axis=0))) <= 0.1 + 1e-12
    assert limited.limited.any()
    assert np.all(np.abs(limited.wanted[limited.limited]) > 0.1)


def test_runs_of_rolling_rows_equal_the_step_by_step_sequence() -> None:
    rng = np.random.default_rng(8)
    n = 600
    speed = np.abs(np.cumsum(rng.normal(0, 0.03, (n, 3)), axis=0))  # creeps around zero
    travel = np.cumsum(rng.normal(0, 0.2, (n, 3)), axis=0)
    hub = np.stack([speed * np.cos(travel), speed * np.sin(travel)], axis=-1)
    force = rng.normal(0, 60, (n, 3, 2))
    tg = steer_targets(hub, force, C_ALPHA, 0.05, 50.0, 0.05)
    assert tg.rolling.all(axis=1).any() and not tg.rolling.all()
    for limit in (math.inf, 0.3):
        fast = steer_sequence(tg, np.zeros(3), limit)
        slow = steer_sequence(tg, np.zeros(3), limit, vectorise=False)
        np.testing.assert_allclose(fast.angle, slow.angle, atol=1e-9)
        assert (fast.limited == slow.limited).all()
