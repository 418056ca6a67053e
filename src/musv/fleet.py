"""The fleet's state at one instant: what the guidance reads.

Every per-vessel quantity is a row: positions ``(N, 2)`` [m] in the inertial
frame of :mod:`musv.geometry`, headings ``(N,)`` [rad], speeds ``(N,)`` [m/s].
Vessel ``i`` (0-based in the code) is "USV i+1" of the paper; its number
matters for the logical-priority collision avoidance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from musv.geometry import FloatArray


@dataclass(frozen=True)
class FleetState:
    """Positions, headings and speeds of N vessels at time ``time`` [s].

    Attributes:
        positions: (N, 2) [m], inertial frame.
        headings: (N,) [rad], from +x toward +y; where unknown, the last
            commanded heading.
        speeds: (N,) [m/s] over ground; where unknown, the last planned speed.
        time: [s] since the start of the mission.
    """

    positions: FloatArray
    headings: FloatArray
    speeds: FloatArray
    time: float = 0.0

    def __post_init__(self) -> None:
        """Store float arrays, with headings and speeds broadcast to one per vessel."""
        p = np.asarray(self.positions, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"positions must be shaped (N, 2), got {p.shape}")
        n = p.shape[0]
        # Copies of their own (a caller may reuse its arrays); broadcast only when
        # given one value for all (a user's loop builds a state every step).
        h = np.array(self.headings, dtype=float)
        if h.shape != (n,):
            h = np.broadcast_to(h, (n,)).copy()
        s = np.array(self.speeds, dtype=float)
        if s.shape != (n,):
            s = np.broadcast_to(s, (n,)).copy()
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "headings", h)
        object.__setattr__(self, "speeds", s)

    @property
    def n_vessels(self) -> int:
        """Number of vessels N."""
        return int(self.positions.shape[0])

    @classmethod
    def at_rest(cls, positions: FloatArray, headings: FloatArray | None = None) -> FleetState:
        """A fleet at ``positions`` with zero speed (headings 0 unless given)."""
        p = np.asarray(positions, dtype=float)
        h = np.zeros(p.shape[0]) if headings is None else np.asarray(headings, dtype=float)
        return cls(positions=p, headings=h, speeds=np.zeros(p.shape[0]))
