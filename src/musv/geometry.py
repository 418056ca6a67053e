"""Frame convention and small geometric primitives.

Frame convention (used everywhere in musv, stated once here)
------------------------------------------------------------
The paper's inertial frame (section II.C, Fig. 4), as in NED:

* ``x`` points forward along the fleet's initial straight course,
* ``y`` points to starboard,
* heading ``psi`` is measured from ``+x`` toward ``+y`` (clockwise seen from
  above), in radians inside the code, wrapped to ``(-pi, pi]``.

Positions are arrays shaped ``(..., 2)`` in metres holding ``(x, y)``;
velocities are ``(..., 2)`` in m/s. Degrees appear only at the edges (scenario
keys and plot labels ending in ``_deg``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Norms below this are treated as zero when a direction is needed [m or m/s].
TINY = 1e-12


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Smallest signed angle equivalent to ``angle``, in ``(-pi, pi]`` [rad].

    This is the "ssa" of Fossen (2021): use it on every heading difference.
    """
    a = np.asarray(angle, dtype=float)
    wrapped = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    # mod maps +pi to -pi; keep +pi so that the interval is (-pi, pi].
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def rotation(angle: float) -> FloatArray:
    """2x2 rotation turning a body-frame vector by heading ``angle`` [rad] into the inertial frame."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def heading_of(vector: ArrayLike) -> FloatArray:
    """Heading of ``vector`` ``(..., 2)`` from +x toward +y [rad] (eq. 7 of the paper).

    Eq. 7 is the four-quadrant arctangent written out case by case; this is
    ``atan2(v_y, v_x)``. For a zero vector it returns 0; callers that must not
    turn toward 0 on a zero velocity hold their previous heading instead
    (see :func:`musv.commands.heading_speed_command`).
    """
    v = np.asarray(vector, dtype=float)
    return np.arctan2(v[..., 1], v[..., 0])


def norm(vector: ArrayLike) -> FloatArray:
    """Euclidean norm over the last axis."""
    v = np.asarray(vector, dtype=float)
    return np.sqrt(np.sum(v * v, axis=-1))


def unit(vector: ArrayLike, fallback: ArrayLike = (1.0, 0.0)) -> FloatArray:
    """Unit vector of ``vector`` ``(..., 2)``; ``fallback`` where its norm is below :data:`TINY`.

    Degenerate geometry (a vessel exactly on an obstacle centre, two vessels on
    the same point) needs *a* direction to be finite; the fallback makes the
    choice explicit and deterministic instead of producing NaN.
    """
    v = np.asarray(vector, dtype=float)
    n = norm(v)[..., None]
    fb = np.broadcast_to(np.asarray(fallback, dtype=float), v.shape)
    safe = np.where(n > TINY, n, 1.0)
    return np.where(n > TINY, v / safe, fb)
