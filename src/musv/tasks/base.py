"""The task abstraction shared by every behaviour (section III, eq. 8).

A behaviour is a *task*: a function ``sigma(p)`` of the vessel's position with
Jacobian ``J = d sigma / d p``, a desired value ``sigma_d`` and a gain law.
Its velocity is eq. 8,

.. math:: v = J^{+} \\lambda (\\sigma_d - \\sigma),

and, because ``sigma_dot = J v``, following ``v`` drives the task error to zero
at rate ``lambda``.

A task is evaluated for the whole fleet at once. It may have several
*instances* per vessel (collision avoidance has one per obstacle and one per
other vessel); each instance is a level of the priority stack of its own.
Arrays are shaped (N vessels, K instances, m task dimension[, 2]).

Adding a behaviour means writing one subclass of :class:`Task` in a module of
this package: it declares ``kind`` (the name used in a scenario's
``guidance.priority``), a frozen ``Params`` dataclass for its
``[guidance.<kind>]`` table, :meth:`Task.from_scenario`, and the three maths
methods. It is found by name; nothing else needs to change.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from musv.fleet import FleetState
from musv.geometry import FloatArray
from musv.nsb.pinv import pinv
from musv.tasks.gains import GainLaw

if TYPE_CHECKING:
    from musv.scenario.schema import Scenario

#: kind -> Task subclass, filled by ``Task.__init_subclass__``.
TASK_TYPES: dict[str, type[Task]] = {}


@dataclass(frozen=True)
class TaskEval:
    """One task evaluated for the fleet.

    Attributes:
        sigma: (N, K, m) task value.
        jacobian: (N, K, m, 2) ``d sigma / d p`` with respect to the vessel's
            own position; all zero where the instance is inactive.
        desired: (N, K, m) desired value ``sigma_d``.
        active: (N, K) whether the instance is in the stack this step.
        error: (N, K) error norm ``|sigma_d - sigma|``.
        gain: (N, K) [1/s] ``lambda``.
        velocity: (N, K, 2) [m/s] eq. 8; zero where inactive.
    """

    sigma: FloatArray
    jacobian: FloatArray
    desired: FloatArray
    active: np.ndarray
    error: FloatArray
    gain: FloatArray
    velocity: FloatArray


class Task(ABC):
    """A behaviour of the NSB stack (eq. 8). See the module docstring."""

    #: Name in scenario files (``guidance.priority``) and logs.
    kind: ClassVar[str]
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
        """K, the number of instances per vessel (levels this task occupies)."""
        return 1

    def labels(self) -> tuple[str, ...]:
        """A readable name for each instance, used in logs."""
        return (self.kind,)

    @abstractmethod
    def sigma(self, fleet: FleetState) -> FloatArray:
        """Task value, (N, K, m)."""

    @abstractmethod
    def jacobian(self, fleet: FleetState) -> FloatArray:
        """``d sigma / d p_i``, (N, K, m, 2)."""

    @abstractmethod
    def desired(self, fleet: FleetState) -> FloatArray:
        """Desired value ``sigma_d``, (N, K, m)."""

    def active(self, fleet: FleetState) -> np.ndarray:
        """Which instances act this step, (N, K) bool. Always, unless overridden."""
        return np.ones((fleet.n_vessels, self.n_instances), dtype=bool)

    def feedforward(self, fleet: FleetState) -> FloatArray | None:
        """Rate (N, K, m) by which the task must move to cancel its reference's own motion.

        ``None`` (the default) for tasks whose reference is fixed. For a moving
        reference ``sigma`` changes by itself at ``d sigma / dt``; adding its
        negative to the rate keeps ``sigma_dot = lambda (sigma_d - sigma)``.
        """
        return None

    def terms(self, fleet: FleetState) -> tuple[FloatArray, FloatArray, FloatArray, np.ndarray,
                                                 FloatArray | None]:
        """``(sigma, jacobian, desired, active, feedforward)`` in one call.

        The default calls the five methods; a task whose methods share costly
        geometry overrides this to compute it once.
        """
        return (self.sigma(fleet), self.jacobian(fleet), self.desired(fleet), self.active(fleet),
                self.feedforward(fleet))

    def evaluate(self, fleet: FleetState, onset_error: FloatArray, v_max: FloatArray) -> TaskEval:
        """Evaluate eq. 8 for every vessel and instance.

        Args:
            fleet: the fleet's state.
            onset_error: (N, K) error norm when each instance became active
                (NaN where it was not active), kept by the caller between steps.
            v_max: (N,) [m/s] maximum speed of each vessel.
        """
        sigma, jac, desired, active, ff = self.terms(fleet)
        jac = np.where(active[..., None, None], jac, 0.0)
        err_vec = desired - sigma
        error = np.sqrt(np.sum(err_vec * err_vec, axis=-1))
        vmax = np.asarray(v_max, dtype=float)[:, None]
        gain = self.gain_law(error, onset_error, vmax)
        rate = gain[..., None] * err_vec
        if ff is not None:
            rate = rate + ff
            if self.gain_law.bounds_speed:
                # Keep the adaptive law's promise |rate| <= v_max (eqs. 10, 13, 16).
                size = np.sqrt(np.sum(rate * rate, axis=-1))
                rate = rate * np.minimum(1.0, vmax / np.maximum(size, 1e-300))[..., None]
        # eq. 8: v = J^+ lambda (sigma_d - sigma)  (+ feed-forward of a moving reference)
        velocity = np.einsum("nkim,nkm->nki", pinv(jac), rate)
        velocity = np.where(active[..., None], velocity, 0.0)
        return TaskEval(sigma, jac, desired, active, error, gain, velocity)
