"""Environmental disturbances acting on the vessels, not on the guidance.

A water current and a steady wind drift are both modelled as a velocity over
ground added to each vessel's own motion, ``p_dot = u (cos psi, sin psi) + c(p, t)``
(Fossen's relative-velocity kinematics for a current, with the hull's
response to the current not modelled beyond the drift). The guidance sees
only its effect, in the positions: the speed and heading a vessel reports are
its own, through the water. The current may be uniform or piecewise, one value per polygonal
region (the first region containing the vessel wins; elsewhere the uniform
value applies).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray


@dataclass(frozen=True)
class CurrentRegion:
    """A region with its own current.

    Attributes:
        vertices: outline ``((x, y), ...)`` [m].
        velocity: current ``(vx, vy)`` [m/s] inside it.
    """

    vertices: tuple[tuple[float, float], ...]
    velocity: tuple[float, float]


@dataclass(frozen=True)
class Disturbance:
    """Current and wind drift.

    Attributes:
        current: uniform current ``(vx, vy)`` [m/s] (where no region applies).
        regions: regions with their own current, checked in order.
        wind_drift: steady drift ``(vx, vy)`` [m/s] the wind gives every vessel.
    """

    current: tuple[float, float] = (0.0, 0.0)
    regions: tuple[CurrentRegion, ...] = ()
    wind_drift: tuple[float, float] = (0.0, 0.0)

    @property
    def active(self) -> bool:
        """Whether any disturbance acts."""
        return bool(self.regions) or self.current != (0.0, 0.0) or self.wind_drift != (0.0, 0.0)

    def drift(self, positions: FloatArray) -> FloatArray:
        """(N, 2) [m/s] drift over ground at ``positions`` (N, 2) [m]."""
        out = np.broadcast_to(np.asarray(self.current, dtype=float), positions.shape).copy()
        if self.regions:
            import shapely

            claimed = np.zeros(positions.shape[0], dtype=bool)
            for region in self.regions:
                inside = shapely.contains_xy(shapely.Polygon(region.vertices),
                                             positions[:, 0], positions[:, 1]) & ~claimed
                out[inside] = region.velocity
                claimed |= inside
        return out + np.asarray(self.wind_drift, dtype=float)


class PackedDrift(NamedTuple):
    """Disturbances of B fleets as compiled loops read them (:func:`drift_at`).

    Attributes:
        current: (B, 2) [m/s] uniform current; wind: (B, 2) [m/s] wind drift.
        outlines: (B, V, 2) [m] every region's outline, region ``k`` at
            ``outlines[b, starts[k]:starts[k + 1]]``; velocity: (B, R, 2) [m/s] its current.
        starts: (R + 1,) where each region's outline starts.
    """

    current: np.ndarray
    wind: np.ndarray
    outlines: np.ndarray
    velocity: np.ndarray
    starts: np.ndarray


def pack_drift(disturbances: list[Disturbance]) -> PackedDrift:
    """B fleets' disturbances, packed; their regions must have the same numbers of vertices."""
    first = disturbances[0]
    counts = [len(r.vertices) for r in first.regions]
    for d in disturbances:
        if [len(r.vertices) for r in d.regions] != counts:
            raise ValueError("every fleet of a batch must have current regions of the same numbers of "
                             "vertices")
    b = len(disturbances)
    index = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    outlines = np.zeros((b, int(index[-1]), 2))
    velocity = np.zeros((b, len(counts), 2))
    for q, d in enumerate(disturbances):
        for k, region in enumerate(d.regions):
            outlines[q, index[k]:index[k + 1]] = np.asarray(region.vertices, dtype=float)
            velocity[q, k] = region.velocity
    return PackedDrift(current=np.array([d.current for d in disturbances], dtype=float).reshape(b, 2),
                       wind=np.array([d.wind_drift for d in disturbances], dtype=float).reshape(b, 2),
                       outlines=outlines, velocity=velocity, starts=index)


@kernel(inline="always")
def _inside(px: float, py: float, outline: np.ndarray, start: int, stop: int) -> bool:
    """Whether ``(px, py)`` is inside the outline ``outline[start:stop]``.

    The even-odd rule; a point on the outline may count either way, where
    shapely counts it outside.
    """
    inside = False
    n = stop - start
    for k in range(n):
        ax, ay = outline[start + k, 0], outline[start + k, 1]
        bx, by = outline[start + (k + 1) % n, 0], outline[start + (k + 1) % n, 1]
        if (ay > py) != (by > py) and px < ax + (py - ay) * (bx - ax) / (by - ay):
            inside = not inside
    return inside


@kernel(inline="always")
def drift_at(drift: PackedDrift, b: int, px: float, py: float) -> tuple[float, float]:
    """:meth:`Disturbance.drift` at one point ``(px, py)`` of fleet ``b`` [m/s].

    The current of the first region containing it (else the uniform
    current), plus the wind drift.
    """
    cx, cy = drift.current[b, 0], drift.current[b, 1]
    for k in range(drift.velocity.shape[1]):
        if _inside(px, py, drift.outlines[b], drift.starts[k], drift.starts[k + 1]):
            cx, cy = drift.velocity[b, k, 0], drift.velocity[b, k, 1]
            break
    return cx + drift.wind[b, 0], cy + drift.wind[b, 1]
