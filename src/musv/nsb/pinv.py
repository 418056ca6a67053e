"""The Moore-Penrose pseudo-inverse and null-space projector, batched over vessels.

The paper's fusion (eq. 4) projects lower-priority velocities with
``N = I - J^+ J``. It must be the *true* pseudo-inverse: a damped inverse would
leak lower-priority motion into the directions the higher task controls. Rank
is decided with an absolute singular-value tolerance so that an inactive task
(all-zero Jacobian) or a vanishing one gives ``J^+ = 0`` and ``N = I`` exactly,
never a huge inverse of round-off.
"""

from __future__ import annotations

import numpy as np

from musv.geometry import FloatArray

#: Singular values at or below this are treated as zero (the matrix loses that rank).
RANK_TOL = 1e-9


def pinv(jac: FloatArray, tol: float = RANK_TOL) -> FloatArray:
    """Moore-Penrose pseudo-inverse of a stack of matrices.

    Args:
        jac: (..., m, n) matrices, e.g. (N, m, 2) task Jacobians.
        tol: singular values ``<= tol`` count as zero.

    Returns:
        (..., n, m) pseudo-inverses.
    """
    u, s, vt = np.linalg.svd(jac, full_matrices=False)
    s_inv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)
    return np.einsum("...ji,...j,...kj->...ik", vt, s_inv, u)


def null_projector(jac: FloatArray, tol: float = RANK_TOL) -> FloatArray:
    """Orthogonal projector onto the null space of ``jac``: ``I - J^+ J`` (eq. 4).

    Args:
        jac: (..., m, n) matrices.

    Returns:
        (..., n, n) projectors: symmetric, idempotent, ``J N = 0``.
    """
    # From the SVD rather than as I - pinv(J) @ J: the row-space basis V_r
    # gives I - V_r V_r^T, symmetric and idempotent to round-off even when J
    # is badly conditioned.
    n = jac.shape[-1]
    _, s, vt = np.linalg.svd(jac, full_matrices=False)
    v_r = np.swapaxes(vt, -1, -2) * (s > tol)[..., None, :]
    return np.eye(n) - v_r @ np.swapaxes(v_r, -1, -2)
