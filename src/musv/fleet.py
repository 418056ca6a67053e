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

    def __init__(self, positions: FloatArray, headings: FloatArray, speeds: FloatArray,
                 time: float = 0.0) -> None:
        """Store float arrays, with headings and speeds broadcast to one per vessel.

        Written out rather than generated: a user's loop builds a state every
        control cycle, and the frozen dataclass's ``__init__`` would set each
        field through ``object.__setattr__`` and then again after conversion.
        """
        p = positions if type(positions) is np.ndarray and positions.dtype is _FLOAT else \
            np.asarray(positions, dtype=float)
        shape = p.shape
        if len(shape) != 2 or shape[1] != 2:
            raise ValueError(f"positions must be shaped (N, 2), got {shape}")
        n = shape[0]
        # Copies of their own (a caller may reuse its arrays); broadcast only when
        # given one value for all. The common case, float arrays of one value per
        # vessel, is tested here rather than in _own (a call less for each).
        one = (n,)
        h = headings.copy() if type(headings) is np.ndarray and headings.dtype is _FLOAT and \
            headings.shape == one else _own(headings, n, "headings")
        s = speeds.copy() if type(speeds) is np.ndarray and speeds.dtype is _FLOAT and \
            speeds.shape == one else _own(speeds, n, "speeds")
        fields = self.__dict__  # frozen: no attribute is set after this
        fields["positions"], fields["headings"], fields["speeds"], fields["time"] = p, h, s, time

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


def _own(values: FloatArray, n: int, name: str) -> np.ndarray:
    """A float array of ``n`` of its own: ``values``, copied (broadcast if one for all).

    For what is not already a float array of ``n``, which :class:`FleetState`
    copies itself.

    Raises:
        ValueError: ``values`` is neither one value nor one per vessel.
    """
    a = np.asarray(values, dtype=float)
    if a.shape not in ((), (1,), (n,)):
        # Said here, not as NumPy's broadcasting error: the positions give N.
        raise ValueError(f"{name} must be one value or one per vessel ({n}, from the positions), "
                         f"got shape {a.shape}")
    return np.array(np.broadcast_to(a, (n,)))


#: NumPy's float64, compared by identity in :class:`FleetState` (the common case, copied as it is).
_FLOAT = np.dtype(np.float64)
