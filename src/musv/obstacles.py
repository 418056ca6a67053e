"""Obstacle geometry: circles and polygons, fixed or moving.

Collision avoidance (eqs. 12-14) needs, for each vessel and obstacle, the
distance ``D`` to the obstacle and the direction in which it grows. The paper's
obstacle is a circle and its task the distance to the centre; here every
obstacle offers its *boundary* distance (signed: negative inside) and the
outward unit normal at the nearest boundary point. For a circle this is the
paper's task shifted by the radius, ``D_boundary = |p - c| - r``, with the
same Jacobian and the same avoidance velocity; for a polygon, convex or
concave, it is the distance to the nearest edge.

Motion: an obstacle may move at a constant velocity or along a track of timed
waypoints (linear between them, held after the last), e.g. a vessel that is
not part of the formation. Its velocity feeds the same moving-obstacle
compensation as other vessels (:mod:`musv.tasks.avoidance`).

Shapely, the standard geometry library, checks polygons when a scenario is
read (a self-intersecting outline is refused). The distance itself is
:func:`obstacle_boundary`, compiled, for one point and one obstacle: the
guidance engine calls it per vessel, and :func:`boundary` maps it over a fleet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from musv.compiled import kernel
from musv.geometry import TINY, FloatArray

#: Engine codes of the obstacle shapes.
CIRCLE, POLYGON = 0, 1

#: Closer than this to a polygon's outline counts as on it [m]: the edge normal is used.
ON_BOUNDARY = 1e-9


@dataclass(frozen=True)
class Obstacle:
    """One obstacle.

    Attributes:
        centre: circle centre at ``t = 0`` ``(x, y)`` [m] (polygons: unused).
        radius: circle radius ``r`` [m] (polygons: 0).
        influence_radius: margin ``r_in`` beyond the boundary where avoidance
            acts [m] (IV.A: ``0.2 r`` for the paper's circle).
        shape: ``"circle"`` or ``"polygon"``.
        vertices: polygon outline ``((x, y), ...)`` [m], at least three.
        velocity: constant velocity ``(vx, vy)`` [m/s] of a moving circle.
        track: timed waypoints ``((t, x, y), ...)`` [s, m] of a moving circle;
            replaces ``centre`` and ``velocity`` when given.
    """

    centre: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0
    influence_radius: float = 0.0
    shape: str = "circle"
    vertices: tuple[tuple[float, float], ...] = ()
    velocity: tuple[float, float] = (0.0, 0.0)
    track: tuple[tuple[float, float, float], ...] = ()

    @property
    def safe_distance(self) -> float:
        """Distance from the circle's centre where avoidance starts, ``d = r + r_in`` [m]."""
        return self.radius + self.influence_radius

    @property
    def moving(self) -> bool:
        """Whether the obstacle moves."""
        return bool(self.track) or self.velocity != (0.0, 0.0)

    def centre_at(self, t: float) -> FloatArray:
        """(2,) [m] a circle's centre at time ``t`` [s]."""
        if self.track:
            tr = np.asarray(self.track, dtype=float)
            return np.array([np.interp(t, tr[:, 0], tr[:, 1]), np.interp(t, tr[:, 0], tr[:, 2])])
        return np.asarray(self.centre, dtype=float) + t * np.asarray(self.velocity, dtype=float)

    def velocity_at(self, t: float) -> FloatArray:
        """(2,) [m/s] a circle's velocity at time ``t`` [s] (zero outside its track's span)."""
        if self.track:
            tr = np.asarray(self.track, dtype=float)
            k = np.searchsorted(tr[:, 0], t, side="right") - 1
            if k < 0 or k >= len(tr) - 1:
                return np.zeros(2)
            span = tr[k + 1, 0] - tr[k, 0]
            return (tr[k + 1, 1:] - tr[k, 1:]) / span
        return np.asarray(self.velocity, dtype=float)


def spec_moves(spec: dict) -> bool:
    """Whether an obstacle given as a plain dict (as logged, :class:`Obstacle` fields) moves."""
    return spec["shape"] == "circle" and (bool(spec["track"]) or tuple(spec["velocity"]) != (0, 0))


@kernel
def obstacle_boundary(px: float, py: float, shape: int, cx: float, cy: float, radius: float,
                      poly: np.ndarray, start: int, stop: int) -> tuple[float, float, float]:
    """Signed boundary distance and outward normal of one obstacle, seen from ``(px, py)``.

    Args:
        px: x [m] of the point seen from.
        py: y [m] of the point seen from.
        shape: :data:`CIRCLE` (centre ``(cx, cy)``, ``radius``) or :data:`POLYGON`
            (outline ``poly[start:stop]``, not repeated at the end).
        cx: a circle's centre x [m] (unused for a polygon).
        cy: a circle's centre y [m] (unused for a polygon).
        radius: a circle's radius [m] (unused for a polygon).
        poly: (K, 2) [m] the vertices of every polygon, one after another.
        start: index in ``poly`` of the polygon's first vertex.
        stop: one past the index of its last vertex.

    Returns:
        ``(distance, nx, ny)``: [m], negative inside; the unit vector pointing
        away from the obstacle (toward the nearest boundary point from
        inside). On a circle's centre it is +x; on a polygon's outline, the
        edge's own outward normal.
    """
    if shape == CIRCLE:
        return circle_boundary(px, py, cx, cy, radius)
    return polygon_boundary_point(px, py, poly, start, stop)


@kernel
def circle_boundary(px: float, py: float, cx: float, cy: float,
                    radius: float) -> tuple[float, float, float]:
    """:func:`obstacle_boundary` of a circle: ``|p - c| - r`` and the radial unit vector (+x on c)."""
    rx, ry = px - cx, py - cy
    r = math.sqrt(rx * rx + ry * ry)
    if r > TINY:
        inv = 1.0 / r
        return r - radius, rx * inv, ry * inv
    return r - radius, 1.0, 0.0


@kernel
def polygon_boundary_point(px: float, py: float, poly: np.ndarray, start: int,
                           stop: int) -> tuple[float, float, float]:
    """:func:`obstacle_boundary` of the polygon ``poly[start:stop]``."""
    n = stop - start
    best, gx, gy, ex, ey = math.inf, 0.0, 0.0, 0.0, 0.0
    inside = False
    area2 = 0.0
    for k in range(n):
        ax, ay = poly[start + k, 0], poly[start + k, 1]
        bx, by = poly[start + (k + 1) % n, 0], poly[start + (k + 1) % n, 1]
        abx, aby = bx - ax, by - ay
        area2 += ax * by - bx * ay
        t = ((px - ax) * abx + (py - ay) * aby) / max(abx * abx + aby * aby, TINY)
        t = min(max(t, 0.0), 1.0)
        qx, qy = px - (ax + t * abx), py - (ay + t * aby)
        dist = math.sqrt(qx * qx + qy * qy)
        if dist < best:
            best, gx, gy, ex, ey = dist, qx, qy, abx, aby
        # Even-odd ray casting toward +x: which side of the outline the point is on.
        if (ay > py) != (by > py) and px < ax + (py - ay) * abx / (by - ay):
            inside = not inside
    if best > ON_BOUNDARY:
        # Away from the outline the normal is the direction from the nearest
        # boundary point to the point, reversed inside.
        sign = -1.0 if inside else 1.0
        return sign * best, sign * gx / best, sign * gy / best
    # On the outline: the edge's outward normal; the orientation decides which side is out.
    ox, oy = (ey, -ex) if area2 > 0.0 else (-ey, ex)
    size = max(math.sqrt(ox * ox + oy * oy), TINY)
    return best, ox / size, oy / size


@kernel
def _boundary_fleet(points: np.ndarray, shapes: np.ndarray, circles: np.ndarray, poly: np.ndarray,
                    index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n, m = points.shape[0], shapes.shape[0]
    dist = np.empty((n, m))
    normal = np.empty((n, m, 2))
    for i in range(n):
        for k in range(m):
            dist[i, k], normal[i, k, 0], normal[i, k, 1] = obstacle_boundary(
                points[i, 0], points[i, 1], shapes[k], circles[k, 0], circles[k, 1], circles[k, 2],
                poly, index[k], index[k + 1])
    return dist, normal


def pack_obstacles(obstacles: tuple[Obstacle, ...], t: float) -> tuple[np.ndarray, np.ndarray,
                                                                       np.ndarray, np.ndarray,
                                                                       np.ndarray]:
    """The obstacles at time ``t`` as the arrays :func:`obstacle_boundary` reads.

    Returns:
        ``(shapes, circles, velocities, poly, index)``: (M,) shape codes;
        (M, 4) ``(cx, cy, radius, safe distance)`` [m] (a polygon's safe
        distance is its influence radius beyond the outline); (M, 2) [m/s]
        velocities; (V, 2) every polygon's outline, obstacle ``k`` at
        ``poly[index[k]:index[k + 1]]``.
    """
    m = len(obstacles)
    shapes = np.array([POLYGON if o.shape == "polygon" else CIRCLE for o in obstacles], dtype=np.int64)
    circles = np.zeros((m, 4))
    velocities = np.zeros((m, 2))
    outlines = []
    index = np.zeros(m + 1, dtype=np.int64)
    for k, o in enumerate(obstacles):
        if o.shape == "polygon":
            outlines.append(np.asarray(o.vertices, dtype=float).reshape(-1, 2))
            index[k + 1] = index[k] + len(o.vertices)
        else:
            circles[k, :2] = o.centre_at(t)
            velocities[k] = o.velocity_at(t)
            index[k + 1] = index[k]
        circles[k, 2] = o.radius
        circles[k, 3] = o.safe_distance
    poly = np.concatenate(outlines) if outlines else np.zeros((0, 2))
    return shapes, circles, velocities, poly, index


class Motion(NamedTuple):
    """How B fleets' M obstacles move, as compiled loops read it (:func:`circle_at`).

    Attributes:
        start: (B, M, 2) [m] each circle's centre at ``t = 0``; velocity: (B, M, 2) [m/s]
            its constant velocity.
        track: (B, T, 3) ``(t, x, y)`` [s, m] every timed track, obstacle ``q``'s at
            ``track[b, starts[q]:starts[q + 1]]`` (none: a constant velocity, or a polygon).
        starts: (M + 1,) where each obstacle's track starts.
    """

    start: np.ndarray
    velocity: np.ndarray
    track: np.ndarray
    starts: np.ndarray


def pack_motion(obstacles: list[tuple[Obstacle, ...]]) -> Motion:
    """B fleets' obstacles' motion; their tracks must have the same numbers of waypoints."""
    counts = [len(o.track) for o in obstacles[0]]
    for fleet in obstacles:
        if [len(o.track) for o in fleet] != counts:
            raise ValueError("every fleet of a batch must have obstacle tracks of the same lengths")
    b, m = len(obstacles), len(counts)
    index = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    start, velocity = np.zeros((b, m, 2)), np.zeros((b, m, 2))
    track = np.zeros((b, int(index[-1]), 3))
    for q, fleet in enumerate(obstacles):
        for k, o in enumerate(fleet):
            start[q, k], velocity[q, k] = o.centre, o.velocity
            if o.track:
                track[q, index[k]:index[k + 1]] = np.asarray(o.track, dtype=float)
    return Motion(start=start, velocity=velocity, track=track, starts=index)


@kernel(inline="always")
def circle_at(motion: Motion, b: int, q: int, t: float) -> tuple[float, float, float, float]:
    """Centre and velocity ``(cx, cy, vx, vy)`` of fleet ``b``'s circle ``q`` at time ``t``.

    :meth:`Obstacle.centre_at` (``np.interp``'s arithmetic on a track) and
    :meth:`Obstacle.velocity_at`.
    """
    first, end = motion.starts[q], motion.starts[q + 1]
    if first == end:
        vx, vy = motion.velocity[b, q, 0], motion.velocity[b, q, 1]
        return motion.start[b, q, 0] + t * vx, motion.start[b, q, 1] + t * vy, vx, vy
    tr = motion.track[b]
    if t < tr[first, 0]:
        return tr[first, 1], tr[first, 2], 0.0, 0.0
    if t >= tr[end - 1, 0]:
        return tr[end - 1, 1], tr[end - 1, 2], 0.0, 0.0
    j = first
    while tr[j + 1, 0] <= t:
        j += 1
    span = tr[j + 1, 0] - tr[j, 0]
    sx, sy = (tr[j + 1, 1] - tr[j, 1]) / span, (tr[j + 1, 2] - tr[j, 2]) / span
    cx, cy = sx * (t - tr[j, 0]) + tr[j, 1], sy * (t - tr[j, 0]) + tr[j, 2]
    return cx, cy, sx, sy


def polygon_boundary(points: FloatArray, vertices: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Signed distance to a polygon's boundary and the outward unit normal.

    Args:
        points: (N, 2) [m].
        vertices: (V, 2) [m] outline, not repeated at the end.

    Returns:
        ``(distance, normal)``: (N,) [m], negative inside; (N, 2) unit vectors
        pointing away from the polygon (toward the nearest boundary point from
        inside). On the boundary itself the edge's outward normal is used.
    """
    v = np.ascontiguousarray(vertices, dtype=float)
    dist, normal = _boundary_fleet(
        np.ascontiguousarray(points, dtype=float).reshape(-1, 2), np.array([POLYGON]),
        np.zeros((1, 4)), v, np.array([0, len(v)]))
    return dist[:, 0], normal[:, 0]


def boundary(obstacles: tuple[Obstacle, ...], points: FloatArray, t: float
             ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Every vessel's signed boundary distance, outward normal and obstacle velocity.

    Args:
        obstacles: M obstacles.
        points: (N, 2) [m] vessel positions.
        t: time [s] (for moving obstacles).

    Returns:
        ``(distance, normal, velocity)``: (N, M) [m], (N, M, 2), (M, 2) [m/s].
    """
    shapes, circles, velocities, poly, index = pack_obstacles(tuple(obstacles), t)
    dist, normal = _boundary_fleet(np.ascontiguousarray(points, dtype=float).reshape(-1, 2),
                                   shapes, circles, poly, index)
    return dist, normal, velocities


# ---------------------------------------------------------------- obstacles met as one

def enclosing_circle(circles: FloatArray) -> tuple[float, float, float]:
    """``(x, y, r)`` [m] of a circle that holds every one of ``circles`` (K, 3) ``(x, y, r)``.

    The smallest such circle for two (the segment through both centres,
    from the far side of one to the far side of the other); for more, the
    first two's, grown by each next circle it does not hold yet in the same
    way: it holds them all, and is at most a little larger than the smallest.
    """
    c = np.asarray(circles, dtype=float)
    x, y, r = float(c[0, 0]), float(c[0, 1]), float(c[0, 2])
    for x2, y2, r2 in c[1:]:
        d = math.hypot(x2 - x, y2 - y)
        if d + r2 <= r:
            continue  # already inside
        if d + r <= r2:
            x, y, r = float(x2), float(y2), float(r2)  # the next holds this one
            continue
        grown = 0.5 * (d + r + r2)
        t = (grown - r) / d
        x, y, r = x + t * (x2 - x), y + t * (y2 - y), grown
    return float(x), float(y), float(r)


def merge_overlapping(obstacles: tuple[Obstacle, ...], keep_clear: FloatArray | None = None
                      ) -> tuple[Obstacle | None, ...]:
    """Each obstacle as collision avoidance meets it: fixed circles whose safe circles overlap as one.

    Between two obstacles whose safe circles (radius plus influence) overlap
    there is no way through that stays outside both, and the two escape
    directions oppose each other in the gap: a vessel whose mission leads
    between them is held there (the local minimum of eq. 12 times two). Met
    as one circle, the :func:`enclosing_circle` of the group (connected by
    overlaps) with the group's largest influence radius, it is gone round
    instead.

    Args:
        obstacles: the M obstacles, in scenario order.
        keep_clear: (P, 2) [m] points no merged safe circle may hold (the
            vessels' starts and goals): a group whose circle would is left
            as it is.

    Returns:
        M entries: the obstacle itself (a polygon, a moving circle, a circle
        whose safe circle overlaps no other's, or one of a group left as it
        is); for the first of a merged group, the group's circle; for the
        rest of the group, None (met through the first).
    """
    out: list[Obstacle | None] = list(obstacles)
    fixed = [k for k, o in enumerate(obstacles) if o.shape == "circle" and not o.moving]
    if len(fixed) < 2:
        return tuple(out)
    parent = {k: k for k in fixed}

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    centres = np.array([obstacles[k].centre for k in fixed], dtype=float)
    safe = np.array([obstacles[k].safe_distance for k in fixed])
    for a in range(len(fixed)):
        gap = np.hypot(*(centres[a + 1:] - centres[a]).T) - safe[a + 1:] - safe[a]
        for b in np.flatnonzero(gap < 0.0) + a + 1:
            ra, rb = root(fixed[a]), root(fixed[b])
            parent[max(ra, rb)] = min(ra, rb)
    groups: dict[int, list[int]] = {}
    for k in fixed:
        groups.setdefault(root(k), []).append(k)
    points = np.zeros((0, 2)) if keep_clear is None else np.asarray(keep_clear, dtype=float).reshape(-1, 2)
    for members in groups.values():
        if len(members) < 2:
            continue
        x, y, r = enclosing_circle(np.array([(*obstacles[k].centre, obstacles[k].radius) for k in members]))
        influence = float(max(obstacles[k].influence_radius for k in members))
        if np.any(np.hypot(points[:, 0] - x, points[:, 1] - y) < r + influence):
            continue  # it would swallow a start or a goal: met one by one
        out[members[0]] = Obstacle(centre=(x, y), radius=r, influence_radius=influence)
        for k in members[1:]:
            out[k] = None
    return tuple(out)
