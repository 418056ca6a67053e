"""The guidance law on its own: fleet state in, planned velocities out.

:class:`Guidance` is everything the NSB/ANSB guidance needs that does not change
during a mission (the ordered tasks per mission leg, the fusion, the bound).
Its :meth:`Guidance.step` is a pure function of the fleet's state and a
:class:`GuidanceMemory`, the only thing carried between calls (the onset
errors ``d - D_a0`` of eq. 13, the last heading command and the mission leg).
The simulator is one caller; a bridge to real boats is another.

One step, for all vessels at once, is one call of the engine
(:mod:`musv.engine`) on a batch of one fleet:

1. every task is evaluated (eq. 8) with its gain law;
2. the active instances are fused in priority order by null-space projection
   (eq. 4, :mod:`musv.nsb.fusion`);
3. under ANSB the fused speed is bounded by each vessel's ``v_max`` keeping
   priority (:mod:`musv.nsb.speed_bound`);
4. the expected heading (eq. 7) and speed are derived.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from musv.engine import Batch, Memory
from musv.engine.batch import FleetPlanner
from musv.fleet import FleetState
from musv.geometry import FloatArray
from musv.scenario.schema import GuidanceSpec, Scenario
from musv.tasks import TASK_TYPES, Task


@dataclass(frozen=True)
class GuidanceMemory:
    """What the guidance remembers between steps.

    Attributes:
        instance: (N, K) the instances acting on each vessel that a behaviour
            remembers, in its own slots (collision avoidance's: obstacle ``k``
            as ``k``, vessel ``j`` as ``M + j``; -1: an empty slot).
        onset: (N, K) their onset errors ``d - D_a0`` (eq. 13), taken when
            each became active.
        heading: (N,) [rad] last heading command, held when the planned speed vanishes.
        leg: the mission leg being sailed (0 first; the last leg is the target).
    """

    instance: np.ndarray
    onset: FloatArray
    heading: FloatArray
    leg: int = 0


@dataclass(frozen=True)
class GuidanceOutput:
    """One guidance step for N vessels and L stack levels.

    Attributes:
        velocity: (N, 2) [m/s] planned (fused, bounded) velocity.
        heading: (N,) [rad] expected heading, eq. 7.
        speed: (N,) [m/s] expected speed ``|velocity|``.
        unbounded_velocity: (N, 2) [m/s] the fused velocity before the speed bound.
        task_velocity: (N, L, 2) [m/s] each level's own velocity (eq. 8).
        contribution: (N, L, 2) [m/s] what each level adds to ``velocity``.
        active: (N, L) bool, which levels act.
        scale: (N, L) speed-bound factor applied to each contribution.
        labels: the L level names (``"avoid_obstacle_1"``, ``"target_reaching"``, ...).
        leg: the mission leg this plan was made for.
        left_out: (N,) avoidance instances each vessel had to leave out for want
            of slots (:mod:`musv.engine.plan`; 0 unless more than 16 obstacles
            or 16 vessels are inside its safe distances at once).
    """

    velocity: FloatArray
    heading: FloatArray
    speed: FloatArray
    unbounded_velocity: FloatArray
    task_velocity: FloatArray
    contribution: FloatArray
    active: np.ndarray
    scale: FloatArray
    labels: tuple[str, ...]
    leg: int = 0
    left_out: np.ndarray | None = None


def leg_tasks(scenario: Scenario) -> tuple[tuple[Task, ...], ...]:
    """Per mission leg, the behaviours named by ``scenario.guidance.priority``, highest first."""
    spec = scenario.guidance
    legs = []
    for k in range(scenario.n_legs):
        leg = scenario.leg_scenario(k)
        tasks = []
        for kind in spec.priority:
            task_type = TASK_TYPES[kind]
            params = spec.params.get(kind) or task_type.Params()
            tasks.append(task_type.from_scenario(leg, params))
        legs.append(tuple(tasks))
    return tuple(legs)


def arrival_radii(scenario: Scenario) -> FloatArray:
    """(L,) [m] each leg's arrival radius for the formation centre (0 for the last leg)."""
    return np.array([leg.arrival_radius for leg in scenario.legs] + [0.0])


@dataclass(frozen=True)
class Guidance:
    """NSB / ANSB guidance for one fleet.

    Attributes:
        leg_tasks: per mission leg, the behaviours, highest priority first
            (one entry for a mission without waypoints).
        v_max: (N,) [m/s] each vessel's maximum speed.
        spec: fusion settings (method, projection, bound).
        waypoints: (L, 2) [m] each leg's end (the last is the target).
        arrival_radii: (L,) [m] a leg is done when the formation centre is
            this close to its end (the last leg ends on arrival at the goals).
    """

    leg_tasks: tuple[tuple[Task, ...], ...]
    v_max: FloatArray
    spec: GuidanceSpec
    waypoints: FloatArray
    arrival_radii: FloatArray

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Guidance:
        """Build the task stack named by ``scenario.guidance.priority``, for every leg."""
        return cls(leg_tasks=leg_tasks(scenario), v_max=scenario.v_max(), spec=scenario.guidance,
                   waypoints=scenario.waypoints(), arrival_radii=arrival_radii(scenario))

    def __post_init__(self) -> None:
        """Pack each leg for the engine (a batch of one fleet) and give it a planner."""
        # The engine's packed form of each leg (a batch of one fleet), and its
        # planner, which keeps its buffers and compiled entry between calls.
        batches = tuple(
            Batch.pack([tasks], self.v_max, projection=self.spec.projection,
                       bounded=self.spec.bounded, hold_speed=self.spec.heading_hold_speed)
            for tasks in self.leg_tasks)
        object.__setattr__(self, "_batches", batches)
        object.__setattr__(self, "_planners", tuple(FleetPlanner(b) for b in batches))
        n = len(self.v_max)
        object.__setattr__(self, "_no_levels", (np.zeros((n, 0, 2)), np.zeros((n, 0, 2)),
                                                np.zeros((n, 0), dtype=bool), np.zeros((n, 0))))
        # The shapes step() checks, and the last leg (a step on it has no leg to end).
        object.__setattr__(self, "_shapes", ((n, 2), (n, batches[0].slots), (n,)))
        object.__setattr__(self, "_last_leg", len(batches) - 1)

    @property
    def tasks(self) -> tuple[Task, ...]:
        """The behaviours of the first leg (every leg has the same kinds, in the same order)."""
        return self.leg_tasks[0]

    @property
    def labels(self) -> tuple[str, ...]:
        """Names of the stack levels, highest first."""
        return tuple(label for task in self.tasks for label in task.labels())

    def initial_memory(self, fleet: FleetState) -> GuidanceMemory:
        """Memory for the first step: nothing active yet, headings as the fleet's."""
        m = Memory.initial(self._batches[0], fleet.headings[None])
        return GuidanceMemory(instance=m.instance[0], onset=m.onset[0], heading=m.heading[0])

    def step(
        self, fleet: FleetState, memory: GuidanceMemory, *, levels: bool = False
    ) -> tuple[GuidanceOutput, GuidanceMemory]:
        """Plan every vessel's velocity for this instant.

        Args:
            fleet: positions (and headings, speeds) now.
            memory: from :meth:`initial_memory` or the previous step.
            levels: also return each stack level's velocity, contribution,
                activity and bound factor (for logs and plots; they take
                N x L entries, with L = 2 + M + N). Without them those four
                arrays have no level columns and ``labels`` is empty; the plan
                is the same.

        Returns:
            The plan, and the memory to pass to the next call. Both are the
            caller's to keep: no later call writes into them.

        Raises:
            ValueError: if the fleet's or the memory's shapes are not this guidance's.
        """
        positions = fleet.positions
        instance, onset, heading = memory.instance, memory.onset, memory.heading
        vector, slots, scalar = self._shapes
        if (positions.shape != vector or instance.shape != slots or onset.shape != slots
                or heading.shape != scalar):
            # The compiled code reads the memory's slots unchecked: refuse a memory not of this guidance.
            raise ValueError(f"this guidance is for {vector[0]} vessels with {slots[1]} memory slots each; "
                             f"got a fleet of positions {positions.shape} and a memory of instances "
                             f"{instance.shape}, onsets {onset.shape} and headings {heading.shape} "
                             "(start from initial_memory)")
        leg = memory.leg
        engine_memory = Memory(_as(heading[None], _FLOAT), _as(instance[None], _INT),
                               _as(onset[None], _FLOAT))
        out, new, diag = self._planners[leg](positions[None], fleet.headings[None], fleet.speeds[None],
                                              fleet.time, engine_memory, levels)
        if diag is not None:
            task_velocity, contribution, active, scale = diag.task[0], diag.contrib[0], diag.active[0], \
                diag.scale[0]
        else:
            task_velocity, contribution, active, scale = self._no_levels
        new_heading = new.heading[0]
        plan = _built(GuidanceOutput, {
            "velocity": out.velocity[0], "heading": new_heading, "speed": out.speed[0],
            "unbounded_velocity": out.unbounded[0], "task_velocity": task_velocity,
            "contribution": contribution, "active": active, "scale": scale,
            "labels": self.labels if levels else (), "leg": leg, "left_out": out.left_out[0]})
        if leg < self._last_leg:
            centre = positions.mean(axis=0)
            if np.linalg.norm(centre - self.waypoints[leg]) <= self.arrival_radii[leg]:
                leg += 1  # the next plan is for the next leg
        return plan, _built(GuidanceMemory, {"instance": new.instance[0], "onset": new.onset[0],
                                             "heading": new_heading, "leg": leg})


def _built(cls: type, fields: dict) -> Any:
    """A frozen dataclass of ``fields`` (all of them), built without its ``__init__``.

    ``Guidance.step`` is called from Python every control cycle, and a frozen
    dataclass's ``__init__`` sets each field through ``object.__setattr__``,
    microseconds for the eleven of :class:`GuidanceOutput`. Neither class has
    a ``__post_init__`` or defaults that this would skip.
    """
    obj: Any = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


_FLOAT, _INT = np.dtype(np.float64), np.dtype(np.int64)


def _as(values: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """``values`` as a C-contiguous array of ``dtype``, copied only if it must be.

    The engine's compiled entry takes one type for each argument.
    """
    if (type(values) is np.ndarray and (values.dtype is dtype or values.dtype == dtype)
            and values.flags.carray):
        return values
    return np.ascontiguousarray(values, dtype=dtype)
