"""Priority fusion by null-space projection: eq. 4 applied down a stack of tasks.

For levels ``1..L`` (1 = highest priority) with Jacobians ``J_k`` and task
velocities ``v_k``, the fused velocity is a sum of *contributions*
``c_k = P_{k-1} v_k``, where ``P_{k-1}`` projects onto what the levels above
``k`` leave free. Two standard ways to build ``P`` are offered, by name:

``"successive"``
    The literal recursion of eq. 4, ``v = v_1 + N_1 (v_2 + N_2 (v_3 + ...))``
    with ``N_k = I - J_k^+ J_k`` (Antonelli et al.'s NSB). ``P_k = N_1 ... N_k``.
    The top task is never disturbed; a middle task may be, by levels below it.
    This is the form the paper writes and the default.

``"augmented"``
    Strict priority: ``P_k`` projects onto the null space of the stacked
    Jacobian ``[J_1; ...; J_k]``, updated as ``P_k = P_{k-1} - (J_k P_{k-1})^+
    (J_k P_{k-1})``. No level is disturbed by any level below it.

``"weighted"``
    Not NSB: the weighted-sum fusion of weight-based helms (every level's
    velocity added with unit weight, no projection), kept as the baseline
    the priority analysis compares against.

An inactive task enters with ``J = 0`` and ``v = 0``: its pseudo-inverse is 0,
its projector the identity, so it is exactly a no-op and every vessel can share
one stack shape.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from musv.geometry import FloatArray
from musv.nsb.pinv import null_projector

PROJECTIONS = ("successive", "augmented", "weighted")


@dataclass(frozen=True)
class FusionResult:
    """Outcome of :func:`fuse` for N vessels and L levels.

    Attributes:
        contributions: (N, L, 2) [m/s] ``c_k``: what each level adds to the
            fused velocity after projection into the null space above it.
        velocity: (N, 2) [m/s] sum of the contributions.
    """

    contributions: FloatArray
    velocity: FloatArray


def fuse(
    jacobians: list[FloatArray], velocities: list[FloatArray], projection: str = "successive"
) -> FusionResult:
    """Fuse prioritised task velocities by null-space projection (eq. 4).

    Args:
        jacobians: L arrays (N, m_k, 2), highest priority first; a level's
            dimension ``m_k`` may differ from the others'.
        velocities: L arrays (N, 2) [m/s], each level's own velocity
            ``v_k = J_k^+ lambda_k (sigma_d - sigma)``.
        projection: ``"successive"`` (eq. 4 as written), ``"augmented"``, or
            ``"weighted"`` (plain sum, no projection).

    Returns:
        The per-level contributions and their sum.
    """
    if projection not in PROJECTIONS:
        raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
    if len(jacobians) != len(velocities):
        raise ValueError("one velocity per Jacobian is needed")
    if not velocities:
        raise ValueError("the task stack is empty")
    n = velocities[0].shape[0]
    n_levels = len(velocities)
    if projection == "successive":
        # The levels' own projectors do not depend on each other: compute them
        # in one batched SVD per task dimension m instead of one call per level.
        own = [np.empty(0)] * n_levels
        for m in {jac.shape[1] for jac in jacobians}:
            idx = [k for k, jac in enumerate(jacobians) if jac.shape[1] == m]
            batch = null_projector(np.stack([jacobians[k] for k in idx], axis=1))
            for pos, k in enumerate(idx):
                own[k] = batch[:, pos]
    if projection == "weighted":
        contributions = np.stack(velocities, axis=1)
        return FusionResult(contributions=contributions, velocity=contributions.sum(axis=1))
    proj = np.broadcast_to(np.eye(2), (n, 2, 2)).copy()
    contributions = np.empty((n, n_levels, 2))
    for k, (jac, vel) in enumerate(zip(jacobians, velocities, strict=True)):
        contributions[:, k] = np.einsum("nij,nj->ni", proj, vel)
        if k == n_levels - 1:
            break  # nothing below the last level: skip its projector
        if projection == "successive":
            proj = proj @ own[k]
        else:
            # Subtract the projector onto the row space of J_k P (from its
            # SVD, well conditioned even when J_k nearly loses rank).
            proj = proj - (np.eye(2) - null_projector(jac @ proj))
    return FusionResult(contributions=contributions, velocity=contributions.sum(axis=1))
