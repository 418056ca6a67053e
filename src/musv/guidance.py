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
4. with the safety filter on (``spec.safety_filter``, :mod:`musv.safety`), the
   plan is replaced by the velocity nearest it that keeps each vessel clear of
   the others, of the fixed circles and of the ships (moving circles, given
   way to starboard head-on and crossing) for the filter's horizons;
5. the expected heading (eq. 7) and speed are derived.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from musv.engine import Batch, Memory
from musv.engine.step import (
    PLAN_FIELDS,
    PLAN_HEADING,
    PLAN_SPEED,
    FleetPlanner,
    memory_fields,
    pack_memory,
    plan_field,
)
from musv.fleet import FleetState
from musv.geometry import FloatArray
from musv.safety import FilterParameters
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
            each became active; under set-based activation, the side each goes
            round on instead (+1 port, -1 starboard, :mod:`musv.tasks.avoidance`).
            (The barycentre on a path keeps its progress along the path [m] in
            its slot of the first vessel, instance 0.)
        heading: (N,) [rad] last heading command, held when the planned speed vanishes.
        leg: the mission leg being sailed (0 first; the last leg is the target).
        free: (N, 2) [m/s] what the last step asked of each vessel without its
            avoidance (the free plan, :mod:`musv.nsb.stack`), which a set-based
            avoidance tests before it lets go; NaN (the default) before a first step.

    A memory from :meth:`Guidance.step` holds its arrays packed in one
    (:func:`musv.engine.step.pack_memory`), which the next step reads as it
    is; each field is read out of it when first asked for. One built here is
    packed the first time a step reads it.
    """

    instance: np.ndarray
    onset: FloatArray
    heading: FloatArray
    leg: int = 0
    free: FloatArray | None = None

    def __post_init__(self) -> None:
        """Store arrays of the types the compiled step reads (int64 instances, float64 the rest).

        :meth:`Guidance.step` builds its memories with these types already and
        without this check.
        """
        object.__setattr__(self, "instance", np.asarray(self.instance, dtype=np.int64))
        object.__setattr__(self, "onset", np.asarray(self.onset, dtype=float))
        object.__setattr__(self, "heading", np.asarray(self.heading, dtype=float))
        free = np.full((self.heading.shape[0], 2), np.nan) if self.free is None else self.free
        object.__setattr__(self, "free", np.asarray(free, dtype=float))


class _Unpacked:
    """Fields of a step's result read out of the result's packed buffer when first asked for.

    :meth:`Guidance.step` leaves its plan and its memory each as one packed
    array (``_packed`` in the object's ``__dict__``, :mod:`musv.engine.step`)
    rather than nine copies of small arrays, each a quarter of a microsecond,
    every control cycle. A non-data descriptor: a field in the object's
    ``__dict__`` (an object built by its ``__init__``, or a field already read)
    is found before it, so only a packed result's first read of a field comes
    here, and the arrays it makes are kept for the next.
    """

    def __init__(self, read: Any) -> None:
        """``read(packed, name)`` makes a dict of fields, ``name``'s among them, of a packed buffer."""
        self._read = read
        self._name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        """Learn the field's name."""
        self._name = name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        """The field of ``obj``'s packed buffer, kept in its ``__dict__`` from now on."""
        if obj is None:
            return self
        fields = self._read(obj.__dict__["_packed"], self._name)
        obj.__dict__.update(fields)
        return fields[self._name]


class _PackedMemory:
    """A memory built field by field, packed for the compiled step the first time a step reads it."""

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        """``obj``'s fields packed (:func:`musv.engine.step.pack_memory`), kept in its ``__dict__``.

        Raises:
            ValueError: the memory's arrays do not fit together.
        """
        if obj is None:
            return self
        d = obj.__dict__
        packed = d["_packed"] = pack_memory(d["heading"], d["free"], d["instance"], d["onset"])
        return packed


def _install(cls: type, names: Any, read: Any) -> None:
    """An :class:`_Unpacked` of ``read`` for each field of ``names`` on ``cls``.

    Installed once the dataclass is made, so that dataclass does not take
    them for defaults (``setattr`` then calls no ``__set_name__``: done here).
    """
    for name in names:
        unpacked = _Unpacked(read)
        unpacked.__set_name__(cls, name)
        setattr(cls, name, unpacked)


_install(GuidanceMemory, ("instance", "onset", "heading", "free"), lambda packed, name: memory_fields(packed))
GuidanceMemory._packed = _PackedMemory()  # not a field: dataclass never sees it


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
            act at once, or more than 16 vessels it avoids are within its safe
            distance, plus the release margin under the set-based activation:
            the lowest-numbered 16 are the ones considered).
        filter_status: (N,) int8, what the safety filter did to each vessel's
            plan (:class:`musv.safety.Status`: 0 FEASIBLE, the least change that
            keeps it safe; 1 INFEASIBLE_SAFEST, no safe velocity, the safest
            one taken; 2 PASSED, not filtered, as with the filter off).

    From :meth:`Guidance.step` without ``levels``, the arrays but ``heading``
    and ``speed`` are read out of one packed array when first asked for
    (:func:`musv.engine.step.plan_field`), and kept.

    There is no per-vessel "arrived" flag, on purpose. Arrival is judged against
    ``scenario.simulation.arrival_tolerance``, a setting of the run rather than
    of the guidance, and a vessel that has arrived stays arrived. The guidance
    would need a history to keep that flag, and ``step`` would need NumPy work
    on every call to compute it. The loop that sails the plan judges arrival,
    as the simulator and the live bridge do::

        goals, tolerance = scenario.goals(), scenario.simulation.arrival_tolerance
        on_final_leg = out.leg == scenario.n_legs - 1
        arrived |= on_final_leg & (np.linalg.norm(fleet.positions - goals, axis=1) <= tolerance)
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
    filter_status: np.ndarray | None = None


def _no_levels(packed: np.ndarray, name: str) -> dict[str, np.ndarray]:
    """A packed plan's level records: none (``step`` without ``levels``), shaped for its N vessels."""
    n = plan_field(packed, "speed").shape[0]
    return {"task_velocity": np.zeros((n, 0, 2)), "contribution": np.zeros((n, 0, 2)),
            "active": np.zeros((n, 0), dtype=bool), "scale": np.zeros((n, 0))}


_install(GuidanceOutput, PLAN_FIELDS, lambda packed, name: {name: plan_field(packed, name)})
_install(GuidanceOutput, ("task_velocity", "contribution", "active", "scale"), _no_levels)


def leg_tasks(scenario: Scenario) -> tuple[tuple[Task, ...], ...]:
    """Per mission leg, the behaviours of ``scenario.guidance.stack``, highest first.

    That is the priority as written, read under its task set.
    """
    spec = scenario.guidance
    legs = []
    for k in range(scenario.n_legs):
        leg = scenario.leg_scenario(k)
        tasks = []
        for kind in spec.stack:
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
        plan_step: [s] how long each plan is held, the safety filter's step
            ``dt`` (``spec.safety_filter``); :meth:`from_scenario` takes the
            scenario's ``dt x guidance_every``.
    """

    leg_tasks: tuple[tuple[Task, ...], ...]
    v_max: FloatArray
    spec: GuidanceSpec
    waypoints: FloatArray
    arrival_radii: FloatArray
    plan_step: float = 0.1

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Guidance:
        """Build the task stack named by ``scenario.guidance.priority``, for every leg."""
        sim = scenario.simulation
        return cls(leg_tasks=leg_tasks(scenario), v_max=scenario.v_max(), spec=scenario.guidance,
                   waypoints=scenario.waypoints(), arrival_radii=arrival_radii(scenario),
                   plan_step=float(sim.dt * sim.guidance_every))

    @property
    def filter_parameters(self) -> FilterParameters | None:
        """The safety filter's parameters (:mod:`musv.safety`), None when it is off."""
        return filter_parameters(self.spec, self.plan_step)

    def __post_init__(self) -> None:
        """Pack each leg for the engine (a batch of one fleet) and give it a planner."""
        # The engine's packed form of each leg (a batch of one fleet), and its
        # planner, which keeps its buffers and compiled entry between calls.
        batches = tuple(
            Batch.pack([tasks], self.v_max, projection=self.spec.projection,
                       bounded=self.spec.bounded, hold_speed=self.spec.heading_hold_speed,
                       safety=self.filter_parameters)
            for tasks in self.leg_tasks)
        object.__setattr__(self, "_batches", batches)
        object.__setattr__(self, "_planners", tuple(FleetPlanner(b) for b in batches))
        n = len(self.v_max)
        # The shapes step() checks, and the last leg (a step on it has no leg to end).
        object.__setattr__(self, "_shapes",
                           ((n, 2), self._planners[0].memory_shape, (n, batches[0].slots), (n,)))
        object.__setattr__(self, "_last_leg", len(batches) - 1)
        object.__setattr__(self, "_command_slices", (slice(PLAN_HEADING * n, (PLAN_HEADING + 1) * n),
                                                     slice(PLAN_SPEED * n, (PLAN_SPEED + 1) * n)))

    @property
    def tasks(self) -> tuple[Task, ...]:
        """The behaviours of the first leg (every leg has the same kinds, in the same order)."""
        return self.leg_tasks[0]

    @property
    def labels(self) -> tuple[str, ...]:
        """Names of the stack levels, highest first."""
        return tuple(label for task in self.tasks for label in task.labels())

    def initial_memory(self, fleet: FleetState) -> GuidanceMemory:
        """Memory for the first step: nothing active yet, headings as the fleet's.

        Raises:
            ValueError: if the fleet is not of this guidance's vessels.
        """
        problem = _state_problem(fleet, len(self.v_max))
        if problem is not None:
            raise ValueError(problem)
        m = Memory.initial(self._batches[0], fleet.headings[None])
        return GuidanceMemory(instance=m.instance[0], onset=m.onset[0], heading=m.heading[0], free=m.free[0])

    def move_circle(self, q: int, centre: tuple[float, float], velocity: tuple[float, float], *,
                    radius: float, safe_distance: float, time: float) -> None:
        """Obstacle ``q``, a circle, is at ``centre`` at ``time`` and moves on at ``velocity``.

        For what is sensed as a session goes, a ship heard on AIS above all:
        the stack keeps its levels and the memory its instances (no new
        guidance, no fresh start), and every later :meth:`step`, on every
        leg, plans with the circle where this report puts it, of this size,
        for collision avoidance and the safety filter alike.

        Args:
            q: the obstacle's index in the collision avoidance's obstacles
                (the scenario's ``[[obstacles]]`` and ships, in order).
            centre: ``(x, y)`` [m] at ``time``.
            velocity: ``(vx, vy)`` [m/s] from then on.
            radius: [m] the circle (a ship's hull circle).
            safe_distance: [m] its safe distance: radius plus influence radius
                (a ship's safe domain).
            time: [s] on the clock of :attr:`FleetState.time`.

        Raises:
            ValueError: if obstacle ``q`` is not a circle of constant velocity
                (a fixed one included) of this guidance, or the sizes are not
                ``0 < radius <= safe_distance``.
        """
        if not 0.0 < radius <= safe_distance:
            raise ValueError(f"expected 0 < radius <= safe_distance, got {radius} and {safe_distance}")
        for planner in self._planners:
            planner.place_circle(q, centre, velocity, radius, safe_distance, time)

    def _shape_problem(self, fleet: FleetState, memory: GuidanceMemory) -> str:
        """What :meth:`step` says when ``fleet`` or ``memory`` is not of this guidance's shapes."""
        slots = self._shapes[2]  # (N, K)
        n = slots[0]
        problem = _state_problem(fleet, n)
        if problem is not None:
            return problem
        free = memory.free.shape  # type: ignore[union-attr] # set by __post_init__
        shapes = memory.instance.shape, memory.onset.shape, memory.heading.shape
        return (f"the memory is shaped for another fleet or stack (instances {shapes[0]}, onsets "
                f"{shapes[1]}, headings {shapes[2]}, free plans {free}); this guidance's is {slots}, "
                f"{slots}, {(n,)} and {(n, 2)} for {n} vessels with {slots[1]} slots each: start from "
                "this guidance's initial_memory")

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
            ValueError: if the fleet's or the memory's shapes are not this
                guidance's; the message says which and what was expected
                ("the fleet state has 4 vessels; this guidance was built for 3").

        Warns:
            MusvWarning: if a vessel's position is not finite (NaN or
                infinite), naming the vessel. The plan is made all the same
                and, the formation's centre being NaN, every vessel's planned
                velocity is NaN: the caller should hold its last commands or
                leave the vessel out (a new guidance for the fleet without it).
        """
        positions = fleet.positions
        vector, packed_shape, slots, scalar = self._shapes
        leg = memory.leg
        # The compiled code reads the arrays unchecked (a wrong shape would read out of
        # bounds): refuse them, saying which is wrong. A FleetState's headings and speeds
        # are float64 arrays, one per row of its positions (its constructor converts and
        # checks), so the fleet's check is one comparison of a tuple at hand.
        if levels:
            heading, instance, onset, free = memory.heading, memory.instance, memory.onset, memory.free
            if (positions.shape != vector or instance.shape != slots or onset.shape != slots
                    or heading.shape != scalar or free.shape != vector):  # type: ignore[union-attr]
                raise ValueError(self._shape_problem(fleet, memory))
            (velocity, new_heading, speed, unbounded, left_out, new_instance, new_onset, new_free, status), \
                (task_velocity, contribution, active, scale) = self._planners[leg].with_levels(
                    positions, fleet.headings, fleet.speeds, float(fleet.time), heading, instance, onset,
                    free)
            plan = _built(GuidanceOutput, {
                "velocity": velocity, "heading": new_heading, "speed": speed, "unbounded_velocity": unbounded,
                "task_velocity": task_velocity, "contribution": contribution, "active": active,
                "scale": scale, "labels": self.labels, "leg": leg, "left_out": left_out,
                "filter_status": status})
            fields = {"instance": new_instance, "onset": new_onset, "heading": new_heading, "free": new_free}
        else:
            try:
                kept = memory._packed  # a C-contiguous float64 array of its own
            except ValueError:  # a memory of arrays that do not fit together
                raise ValueError(self._shape_problem(fleet, memory)) from None
            if positions.shape != vector or kept.shape != packed_shape:  # (N, 3 + 2K): N and K
                raise ValueError(self._shape_problem(fleet, memory))
            packed_plan, new_kept = self._planners[leg](positions, fleet.headings, fleet.speeds,
                                                        float(fleet.time), kept)
            # The other arrays are read out of the two packed buffers when first asked
            # for (GuidanceOutput, GuidanceMemory): two copies a step, not nine; the
            # level records, which have no levels here, are made only if asked for.
            heading, speed = self._command_slices  # the commands, which every loop reads, as views
            plan = _built(GuidanceOutput, {
                "_packed": packed_plan, "heading": packed_plan[heading], "speed": packed_plan[speed],
                "labels": (), "leg": leg})
            fields = {"_packed": new_kept}
        if leg < self._last_leg:
            centre = positions.mean(axis=0)
            if np.linalg.norm(centre - self.waypoints[leg]) <= self.arrival_radii[leg]:
                leg += 1  # the next plan is for the next leg
        fields["leg"] = leg
        return plan, _built(GuidanceMemory, fields)


def filter_parameters(spec: GuidanceSpec, plan_step: float) -> FilterParameters | None:
    """``spec.safety_filter`` as :class:`musv.safety.FilterParameters` for plans held ``plan_step`` [s].

    None when the filter is off, or is one of the comparison methods
    (``method = "pyrvo"`` or ``"cbf-qp"``), which the engine does not run:
    :func:`musv.simulate.simulate` runs them after the guidance
    (:mod:`musv.safety.baselines`). The engine takes each pair's neighbour
    range itself (``separation + tau (v_max_i + v_max_j)``):
    ``neighbour_range`` is not used.
    """
    f = spec.safety_filter
    if not f.enabled or f.kind != "musv":
        return None
    return FilterParameters(separation=f.separation, dt=plan_step, tau=f.horizon,
                            tau_obstacle=f.obstacle_horizon, tau_ship=f.ship_horizon, colregs=f.colregs,
                            max_neighbours=f.max_neighbours,
                            obstacle_margin=f.obstacle_margin)


def _state_problem(fleet: FleetState, n: int) -> str | None:
    """What is wrong with ``fleet`` for a guidance of ``n`` vessels, or ``None``."""
    got = fleet.positions.shape
    if got != (n, 2):
        return (f"the fleet state has {got[0]} vessels; this guidance was built for {n}"
                if len(got) == 2 and got[1] == 2 else
                f"the fleet state's positions are shaped {got}; this guidance was built for ({n}, 2)")
    for name in ("headings", "speeds"):
        shape = getattr(fleet, name).shape
        if shape != (n,):
            return (f"the fleet state's {name} are shaped {shape}; this guidance was built for "
                    f"{n} vessels: ({n},)")
    return None


def _built(cls: type, fields: dict) -> Any:
    """A frozen dataclass of ``fields`` (all of them), built without its ``__init__``.

    ``Guidance.step`` is called from Python every control cycle, and a frozen
    dataclass's ``__init__`` sets each field through ``object.__setattr__``,
    microseconds for the twelve of :class:`GuidanceOutput`. The arrays given
    are of the types :class:`GuidanceMemory`'s ``__post_init__`` (the one
    step that this skips) would make them.
    """
    obj: Any = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj

