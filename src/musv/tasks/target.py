"""Target reaching (section III.A, eqs. 9-11).

Task: the distance to the vessel's goal, ``sigma_c = D_c = |p_t - p_i|``
(eq. 11), desired value 0. Its Jacobian is the row
``J_c = -(p_t - p_i)^T / D_c``, so ``J_c^+ = -J_c^T`` and eq. 8 gives eq. 9,
``v_c = lambda_c (p_t - p_i)``.

Rank 1, on purpose: with a 2-D position task (``J_c = I``) the null space is
empty and the formation behaviour below it could never act; the paper's vector
graphs (Figs. 2-3) project the formation velocity onto the direction normal to
``v_c``, which is what a distance task gives.

Each vessel's goal ``p_t`` is its own slot of the formation placed at the
mission target (the target point plus the vessel's formation offset), so that
the fleet arrives in formation instead of converging on one point.

Gains: NSB, a constant ``lambda_c`` (IV.A: 0.001 1/s); ANSB, eq. 10,
``lambda_c = v_max / sqrt(D_c^2 + r_c^2)``, so ``|v_c| < v_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from musv.compiled import kernel
from musv.geometry import TINY, FloatArray
from musv.tasks.base import Task
from musv.tasks.gains import GainLaw, SoftSaturationGain, method_gain

if TYPE_CHECKING:
    from musv.scenario.schema import Scenario

#: Engine code of target reaching.
CODE = 0


@kernel(inline="always")
def target_distance(px: float, py: float, gx: float, gy: float) -> tuple[float, float, float]:
    """``(D_c, J_c)`` of eq. 11 for a vessel at ``(px, py)`` and its goal ``(gx, gy)``.

    Returns:
        ``(D_c, jx, jy)``: the distance [m] and the Jacobian row
        ``-(p_t - p_i)^T / D_c``; on the goal itself the distance is not
        differentiable and the task is met, so the honest row is zero.
    """
    dx, dy = gx - px, gy - py
    d = math.sqrt(dx * dx + dy * dy)
    if d > TINY:
        inv = 1.0 / d
        return d, -dx * inv, -dy * inv
    return d, 0.0, 0.0


@dataclass(frozen=True)
class TargetReaching(Task):
    """Drive each vessel to its goal (eqs. 9-11).

    Attributes:
        goals: (N, 2) [m] each vessel's goal (its slot at the target).
        gain_law: constant (NSB) or :class:`SoftSaturationGain` with ``r_c`` (ANSB).
    """

    kind = "target_reaching"
    code = CODE

    @dataclass(frozen=True)
    class Params:
        """``[guidance.target_reaching]`` of a scenario file."""

        gain_per_s: float = 0.001
        """NSB gain ``lambda_c`` [1/s] (IV.A)."""
        regulation_radius_m: float = 40.0
        """ANSB regulatory factor ``r_c`` [m] of eq. 10 (not given by the paper)."""

    goals: FloatArray
    gain_law: GainLaw

    @classmethod
    def from_scenario(cls, scenario: Scenario, params: TargetReaching.Params) -> TargetReaching:
        law = method_gain(scenario.guidance.method, params.gain_per_s,
                          SoftSaturationGain(params.regulation_radius_m))
        return cls(goals=scenario.goals(), gain_law=law)
