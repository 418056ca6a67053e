"""The Moore-Penrose pseudo-inverse and null-space projector of planar task Jacobians.

The paper's fusion (eq. 4) projects lower-priority velocities with
``N = I - J^+ J``. It must be the *true* pseudo-inverse: a damped inverse would
leak lower-priority motion into the directions the higher task controls. Rank
is decided with an absolute singular-value tolerance so that an inactive task
(all-zero Jacobian) or a vanishing one gives ``J^+ = 0`` and ``N = I`` exactly,
never a huge inverse of round-off.

A vessel's position is planar, so every Jacobian has two columns and rank at
most 2; a task of dimension ``m <= 2`` is stored as a 2 x 2 matrix whose
unused second row is zero. Everything here is closed-form 2 x 2 algebra,
compiled with Numba (:func:`numba.njit`): the guidance engine calls the
per-matrix functions once per vessel and level, and :func:`pinv` and
:func:`null_projector` map them over stacks for NumPy callers.

Singular values of ``A = [[a, b], [c, d]]`` come from the stable closed form
``s_1 = Q + R``, ``s_2 = |det A| / s_1`` with ``Q = |(a + d, c - b)| / 2`` and
``R = |(a - d, b + c)| / 2``: no squaring, so ``s`` keeps full relative
precision and the rank test against :data:`RANK_TOL` means what it says.
"""

from __future__ import annotations

import math

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray

#: Singular values at or below this are treated as zero (the matrix loses that rank).
RANK_TOL = 1e-9


@kernel(inline="always")
def singular_values_2x2(a: float, b: float, c: float, d: float) -> tuple[float, float]:
    """``(s_1, s_2)``, ``s_1 >= s_2 >= 0``, of ``[[a, b], [c, d]]``."""
    q = 0.5 * math.sqrt((a + d) * (a + d) + (c - b) * (c - b))
    r = 0.5 * math.sqrt((a - d) * (a - d) + (b + c) * (b + c))
    s1 = q + r
    s2 = abs(a * d - b * c) / s1 if s1 > 0.0 else 0.0
    return s1, s2


@kernel(inline="always")
def rowspace_projector_2x2(a: float, b: float, c: float, d: float,
                           tol: float) -> tuple[float, float, float, float]:
    """Orthogonal projector ``J^+ J`` onto the row space of ``J = [[a, b], [c, d]]``, row-major."""
    if c == 0.0 and d == 0.0:  # a single row (a scalar task): s_1 = |(a, b)|, s_2 = 0
        nn = a * a + b * b
        if nn <= tol * tol:
            return 0.0, 0.0, 0.0, 0.0
        h = 1.0 / nn
        return a * a * h, a * b * h, a * b * h, b * b * h
    if b == 0.0 and c == 0.0:  # diagonal (J = I for a position task): s = |a|, |d|
        return (1.0 if abs(a) > tol else 0.0), 0.0, 0.0, (1.0 if abs(d) > tol else 0.0)
    s1, s2 = singular_values_2x2(a, b, c, d)
    if s2 > tol:
        return 1.0, 0.0, 0.0, 1.0  # full rank: the row space is the plane
    if s1 <= tol:
        return 0.0, 0.0, 0.0, 0.0
    # Rank 1: both rows are parallel (to round-off); the longer one fixes the direction.
    if a * a + b * b >= c * c + d * d:
        x, y = a, b
    else:
        x, y = c, d
    h = 1.0 / (x * x + y * y)
    return x * x * h, x * y * h, x * y * h, y * y * h


@kernel(inline="always")
def pinv_apply_2x2(a: float, b: float, c: float, d: float, r0: float, r1: float,
                   tol: float) -> tuple[float, float]:
    """``J^+ r`` for ``J = [[a, b], [c, d]]`` and ``r = (r0, r1)`` (eq. 8 with ``r`` the task rate)."""
    if c == 0.0 and d == 0.0:  # a single row: J^+ = J^T / |J|^2
        nn = a * a + b * b
        if nn <= tol * tol:
            return 0.0, 0.0
        h = r0 / nn
        return a * h, b * h
    if b == 0.0 and c == 0.0:  # diagonal (J = I for a position task: nothing to divide)
        x = (r0 if a == 1.0 else r0 / a) if abs(a) > tol else 0.0
        y = (r1 if d == 1.0 else r1 / d) if abs(d) > tol else 0.0
        return x, y
    s1, s2 = singular_values_2x2(a, b, c, d)
    if s1 <= tol:
        return 0.0, 0.0
    if s2 > tol:
        det = a * d - b * c
        return (d * r0 - b * r1) / det, (-c * r0 + a * r1) / det
    # Rank 1: J = s_1 u v^T, J^+ = J^T / s_1^2 (= J^T / ||J||_F^2 for rank one).
    h = 1.0 / (s1 * s1)
    return (a * r0 + c * r1) * h, (b * r0 + d * r1) * h


@kernel
def _pinv_stack(jac: np.ndarray, tol: float) -> np.ndarray:
    n, m = jac.shape[0], jac.shape[1]
    out = np.zeros((n, 2, m))
    for k in range(n):
        a, b = jac[k, 0, 0], jac[k, 0, 1]
        c, d = (jac[k, 1, 0], jac[k, 1, 1]) if m == 2 else (0.0, 0.0)
        for j in range(m):
            x, y = pinv_apply_2x2(a, b, c, d, 1.0 if j == 0 else 0.0, 1.0 if j == 1 else 0.0, tol)
            out[k, 0, j] = x
            out[k, 1, j] = y
    return out


@kernel
def _null_stack(jac: np.ndarray, tol: float) -> np.ndarray:
    n, m = jac.shape[0], jac.shape[1]
    out = np.zeros((n, 2, 2))
    for k in range(n):
        a, b = jac[k, 0, 0], jac[k, 0, 1]
        c, d = (jac[k, 1, 0], jac[k, 1, 1]) if m == 2 else (0.0, 0.0)
        p00, p01, p10, p11 = rowspace_projector_2x2(a, b, c, d, tol)
        out[k, 0, 0] = 1.0 - p00
        out[k, 0, 1] = -p01
        out[k, 1, 0] = -p10
        out[k, 1, 1] = 1.0 - p11
    return out


def _as_stack(jac: FloatArray) -> tuple[np.ndarray, tuple[int, ...]]:
    j = np.asarray(jac, dtype=float)
    if j.ndim < 2 or j.shape[-1] != 2 or j.shape[-2] not in (1, 2):
        raise ValueError(f"expected (..., m, 2) Jacobians with m in (1, 2), got shape {j.shape}")
    return np.ascontiguousarray(j.reshape(-1, j.shape[-2], 2)), j.shape[:-2]


def pinv(jac: FloatArray, tol: float = RANK_TOL) -> FloatArray:
    """Moore-Penrose pseudo-inverse of a stack of planar Jacobians.

    Args:
        jac: (..., m, 2) matrices, ``m`` in (1, 2), e.g. (N, m, 2) task Jacobians.
        tol: singular values ``<= tol`` count as zero.

    Returns:
        (..., 2, m) pseudo-inverses.
    """
    stack, lead = _as_stack(jac)
    return _pinv_stack(stack, tol).reshape(*lead, 2, stack.shape[1])


def null_projector(jac: FloatArray, tol: float = RANK_TOL) -> FloatArray:
    """Orthogonal projector onto the null space of ``jac``: ``I - J^+ J`` (eq. 4).

    Args:
        jac: (..., m, 2) matrices, ``m`` in (1, 2).
        tol: singular values ``<= tol`` count as zero.

    Returns:
        (..., 2, 2) projectors: symmetric, idempotent, ``J N = 0``.
    """
    stack, lead = _as_stack(jac)
    return _null_stack(stack, tol).reshape(*lead, 2, 2)
