"""The task abstraction shared by every behaviour (section III, eq. 8).

A behaviour is a *task*: a function ``sigma(p)`` of the vessel's position with
Jacobian ``J = d sigma / d p``, a desired value ``sigma_d`` and a gain law.
Its velocity is eq. 8,

.. math:: v = J^{+} \\lambda (\\sigma_d - \\sigma),

and, because ``sigma_dot = J v``, following ``v`` drives the task error to zero
at rate ``lambda``. :func:`task_velocity` is eq. 8 for one vessel and one task
instance, compiled: the guidance engine (:mod:`musv.engine`) calls it for
every level of every vessel's stack.

A task may have several *instances* per vessel (collision avoidance has one
per obstacle and one per other vessel); each instance is a level of the
priority stack of its own.

A behaviour is one subclass of :class:`Task` in a module of this package: it
declares ``kind`` (the name used in a scenario's ``guidance.priority``) and
``code`` (its branch in the engine's stack, :func:`musv.engine.plan.single_level`
or :func:`musv.engine.plan.plan_vessels`), a frozen ``Params`` dataclass for its
``[guidance.<kind>]`` table and :meth:`Task.from_scenario`; its geometry (the
task value and Jacobian of one vessel) is a compiled function beside it in the
same module.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

from musv.compiled import kernel
from musv.nsb.pinv import RANK_TOL, pinv_apply_2x2
from musv.tasks.gains import GainLaw

if TYPE_CHECKING:
    from musv.scenario.schema import Scenario

#: kind -> Task subclass, filled by ``Task.__init_subclass__``.
TASK_TYPES: dict[str, type[Task]] = {}


@kernel(inline="always")
def task_velocity(j00: float, j01: float, j10: float, j11: float, e0: float, e1: float,
                  gain: float, feedforward: float, cap: bool, v_max: float) -> tuple[float, float]:
    """Eq. 8 for one task instance: ``v = J^+ (lambda (sigma_d - sigma) + f)``.

    Args:
        j00, j01, j10, j11: the Jacobian, row-major (a rank-1 task's second row is 0).
        e0, e1: the error ``sigma_d - sigma`` (``e1 = 0`` for a scalar task).
        gain: ``lambda`` [1/s].
        feedforward: a scalar task's rate that cancels its reference's own
            motion (a closing obstacle, :mod:`musv.tasks.avoidance`), 0 if none.
        cap: whether the gain law promises ``|rate| <= v_max`` (ANSB): a
            feed-forward then may not break that promise (eqs. 10, 13, 16).
        v_max: [m/s] the vessel's maximum speed.
    """
    r0 = gain * e0 + feedforward
    r1 = gain * e1
    if cap and feedforward != 0.0:
        size = math.sqrt(r0 * r0 + r1 * r1)
        f = min(1.0, v_max / max(size, 1e-300))
        r0 *= f
        r1 *= f
    return pinv_apply_2x2(j00, j01, j10, j11, r0, r1, RANK_TOL)


class Task(ABC):
    """A behaviour of the NSB stack (eq. 8). See the module docstring."""

    #: Name in scenario files (``guidance.priority``) and logs.
    kind: ClassVar[str]
    #: Its branch in the engine's per-vessel stack (:mod:`musv.engine.plan`).
    code: ClassVar[int]
    #: Frozen dataclass of the parameters read from ``[guidance.<kind>]``.
    Params: ClassVar[type]
    #: Gain law in use (constant for NSB, adaptive for ANSB).
    gain_law: GainLaw

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("kind")
        if kind is not None:
            if kind in TASK_TYPES and TASK_TYPES[kind] is not cls:
                raise TypeError(f"task kind {kind!r} is defined twice")
            TASK_TYPES[kind] = cls

    @classmethod
    @abstractmethod
    def from_scenario(cls, scenario: Scenario, params: Any) -> Task:
        """Build the task for ``scenario`` (method, mission, fleet) from its params."""

    @property
    def n_instances(self) -> int:
        """K, the number of instances (stack levels) per vessel."""
        return 1

    def labels(self) -> tuple[str, ...]:
        """A readable name for each instance, used in logs."""
        return (self.kind,)
