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

Shapely, the standard geometry library, checks polygons (a self-intersecting
outline is refused) and answers point-in-polygon; distances are plain NumPy,
vectorised over vessels and edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from musv.geometry import TINY, FloatArray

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
    import shapely

    a = vertices
    b = np.roll(vertices, -1, axis=0)
    ab = b - a  # (V, 2)
    ap = points[:, None, :] - a[None, :, :]  # (N, V, 2)
    t = np.clip(np.sum(ap * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), TINY), 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]  # (N, V, 2)
    gap = points[:, None, :] - nearest
    dist = np.sqrt(np.sum(gap * gap, axis=-1))
    k = np.argmin(dist, axis=1)
    rows = np.arange(points.shape[0])
    d = dist[rows, k]
    g = gap[rows, k]
    inside = shapely.contains_xy(shapely.Polygon(vertices), points[:, 0], points[:, 1])
    # The edge's own outward normal, for points on the boundary (g = 0); the
    # outline's orientation decides which side is out.
    edge = ab[k]
    signed_area = 0.5 * np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1])
    out = np.column_stack([edge[:, 1], -edge[:, 0]]) * (1.0 if signed_area > 0 else -1.0)
    out = out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), TINY)
    # Away from the boundary the normal is the direction from the nearest
    # boundary point to the vessel, reversed inside; on it, the edge's own.
    toward = g / np.maximum(d, TINY)[:, None]
    normal = np.where(d[:, None] > ON_BOUNDARY, np.where(inside[:, None], -toward, toward), out)
    return np.where(inside, -d, d), normal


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
    n, m = points.shape[0], len(obstacles)
    dist = np.empty((n, m))
    normal = np.empty((n, m, 2))
    vel = np.zeros((m, 2))
    for k, o in enumerate(obstacles):
        if o.shape == "polygon":
            dist[:, k], normal[:, k] = polygon_boundary(points, np.asarray(o.vertices, dtype=float))
            continue
        rel = points - o.centre_at(t)
        r = np.sqrt(np.sum(rel * rel, axis=-1))
        # On the centre itself there is no direction: push along +x.
        normal[:, k] = np.where(r[:, None] > TINY, rel / np.maximum(r, TINY)[:, None], [1.0, 0.0])
        dist[:, k] = r - o.radius
        vel[k] = o.velocity_at(t)
    return dist, normal, vel
