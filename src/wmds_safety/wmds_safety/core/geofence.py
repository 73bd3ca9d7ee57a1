"""Predictive geofence (method.md §6): the base must come to rest inside the workspace.

On a trip the base keeps its velocity for the latency ``t_latency`` (detection,
relay, clamp release, pad drop), then slides to rest at ``a_stop``, along the
direction of its current velocity. The stopping distance is

    d = v·t_latency + v² / (2·a_stop)

and the braking path is the segment from the current point p to p + d·v/|v|.
The geofence trips as soon as any point of that path lies closer than
``margin`` to the boundary of ``workspace_polygon`` or outside it, i.e. leaves
the polygon shrunk by the margin (its erosion). This is exact for any simple
polygon, convex or not: the path is inside the erosion if and only if its start
lies inside the polygon, it crosses no edge, and its distance to every edge is
at least the margin.

Examples
--------
>>> fence = Geofence.from_flat([-10.0, -10.0, 10.0, -10.0, 10.0, 10.0, -10.0, 10.0],
...                            a_stop=5.0, t_latency=0.1, margin=0.5)
>>> r = fence.check((0.0, 0.0), (5.0, 0.0))
>>> round(r.stopping_distance, 3), round(r.clearance, 3), r.inside
(3.0, 6.5, True)
>>> fence.check((7.0, 0.0), (5.0, 0.0)).inside
False
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import NDArray

__all__ = ['polygon_problems', 'polygon_from_flat', 'stopping_distance', 'point_in_polygon',
           'polygon_edges', 'segment_distance', 'segments_intersect', 'GeofenceResult', 'Geofence']

Point = tuple[float, float]
#: An edge (x1, y1, x2, y2) [m].
Edge = tuple[float, float, float, float]

_EPS = 1e-12


def stopping_distance(speed: float, t_latency: float, a_stop: float) -> float:
    """Distance covered until rest: v·t_latency + v²/(2·a_stop) [m].

    Parameters
    ----------
    speed : float >= 0
        Current speed |v| [m/s].
    t_latency : float >= 0
        Time at full speed before the pads brake [s].
    a_stop : float > 0
        Mean braking deceleration of the pads [m/s²].

    Raises
    ------
    ValueError
        A value is not finite or out of its domain.

    Examples
    --------
    >>> round(stopping_distance(2.0, 0.1, 5.0), 9)
    0.6
    """
    if not (math.isfinite(speed) and speed >= 0.0):
        raise ValueError(f'speed = {speed} m/s, must be finite and >= 0')
    if not (math.isfinite(t_latency) and t_latency >= 0.0):
        raise ValueError(f't_latency = {t_latency} s, must be finite and >= 0')
    if not (math.isfinite(a_stop) and a_stop > 0.0):
        raise ValueError(f'stop_deceleration = {a_stop} m/s², must be finite and > 0')
    return speed * t_latency + speed * speed / (2.0 * a_stop)


def _orient(a: Point, b: Point, c: Point) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _on_segment(a: Point, b: Point, p: Point) -> bool:
    return (min(a[0], b[0]) - _EPS <= p[0] <= max(a[0], b[0]) + _EPS
            and min(a[1], b[1]) - _EPS <= p[1] <= max(a[1], b[1]) + _EPS)


def segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool:
    """True when segments ab and cd share a point (touching counts).

    >>> segments_intersect((0, 0), (2, 2), (0, 2), (2, 0))
    True
    >>> segments_intersect((0, 0), (1, 0), (0, 1), (1, 1))
    False
    """
    d1 = _orient(c, d, a)
    d2 = _orient(c, d, b)
    d3 = _orient(a, b, c)
    d4 = _orient(a, b, d)
    if ((d1 > _EPS and d2 < -_EPS) or (d1 < -_EPS and d2 > _EPS)) and (
            (d3 > _EPS and d4 < -_EPS) or (d3 < -_EPS and d4 > _EPS)):
        return True
    return ((abs(d1) <= _EPS and _on_segment(c, d, a))
            or (abs(d2) <= _EPS and _on_segment(c, d, b))
            or (abs(d3) <= _EPS and _on_segment(a, b, c))
            or (abs(d4) <= _EPS and _on_segment(a, b, d)))


def _point_segment_distance(p: Point, a: Point, b: Point) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    if length2 <= _EPS:
        return math.hypot(p[0] - a[0], p[1] - a[1])
    s = max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / length2))
    return math.hypot(p[0] - a[0] - s * ax, p[1] - a[1] - s * ay)


def segment_distance(a: Point, b: Point, c: Point, d: Point) -> float:
    """Shortest distance between segments ab and cd [m] (0 when they intersect).

    >>> segment_distance((0, 0), (1, 0), (0, 1), (1, 1))
    1.0
    """
    if segments_intersect(a, b, c, d):
        return 0.0
    return min(_point_segment_distance(a, c, d), _point_segment_distance(b, c, d),
               _point_segment_distance(c, a, b), _point_segment_distance(d, a, b))


def point_in_polygon(p: Point, vertices: NDArray[np.float64]) -> bool:
    """Even-odd rule: True when ``p`` lies strictly inside the polygon (boundary: either).

    Parameters
    ----------
    p : (float, float)
        The point [m].
    vertices : NDArray[np.float64], shape (n, 2)
        The polygon's vertices in order [m].
    """
    return _inside_edges(p, polygon_edges(vertices))


def polygon_edges(vertices: NDArray[np.float64]) -> tuple[Edge, ...]:
    """The edges (x1, y1, x2, y2) of a polygon of shape (n, 2) as Python floats [m].

    Vertex i to vertex i + 1, the last back to the first; precomputed once, so the
    checks per sample index no array and build no numpy scalar.
    """
    pts = [(float(x), float(y)) for x, y in np.asarray(vertices, dtype=np.float64)]
    return tuple((*pts[i], *pts[(i + 1) % len(pts)]) for i in range(len(pts)))


def _inside_edges(p: Point, edges: Sequence[Edge]) -> bool:
    """:func:`point_in_polygon` on the polygon's :func:`polygon_edges`."""
    x, y = p
    inside = False
    for x1, y1, x2, y2 in edges:
        if (y1 > y) != (y2 > y):
            x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < x_cross:
                inside = not inside
    return inside


def polygon_problems(flat: Sequence[float], name: str = 'workspace_polygon') -> list[str]:
    """Check a flat ``[x1, y1, x2, y2, ...]`` list as a simple polygon.

    Rules: an even number of finite values, at least 3 vertices, no repeated
    consecutive vertex, a non-zero area, no two non-adjacent edges touching or
    crossing (simple, not self-intersecting).

    Returns
    -------
    list of str
        One sentence per broken rule, naming the parameter; empty when valid.

    Examples
    --------
    >>> polygon_problems([0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0])
    []
    >>> polygon_problems([0.0, 0.0, 2.0, 2.0, 2.0, 0.0, 0.0, 1.0])[0][:60]
    'workspace_polygon: edge 0 (0, 0)-(2, 2) crosses edge 2 (2, 0'
    """
    values = list(flat)
    if len(values) % 2:
        return [f'{name} has {len(values)} values, must be x, y pairs (an even count)']
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        return [f'{name} = {values}, every coordinate must be a finite number [m]']
    n = len(values) // 2
    if n < 3:
        return [f'{name} has {n} vertices, must have at least 3']
    pts = [(float(values[2 * i]), float(values[2 * i + 1])) for i in range(n)]
    problems: list[str] = []
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        if math.hypot(b[0] - a[0], b[1] - a[1]) <= 1e-9:
            problems.append(f'{name}: vertices {i} and {(i + 1) % n} coincide at '
                            f'({a[0]:g}, {a[1]:g}): edges must have a length > 0')
    if problems:
        return problems
    area2 = sum(pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1]
                for i in range(n))
    if abs(area2) <= 1e-9:
        return [f'{name} encloses no area: the vertices must not lie on one line']
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                # adjacent edges share a vertex; they must not fold back onto each other
                c, d = pts[j], pts[(j + 1) % n]
                shared = b if j == i + 1 else a
                other_1 = a if j == i + 1 else b
                other_2 = d if j == i + 1 else c
                if (abs(_orient(shared, other_1, other_2)) <= 1e-12
                        and (other_1[0] - shared[0]) * (other_2[0] - shared[0])
                        + (other_1[1] - shared[1]) * (other_2[1] - shared[1]) > 0.0):
                    problems.append(f'{name}: edges {i} and {j} overlap: must be a simple '
                                    f'polygon')
                continue
            c, d = pts[j], pts[(j + 1) % n]
            if segments_intersect(a, b, c, d):
                problems.append(f'{name}: edge {i} ({a[0]:g}, {a[1]:g})-({b[0]:g}, {b[1]:g}) '
                                f'crosses edge {j} ({c[0]:g}, {c[1]:g})-({d[0]:g}, {d[1]:g}): '
                                f'must be a simple polygon')
    return problems


def polygon_from_flat(flat: Sequence[float], name: str = 'workspace_polygon'
                      ) -> NDArray[np.float64]:
    """Vertices, shape (n, 2) [m], of a flat list checked by :func:`polygon_problems`.

    Raises
    ------
    ValueError
        Naming every broken rule.
    """
    problems = polygon_problems(flat, name)
    if problems:
        raise ValueError('; '.join(problems))
    return np.asarray(flat, dtype=np.float64).reshape(-1, 2)


@dataclass(frozen=True, slots=True)
class GeofenceResult:
    """The outcome of one check.

    Attributes
    ----------
    inside : bool
        The whole braking path keeps at least the margin from the boundary.
    stopping_distance : float
        d = v·t_latency + v²/(2·a_stop) [m].
    stop_point : (float, float)
        Predicted point of rest [m, odom frame].
    clearance : float
        Distance of the braking path to the boundary less the margin [m];
        negative when the path leaves the shrunk polygon (−margin − distance when
        a point of it lies outside the polygon).
    detail : str
        Empty when inside, else a sentence naming the positions, speed and rule.
    """

    inside: bool
    stopping_distance: float
    stop_point: Point
    clearance: float
    detail: str


@dataclass(frozen=True, slots=True)
class Geofence:
    """The workspace and the braking model.

    Attributes
    ----------
    vertices : NDArray[np.float64], shape (n, 2)
        Simple polygon in the `odom` frame [m], in order (either orientation).
    a_stop : float > 0
        Braking deceleration of the pads, ``stop_deceleration`` [m/s²].
    t_latency : float >= 0
        Detection and actuation latency at full speed [s].
    margin : float >= 0
        Distance the braking path must keep from the boundary [m].
    """

    vertices: NDArray[np.float64]
    a_stop: float
    t_latency: float
    margin: float
    _edges: tuple[Edge, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        flat = [float(v) for v in np.asarray(self.vertices, dtype=np.float64).ravel()]
        problems = polygon_problems(flat)
        if not (math.isfinite(self.a_stop) and self.a_stop > 0.0):
            problems.append(f'stop_deceleration = {self.a_stop} m/s², must be > 0')
        if not (math.isfinite(self.t_latency) and self.t_latency >= 0.0):
            problems.append(f'detection_latency = {self.t_latency} s, must be >= 0')
        if not (math.isfinite(self.margin) and self.margin >= 0.0):
            problems.append(f'geofence_margin = {self.margin} m, must be >= 0')
        if problems:
            raise ValueError('; '.join(problems))
        object.__setattr__(self, '_edges', polygon_edges(self.vertices))

    @classmethod
    def from_flat(cls, flat: Sequence[float], a_stop: float, t_latency: float,
                  margin: float) -> Geofence:
        """Build from the flat ``workspace_polygon`` parameter [m]."""
        return cls(polygon_from_flat(flat), a_stop, t_latency, margin)

    def boundary_distance(self, a: Point, b: Point) -> float:
        """Shortest distance of segment ab to the polygon's boundary [m]."""
        best = math.inf
        for x1, y1, x2, y2 in self._edges:
            best = min(best, segment_distance(a, b, (x1, y1), (x2, y2)))
        return best

    def check(self, position: Point, velocity: Point, extra_latency: float = 0.0
              ) -> GeofenceResult:
        """Check the braking path from ``position`` along ``velocity``.

        Parameters
        ----------
        position : (float, float)
            Measured position of the CG in `odom` [m].
        velocity : (float, float)
            Measured velocity of the CG in `odom` [m/s].
        extra_latency : float >= 0
            Further latency, e.g. the age of the measurement [s].

        Raises
        ------
        ValueError
            A value is not finite.
        """
        px, py = float(position[0]), float(position[1])
        vx, vy = float(velocity[0]), float(velocity[1])
        if not all(math.isfinite(v) for v in (px, py, vx, vy, extra_latency)):
            raise ValueError(f'geofence input position = ({px}, {py}) m, velocity = '
                             f'({vx}, {vy}) m/s, latency +{extra_latency} s: must be finite')
        speed = math.hypot(vx, vy)
        d = stopping_distance(speed, self.t_latency + max(0.0, extra_latency), self.a_stop)
        if speed > 0.0:
            stop = (px + d * vx / speed, py + d * vy / speed)
        else:
            stop = (px, py)
        start_inside = _inside_edges((px, py), self._edges)
        stop_inside = _inside_edges(stop, self._edges)
        distance = self.boundary_distance((px, py), stop)
        path_inside = start_inside and stop_inside and distance > 0.0
        clearance = distance - self.margin if path_inside else -self.margin - distance
        inside = path_inside and clearance >= 0.0
        detail = ''
        if not inside:
            where = (f'the base at ({px:.2f}, {py:.2f}) m is outside the workspace'
                     if not start_inside else
                     f'predicted stop at ({stop[0]:.2f}, {stop[1]:.2f}) m')
            detail = (f'{where}, speed {speed:.2f} m/s, stopping distance {d:.2f} m: the '
                      f'braking path keeps {clearance + self.margin:.2f} m from the boundary, '
                      f'must keep >= geofence_margin {self.margin:g} m')
        return GeofenceResult(inside, d, stop, clearance, detail)
