r"""The behaviour interface (section III, eq. 8): what one module declares to add a behaviour.

A behaviour is a *task*: a function ``sigma(p)`` of the vessel's position with
Jacobian ``J = d sigma / d p``, a desired value ``sigma_d`` and a gain law.
Its velocity is eq. 8,

.. math:: v = J^{+} \lambda (\sigma_d - \sigma),

and, because ``sigma_dot = J v``, following ``v`` drives the task error to zero
at rate ``lambda``. :func:`task_velocity` is eq. 8 for one vessel and one task
instance, compiled.

A task may have several *instances* per vessel (collision avoidance has one
per obstacle and one per other vessel); each acting instance is a level of the
vessel's priority stack of its own.

A behaviour is one subclass of :class:`Task` in one module, which declares:

* ``kind``: its name in a scenario's ``guidance.priority`` and in logs; the
  class registers itself under it when it is defined (:data:`TASK_TYPES`);
* ``Params``: a frozen dataclass, its ``[guidance.<kind>]`` table;
* :meth:`Task.from_scenario`: the task for a scenario, with the gain law of
  the scenario's method (NSB constant, ANSB adaptive: :mod:`musv.tasks.gains`);
* ``Data``: a :class:`typing.NamedTuple` of the arrays its compiled code reads
  for a batch of B fleets, and :meth:`Task.pack`, which builds it;
* its compiled code (functions made with :func:`musv.compiled.kernel`, each
  taking the behaviour's ``Data`` first), as class attributes:

  ``level(data, dense, slot, block) -> int``
      evaluates the behaviour for the vessels of one block
      (:mod:`musv.nsb.stack`). A behaviour with one instance per vessel
      writes each vessel's ``J`` and ``v`` (eq. 8) into the block's rows and
      returns :data:`ROWS`: the engine adds them to the stacks. One whose
      instances vary from vessel to vessel adds each acting one itself and
      returns :data:`STACKED`. ``dense`` is the behaviour's first column in
      the dense diagnostics, ``slot`` its first slot in the memory carried
      between steps (:attr:`Task.n_slots`);
  ``prepare(data, b, world, memory_in, memory_out, out, slot)``
      per-fleet work before fleet ``b``'s vessels are planned (optional;
      :func:`no_prepare` by default). A fleet-level behaviour keeps what it
      carries between steps in its memory slots of the fleet's first vessel,
      from ``slot`` on (the progress along a path); one that sets each
      vessel's formation slot for the step writes it to ``out.formation``
      when that has vessels (the log and the metrics measure the formation
      error against it);
  ``reach(data, b) -> float``
      the distance [m] within which a vessel of fleet ``b`` needs the other
      vessels (optional, 0 by default); the engine's neighbour grid is sized
      by the largest.

The engine (:mod:`musv.engine`) is generic over the registered behaviours: it
calls these through :func:`behaviour_level`, :func:`behaviour_prepare` and
:func:`behaviour_reach`, which Numba resolves by the type of ``Data``.

The three run without Numba's runtime (no reference counting:
``musv/compiled.py``), so they must not allocate arrays: keep scratch in the
block's rows or in the ``Data``. A ``level`` that allocates fails to compile,
with Numba's "No implementation of function level ..." and, further down its
message, "Only accept returning of array passed into the function as argument".

A behaviour may also give its task function in NumPy, :meth:`Task.task_function`
(``sigma``, ``J``, ``sigma_d`` and which instances act, as a
:class:`TaskFunction`): written from the behaviour's equations, not from its
kernel, it is what :func:`musv.testing.check_task` checks the behaviour
against (its Jacobian against finite differences of its ``sigma``, and the
engine's eq. 8 velocities against eq. 8 computed from it). The package's
behaviours all give it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numba.core.extending import overload

from musv.compiled import NO_RUNTIME, kernel
from musv.nsb.pinv import RANK_TOL, pinv_apply_2x2
from musv.tasks.gains import GainLaw

if TYPE_CHECKING:
    from musv.fleet import FleetState
    from musv.geometry import FloatArray
    from musv.scenario.schema import Scenario

#: kind -> Task subclass, filled by ``Task.__init_subclass__``.
TASK_TYPES: dict[str, type[Task]] = {}
#: A behaviour's ``Data`` class -> the behaviour, for the engine's compiled dispatch.
DATA_TYPES: dict[type, type[Task]] = {}

#: What a ``level`` kernel returns: its instance is in the block's J and V rows
#: (one per vessel, for the engine to stack), or it stacked its instances itself.
ROWS, STACKED = 1, 0


@kernel(inline="always")
def task_velocity(j00: float, j01: float, j10: float, j11: float, e0: float, e1: float,
                  gain: float, feedforward: float, cap: bool, v_max: float) -> tuple[float, float]:
    """Eq. 8 for one task instance: ``v = J^+ (lambda (sigma_d - sigma) + f)``.

    Args:
        j00: ``J[0, 0]``.
        j01: ``J[0, 1]``.
        j10: ``J[1, 0]`` (0 for a rank-1 task).
        j11: ``J[1, 1]`` (0 for a rank-1 task).
        e0: the error ``sigma_d - sigma``, first component.
        e1: its second component (0 for a scalar task).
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


@kernel(_nrt=False)
def no_prepare(data, b, world, memory_in, memory_out, out, slot):  # noqa: ARG001 - the interface's signature
    """The default ``prepare``: nothing to do per fleet."""


@kernel(_nrt=False)
def no_reach(data, b):  # noqa: ARG001 - the interface's signature
    """The default ``reach``: the behaviour needs no other vessels."""
    return 0.0


@dataclass(frozen=True)
class Limits:
    """How many instances of the behaviours that have many a vessel carries at once.

    Attributes:
        max_obstacles: obstacle-avoidance instances; also how many candidate
            obstacles the neighbour grid lists per vessel before it checks them all.
        max_neighbours: vessel-avoidance instances (the lowest-numbered vessels).
    """

    max_obstacles: int = 16
    max_neighbours: int = 16


@dataclass(frozen=True)
class TaskFunction:
    """A behaviour's task (eq. 8's inputs) for N vessels and its K instances, in NumPy.

    Vessel ``i``'s instance ``k`` is the task ``sigma(p)`` of an m-vector
    (m = 1 for a distance, 2 for a position offset) evaluated at the point
    ``p = positions[i]`` given to :meth:`Task.task_function`, everything it
    refers to (the goals, the formation centre, the obstacles, the other
    vessels) held where the fleet state puts them: ``J = d sigma / d p`` is
    the derivative with respect to that vessel's own position alone.

    Attributes:
        sigma: (N, K, m) the task value [the task's unit: m for the package's
            behaviours]; NaN where it is not defined (a vessel and itself).
        jacobian: (N, K, m, 2) ``J = d sigma / d p`` [task unit per m]; a
            rank-1 task's J is its one row.
        desired: (N, K, m) ``sigma_d`` [task unit].
        active: (N, K) whether the instance acts on the vessel (a level of its
            stack); an instance that does not act plans no velocity.
        feedforward: (N, K) [task unit/s] a scalar task's rate that cancels its
            reference's own motion (a closing obstacle or vessel), added to
            ``lambda (sigma_d - sigma)`` before ``J^+``; zero if none (None: zero).
    """

    sigma: FloatArray
    jacobian: FloatArray
    desired: FloatArray
    active: np.ndarray
    feedforward: FloatArray | None = None


class Task(ABC):
    """A behaviour of the NSB stack (eq. 8). See the module docstring."""

    #: Name in scenario files (``guidance.priority``) and logs.
    kind: ClassVar[str]
    #: Frozen dataclass of the parameters read from ``[guidance.<kind>]``.
    Params: ClassVar[type]
    #: NamedTuple of the arrays the compiled code reads, for a batch of fleets (:meth:`pack`).
    Data: ClassVar[type]
    #: Compiled ``level(data, dense, slot, block) -> int`` (see the module docstring).
    level: ClassVar[Any]
    #: Compiled ``prepare(data, b, world, memory_in, memory_out, out, slot)``.
    prepare: ClassVar[Any] = no_prepare
    #: Compiled ``reach(data, b) -> float`` [m].
    reach: ClassVar[Any] = no_reach
    #: Whether the task couples the vessels: its Jacobian is the whole fleet's
    #: (the barycentre), not each vessel's own, so its ``task_function`` cannot
    #: be written per vessel and :func:`musv.testing.check_task` does not apply.
    coupled: ClassVar[bool] = False
    #: Gain law in use (constant for NSB, adaptive for ANSB).
    gain_law: GainLaw

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Register a behaviour that names its ``kind``, by kind and by ``Data`` class.

        Raises:
            TypeError: if another class already registered that kind.
        """
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("kind")
        if kind is not None:
            old = TASK_TYPES.get(kind)
            if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
                raise TypeError(f"task kind {kind!r} is defined twice")
            TASK_TYPES[kind] = cls
            DATA_TYPES[cls.Data] = cls

    @classmethod
    @abstractmethod
    def from_scenario(cls, scenario: Scenario, params: Any) -> Task:
        """Build the task for ``scenario`` (method, mission, fleet) from its params."""

    @classmethod
    @abstractmethod
    def pack(cls, tasks: Sequence[Task], n_vessels: int, limits: Limits) -> Any:
        """The ``Data`` of B fleets of ``n_vessels`` vessels, one task of this behaviour per fleet."""

    @classmethod
    def empty(cls, n_batch: int, n_vessels: int, limits: Limits) -> Any:
        """A ``Data`` for B fleets without this behaviour, or None (the default).

        The engine compiles one planner per set of behaviours in a batch's
        tuple; the package's own behaviours give an empty ``Data`` (never
        dispatched to, its ``prepare`` and ``reach`` harmless), so that every
        stack of them, whatever its subset and order, shares one compiled
        planner.
        """
        return None

    @property
    def n_instances(self) -> int:
        """The number of instances (dense diagnostic columns) per vessel."""
        return 1

    def max_levels(self, limits: Limits) -> int:
        """The most instances that can act on one vessel at once (levels of its stack)."""
        return 1

    def n_slots(self, limits: Limits) -> int:
        """Memory slots per vessel this behaviour keeps between steps (0: none)."""
        return 0

    @property
    def reads_free_plan(self) -> bool:
        """Whether the behaviour's ``level`` reads the free plan (``block.memory_in.free``).

        The engine computes it, and keeps it in the memory, only for a stack
        with such a behaviour (:mod:`musv.nsb.stack`).
        """
        return False

    def obstacle_margin(self) -> float:
        """How far past an obstacle's safe distance [m] the behaviour may act (0: not at all).

        The engine lists each vessel's candidate obstacles from their zones
        widened by the largest margin of the stack's behaviours.
        """
        return 0.0

    def labels(self) -> tuple[str, ...]:
        """A readable name for each instance, used in logs."""
        return (self.kind,)

    def task_function(self, positions: FloatArray, fleet: FleetState) -> TaskFunction:
        """The task function of every vessel and instance, in NumPy (optional).

        Written from the behaviour's equations (not from its kernel), it is
        what :func:`musv.testing.check_task` checks the behaviour against. The
        behaviour's gain law (:attr:`gain_law`) applies to the error norm
        ``|sigma_d - sigma|`` of each instance, as in the compiled code.

        Args:
            positions: (N, 2) [m] the point at which each vessel's task is
                evaluated (``fleet.positions`` for the task now; other points
                for finite differences).
            fleet: the fleet's state at the start of the step: what the task
                refers to and holds while a vessel acts (the other vessels'
                positions and velocities, the formation centre, the time for
                moving obstacles).

        Returns:
            ``sigma``, ``J``, ``sigma_d`` and activity of the :attr:`n_instances`
            instances, in :meth:`labels` order.

        Raises:
            NotImplementedError: if the behaviour does not give its task function.
        """
        raise NotImplementedError(f"behaviour {self.kind!r} ({type(self).__qualname__}) gives no "
                                  "task_function")


def behaviour_of(data: Any) -> type[Task]:
    """The behaviour whose ``Data`` has the Numba type ``data``."""
    task = DATA_TYPES.get(getattr(data, "instance_class", type(None)))
    if task is None:
        raise TypeError(f"{data} is not the Data of a registered behaviour")
    return task


# The three calls the engine makes. In compiled code Numba resolves each by the
# type of ``data`` (the overloads below); run as Python (NUMBA_DISABLE_JIT=1,
# for debugging) they look the behaviour up by the class of ``data``.
def behaviour_level(data, dense, slot, block):
    """``level`` of the behaviour whose ``Data`` is ``data``."""
    return DATA_TYPES[type(data)].level(data, dense, slot, block)


def behaviour_prepare(data, b, world, memory_in, memory_out, out, slot):
    """``prepare`` of the behaviour whose ``Data`` is ``data``."""
    DATA_TYPES[type(data)].prepare(data, b, world, memory_in, memory_out, out, slot)


def behaviour_reach(data, b):
    """``reach`` of the behaviour whose ``Data`` is ``data``."""
    return DATA_TYPES[type(data)].reach(data, b)


@overload(behaviour_level, jit_options=NO_RUNTIME)
def _level(data, dense, slot, block):
    level = behaviour_of(data).level

    def impl(data, dense, slot, block):
        return level(data, dense, slot, block)
    return impl


@overload(behaviour_prepare, jit_options=NO_RUNTIME)
def _prepare(data, b, world, memory_in, memory_out, out, slot):
    prepare = behaviour_of(data).prepare

    def impl(data, b, world, memory_in, memory_out, out, slot):
        prepare(data, b, world, memory_in, memory_out, out, slot)
    return impl


@overload(behaviour_reach, jit_options=NO_RUNTIME)
def _reach(data, b):
    reach = behaviour_of(data).reach

    def impl(data, b):
        return reach(data, b)
    return impl
