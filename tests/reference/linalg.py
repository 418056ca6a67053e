"""Pseudo-inverses and projectors by the singular value decomposition.

The guidance's projectors are ``N = I - J^+ J`` (eq. 4) for planar task
Jacobians ``J`` (m x 2, m <= 2). Here ``J^+`` is the Moore-Penrose
pseudo-inverse computed from LAPACK's SVD, with the rank decided by the
project's documented absolute tolerance: singular values at or below
:data:`RANK_TOL` count as zero, so an all-zero (inactive) Jacobian has
``J^+ = 0`` and ``N = I``.

``J^+ J`` is the orthogonal projector onto ``J``'s row space, ``V_r V_r^T``
with ``V_r`` the right singular vectors of the kept singular values; it is
formed that way here rather than as the product ``J^+ J``, which is off by
about ``eps`` times ``J``'s condition number when ``J`` is badly conditioned.

Every function takes stacks: arrays shaped ``(..., m, n)``.
"""

from __future__ import annotations

import numpy as np

#: Singular values at or below this count as zero (docs/theory.md, "The pseudo-inverse").
RANK_TOL = 1e-9


def pinv(a: np.ndarray, tol: float = RANK_TOL) -> np.ndarray:
    """Moore-Penrose pseudo-inverse with an absolute rank tolerance.

    Args:
        a: (..., m, n) matrices.
        tol: singular values ``<= tol`` are treated as zero.

    Returns:
        (..., n, m) the pseudo-inverses ``V diag(1/s) U^T`` over the kept singular values.
    """
    a = np.asarray(a, dtype=float)
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    keep = s > tol
    inv = np.zeros_like(s)
    np.divide(1.0, s, out=inv, where=keep)
    return np.swapaxes(vt, -1, -2) @ (inv[..., :, None] * np.swapaxes(u, -1, -2))


def rowspace_projector(a: np.ndarray, tol: float = RANK_TOL) -> np.ndarray:
    """``A^+ A``: the orthogonal projector onto the row space of each ``A`` (..., m, n), as ``V_r V_r^T``."""
    a = np.asarray(a, dtype=float)
    _, s, vt = np.linalg.svd(a, full_matrices=False)
    vr = np.swapaxes(vt, -1, -2) * (s > tol)[..., None, :]  # the kept right singular vectors
    return vr @ np.swapaxes(vr, -1, -2)


def null_projector(a: np.ndarray, tol: float = RANK_TOL) -> np.ndarray:
    """``I - A^+ A``: the orthogonal projector onto the null space of each ``A`` (..., m, n)."""
    a = np.asarray(a, dtype=float)
    return np.eye(a.shape[-1]) - rowspace_projector(a, tol)


def null_basis(a: np.ndarray, tol: float = RANK_TOL) -> np.ndarray:
    """The right singular vectors of each ``A`` (..., m, n) that span its null space, as columns.

    Returns:
        (..., n, n): ``V`` with the columns of the kept singular values (``> tol``) set to zero, so
        that ``A V`` vanishes to rounding and ``V V^T = I - A^+ A``.
    """
    a = np.asarray(a, dtype=float)
    m, n = a.shape[-2:]
    _, s, vt = np.linalg.svd(a, full_matrices=True)
    free = np.ones(a.shape[:-2] + (n,), dtype=bool)
    free[..., : min(m, n)] = s <= tol
    return np.swapaxes(vt, -1, -2) * free[..., None, :]
