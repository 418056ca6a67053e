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

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray
from musv.nsb.stack import (
    AX,
    AY,
    BLOCK,
    BX,
    BY,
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


class FormationData(NamedTuple):
    """What the compiled formation reads, for B fleets of N vessels.

    Attributes:
        offsets: (B, N, 2) [m] slot offsets ``delta_f,d``.
        gains: (B, 2) the gain law ``(code, parameter)`` (:func:`musv.tasks.gains.gain_value`).
        centre: (B, 2) [m] each fleet's centre ``c``, written by :func:`formation_prepare`.
    """

    offsets: np.ndarray
    gains: np.ndarray
    centre: np.ndarray


@kernel(inline="always")
def fleet_centre(pos, b):
    """``(cx, cy)`` [m] the centre ``c`` of fleet ``b`` of ``pos`` (B, N, 2): the mean of its positions."""
    n = pos.shape[1]
    sx, sy = 0.0, 0.0
    for i in range(n):
        sx += pos[b, i, 0]
        sy += pos[b, i, 1]
    return sx / n, sy / n


@kernel(_nrt=False)
def formation_prepare(data, b, world, memory_in, memory_out, out, slot):  # noqa: ARG001 - the interface's
    """The centre ``c`` of fleet ``b``, the mean of its positions, read once for the step."""
    data.centre[b, 0], data.centre[b, 1] = fleet_centre(world.pos, b)


@kernel(_nrt=False)
def formation_level(data, dense, slot, block):  # noqa: ARG001 - the interface's signature
    """Eqs. 15-17 for the vessels of a block, ``(J, v)`` into the block's rows.

    ``sigma = p_i - c``, ``sigma_d = delta_f,d``, ``J = I``; one instance per vessel.
    """
    state = block.state
    index = block.index_rows
    w = block.w
    for k in range(w):
        fb, i = index[FLEET + k], index[VESSEL + k]
        state[LAW + k], state[PARAMETER + k] = data.gains[fb, 0], data.gains[fb, 1]
        state[AX + k], state[AY + k] = data.centre[fb, 0], data.centre[fb, 1]
        state[BX + k], state[BY + k] = data.offsets[fb, i, 0], data.offsets[fb, i, 1]
    for k in range(min(w, BLOCK)):
        vm, law, parameter = state[VM + k], int(state[LAW + k]), state[PARAMETER + k]
        ex, ey = formation_error(state[PX + k], state[PY + k], state[AX + k], state[AY + k], state[BX + k],
                                 state[BY + k])
        e = math.sqrt(ex * ex + ey * ey)
        lam = gain_value(law, parameter, e, math.nan, vm)
        vx, vy = task_velocity(1.0, 0.0, 0.0, 1.0, ex, ey, lam, 0.0, law != CONSTANT, vm)
        state[J00 + k], state[J01 + k], state[J10 + k], state[J11 + k] = 1.0, 0.0, 0.0, 1.0
        state[VX + k], state[VY + k] = vx, vy
    return ROWS


@dataclass(frozen=True)
class CooperativeFormation(Task):
    """Keep each vessel at its slot relative to the formation centre (eqs. 15-17).

    Attributes:
        offsets: (N, 2) [m] slot offsets ``delta_f,d`` in the inertial frame
            (they average to zero).
        gain_law: constant (NSB) or :class:`SoftSaturationGain` with ``r_f`` (ANSB).
    """

    kind = "formation"
    Data = FormationData
    level = formation_level
    prepare = formation_prepare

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
        """The scenario's slot offsets, with its method's gain law (eq. 16 for ANSB)."""
        law = method_gain(scenario.guidance.method, params.gain_per_s,
                          SoftSaturationGain(params.threshold_m))
        return cls(offsets=scenario.slot_offsets(), gain_law=law)

    @classmethod
    def empty(cls, n_batch: int, n_vessels: int, limits: Limits) -> FormationData:
        """Zero offsets, gains and centres for B fleets without the formation task."""
        return FormationData(offsets=np.zeros((n_batch, n_vessels, 2)), gains=np.zeros((n_batch, 2)),
                             centre=np.zeros((n_batch, 2)))

    @classmethod
    def pack(cls, tasks: Sequence[Task], n_vessels: int, limits: Limits) -> FormationData:
        """Each fleet's slot offsets [m] and gain law; the centres are filled in by ``prepare``."""
        offsets = np.zeros((len(tasks), n_vessels, 2))
        gains = np.zeros((len(tasks), 2))
        for b, task in enumerate(tasks):
            if not isinstance(task, CooperativeFormation):
                raise TypeError(f"fleet {b}: expected a CooperativeFormation, got {type(task).__name__}")
            offsets[b] = task.offsets
            gains[b] = (task.gain_law.code, task.gain_law.parameter)
        return FormationData(offsets=offsets, gains=gains, centre=np.zeros((len(tasks), 2)))

    def task_function(self, positions: FloatArray, fleet: FleetState) -> TaskFunction:
        """Eq. 15 in NumPy: ``sigma = delta_f = p - c``, ``sigma_d = delta_f,d``, ``J = I``.

        The centre ``c`` is the mean of ``fleet.positions`` (held); one instance.
        """
        p = np.asarray(positions, dtype=float)
        n = len(p)
        centre = formation_centre(np.asarray(fleet.positions, dtype=float))
        return TaskFunction(sigma=(p - centre)[:, None, :],
                            jacobian=np.broadcast_to(np.eye(2), (n, 1, 2, 2)).copy(),
                            desired=np.asarray(self.offsets, dtype=float)[:, None, :].copy(),
                            active=np.ones((n, 1), dtype=bool))
