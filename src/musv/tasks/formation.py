"""Cooperative formation (section III.C, eqs. 15-17).

Task: the vessel's offset from the formation centre,
``sigma_f = delta_f = p_i - c`` (2-D), desired value its slot offset
``delta_f,d``. The centre ``c`` (the mean of the fleet's positions) is read
from the fleet state at the start of the step and held as a reference while
the vessel acts, as in a distributed implementation where each vessel
receives it, so ``J_f = I``. The desired formation point is
``x_f = c + delta_f,d`` and ``D_f = |x_f - p_i|`` (eq. 17).

Sign of eq. 15: it prints ``(delta_f - delta_f,d)``; only
``(delta_f,d - delta_f)`` drives the vessel toward its slot, which is what eq. 8
gives and what is used here.

Gains: NSB, a constant ``lambda_f`` (IV.A: 0.020 1/s); ANSB, eq. 16,
``lambda_f = v_max / sqrt(D_f^2 + r_f^2)``, so ``|v_f| < v_max``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray
from musv.tasks.base import Task
from musv.tasks.gains import GainLaw, SoftSaturationGain, method_gain

if TYPE_CHECKING:
    from musv.scenario.schema import Scenario

#: Engine code of the cooperative formation.
CODE = 2


def formation_centre(positions: FloatArray) -> FloatArray:
    """(2,) [m] the centre ``c`` of the formation: the mean of ``positions`` (N, 2)."""
    return np.mean(positions, axis=0)


@kernel(inline="always")
def formation_error(px: float, py: float, cx: float, cy: float, ox: float,
                    oy: float) -> tuple[float, float]:
    """``delta_f,d - delta_f`` (eq. 15 with the sign toward the slot) for a vessel at ``(px, py)``.

    ``delta_f = p_i - c`` with ``c = (cx, cy)`` the centre, ``delta_f,d = (ox, oy)``
    the slot offset; the Jacobian is ``J_f = I``.
    """
    return ox - (px - cx), oy - (py - cy)


@dataclass(frozen=True)
class CooperativeFormation(Task):
    """Keep each vessel at its slot relative to the formation centre (eqs. 15-17).

    Attributes:
        offsets: (N, 2) [m] slot offsets ``delta_f,d`` in the inertial frame
            (they average to zero).
        gain_law: constant (NSB) or :class:`SoftSaturationGain` with ``r_f`` (ANSB).
    """

    kind = "formation"
    code = CODE

    @dataclass(frozen=True)
    class Params:
        """``[guidance.formation]`` of a scenario file."""

        gain_per_s: float = 0.020
        """NSB gain ``lambda_f`` [1/s] (IV.A)."""
        threshold_m: float = 10.0
        """ANSB formation threshold ``r_f`` [m] of eq. 16 (not given by the paper)."""

    offsets: FloatArray
    gain_law: GainLaw

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, params: CooperativeFormation.Params
    ) -> CooperativeFormation:
        law = method_gain(scenario.guidance.method, params.gain_per_s,
                          SoftSaturationGain(params.threshold_m))
        return cls(offsets=scenario.slot_offsets(), gain_law=law)
