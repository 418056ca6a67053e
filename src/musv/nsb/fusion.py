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
its projector the identity, so it is exactly a no-op; the engine therefore
leaves a vessel's inactive levels out of its own stack.

:func:`project_step` is one step down the stack (``P_{k-1} -> P_k``) on
scalars, compiled: the guidance engine (:mod:`musv.engine.plan`) calls it per
vessel and level, :func:`fuse_levels` runs it down one vessel's stack, and
:func:`fuse` maps that over a fleet for NumPy callers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray
from musv.nsb.pinv import RANK_TOL, rowspace_projector_2x2

PROJECTIONS = ("successive", "augmented", "weighted")
#: Engine codes of :data:`PROJECTIONS`, in that order.
SUCCESSIVE, AUGMENTED, WEIGHTED = 0, 1, 2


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


@kernel(inline="always")
def project_step(p00: float, p01: float, p10: float, p11: float, a: float, b: float, c: float,
                 d: float, projection: int) -> tuple[float, float, float, float]:
    """The projector below a level, from the one above it (``P_{k-1}``) and its Jacobian ``J_k``.

    Args:
        p00: ``P_{k-1}[0, 0]`` (``P_{k-1}`` is ``I`` above the first level).
        p01: ``P_{k-1}[0, 1]``.
        p10: ``P_{k-1}[1, 0]``.
        p11: ``P_{k-1}[1, 1]``.
        a: ``J_k[0, 0]``.
        b: ``J_k[0, 1]``.
        c: ``J_k[1, 0]`` (0 for a rank-1 task).
        d: ``J_k[1, 1]`` (0 for a rank-1 task).
        projection: :data:`SUCCESSIVE` or :data:`AUGMENTED`.

    Returns:
        ``P_k``, row-major.
    """
    if projection == SUCCESSIVE:
        # P_k = P_{k-1} N_k with N_k = I - J_k^+ J_k.
        r00, r01, r10, r11 = rowspace_projector_2x2(a, b, c, d, RANK_TOL)
        n00, n01, n10, n11 = 1.0 - r00, -r01, -r10, 1.0 - r11
        return (p00 * n00 + p01 * n10, p00 * n01 + p01 * n11,
                p10 * n00 + p11 * n10, p10 * n01 + p11 * n11)
    # P_k = P_{k-1} - (J_k P_{k-1})^+ (J_k P_{k-1}), the projector onto the null
    # space of the augmented Jacobian, in the plane: I, the line of a unit
    # vector n (P = n n^T) or nothing, told apart by its trace (its rank).
    # Written case by case, not as that difference: on a P_{k-1} that should
    # be 0 but holds round-off, J_k P_{k-1} can pass the rank test on the
    # round-off alone, and P_k would stop being a projector.
    rank = p00 + p11
    if rank > 1.5:  # nothing above: the null space of J_k
        r00, r01, r10, r11 = rowspace_projector_2x2(a, b, c, d, RANK_TOL)
        return 1.0 - r00, -r01, -r10, 1.0 - r11
    if rank < 0.5:  # nothing left free
        return 0.0, 0.0, 0.0, 0.0
    # A line: it stays free unless J_k moves along it (|J_k n| above the
    # rank tolerance, the singular value of J_k P_{k-1}).
    first = p00 >= p11
    scale = 1.0 / math.sqrt(p00 if first else p11)
    nx, ny = (p00 * scale, p10 * scale) if first else (p01 * scale, p11 * scale)
    jn0, jn1 = a * nx + b * ny, c * nx + d * ny
    if jn0 * jn0 + jn1 * jn1 > RANK_TOL * RANK_TOL:
        return 0.0, 0.0, 0.0, 0.0
    return p00, p01, p10, p11


@kernel
def fuse_levels(jac: np.ndarray, vel: np.ndarray, n_levels: int, projection: int,
                contrib: np.ndarray) -> None:
    """Fuse one vessel's first ``n_levels`` levels (eq. 4) into ``contrib``.

    Args:
        jac: (L, 2, 2) Jacobians, highest priority first (a rank-1 task's
            second row is zero).
        vel: (L, 2) [m/s] each level's own velocity (eq. 8).
        n_levels: how many of the L levels are in use.
        projection: :data:`SUCCESSIVE`, :data:`AUGMENTED` or :data:`WEIGHTED`.
        contrib: (L, 2) output, the contribution ``c_k = P_{k-1} v_k`` of each level.
    """
    # P, the projector onto what the levels above leave free, row-major.
    p00, p01, p10, p11 = 1.0, 0.0, 0.0, 1.0
    for k in range(n_levels):
        vx, vy = vel[k, 0], vel[k, 1]
        contrib[k, 0] = p00 * vx + p01 * vy
        contrib[k, 1] = p10 * vx + p11 * vy
        if projection == WEIGHTED or k == n_levels - 1:
            continue  # nothing projected (weighted), or nothing below the last level
        p00, p01, p10, p11 = project_step(p00, p01, p10, p11, jac[k, 0, 0], jac[k, 0, 1],
                                          jac[k, 1, 0], jac[k, 1, 1], projection)


@kernel
def _fuse_fleet(jac: np.ndarray, vel: np.ndarray, projection: int) -> np.ndarray:
    n, n_levels = vel.shape[0], vel.shape[1]
    contrib = np.zeros((n, n_levels, 2))
    for i in range(n):
        fuse_levels(jac[i], vel[i], n_levels, projection, contrib[i])
    return contrib


def fuse(
    jacobians: list[FloatArray], velocities: list[FloatArray], projection: str = "successive"
) -> FusionResult:
    """Fuse prioritised task velocities by null-space projection (eq. 4).

    Args:
        jacobians: L arrays (N, m_k, 2), highest priority first; a level's
            dimension ``m_k`` (1 or 2) may differ from the others'.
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
    jac = np.zeros((n, len(jacobians), 2, 2))
    for k, j in enumerate(jacobians):
        j = np.asarray(j, dtype=float)
        if j.shape[1] not in (1, 2) or j.shape[2] != 2:
            raise ValueError(f"level {k}: expected an (N, m, 2) Jacobian with m in (1, 2), "
                             f"got {j.shape}")
        jac[:, k, : j.shape[1]] = j
    vel = np.ascontiguousarray(np.stack(velocities, axis=1), dtype=float)
    contributions = _fuse_fleet(jac, vel, PROJECTIONS.index(projection))
    return FusionResult(contributions=contributions, velocity=contributions.sum(axis=1))
