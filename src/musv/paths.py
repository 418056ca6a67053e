r"""Mission paths for the fleet's centre: polylines with rounded corners and ellipses.

A path is sampled once into a table of vertices, each with the arc length
``s`` [m] at which it lies and the path's tangent angle ``gamma`` [rad] there
(measured like a heading, from ``+x`` toward ``+y``: :mod:`musv.geometry`).
Between two vertices the point moves along the chord and ``gamma`` turns
linearly with ``s``, so that the tangent, and the formation frame that turns
with it, is continuous: a polyline's corners are rounded with circular arcs of
a stated turn radius (a vessel cannot turn on the spot, and neither should a
formation), an ellipse is sampled finely enough that the chords lie within
millimetres of it. The curvature between two vertices is
``kappa = d gamma / d s``.

The guidance (:mod:`musv.tasks.barycentre`) follows a path by line-of-sight
(LOS) guidance of the centre (Fossen, *Handbook of Marine Craft Hydrodynamics
and Motion Control*, 2nd ed., 2021, section 12.4): with ``s*`` the point of
the path nearest the centre ``c``, ``gamma_p`` the tangent there and
``e = -(c_x - x_p) sin gamma_p + (c_y - y_p) cos gamma_p`` the cross-track
error (positive to starboard of the path), the desired course is

.. math:: \chi_d = \gamma_p - \arctan(e / \Delta)

with the lookahead distance ``Delta`` [m]: the centre steers toward the point
``Delta`` ahead on the tangent, and the cross-track error decays along the
path over a distance of about ``Delta``.

The compiled functions here take the table's arrays of one fleet; the
:class:`PathTable` is their NumPy face, which the scenario builds and the
tests check against the curves' own equations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray

#: Largest turn of the tangent between two vertices of a sampled arc or ellipse [rad].
MAX_TURN_PER_VERTEX = math.radians(1.0)


@dataclass(frozen=True)
class PathTable:
    """A sampled path: vertices, their arc lengths and tangent angles.

    Attributes:
        points: (M, 2) [m] the vertices, in order; a closed path's last vertex
            is its first again.
        s: (M,) [m] the arc length at each vertex (along the chords), from 0.
        gamma: (M,) [rad] the tangent angle at each vertex, unwrapped
            (continuous from vertex to vertex; a closed path's last is its
            first plus its winding, ``+-2 pi``).
        closed: whether the path is a loop.
    """

    points: FloatArray
    s: FloatArray
    gamma: FloatArray
    closed: bool

    @property
    def length(self) -> float:
        """[m] the path's length (one lap of a closed path)."""
        return float(self.s[-1])

    @property
    def start(self) -> FloatArray:
        """(2,) [m] the path's first point."""
        return self.points[0].copy()

    @property
    def end(self) -> FloatArray:
        """(2,) [m] where the path ends: its last point (a closed path's first)."""
        return self.points[-1].copy()

    def at(self, s: float) -> tuple[FloatArray, float, float]:
        """The point (2,) [m], tangent angle [rad] and curvature [1/m] at arc length ``s``.

        A closed path's ``s`` counts laps on (it is taken modulo the length);
        an open path's is clamped to ``[0, length]``.
        """
        x, y, gamma, kappa = path_at(self.points, self.s, self.gamma, len(self.s), self.closed, float(s))
        return np.array([x, y]), gamma, kappa


def _table(points: FloatArray, gamma: FloatArray, closed: bool) -> PathTable:
    """The table of vertices ``points`` (M, 2) with tangents ``gamma`` (M,), unwrapped here."""
    points = np.asarray(points, dtype=float)
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate([[True], chords > 1e-9])  # a vertex repeated (a zero-length chord) goes
    points, gamma = points[keep], np.unwrap(np.asarray(gamma, dtype=float)[keep])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    return PathTable(points=points, s=s, gamma=gamma, closed=closed)


def _arc(centre: FloatArray, radius: float, start: float, turn: float) -> tuple[FloatArray, FloatArray]:
    """Points and tangents of a circular arc: from polar angle ``start`` [rad], turning by ``turn``.

    The angle is the bearing from the centre, as a heading; ``turn > 0`` is
    clockwise seen from above (to starboard), whose tangent is the bearing
    plus ``pi / 2``.
    """
    steps = max(1, math.ceil(abs(turn) / MAX_TURN_PER_VERTEX))
    bearing = start + turn * np.linspace(0.0, 1.0, steps + 1)
    points = centre + radius * np.column_stack([np.cos(bearing), np.sin(bearing)])
    return points, bearing + math.copysign(0.5 * math.pi, turn)


def polyline(points: FloatArray, *, turn_radius: float, closed: bool = False) -> PathTable:
    """A polyline through ``points`` (K, 2) [m], each corner rounded by an arc of ``turn_radius`` [m].

    The arc is tangent to both legs of the corner, so it cuts the corner by
    ``turn_radius tan(theta / 2)`` along each leg (``theta`` the turn); that
    must leave each leg long enough for its two corners. A closed polyline
    joins its last point to its first and rounds that corner too; it starts
    where its first leg's straight part does (just past the first point's
    arc) and ends there, one lap later.

    Raises:
        ValueError: for fewer than two points, a repeated point, a corner that
            turns back on itself, or legs too short for their rounded corners.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"a polyline needs at least two (x, y) points, got shape {pts.shape}")
    if closed and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    if closed and len(pts) < 3:
        raise ValueError("a closed polyline needs at least three distinct points")
    legs = (np.roll(pts, -1, axis=0) - pts) if closed else np.diff(pts, axis=0)
    lengths = np.linalg.norm(legs, axis=1)
    if np.any(lengths <= 1e-9):
        raise ValueError("a polyline's consecutive points must differ")
    headings = np.arctan2(legs[:, 1], legs[:, 0])
    # The corners: between leg k - 1 and leg k, at point k (every point of a loop).
    corners = range(len(pts)) if closed else range(1, len(pts) - 1)
    cut = np.zeros((len(legs), 2))  # how much of each leg its start and end corners take
    arcs: dict[int, tuple[FloatArray, FloatArray]] = {}
    for k in corners:
        before, after = headings[k - 1], headings[k % len(legs)]
        turn = (after - before + math.pi) % (2.0 * math.pi) - math.pi
        if abs(turn) > math.pi - 1e-6:
            raise ValueError(f"the polyline turns back on itself at point {k} {tuple(pts[k])}")
        if abs(turn) < 1e-9:
            continue
        if turn_radius <= 0.0:
            raise ValueError(f"the polyline turns {math.degrees(turn):.0f} deg at point {k}: a turn radius "
                             "> 0 is needed to round its corners")
        tangent = turn_radius * math.tan(0.5 * abs(turn))
        cut[k - 1, 1] += tangent
        cut[k % len(legs), 0] += tangent
        # The arc's centre lies on the side the path turns to, turn_radius from both legs.
        side = math.copysign(0.5 * math.pi, turn)
        entry = pts[k] - tangent * np.array([math.cos(before), math.sin(before)])
        centre = entry + turn_radius * np.array([math.cos(before + side), math.sin(before + side)])
        arcs[k] = _arc(centre, turn_radius, before - side, turn)
    too_short = np.flatnonzero(cut.sum(axis=1) > lengths + 1e-9)
    if too_short.size:
        k = int(too_short[0])
        raise ValueError(f"the polyline's leg {k} ({lengths[k]:.1f} m) is too short for the turn radius "
                         f"{turn_radius:g} m of its corners")
    out_points: list[FloatArray] = []
    out_gamma: list[FloatArray] = []
    for k in range(len(legs)):
        if k in arcs and not (closed and k == 0):
            out_points.append(arcs[k][0])
            out_gamma.append(arcs[k][1])
        direction = np.array([math.cos(headings[k]), math.sin(headings[k])])
        a = pts[k] + cut[k, 0] * direction
        b = pts[k] + (lengths[k] - cut[k, 1]) * direction
        out_points.append(np.stack([a, b]))
        out_gamma.append(np.full(2, headings[k]))
    if closed:
        # Back to the start: the first corner's arc once more, then the path is one lap.
        if 0 in arcs:
            out_points.append(arcs[0][0])
            out_gamma.append(arcs[0][1])
        else:
            out_points.append(out_points[0][:1])
            out_gamma.append(headings[:1])
    return _table(np.concatenate(out_points), np.concatenate(out_gamma), closed)


def ellipse(centre: FloatArray, semi_axes: tuple[float, float], *, orientation: float = 0.0,
            start: float = 0.0, clockwise: bool = True) -> PathTable:
    """A closed ellipse: ``c + R(orientation) (a cos t, b sin t)``, from parameter ``t = start``.

    Args:
        centre: (2,) [m].
        semi_axes: ``(a, b)`` [m], along the ellipse's own x and y axes.
        orientation: [rad] the heading of the ellipse's x axis.
        start: [rad] the parameter ``t`` of the path's first point.
        clockwise: the sense of travel seen from above (``t`` increasing is
            clockwise in the x-north, y-east frame).
    """
    a, b = float(semi_axes[0]), float(semi_axes[1])
    if a <= 0 or b <= 0:
        raise ValueError(f"an ellipse's semi-axes must be positive, got {semi_axes}")
    # The tangent turns fastest where the curvature peaks (the ends of the longer
    # axis): sample so that it turns at most MAX_TURN_PER_VERTEX there.
    perimeter = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan
    kappa_max = max(a, b) / min(a, b) ** 2
    steps = max(64, math.ceil(perimeter * kappa_max / MAX_TURN_PER_VERTEX))
    sense = 1.0 if clockwise else -1.0
    t = start + sense * np.linspace(0.0, 2.0 * math.pi, steps + 1)
    c, s = math.cos(orientation), math.sin(orientation)
    local = np.column_stack([a * np.cos(t), b * np.sin(t)])
    tangent = sense * np.column_stack([-a * np.sin(t), b * np.cos(t)])
    turn = np.array([[c, -s], [s, c]])
    points = np.asarray(centre, dtype=float) + local @ turn.T
    heading = tangent @ turn.T
    table = _table(points, np.arctan2(heading[:, 1], heading[:, 0]), closed=True)
    # The sampled loop ends where it began, exactly.
    table.points[-1] = table.points[0]
    return table


@kernel(inline="always")
def path_segment(s_table, count, s):
    """The chord ``k`` (vertices ``k``, ``k + 1``) holding arc length ``s``, by bisection.

    ``s`` within ``[0, s_table[count - 1]]``; of the table's first ``count`` entries.
    """
    lo, hi = 0, count - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if s_table[mid] <= s:
            lo = mid
        else:
            hi = mid
    return lo


@kernel(inline="always")
def path_at(points, s_table, gamma, count, closed, s):
    """``(x, y, gamma, kappa)`` of the path at arc length ``s``: point [m], tangent [rad], curvature [1/m].

    Of the path in the first ``count`` entries of the table's arrays
    (:class:`PathTable`). A closed path's ``s`` is taken modulo its length (its
    laps), an open path's clamped to it.
    """
    length = s_table[count - 1]
    if closed:
        s = s % length
    else:
        s = min(max(s, 0.0), length)
    k = path_segment(s_table, count, s)
    ds = s_table[k + 1] - s_table[k]
    f = (s - s_table[k]) / ds if ds > 0.0 else 0.0
    x = points[k, 0] + f * (points[k + 1, 0] - points[k, 0])
    y = points[k, 1] + f * (points[k + 1, 1] - points[k, 1])
    kappa = (gamma[k + 1] - gamma[k]) / ds if ds > 0.0 else 0.0
    return x, y, gamma[k] + f * (gamma[k + 1] - gamma[k]), kappa


@kernel(inline="always")
def path_nearest(points, s_table, count, closed, cx, cy, s_lo, s_hi):
    """The arc length in ``[s_lo, s_hi]`` of the path's point nearest ``(cx, cy)``.

    ``s`` counts a closed path's laps (``s_lo`` may be any lap's); the
    window is searched chord by chord. The first nearest point if several are.
    """
    length = s_table[count - 1]
    best_s, best_d = s_lo, math.inf
    lap = math.floor(s_lo / length) * length if closed else 0.0
    k = path_segment(s_table, count, min(max(s_lo - lap, 0.0), length))
    while True:
        a0, a1 = lap + s_table[k], lap + s_table[k + 1]
        lo, hi = max(a0, s_lo), min(a1, s_hi)
        ax, ay = points[k, 0], points[k, 1]
        dx, dy = points[k + 1, 0] - ax, points[k + 1, 1] - ay
        chord = a1 - a0
        # The chord's nearest point, its parameter kept to the window's part of it.
        f = ((cx - ax) * dx + (cy - ay) * dy) / (chord * chord) if chord > 0.0 else 0.0
        if chord > 0.0:
            f = min(max(f, (lo - a0) / chord), (hi - a0) / chord)
        px, py = ax + f * dx - cx, ay + f * dy - cy
        d = px * px + py * py
        if d < best_d:
            best_d, best_s = d, a0 + f * chord
        if a1 >= s_hi:
            break
        k += 1
        if k == count - 1:  # past the last vertex: the next lap, or the end of an open path
            if not closed:
                break
            k, lap = 0, lap + length
    return best_s
