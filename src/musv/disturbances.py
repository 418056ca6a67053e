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

import numpy as np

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
