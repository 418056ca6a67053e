"""The engine's Python face: a batch of fleets packed into arrays, planned in one call.

:class:`Batch` is what does not change during a mission leg, for B fleets of
N vessels that share one priority stack (the same behaviours in the same
order): each fleet's goals, slot offsets, gains, obstacles, safe distances and
limits. :func:`plan` runs :func:`musv.engine.plan.plan_batch` on the fleets'
states and returns the plan and the memory for the next step.

:class:`musv.guidance.Guidance` is a batch of one; Monte-Carlo studies and the
benchmark pack thousands.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np

from musv.engine.addresses import address_table
from musv.engine.neighbours import FRAME_SIZE, table_size
from musv.engine.plan import (
    BOUNDED,
    BY_ADDRESS,
    COMPENSATE,
    MAX_NEIGHBOURS,
    MAX_OBSTACLES,
    N_OPTIONS,
    PROJECTION,
    RULE,
    plan_batch,
    plan_batch_by_address,
    plan_batch_serial,
)
from musv.geometry import FloatArray
from musv.nsb.fusion import PROJECTIONS
from musv.obstacles import Obstacle, pack_obstacles
from musv.tasks.avoidance import CollisionAvoidance
from musv.tasks.base import Task
from musv.tasks.formation import CooperativeFormation
from musv.tasks.target import TargetReaching

#: Batches of fewer vessels (fleets x vessels) than this are planned on one thread.
PARALLEL_ABOVE = 2048
#: The planner's first arguments, which change from call to call: the state and the obstacles.
N_VARYING = 8
# Where, in the planner's arguments (Workspace.arguments), the by-address
# entry finds the arrays of its table and its own arguments but the table.
_PARAMETERS = tuple(inspect.signature(plan_batch_serial.py_func).parameters)
_BY_ADDRESS_AT = tuple(_PARAMETERS.index(name) for name, _, _ in BY_ADDRESS)
_PASSED_AT = tuple(_PARAMETERS.index(name)
                   for name in tuple(inspect.signature(plan_batch_by_address.py_func).parameters)[:-1])
#: Vessel-avoidance instances a vessel carries at once, by default (see :mod:`musv.engine.plan`).
MAX_NEIGHBOURS_DEFAULT = 16
#: Obstacle-avoidance instances a vessel carries at once, by default; also how
#: many candidate obstacles the grid lists per vessel before it checks them all.
MAX_OBSTACLES_DEFAULT = 16


@dataclass(frozen=True)
class Batch:
    """B fleets of N vessels under one priority stack, packed for the engine.

    Attributes:
        tasks: per fleet, its behaviours, highest priority first.
        stack: (T,) the behaviours' engine codes.
        gains: (B, T, 2) each behaviour's gain law ``(code, parameter)``.
        goals: (B, N, 2) [m] target-reaching goals (zero without the behaviour).
        offsets: (B, N, 2) [m] formation slot offsets (zero without it).
        v_max: (B, N) [m/s].
        obstacles: per fleet, its M obstacles.
        vessel_safe: (B,) [m] inter-vessel safe distance (0 without avoidance).
        options: (6,) int: inter-vessel rule, compensation, projection, bounded, max
            neighbours, max obstacles (:mod:`musv.engine.plan`).
        hold_speed: [m/s] plans slower than this hold the last heading (eq. 7).
        labels: names of the dense levels (one per possible instance).
    """

    tasks: tuple[tuple[Task, ...], ...]
    stack: np.ndarray
    gains: FloatArray
    goals: FloatArray
    offsets: FloatArray
    v_max: FloatArray
    obstacles: tuple[tuple[Obstacle, ...], ...]
    vessel_safe: FloatArray
    options: np.ndarray
    hold_speed: float
    labels: tuple[str, ...]

    @classmethod
    def pack(cls, tasks: Sequence[Sequence[Task]], v_max: FloatArray, *, projection: str = "successive",
             bounded: bool = True, hold_speed: float = 1e-3,
             max_neighbours: int = MAX_NEIGHBOURS_DEFAULT,
             max_obstacles: int = MAX_OBSTACLES_DEFAULT) -> Batch:
        """Pack B fleets' task stacks.

        Args:
            tasks: per fleet, its behaviours highest first; every fleet has the
                same kinds in the same order, the same number of vessels and
                obstacles, and its polygons the same numbers of vertices.
            v_max: (B, N) [m/s], or (N,) shared.
            projection: one of :data:`musv.nsb.fusion.PROJECTIONS`.
            bounded: enforce the ANSB speed bound.
            hold_speed: [m/s] see :attr:`hold_speed`.
            max_neighbours: vessel-avoidance instances per vessel at once.
            max_obstacles: obstacle-avoidance instances per vessel at once.
        """
        tasks = tuple(tuple(t) for t in tasks)
        if not tasks or not tasks[0]:
            raise ValueError("a batch needs at least one fleet with at least one behaviour")
        kinds = tuple(t.kind for t in tasks[0])
        if any(tuple(t.kind for t in fleet) != kinds for fleet in tasks):
            raise ValueError(f"every fleet of a batch must have the stack {kinds}")
        if projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
        if max_neighbours < 1 or max_obstacles < 1:
            raise ValueError(f"max_neighbours and max_obstacles must be at least 1, got "
                             f"{max_neighbours} and {max_obstacles}")
        n_batch = len(tasks)
        vm = np.asarray(v_max, dtype=float)
        n = vm.shape[-1]
        # A copy of its own, writeable like the batch's other arrays, so that
        # every batch gives the planner one type for it (and it can go by address).
        vm = np.array(np.broadcast_to(vm, (n_batch, n)), dtype=float)
        goals = np.zeros((n_batch, n, 2))
        offsets = np.zeros((n_batch, n, 2))
        gains = np.zeros((n_batch, len(kinds), 2))
        vessel_safe = np.zeros(n_batch)
        obstacles: list[tuple[Obstacle, ...]] = [() for _ in range(n_batch)]
        options = np.zeros(N_OPTIONS, dtype=np.int64)
        options[PROJECTION] = PROJECTIONS.index(projection)
        options[BOUNDED] = int(bounded)
        options[MAX_NEIGHBOURS] = max_neighbours
        options[MAX_OBSTACLES] = max_obstacles
        rules = set()  # the batch holds one inter-vessel rule and motion compensation
        for b, fleet in enumerate(tasks):
            for t, task in enumerate(fleet):
                gains[b, t] = (task.gain_law.code, task.gain_law.parameter)
                if isinstance(task, TargetReaching):
                    goals[b] = task.goals
                elif isinstance(task, CooperativeFormation):
                    offsets[b] = task.offsets
                elif isinstance(task, CollisionAvoidance):
                    if task.n_vessels != n:
                        raise ValueError(f"fleet {b}: avoidance is set for {task.n_vessels} "
                                         f"vessels, the fleet has {n}")
                    vessel_safe[b] = task.vessel_safe_distance
                    obstacles[b] = task.obstacles
                    options[RULE] = task.rule_code
                    options[COMPENSATE] = int(task.compensate_vessel_motion)
                    rules.add((task.rule, task.compensate_vessel_motion))
        if len(rules) > 1:
            raise ValueError("every fleet of a batch must have the same inter-vessel rule and motion "
                             f"compensation, got {sorted(rules)}")
        shapes = [tuple((o.shape, len(o.vertices)) for o in obs) for obs in obstacles]
        if any(s != shapes[0] for s in shapes):
            raise ValueError("every fleet of a batch must have obstacles of the same shapes")
        return cls(tasks=tasks, stack=np.array([t.code for t in tasks[0]], dtype=np.int64),
                   gains=gains, goals=goals, offsets=offsets, v_max=vm,
                   obstacles=tuple(obstacles), vessel_safe=vessel_safe, options=options,
                   hold_speed=float(hold_speed),
                   labels=tuple(label for task in tasks[0] for label in task.labels()))

    @property
    def n_batch(self) -> int:
        """B, the number of fleets."""
        return self.goals.shape[0]

    @property
    def n_vessels(self) -> int:
        """N, vessels per fleet."""
        return self.goals.shape[1]

    @property
    def n_obstacles(self) -> int:
        """M, obstacles per fleet."""
        return len(self.obstacles[0])

    @property
    def max_neighbours(self) -> int:
        """K, vessel-avoidance instances a vessel carries at once."""
        return int(self.options[MAX_NEIGHBOURS])

    @property
    def max_obstacles(self) -> int:
        """Obstacle-avoidance instances a vessel carries at once."""
        return int(self.options[MAX_OBSTACLES])

    @property
    def slots(self) -> int:
        """Avoidance instances a vessel carries at once: obstacles, then vessels."""
        return self.max_obstacles + self.max_neighbours

    @functools.cached_property
    def max_levels(self) -> int:
        """The most levels one vessel's stack can hold (at least 1)."""
        avoid = min(self.max_obstacles, self.n_obstacles) + min(self.max_neighbours, self.n_vessels)
        return max(1, sum(avoid if isinstance(t, CollisionAvoidance) else 1 for t in self.tasks[0]))

    def obstacles_at(self, t: float | FloatArray) -> tuple[np.ndarray, ...]:
        """``(shapes, circles, velocities, poly, index)`` of every fleet at time ``t`` (see
        :func:`musv.obstacles.pack_obstacles`), stacked over the batch."""
        times = np.broadcast_to(np.asarray(t, dtype=float), (self.n_batch,))
        packed = [pack_obstacles(obs, float(tb)) for obs, tb in zip(self.obstacles, times, strict=True)]
        shapes, index = packed[0][0], packed[0][4]
        return (shapes, np.stack([p[1] for p in packed]), np.stack([p[2] for p in packed]),
                np.stack([p[3] for p in packed]), index)


@dataclass(frozen=True)
class Memory:
    """What the engine carries between steps, for B fleets of N vessels.

    Attributes:
        instance: (B, N, K) the avoidance instances acting on each vessel, in
            stack order: obstacle ``k`` as ``k``, vessel ``j`` as ``M + j``.
        onset: (B, N, K) their onset errors ``d - D_a0`` (eq. 13).
        count: (B, N) how many slots are in use; the slots beyond hold nothing
            meaningful (the engine does not clear them, to keep the step cheap).
        heading: (B, N) [rad] last heading command.
    """

    instance: np.ndarray
    onset: FloatArray
    count: np.ndarray
    heading: FloatArray

    @classmethod
    def initial(cls, batch: Batch, headings: FloatArray) -> Memory:
        """Nothing active yet; headings as the fleets' own (B, N)."""
        b, n, k = batch.n_batch, batch.n_vessels, batch.slots
        return cls(instance=np.full((b, n, k), -1, dtype=np.int64), onset=np.full((b, n, k), np.nan),
                   count=np.zeros((b, n), dtype=np.int64),
                   heading=np.array(np.broadcast_to(headings, (b, n)), dtype=float))

    def tidy(self) -> Memory:
        """A copy with the unused slots cleared (-1, NaN): for reading and comparing."""
        used = np.arange(self.instance.shape[-1]) < self.count[..., None]
        return Memory(instance=np.where(used, self.instance, -1), onset=np.where(used, self.onset, np.nan),
                      count=self.count.copy(), heading=self.heading.copy())


@dataclass(frozen=True)
class Plan:
    """One step's plan for B fleets of N vessels (L dense levels when diagnostics were asked).

    Attributes:
        velocity: (B, N, 2) [m/s] planned (fused, bounded) velocity.
        heading: (B, N) [rad] expected heading, eq. 7.
        speed: (B, N) [m/s] ``|velocity|``.
        unbounded_velocity: (B, N, 2) [m/s] before the speed bound.
        left_out: (B, N) vessel-avoidance instances left out for want of slots.
        task_velocity, contribution: (B, N, L, 2) [m/s] each level's own
            velocity and what it adds (None without diagnostics).
        active, scale: (B, N, L) which levels act and their bound factor.
    """

    velocity: FloatArray
    heading: FloatArray
    speed: FloatArray
    unbounded_velocity: FloatArray
    left_out: np.ndarray
    task_velocity: FloatArray | None = None
    contribution: FloatArray | None = None
    active: np.ndarray | None = None
    scale: FloatArray | None = None


class Workspace:
    """Arrays :func:`plan` may reuse from call to call, for one batch.

    Without one, every call allocates its outputs, its memory and its grid
    afresh, which for a large fleet costs more than the planning itself
    (fresh pages are zeroed by the kernel on first touch). With one, the plan
    returned is overwritten by the next call and the memory by the call after
    it (two memories alternate), so a caller keeps only what it copies.
    """

    def __init__(self, batch: Batch) -> None:
        b, n = batch.n_batch, batch.n_vessels
        size = table_size(n)
        self.start = np.zeros((b, size + 1), dtype=np.uint32)
        self.order = np.zeros((b, n if size > 1 else 0), dtype=np.uint32)
        self.frame = np.zeros((b, FRAME_SIZE))
        self.cand = np.zeros((b, n if size > 1 else 0, batch.max_obstacles), dtype=np.int32)
        self.n_cand = np.zeros((b, n), dtype=np.int32)
        self.centre = np.zeros((b, 2))
        self.velocity, self.unbounded = np.zeros((b, n, 2)), np.zeros((b, n, 2))
        self.speed, self.left_out = np.zeros((b, n)), np.zeros((b, n), dtype=np.int64)
        # Zero-level diagnostics: what the planner gets when none are asked for.
        self.no_diagnostics = (np.empty((b, n, 0, 2)), np.empty((b, n, 0, 2)),
                               np.empty((b, n, 0), dtype=np.bool_), np.empty((b, n, 0)))
        self.memories = tuple(Memory.initial(batch, np.zeros((b, n))) for _ in range(2))
        self.shapes = ((b, n, 2), (b, n))
        self._kept: list[_Kept | None] = [None, None]
        self._not_by_address: Batch | None = None  # a batch whose arrays (or memories') were refused

    def next_memory(self, memory: Memory) -> Memory:
        """The buffer to write the next memory to: the one ``memory`` is not."""
        first = self.memories[0]
        return self.memories[1] if memory.instance is first.instance else first

    def arguments(self, batch: Batch, memory: Memory, new: Memory,
                  diagnostics: tuple[np.ndarray, ...] | None = None) -> list:
        """The planner's arguments, as a list whose first :data:`N_VARYING` entries
        (the fleets' state and the obstacles) the caller fills in: then the
        batch's constants, the memories in and out, these buffers, the
        diagnostics' and the levels; the thread count last, also the caller's."""
        return [None] * N_VARYING + [
            batch.v_max, batch.goals, batch.offsets, batch.stack, batch.gains, batch.vessel_safe,
            batch.options, batch.hold_speed, memory.heading, memory.instance, memory.onset, memory.count,
            new.instance, new.onset, new.count, self.start, self.order, self.frame, self.cand,
            self.n_cand, self.centre, self.velocity, new.heading, self.speed, self.unbounded,
            self.left_out, *(diagnostics or self.no_diagnostics), batch.max_levels, 1]

    def kept(self, batch: Batch, memory: Memory) -> _Kept | None:
        """What :func:`plan` keeps for a one-thread call of ``batch`` without diagnostics
        that reads ``memory``, one of :attr:`memories` (None for any other memory, or if
        an array of the batch or of the memories cannot be passed by address: then
        every call of ``batch`` goes through Numba's dispatcher).

        A small fleet's step costs a few microseconds, and gathering 30
        attributes or building a dataclass a measurable part of one.
        """
        if memory.instance is self.memories[0].instance:
            i = 0
        elif memory.instance is self.memories[1].instance:
            i = 1
        else:
            return None
        kept = self._kept[i]
        if kept is not None and kept.batch is batch:
            return kept
        if batch is self._not_by_address:
            return None
        new = self.memories[1 - i]
        full = self.arguments(batch, memory, new)
        try:
            table = address_table([full[k] for k in _BY_ADDRESS_AT], BY_ADDRESS)
        except TypeError:  # a batch or memory built by hand with other dtypes
            table = None
        if table is None:
            self._not_by_address = batch
            return None
        kept = self._kept[i] = _Kept(
            batch, new, full, [*(full[k] for k in _PASSED_AT), table],
            Plan(self.velocity, new.heading, self.speed, self.unbounded, self.left_out))
        return kept

    def __getstate__(self) -> dict:
        """What a copy or a pickle keeps: everything but the calls' records, whose
        tables hold this workspace's own addresses (a copy would write here)."""
        state = dict(self.__dict__)
        state["_kept"], state["_not_by_address"] = [None, None], None
        return state


class _Kept:
    """A :class:`Workspace`'s record of the calls that read one of its memories.

    ``args`` are the arguments of the planner's by-address entry
    (:func:`musv.engine.plan.plan_batch_by_address`): of the ~30 arrays that
    stay put from call to call, its table holds the addresses, so that Numba
    converts one array for them instead of each (:mod:`musv.engine.addresses`);
    ``arrays`` are the planner's whole argument list, kept to keep those arrays
    alive as long as the table. ``entry`` is that entry's compiled code once
    Numba's dispatcher has checked the arguments' types, and ``obstacles``
    the caller's obstacles tuple at that check (None: packed by the batch).
    The dispatcher works out every argument's type on every call, a
    measurable part of a small fleet's step; of ``args`` only the state and
    the obstacles change, :func:`plan` gives the state one type, and the batch
    packs its obstacles with one type, so later calls go straight to
    ``entry`` unless the obstacles come from elsewhere than at the check.
    """

    __slots__ = ("batch", "new", "arrays", "args", "plan", "entry", "obstacles")

    def __init__(self, batch: Batch, new: Memory, arrays: list, args: list, plan: Plan) -> None:
        self.batch, self.new, self.arrays, self.args, self.plan = batch, new, arrays, args, plan
        self.entry: Callable[..., None] | None = None
        self.obstacles: tuple[np.ndarray, ...] | None = None


def plan(batch: Batch, positions: FloatArray, headings: FloatArray, speeds: FloatArray,
         time: float | FloatArray, memory: Memory, *, diagnostics: bool = False,
         obstacles: tuple[np.ndarray, ...] | None = None,
         workspace: Workspace | None = None) -> tuple[Plan, Memory]:
    """Plan every vessel of every fleet for this instant.

    Args:
        batch: the fleets' stacks.
        positions: (B, N, 2) [m]; headings, speeds: (B, N) [rad, m/s] (the
            speeds and headings feed the moving-vessel compensation).
        time: [s], one for all or (B,) (moving obstacles).
        memory: from :meth:`Memory.initial` or the previous step.
        diagnostics: also return every dense level's velocity, contribution,
            activity and bound factor (memory O(N L); for logs of small fleets).
        obstacles: the fleets' obstacles already packed for ``time``
            (:meth:`Batch.obstacles_at`), to skip packing them again.
        workspace: arrays to reuse (see :class:`Workspace`); None allocates.

    Returns:
        The plan and the memory for the next step.
    """
    ws = workspace or Workspace(batch)
    vector_shape, scalar_shape = ws.shapes
    b, n = scalar_shape
    serial = b * n <= PARALLEL_ABOVE
    kept = ws.kept(batch, memory) if serial and not diagnostics else None
    if kept is not None:
        new, args = kept.new, kept.args
    else:
        new = ws.next_memory(memory)
        if diagnostics:
            n_dense = len(batch.labels)
            d_task, d_contrib = np.empty((b, n, n_dense, 2)), np.empty((b, n, n_dense, 2))
            d_active, d_scale = np.empty((b, n, n_dense), dtype=np.bool_), np.empty((b, n, n_dense))
            args = ws.arguments(batch, memory, new, (d_task, d_contrib, d_active, d_scale))
        else:
            args = ws.arguments(batch, memory, new)
    args[0], args[1], args[2] = _state(positions, headings, speeds, vector_shape, scalar_shape)
    args[3], args[4], args[5], args[6], args[7] = obstacles or batch.obstacles_at(time)
    if kept is not None:
        if kept.entry is not None and obstacles is kept.obstacles:
            kept.entry(*args)
        else:
            plan_batch_by_address(*args)  # checks the types; compiles, or loads from the cache, once
            signature = tuple(plan_batch_by_address.typeof_pyval(a) for a in args)
            kept.entry, kept.obstacles = plan_batch_by_address.get_overload(signature), obstacles
        return kept.plan, new
    if serial:
        plan_batch_serial(*args)
    else:
        args[-1] = 8 * numba.get_num_threads()
        plan_batch(*args)
    if diagnostics:
        return Plan(ws.velocity, new.heading, ws.speed, ws.unbounded, ws.left_out, d_task, d_contrib,
                    d_active, d_scale), new
    return Plan(ws.velocity, new.heading, ws.speed, ws.unbounded, ws.left_out), new


def _state(positions: FloatArray, headings: FloatArray, speeds: FloatArray, vector_shape: tuple[int, ...],
           scalar_shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The state as aligned, writeable, C-contiguous float arrays of the batch's shapes
    (broadcast), each copied only if it must be: the compiled planner's one type for them
    (see :class:`_Kept`). One function for the three, the checks written out: a small
    fleet's step costs a few microseconds, and a Python call a measurable part of one."""
    if not (type(positions) is np.ndarray and positions.dtype is _FLOAT
            and positions.shape == vector_shape and positions.flags.carray):
        positions = _contiguous(positions, vector_shape)
    if not (type(headings) is np.ndarray and headings.dtype is _FLOAT
            and headings.shape == scalar_shape and headings.flags.carray):
        headings = _contiguous(headings, scalar_shape)
    if not (type(speeds) is np.ndarray and speeds.dtype is _FLOAT
            and speeds.shape == scalar_shape and speeds.flags.carray):
        speeds = _contiguous(speeds, scalar_shape)
    return positions, headings, speeds


def _contiguous(values: FloatArray, shape: tuple[int, ...]) -> np.ndarray:
    """``values`` as an aligned, writeable, C-contiguous float array of ``shape`` (a copy)."""
    return np.array(np.broadcast_to(np.asarray(values, dtype=float), shape), dtype=float, order="C")


#: The planner's float dtype, compared by identity in :func:`_state` (cheaper than ``==``).
_FLOAT = np.dtype(np.float64)
