"""Priority fusion (eq. 4) and the ANSB speed bound, from their definitions.

Contributions: with ``P_0 = I``, level ``k`` adds ``c_k = P_{k-1} v_k`` and the
fused velocity is ``v = sum_k c_k`` (docs/theory.md, "Priority fusion"). The
projector ``P_{k-1}`` is, by projection mode:

``"successive"``
    ``N_1 N_2 ... N_{k-1}`` with ``N_j = I - J_j^+ J_j``: eq. 4 applied down the
    stack, ``v = v_1 + N_1 (v_2 + N_2 (v_3 + ...))``;
``"augmented"``
    the orthogonal projector onto the null space of the stacked Jacobian
    ``[J_1; ...; J_{k-1}]``, built level by level as documented,
    ``P_k = P_{k-1} - (J_k P_{k-1})^+ (J_k P_{k-1})``, with the rank of
    ``J_k P_{k-1}`` decided by the SVD's tolerance. It is kept as
    ``P_k = B_k B_k^T`` with ``B_k`` an orthonormal basis of what is left
    free: ``B_k = B_{k-1} W`` with ``W`` the right singular vectors of
    ``J_k B_{k-1}`` at or below the tolerance. ``J_k B_{k-1}`` has the singular
    values of ``J_k P_{k-1}``, so the rank decision is the documented one,
    and there is no subtraction: ``P_{k-1} - (J_k P_{k-1})^+ (J_k P_{k-1})``
    turns the rounding in ``P_{k-1}`` into a ``P_k`` that is no projector when
    ``J_k P_{k-1}`` is small (a row nearly parallel to one above). The rank
    of the stack itself would be decided differently near the tolerance: two
    unit rows at an angle ``delta`` give the stack the least singular value
    ``sqrt(1 - |cos delta|)`` (about ``delta / sqrt(2)``), ``J_2 P_1`` the value ``|sin delta|``;
``"weighted"``
    ``I`` (a plain sum, no projection).

The bound keeps priority (docs/theory.md, "The ANSB speed bound"): from the
top, with the running sum ``S_0 = 0``, each level is scaled by the largest
``s`` in ``[0, 1]`` with ``|S_{k-1} + s c_k| <= v_max``, and once a level has
been scaled (``s < 1``) every level below it is dropped (``s = 0``). The
weighted sum has no priorities: it is scaled as one vector.

Where the running sum already equals ``v_max`` (an ANSB avoidance at its
onset asks for exactly ``v_max``, eq. 13; so does a capped feed-forward), the
root for the next level is ``s = sqrt(v_max^2 - |S|^2) / |c|`` for a ``c``
normal to ``S``: in floating point ``v_max^2 - |S|^2`` is a rounding error of
either sign, and ``s`` would amplify it to ``sqrt(eps) v_max``, about
``1e-8 v_max`` of lower-priority motion that exact arithmetic does not have.
The reference therefore takes ``|S| = v_max`` as reached when
``v_max^2 - |S|^2 <= SATURATED v_max^2`` and uses the root's limit there,
``s = max(0, -2 S.c / |c|^2)``.
"""

from __future__ import annotations

import math

import numpy as np

from reference.linalg import null_basis, null_projector

#: Relative margin within which a running sum counts as having reached ``v_max`` (about 45 ulp of
#: ``v_max^2``; rounding of a unit Jacobian row and of the gain puts an onset's ``|v_a|^2`` within a few).
SATURATED = 1e-14


def contributions(jacobians: list[np.ndarray], velocities: np.ndarray, projection: str) -> np.ndarray:
    """Each level's contribution ``c_k = P_{k-1} v_k`` for every vessel.

    Args:
        jacobians: L arrays (N, m_k, 2), highest priority first.
        velocities: (N, L, 2) [m/s] the task velocities (eq. 8).
        projection: ``"successive"``, ``"augmented"`` or ``"weighted"``.

    Returns:
        (N, L, 2) [m/s].
    """
    n, n_levels = velocities.shape[:2]
    out = np.zeros_like(velocities)
    if projection == "weighted":
        return velocities.copy()
    if projection not in ("successive", "augmented"):
        raise ValueError(f"unknown projection {projection!r}")
    projector = np.broadcast_to(np.eye(2), (n, 2, 2))
    basis = np.broadcast_to(np.eye(2), (n, 2, 2))  # augmented: P = B B^T, B's columns orthonormal or 0
    for k in range(n_levels):
        out[:, k] = (projector @ velocities[:, k, :, None])[..., 0]
        if projection == "successive":
            projector = projector @ null_projector(jacobians[k])
        else:
            basis = basis @ null_basis(jacobians[k] @ basis)
            projector = basis @ np.swapaxes(basis, -1, -2)
    return out


def largest_step(total: np.ndarray, c: np.ndarray, v_max: float) -> float:
    """The largest ``s >= 0`` with ``|total + s c| = v_max`` (``inf`` if ``c = 0``), for ``|total| <= v_max``.

    The positive root of ``|c|^2 s^2 + 2 (total . c) s + |total|^2 - v_max^2``,
    written in the form that does not cancel.
    """
    a = float(c @ c)
    if a == 0.0:
        return math.inf
    b = float(total @ c)
    q = float(total @ total) - v_max * v_max  # <= 0
    root = math.sqrt(max(b * b - a * q, 0.0))
    if b >= 0.0:
        denominator = b + root
        return -q / denominator if denominator > 0.0 else 0.0
    return (root - b) / a


def bound_factors(contrib: np.ndarray, v_max: float) -> tuple[np.ndarray, bool]:
    """The priority-keeping speed bound for one vessel.

    Args:
        contrib: (L, 2) [m/s] its contributions, highest priority first.
        v_max: [m/s] its maximum speed.

    Returns:
        ``(scale, touching)``: (L,) each level's factor, and whether the running
        sum reached ``v_max`` within rounding with a level added whole (see
        :data:`SATURATED`).
    """
    scale = np.zeros(len(contrib))
    total = np.zeros(2)
    vv = v_max * v_max
    touching = False
    for k, c in enumerate(contrib):
        a = float(c @ c)
        if a > 0.0 and vv - float(total @ total) <= SATURATED * vv:
            # |total| = v_max to rounding: the root's limit, s = max(0, -2 total.c / |c|^2).
            s = max(0.0, -2.0 * float(total @ c) / a)
        else:
            s = largest_step(total, c, v_max)
        s = min(max(s, 0.0), 1.0)
        scale[k] = s
        total = total + s * c
        if a > 0.0 and s >= 1.0 - SATURATED and float(total @ total) >= (1.0 - SATURATED) * vv:
            touching = True
        if s < 1.0:
            break  # every lower level is dropped
    return scale, touching


def bounded(contrib: np.ndarray, v_max: np.ndarray, projection: str) -> tuple[np.ndarray, np.ndarray]:
    """The bound for every vessel.

    Args:
        contrib: (N, L, 2) [m/s] the contributions.
        v_max: (N,) [m/s].
        projection: the weighted sum is scaled as one vector, the others level by level.

    Returns:
        ``(scale, touching)``: (N, L) the factors and (N,) the vessels whose
        running sum met ``v_max`` within rounding (:func:`bound_factors`).
    """
    if projection == "weighted":
        speed = np.linalg.norm(contrib.sum(axis=1), axis=1)
        factor = np.ones_like(speed)
        np.divide(v_max, speed, out=factor, where=speed > v_max)
        return np.repeat(factor[:, None], contrib.shape[1], axis=1), np.zeros(len(speed), bool)
    done = [bound_factors(c, vm) for c, vm in zip(contrib, v_max, strict=True)]
    return np.array([d[0] for d in done]), np.array([d[1] for d in done], dtype=bool)
