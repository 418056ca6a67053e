"""Formation shapes: slot offsets in the formation's own frame.

A formation frame has ``x`` toward the formation's course and ``y`` to its
starboard (the inertial convention of :mod:`musv.geometry`); it is turned into
the inertial frame by the formation's orientation. Offsets are relative to the
formation centre, so they must average to zero: the centre of the fleet is the
mean of its positions (eq. 15), and slots whose mean is not zero could never
all be reached. Offsets that do not average to zero are re-centred with a
:class:`~musv.exceptions.MusvWarning`.

Shapes are registered by name in :data:`SHAPES`; a new shape is one function
``(n_vessels, size) -> (N, 2)`` added to it.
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


#: shape name -> ``f(n_vessels, size) -> (N, 2)`` offsets in the formation frame.
SHAPES: dict[str, Callable[[int, float], FloatArray]] = {
    "polygon": regular_polygon,
}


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
