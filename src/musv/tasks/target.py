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
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from musv.compiled import kernel
from musv.geometry import TINY, FloatArray
from musv.nsb.stack import (
    AX,
    AY,
    BLOCK,
    FLEET,
    J00,
    J01,
    J10,
    J11,
    LAW,
    PARAMETER,
    PX,
    PY,
    VESSEL,
    VM,
    VX,
    VY,
)
from musv.tasks.base import ROWS, Limits, Task, TaskFunction, task_velocity
from musv.tasks.gains import CONSTANT, GainLaw, SoftSaturationGain, gain_value, method_gain

if TYPE_CHECKING:
    from musv.fleet import FleetState
    from musv.scenario.schema import Scenario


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


class TargetData(NamedTuple):
    """What the compiled target reaching reads, for B fleets of N vessels.

    Attributes:
        goals: (B, N, 2) [m] each vessel's goal.
        gains: (B, 2) the gain law ``(code, parameter)`` (:func:`musv.tasks.gains.gain_value`).
    """

    goals: np.ndarray
    gains: np.ndarray


@kernel(_nrt=False)
def target_level(data, dense, slot, block):  # noqa: ARG001 - the interface's signature
    """Eqs. 9-11 for the vessels of a block, ``(J, v)`` into the block's rows.

    ``sigma = D_c``, ``sigma_d = 0``, ``J`` the unit row away from the goal;
    one instance per vessel. The inputs are gathered into the block's rows first, so that the loop that
    does the maths reads and writes rows only and compiles to SIMD code.
    """
    state = block.state
    index = block.index_rows
    w = block.w
    for k in range(w):
        fb, i = index[FLEET + k], index[VESSEL + k]
        state[LAW + k], state[PARAMETER + k] = data.gains[fb, 0], data.gains[fb, 1]
        state[AX + k], state[AY + k] = data.goals[fb, i, 0], data.goals[fb, i, 1]
    for k in range(min(w, BLOCK)):
        vm, law, parameter = state[VM + k], int(state[LAW + k]), state[PARAMETER + k]
        d, j00, j01 = target_distance(state[PX + k], state[PY + k], state[AX + k], state[AY + k])
        lam = gain_value(law, parameter, d, math.nan, vm)
        vx, vy = task_velocity(j00, j01, 0.0, 0.0, -d, 0.0, lam, 0.0, law != CONSTANT, vm)
        state[J00 + k], state[J01 + k], state[J10 + k], state[J11 + k] = j00, j01, 0.0, 0.0
        state[VX + k], state[VY + k] = vx, vy
    return ROWS


@dataclass(frozen=True)
class TargetReaching(Task):
    """Drive each vessel to its goal (eqs. 9-11).

    Attributes:
        goals: (N, 2) [m] each vessel's goal (its slot at the target).
        gain_law: constant (NSB) or :class:`SoftSaturationGain` with ``r_c`` (ANSB).
    """

    kind = "target_reaching"
    Data = TargetData
    level = target_level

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
        """The scenario's goals, with its method's gain law (eq. 10 for ANSB)."""
        law = method_gain(scenario.guidance.method, params.gain_per_s,
                          SoftSaturationGain(params.regulation_radius_m))
        return cls(goals=scenario.goals(), gain_law=law)

    @classmethod
    def empty(cls, n_batch: int, n_vessels: int, limits: Limits) -> TargetData:
        """Zero goals and gains for B fleets without target reaching."""
        return TargetData(goals=np.zeros((n_batch, n_vessels, 2)), gains=np.zeros((n_batch, 2)))

    @classmethod
    def pack(cls, tasks: Sequence[Task], n_vessels: int, limits: Limits) -> TargetData:
        """Each fleet's goals [m] and gain law ``(code, parameter)``."""
        goals = np.zeros((len(tasks), n_vessels, 2))
        gains = np.zeros((len(tasks), 2))
        for b, task in enumerate(tasks):
            if not isinstance(task, TargetReaching):
                raise TypeError(f"fleet {b}: expected a TargetReaching, got {type(task).__name__}")
            goals[b] = task.goals
            gains[b] = (task.gain_law.code, task.gain_law.parameter)
        return TargetData(goals=goals, gains=gains)

    def task_function(self, positions: FloatArray, fleet: FleetState) -> TaskFunction:
        """Eq. 11 in NumPy: ``sigma = D_c = |p_t - p|``, ``sigma_d = 0``, ``J = -(p_t - p)^T / D_c``.

        ``J`` is the zero row on the goal itself; one instance.
        """
        p = np.asarray(positions, dtype=float)
        to_goal = np.asarray(self.goals, dtype=float) - p
        dist = np.sqrt(np.sum(to_goal * to_goal, axis=1))
        jac = np.zeros((len(p), 1, 1, 2))
        far = dist > TINY
        jac[far, 0, 0] = -to_goal[far] / dist[far, None]
        return TaskFunction(sigma=dist[:, None, None], jacobian=jac, desired=np.zeros((len(p), 1, 1)),
                            active=np.ones((len(p), 1), dtype=bool))
