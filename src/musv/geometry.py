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

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musv.compiled import kernel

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


@kernel(inline="always")
def wrap_one(angle: float) -> float:
    """:func:`wrap_angle` of one angle, for compiled loops.

    The same arithmetic, ``mod(a + pi, 2 pi) - pi`` with NumPy's floor modulo
    and ``-pi`` sent to ``pi``, so both give one result.
    """
    # Python's float modulo, which Numba follows: C's fmod moved onto the divisor's sign,
    # NumPy's np.mod for floats.
    wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
    return math.pi if wrapped == -math.pi else wrapped


def rotation(angle: float) -> FloatArray:
    """2x2 rotation turning a body-frame vector by heading ``angle`` [rad] into the inertial frame."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


# atan on [0, 0.66] as P(z) / Q(z), z = r^2: the coefficients of Cephes
# (S. L. Moshier, Cephes Math Library, atan.c), relative error below 1e-16.
_P0, _P1, _P2 = -8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1
_P3, _P4 = -1.228866684490136173410e2, -6.485021904942025371773e1
_Q0, _Q1, _Q2 = 2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2
_Q3, _Q4 = 4.853903996359136964868e2, 1.945506571482613964425e2
#: What the double nearest pi/2 leaves out of pi/2 (half of it for pi/4), added back as Cephes does.
_MOREBITS = 6.123233995736765886130e-17


@kernel(inline="always")
def atan2(y: float, x: float) -> float:
    """Heading of ``(x, y)`` from +x toward +y [rad], in ``(-pi, pi]`` (eq. 7).

    The four-quadrant arctangent, within two units in the last place of the
    C library's ``atan2`` (tests/test_geometry.py), written with selects and
    no call so that a loop of them compiles to SIMD code (the guidance takes a
    heading per vessel per step). Unlike the C function it gives ``pi``, never
    ``-pi``, on the negative x axis (whatever the sign of a zero ``y``, or a
    ``y`` too small to move the result off ``pi``) and 0 for a zero vector.
    Finite inputs.
    """
    ax, ay = abs(x), abs(y)
    hi, lo = max(ax, ay), min(ax, ay)
    t = lo / hi if hi > 0.0 else 0.0  # tan of the angle to the nearer axis, in [0, 1]
    # Above 0.66, atan t = pi/4 + atan((t - 1) / (t + 1)).
    big = t > 0.66
    r = (t - 1.0) / (t + 1.0) if big else t
    z = r * r
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    a = r + r * z * p / q
    a = a + (0.25 * math.pi + 0.5 * _MOREBITS) if big else a
    a = (0.5 * math.pi + _MOREBITS) - a if ay > ax else a
    a = math.pi - a if x < 0.0 else a
    return -a if (y < 0.0 and a < math.pi) else a


@kernel
def _headings(vx: np.ndarray, vy: np.ndarray, out: np.ndarray) -> None:
    for k in range(out.shape[0]):
        out[k] = atan2(vy[k], vx[k])


def heading_of(vector: ArrayLike) -> FloatArray:
    """Heading of ``vector`` ``(..., 2)`` from +x toward +y [rad] (eq. 7 of the paper).

    Eq. 7 is the four-quadrant arctangent written out case by case; this is
    :func:`atan2`, the one the guidance uses. For a zero vector it returns 0;
    callers that must not turn toward 0 on a zero velocity hold their previous
    heading instead (see :func:`musv.commands.heading_speed_command`).
    """
    v = np.asarray(vector, dtype=float)
    flat = v.reshape(-1, 2)
    out = np.empty(flat.shape[0])
    _headings(np.ascontiguousarray(flat[:, 0]), np.ascontiguousarray(flat[:, 1]), out)
    return out.reshape(v.shape[:-1])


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


def segment_min_distance(rel_start: FloatArray, rel_end: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Closest approach to the origin of points moving straight from ``rel_start`` to ``rel_end``.

    Args:
        rel_start: (..., 2) relative positions at the start of a step.
        rel_end: (..., 2) relative positions at its end.

    Returns:
        ``(distance, tau)``: (...) the minimum distance and where in the step
        it occurs (0 at the start, 1 at the end).
    """
    d = rel_end - rel_start
    dd = np.sum(d * d, axis=-1)
    tau = np.where(dd > 0, -np.sum(rel_start * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0)
    tau = np.clip(tau, 0.0, 1.0)
    closest = rel_start + tau[..., None] * d
    return np.sqrt(np.sum(closest * closest, axis=-1)), tau
