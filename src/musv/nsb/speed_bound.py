"""The ANSB speed bound, enforced so that priority is kept.

The paper claims the fused ANSB speed stays below ``v_max`` (III.C). The gains
alone do not guarantee it: target reaching gives ``|v_c| < v_max`` and the
formation velocity projected perpendicular to it adds in quadrature, so
``|v_c + N_c v_f|`` can reach ``sqrt(2) v_max``. The bound is therefore enforced
here, level by level from the top: each contribution ``c_k`` is added whole
while the running sum stays within ``v_max``; the first contribution that would
break the bound is scaled by the largest ``s_k`` in ``[0, 1]`` that keeps
``|sum| <= v_max``, and every level below it is dropped for that step
(``s = 0``), as is every level below a sum that reaches ``v_max`` (to
rounding, :data:`AT_BOUND`). Higher-priority motion is never reduced to make
room for a lower one, and the direction of the highest-priority contribution
is never changed.

:func:`bound_factor` is one level's factor on scalars, compiled (the guidance
engine calls it per vessel and level); :func:`bound_levels` bounds one
vessel's stack with it and :func:`bound_speed` maps that over a fleet.
"""

from __future__ import annotations

import math

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray

#: A running sum this close to ``v_max`` (relative, on the squares) is at the bound: the
#: levels below it get nothing. Exact arithmetic puts an ANSB avoidance at its onset
#: (eq. 13) exactly at ``v_max``; its rounding, a few units in the last place, would
#: otherwise leave the next level a root ``sqrt(v_max^2 - |t|^2) / |b|`` of about
#: 1e-8 v_max (the square root of the rounding). 64 units of 2^-52.
AT_BOUND = 64.0 * 2.0**-52


@kernel(inline="always")
def at_bound(tx: float, ty: float, v_max: float) -> bool:
    """Whether the running sum ``t`` is at ``v_max`` to rounding (:data:`AT_BOUND`)."""
    return tx * tx + ty * ty >= v_max * v_max * (1.0 - AT_BOUND)


@kernel(inline="always")
def bound_factor(tx: float, ty: float, bx: float, by: float, v_max: float) -> float:
    """The largest ``s`` in ``[0, 1]`` with ``|t + s b| <= v_max`` [m/s].

    For a running sum ``t`` already within ``v_max`` and the next contribution ``b``.
    """
    bb = bx * bx + by * by
    if bb <= 0.0:
        return 1.0
    ab = tx * bx + ty * by
    aa = tx * tx + ty * ty
    # Root of bb s^2 + 2 ab s + (aa - v^2); aa <= v^2 holds by construction,
    # so the discriminant is >= 0.
    s = (-ab + math.sqrt(max(ab * ab - bb * (aa - v_max * v_max), 0.0))) / bb
    return min(max(s, 0.0), 1.0)


@kernel
def bound_levels(contrib: np.ndarray, n_levels: int, v_max: float,
                 scale: np.ndarray) -> tuple[float, float]:
    """Bound one vessel's first ``n_levels`` contributions (L, 2) top-down to ``v_max``.

    Writes each level's factor in ``[0, 1]`` to ``scale`` (L,) and returns the
    bounded velocity ``(vx, vy)`` [m/s].
    """
    # Fast path, exact: while no running sum exceeds v_max every level is added whole.
    vv = v_max * v_max
    tx, ty = 0.0, 0.0
    whole = True
    for k in range(n_levels):
        tx += contrib[k, 0]
        ty += contrib[k, 1]
        if tx * tx + ty * ty > vv:
            whole = False
            break
    if whole:
        for k in range(n_levels):
            scale[k] = 1.0
        return tx, ty
    tx, ty = 0.0, 0.0
    open_ = True  # False once a level has been scaled
    for k in range(n_levels):
        s = bound_factor(tx, ty, contrib[k, 0], contrib[k, 1], v_max) if open_ else 0.0
        scale[k] = s
        tx += s * contrib[k, 0]
        ty += s * contrib[k, 1]
        open_ = open_ and s >= 1.0 and not at_bound(tx, ty, v_max)
    return tx, ty


@kernel
def _bound_fleet(contrib: np.ndarray, v_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n, n_levels = contrib.shape[0], contrib.shape[1]
    scales = np.zeros((n, n_levels))
    velocity = np.zeros((n, 2))
    for i in range(n):
        velocity[i, 0], velocity[i, 1] = bound_levels(contrib[i], n_levels, v_max[i], scales[i])
    return scales, velocity


def bound_speed(contributions: FloatArray, v_max: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Scale contributions top-down so that the fused speed never exceeds ``v_max``.

    Args:
        contributions: (N, L, 2) [m/s] per-level contributions, highest first.
        v_max: (N,) [m/s] each vessel's maximum speed.

    Returns:
        ``(scales, velocity)``: (N, L) factors in ``[0, 1]`` applied to each
        contribution, and the bounded fused velocity (N, 2) [m/s].
    """
    c = np.ascontiguousarray(contributions, dtype=float)
    vmax = np.ascontiguousarray(np.broadcast_to(np.asarray(v_max, dtype=float), c.shape[:1]))
    return _bound_fleet(c, vmax)
