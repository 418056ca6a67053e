"""Formation shapes: slot offsets in the formation's own frame.

A formation frame has ``x`` toward the formation's course and ``y`` to its
starboard (the inertial convention of :mod:`musv.geometry`); it is turned into
the inertial frame by the formation's orientation. Offsets are relative to the
formation centre, so they must average to zero: the centre of the fleet is the
mean of its positions (eq. 15), and slots whose mean is not zero could never
all be reached. Offsets that do not average to zero are re-centred with a
:class:`~musv.exceptions.MusvWarning`.

Shapes are registered by name in :data:`SHAPES`; a new shape is one function
``(n_vessels, size) -> (N, 2)`` added to it, with the name of its size
parameter in :data:`SIZE_KEYS` when it is a spacing rather than a size.

Which vessel takes which slot: either slot ``k`` for vessel ``k`` (the paper's
pentagon fixes USV 1 at the forward vertex), or the assignment of least total
distance from the start (:func:`assign_slots`). Minimising the sum of straight-
line distances (not of squares) also means no two vessels' straight paths to
their slots cross: if two did, swapping their slots would shorten the total
(triangle inequality).

The exact assignment needs the N x N distances and up to cubic time, so above
:data:`EXACT_ASSIGNMENT_MAX` vessels :func:`assign_slots` splits the fleet and
the slots together into groups of at most :data:`ASSIGNMENT_GROUP` and assigns
each group exactly (:func:`assign_slots_grouped`): memory linear in N, time
N log N for the splits plus a bounded cost per group.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np

from musv.exceptions import MusvWarning
from musv.geometry import FloatArray, rotation


def regular_polygon(n_vessels: int, circumradius: float) -> FloatArray:
    """Vertices of a regular ``n_vessels``-gon, vessel 1 at the forward vertex (IV.A).

    The following vessels take the next vertices turning toward starboard
    (clockwise seen from above in the paper's frame): vessel ``k`` at bearing
    ``2 pi (k - 1) / n`` from the centre.

    Args:
        n_vessels: number of vertices N (>= 1).
        circumradius: distance from the centre to each vertex [m].

    Returns:
        (N, 2) [m] offsets in the formation frame.
    """
    bearings = 2.0 * np.pi * np.arange(n_vessels) / max(n_vessels, 1)
    offsets = circumradius * np.column_stack([np.cos(bearings), np.sin(bearings)])
    return offsets if n_vessels > 1 else np.zeros((1, 2))


def line_abreast(n_vessels: int, spacing: float) -> FloatArray:
    """Side by side across the course, ``spacing`` [m] apart, vessel 1 to port."""
    return np.column_stack([np.zeros(n_vessels), spacing * (np.arange(n_vessels) - (n_vessels - 1) / 2)])


def column(n_vessels: int, spacing: float) -> FloatArray:
    """Single file along the course, ``spacing`` [m] apart, vessel 1 leading."""
    return np.column_stack([-spacing * np.arange(n_vessels), np.zeros(n_vessels)])


def wedge(n_vessels: int, spacing: float) -> FloatArray:
    """A V opening astern at 45 deg each side, vessel 1 at the apex.

    Vessels 2, 3, ... alternate starboard, port, going aft by ``spacing`` [m]
    along each arm.
    """
    k = np.arange(n_vessels)
    rank = (k + 1) // 2  # 0, 1, 1, 2, 2, ...: position along the arm
    side = np.where(k % 2 == 1, 1.0, -1.0) * (k > 0)
    along = spacing * rank / np.sqrt(2.0)
    return np.column_stack([-along, side * along])


def diamond(n_vessels: int, half_diagonal: float) -> FloatArray:
    """Evenly spaced around a square turned 45 deg (a rhombus), vessel 1 at its forward corner.

    With four vessels: forward, starboard, astern and port corners at
    ``half_diagonal`` [m] from the centre.
    """
    t = 4.0 * np.arange(n_vessels) / max(n_vessels, 1)  # perimeter parameter, 1 per side
    corners = half_diagonal * np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
    side = np.floor(t).astype(int)
    frac = (t - side)[:, None]
    return corners[side] * (1 - frac) + corners[side + 1] * frac


#: shape name -> ``f(n_vessels, size) -> (N, 2)`` offsets in the formation frame.
SHAPES: dict[str, Callable[[int, float], FloatArray]] = {
    "polygon": regular_polygon,
    "line_abreast": line_abreast,
    "column": column,
    "wedge": wedge,
    "diamond": diamond,
}

#: Scenario key of each shape's size parameter (``size_m`` unless listed).
SIZE_KEYS: dict[str, str] = {"line_abreast": "spacing_m", "column": "spacing_m", "wedge": "spacing_m"}

ASSIGNMENTS = ("optimal", "fixed")


#: Fleets up to this size get the exact assignment of least total distance.
#: Beyond it the N x N distances (N^2 memory; 10^5 vessels would need 149 GiB)
#: and the solver's time (1.3 s for 1000 vessels from a grid onto a line abreast,
#: 59 s for 4000, growing as N^3) rule it out.
EXACT_ASSIGNMENT_MAX = 1000

#: Largest group assigned exactly by :func:`assign_slots_grouped`: small enough
#: that a group's distances (ASSIGNMENT_GROUP^2 floats) and solve are cheap,
#: large enough that most neighbours share a group.
ASSIGNMENT_GROUP = 256


def assign_slots(positions: FloatArray, offsets: FloatArray) -> FloatArray:
    """Slot offsets reordered so that vessel ``i`` gets the slot of least total distance.

    Up to :data:`EXACT_ASSIGNMENT_MAX` vessels the assignment is exact; above
    it, it is :func:`assign_slots_grouped`'s, exact within groups only.

    Args:
        positions: (N, 2) [m] start positions.
        offsets: (N, 2) [m] slot offsets (inertial frame, averaging zero).

    Returns:
        (N, 2) [m] the offsets, row ``i`` for vessel ``i``.
    """
    if len(positions) > EXACT_ASSIGNMENT_MAX:
        return assign_slots_grouped(positions, offsets)
    from scipy.optimize import linear_sum_assignment

    slots = positions.mean(axis=0) + offsets
    cost = np.linalg.norm(positions[:, None, :] - slots[None, :, :], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    return offsets[cols[np.argsort(rows)]]


def assign_slots_grouped(positions: FloatArray, offsets: FloatArray, *,
                         group: int = ASSIGNMENT_GROUP) -> FloatArray:
    """Slot offsets reordered by recursive halving, then exactly within each group.

    The vessels and the slots are split together: both are ranked along the
    axis (x or y) on which the vessels and slots together spread the most, and
    the first half of the vessels goes with the first half of the slots, the
    rest with the rest; each half is split again until it holds at most
    ``group``, where the assignment of least total distance is solved. Along
    one axis this is the sorted matching, which is the least total distance
    for points on a line; in the plane it keeps each vessel's slot on its own
    side of every split, but the total is no longer the least, and paths from
    different groups may cross.

    Args:
        positions: (N, 2) [m] start positions.
        offsets: (N, 2) [m] slot offsets (inertial frame, averaging zero).
        group: largest group assigned exactly (>= 1).

    Returns:
        (N, 2) [m] the offsets, row ``i`` for vessel ``i``.
    """
    from scipy.optimize import linear_sum_assignment

    positions = np.asarray(positions, dtype=float)
    offsets = np.asarray(offsets, dtype=float)
    slots = positions.mean(axis=0) + offsets
    chosen = np.empty(len(positions), dtype=np.intp)  # vessel i -> slot chosen[i]
    # An explicit stack, not recursion: log2(N / group) levels, but no limit to hit.
    pending = [(np.arange(len(positions)), np.arange(len(slots)))]
    while pending:
        vessels, places = pending.pop()
        if len(vessels) <= group:
            cost = np.linalg.norm(positions[vessels, None, :] - slots[None, places, :], axis=-1)
            rows, cols = linear_sum_assignment(cost)
            chosen[vessels[rows]] = places[cols]
            continue
        both = np.concatenate([positions[vessels], slots[places]])
        axis = int(np.argmax(np.ptp(both, axis=0)))
        other = 1 - axis
        # Ranked by the axis, ties by the other coordinate, then by index: one order on any machine.
        by_vessel = vessels[np.lexsort((vessels, positions[vessels, other], positions[vessels, axis]))]
        by_place = places[np.lexsort((places, slots[places, other], slots[places, axis]))]
        half = len(vessels) // 2
        pending.append((by_vessel[:half], by_place[:half]))
        pending.append((by_vessel[half:], by_place[half:]))
    return offsets[chosen]


def centred(offsets: FloatArray, *, tol: float = 1e-9, what: str = "formation offsets") -> FloatArray:
    """``offsets`` (N, 2) shifted to average zero, warning if they did not."""
    offsets = np.asarray(offsets, dtype=float)
    mean = offsets.mean(axis=0)
    if np.linalg.norm(mean) > tol:
        warnings.warn(
            f"{what} average ({mean[0]:.3g}, {mean[1]:.3g}) m, not zero; re-centred "
            "so that every slot can be reached (the formation centre is the fleet's mean)",
            MusvWarning,
            stacklevel=2,
        )
        offsets = offsets - mean
    return offsets


def to_inertial(offsets: FloatArray, orientation: float) -> FloatArray:
    """Turn formation-frame offsets (N, 2) into the inertial frame, heading ``orientation`` [rad]."""
    return np.asarray(offsets, dtype=float) @ rotation(orientation).T
