"""The predictive geofence (pure): stopping distance, any simple polygon, parameter checks."""

import doctest
import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from wmds_safety.core import geofence as gf

SQUARE = [-10.0, -10.0, 10.0, -10.0, 10.0, 10.0, -10.0, 10.0]
#: A U open to the top: two arms x in [-10, -4] and [4, 10], joined below y = -4.
U_SHAPE = [-10.0, -10.0, 10.0, -10.0, 10.0, 10.0, 4.0, 10.0, 4.0, -4.0, -4.0, -4.0,
           -4.0, 10.0, -10.0, 10.0]
#: An L: the square's top-right quadrant cut away.
L_SHAPE = [-10.0, -10.0, 10.0, -10.0, 10.0, 0.0, 0.0, 0.0, 0.0, 10.0, -10.0, 10.0]


def test_doctests() -> None:
    result = doctest.testmod(gf)
    assert result.failed == 0 and result.attempted > 0


def test_stopping_distance_formula() -> None:
    # v·t_latency + v²/(2·a_stop) at v = 3 m/s, 0.1 s, 7 m/s²
    assert gf.stopping_distance(3.0, 0.1, 7.0) == pytest.approx(0.3 + 9.0 / 14.0)
    assert gf.stopping_distance(0.0, 0.1, 7.0) == 0.0


@pytest.mark.parametrize('args, name', [((-1.0, 0.1, 7.0), 'speed'),
                                        ((math.nan, 0.1, 7.0), 'speed'),
                                        ((1.0, -0.1, 7.0), 't_latency'),
                                        ((1.0, 0.1, 0.0), 'stop_deceleration'),
                                        ((1.0, 0.1, math.inf), 'stop_deceleration')])
def test_stopping_distance_refuses_bad_values(args: tuple, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        gf.stopping_distance(*args)


def _simulate_brake(p: tuple[float, float], v: tuple[float, float], t_latency: float,
                    a_stop: float, dt: float = 1e-4) -> tuple[float, float]:
    """Integrate: full speed for t_latency, then friction deceleration opposite to v."""
    x, y = p
    vx, vy = v
    t = 0.0
    while True:
        speed = math.hypot(vx, vy)
        if speed < 1e-9:
            return x, y
        if t >= t_latency:
            dv = min(speed, a_stop * dt)
            vx2, vy2 = vx - dv * vx / speed, vy - dv * vy / speed
            x += 0.5 * (vx + vx2) * dt
            y += 0.5 * (vy + vy2) * dt
            vx, vy = vx2, vy2
        else:
            x += vx * dt
            y += vy * dt
        t += dt


def test_the_predicted_stop_is_where_the_braked_base_comes_to_rest() -> None:
    fence = gf.Geofence.from_flat(SQUARE, a_stop=6.5, t_latency=0.1, margin=0.5)
    result = fence.check((1.0, -2.0), (2.0, 1.5))
    rest = _simulate_brake((1.0, -2.0), (2.0, 1.5), 0.1, 6.5)
    assert result.stop_point == pytest.approx(rest, abs=2e-3)


def _brute_force_inside(vertices: np.ndarray, a: tuple, b: tuple, margin: float,
                        n: int = 400) -> tuple[float, bool]:
    """Smallest distance to the boundary along ab, and whether every sample is inside."""
    fence = gf.Geofence(vertices, 1.0, 0.0, 0.0)
    worst = math.inf
    all_inside = True
    for s in np.linspace(0.0, 1.0, n):
        p = (a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))
        all_inside &= gf.point_in_polygon(p, vertices)
        worst = min(worst, fence.boundary_distance(p, p))
    return worst, all_inside


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([SQUARE, U_SHAPE, L_SHAPE]),
       st.floats(-12.0, 12.0), st.floats(-12.0, 12.0),
       st.floats(-8.0, 8.0), st.floats(-8.0, 8.0), st.floats(0.0, 1.5))
def test_check_agrees_with_sampling_the_braking_path(flat: list, x: float, y: float,
                                                     vx: float, vy: float,
                                                     margin: float) -> None:
    fence = gf.Geofence.from_flat(flat, a_stop=6.5, t_latency=0.1, margin=margin)
    result = fence.check((x, y), (vx, vy))
    worst, all_inside = _brute_force_inside(fence.vertices, (x, y), result.stop_point, margin)
    sampled_ok = all_inside and worst >= margin
    # away from the decision boundary (sampling resolution), both must agree
    assume(abs(worst - margin) > 0.1 or not all_inside)
    if result.inside:
        assert sampled_ok, result
    elif all_inside and worst > margin + 0.1:
        pytest.fail(f'tripped although the sampled path keeps {worst:.2f} m: {result}')


def test_u_shape_trips_when_the_path_crosses_the_gap_even_if_it_ends_inside() -> None:
    fence = gf.Geofence.from_flat(U_SHAPE, a_stop=6.5, t_latency=0.1, margin=0.5)
    # in the left arm at y = 5, heading right at 8 m/s: stops about 5.7 m on, beyond the
    # gap (x in [-4, 4]) would be outside; from x = -6 the stop lands in the gap
    assert not fence.check((-6.0, 5.0), (8.0, 0.0)).inside
    # from x = -9.5 at 14 m/s: d = 1.4 + 196/13 = 16.5 m, the stop x ≈ 7.0 is in the right arm
    result = fence.check((-9.5, 8.0), (14.0, 0.0))
    assert gf.point_in_polygon(result.stop_point, fence.vertices)  # stops in the right arm
    assert not result.inside  # but the path leaves the workspace
    assert 'braking path keeps' in result.detail


def test_standing_still_inside_and_outside() -> None:
    fence = gf.Geofence.from_flat(L_SHAPE, a_stop=6.5, t_latency=0.1, margin=0.5)
    assert fence.check((-5.0, -5.0), (0.0, 0.0)).inside
    outside = fence.check((5.0, 5.0), (0.0, 0.0))  # in the missing quadrant
    assert not outside.inside and 'outside the workspace' in outside.detail
    near = fence.check((9.7, -5.0), (0.0, 0.0))  # inside, but within the margin
    assert not near.inside and near.clearance == pytest.approx(-0.2)


def test_clearance_shrinks_with_speed_towards_the_edge() -> None:
    fence = gf.Geofence.from_flat(SQUARE, a_stop=6.5, t_latency=0.1, margin=0.5)
    clearances = [fence.check((0.0, 0.0), (v, 0.0)).clearance for v in (0.0, 2.0, 4.0, 8.0)]
    assert clearances == sorted(clearances, reverse=True)
    assert clearances[0] == pytest.approx(9.5)


def test_orientation_of_the_polygon_does_not_matter() -> None:
    flat = list(np.asarray(L_SHAPE).reshape(-1, 2)[::-1].ravel())
    a = gf.Geofence.from_flat(L_SHAPE, 6.5, 0.1, 0.5).check((-2.0, 3.0), (3.0, 1.0))
    b = gf.Geofence.from_flat(flat, 6.5, 0.1, 0.5).check((-2.0, 3.0), (3.0, 1.0))
    assert a.inside == b.inside and a.clearance == pytest.approx(b.clearance)


def test_extra_latency_lengthens_the_path() -> None:
    fence = gf.Geofence.from_flat(SQUARE, 6.5, 0.1, 0.5)
    assert (fence.check((0.0, 0.0), (4.0, 0.0), extra_latency=0.2).stopping_distance
            == pytest.approx(fence.check((0.0, 0.0), (4.0, 0.0)).stopping_distance + 0.8))


def test_non_finite_input_is_refused() -> None:
    fence = gf.Geofence.from_flat(SQUARE, 6.5, 0.1, 0.5)
    with pytest.raises(ValueError, match='must be finite'):
        fence.check((math.nan, 0.0), (0.0, 0.0))


@pytest.mark.parametrize('flat, rule', [
    ([0.0, 0.0, 1.0, 0.0, 1.0], 'even count'),
    ([0.0, 0.0, 1.0, 0.0], 'at least 3'),
    ([0.0, 0.0, 1.0, math.nan, 0.0, 1.0], 'finite'),
    ([0.0, 0.0, 2.0, 2.0, 2.0, 0.0, 0.0, 1.0], 'crosses edge'),
    ([0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0], 'coincide'),
    ([0.0, 0.0, 1.0, 1.0, 2.0, 2.0], 'no area'),
    ([0.0, 0.0, 2.0, 0.0, 1.0, 0.0, 1.0, 1.0], 'overlap'),
    # a figure whose edges touch at a point: not simple
    ([0.0, 0.0, 4.0, 0.0, 4.0, 4.0, 2.0, 0.0, 0.0, 4.0], 'crosses edge'),
])
def test_polygon_problems(flat: list, rule: str) -> None:
    problems = gf.polygon_problems(flat)
    assert any(rule in p for p in problems), problems
    assert all(p.startswith('workspace_polygon') for p in problems)
    with pytest.raises(ValueError, match=rule):
        gf.Geofence.from_flat(flat, 6.5, 0.1, 0.5)


@pytest.mark.parametrize('flat', [SQUARE, U_SHAPE, L_SHAPE, [0.0, 0.0, 3.0, 0.0, 0.0, 2.0]])
def test_simple_polygons_pass(flat: list) -> None:
    assert gf.polygon_problems(flat) == []


@given(st.integers(3, 12), st.floats(1.0, 50.0), st.floats(0.0, 2 * math.pi))
def test_regular_polygons_are_simple_and_contain_their_centre(
        n: int, r: float, phase: float) -> None:
    angles = phase + 2 * math.pi * np.arange(n) / n
    flat = list(np.column_stack([r * np.cos(angles), r * np.sin(angles)]).ravel())
    assert gf.polygon_problems(flat) == []
    fence = gf.Geofence.from_flat(flat, 6.5, 0.1, 0.0)
    assert fence.check((0.0, 0.0), (0.0, 0.0)).inside


def test_braking_model_parameters_are_checked() -> None:
    with pytest.raises(ValueError, match='stop_deceleration'):
        gf.Geofence.from_flat(SQUARE, 0.0, 0.1, 0.5)
    with pytest.raises(ValueError, match='geofence_margin'):
        gf.Geofence.from_flat(SQUARE, 6.5, 0.1, -1.0)
    with pytest.raises(ValueError, match='detection_latency'):
        gf.Geofence.from_flat(SQUARE, 6.5, math.nan, 0.5)
