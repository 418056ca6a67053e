"""The ANSB speed bound, enforced so that priority is kept.

The paper claims the fused ANSB speed stays below ``v_max`` (III.C). The gains
alone do not guarantee it: target reaching gives ``|v_c| < v_max`` and the
formation velocity projected perpendicular to it adds in quadrature, so
``|v_c + N_c v_f|`` can reach ``sqrt(2) v_max``. The bound is therefore enforced
here, level by level from the top: each contribution ``c_k`` is added whole
while the running sum stays within ``v_max``; the first contribution that would
break the bound is scaled by the largest ``s_k`` in ``[0, 1]`` that keeps
``|sum| <= v_max``, and every level below it is dropped for that step
(``s = 0``). Higher-priority motion is never reduced to make room for a lower
one, and the direction of the highest-priority contribution is never changed.
"""

from __future__ import annotations

import numpy as np

from musv.geometry import FloatArray


def bound_speed(contributions: FloatArray, v_max: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Scale contributions top-down so that the fused speed never exceeds ``v_max``.

    Args:
        contributions: (N, L, 2) [m/s] per-level contributions, highest first.
        v_max: (N,) [m/s] each vessel's maximum speed.

    Returns:
        ``(scales, velocity)``: (N, L) factors in ``[0, 1]`` applied to each
        contribution, and the bounded fused velocity (N, 2) [m/s].
    """
    n, n_levels, _ = contributions.shape
    vmax = np.asarray(v_max, dtype=float).reshape(n)
    # Fast path, exact: if no running sum exceeds v_max, every level is added whole.
    partial = np.cumsum(contributions, axis=1)
    if np.all(np.sum(partial * partial, axis=2) <= (vmax * vmax)[:, None]):
        return np.ones((n, n_levels)), partial[:, -1]
    total = np.zeros((n, 2))
    scales = np.zeros((n, n_levels))
    open_ = np.ones(n, dtype=bool)  # False once a level has been scaled
    for k in range(n_levels):
        b = contributions[:, k]
        bb = np.sum(b * b, axis=1)
        ab = np.sum(total * b, axis=1)
        aa = np.sum(total * total, axis=1)
        # Largest s >= 0 with |total + s b| = v_max: root of bb s^2 + 2 ab s + (aa - v^2).
        # aa <= v^2 holds by construction, so the discriminant is >= 0.
        disc = np.maximum(ab * ab - bb * (aa - vmax * vmax), 0.0)
        s_max = np.where(bb > 0.0, (-ab + np.sqrt(disc)) / np.where(bb > 0.0, bb, 1.0), np.inf)
        s = np.where(open_, np.clip(s_max, 0.0, 1.0), 0.0)
        scales[:, k] = s
        total = total + s[:, None] * b
        open_ &= s >= 1.0
    return scales, total
