"""The engine's Python face: a batch of fleets packed into arrays, planned in one call.

:class:`Batch` is what does not change during a mission leg, for B fleets of
N vessels that share one priority stack (the same behaviours in the same
order): each behaviour's ``Data`` (packed by the behaviour itself,
:meth:`musv.tasks.base.Task.pack`), the obstacles and the limits. :func:`plan`
runs the compiled planner (:mod:`musv.engine.plan`) on the fleets' states and returns the
plan and the memory for the next step.

:class:`musv.guidance.Guidance` is a batch of one; Monte-Carlo studies and the
benchmark pack thousands.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from musv.engine.groups import Diagnostics, Grid, Memory, Output, Safety, Stack, World
from musv.engine.plan import (
    keep_out_of_cache,
    plan_batch_serial,
    plan_share,
    prepare_share,
    prepare_small_share,
)
from musv.engine.threads import ThreadTeam, in_threads, thread_count
from musv.geometry import FloatArray
from musv.neighbours import FRAME_SIZE, table_size
from musv.nsb.fusion import PROJECTIONS
from musv.obstacles import Obstacle, pack_obstacles
from musv.safety import FilterParameters
from musv.safety.orca import PASSED
from musv.tasks.base import TASK_TYPES, Limits, Task

#: Batches of fewer vessels (fleets x vessels) than this are planned on one thread.
PARALLEL_ABOVE = 2048
#: Vessel-avoidance instances a vessel carries at once, by default (see :mod:`musv.engine.plan`).
MAX_NEIGHBOURS_DEFAULT = Limits().max_neighbours
#: Obstacle-avoidance instances a vessel carries at once, by default; also how
#: many candidate obstacles the grid lists per vessel before it checks them all.
MAX_OBSTACLES_DEFAULT = Limits().max_obstacles


@dataclass(frozen=True)
class Batch:
    """B fleets of N vessels under one priority stack, packed for the engine.

    Attributes:
        tasks: per fleet, its behaviours, highest priority first.
        stack: the packed stack (:class:`musv.engine.groups.Stack`): each
            behaviour's ``Data``, the levels' order, the fusion settings, ``v_max``.
        obstacles: per fleet, its M obstacles.
        limits: instances a vessel carries at once.
        labels: names of the dense levels (one per possible instance).
        slot_ranges: each level's memory slots ``(first, end)``.
    """

    tasks: tuple[tuple[Task, ...], ...]
    stack: Stack
    obstacles: tuple[tuple[Obstacle, ...], ...]
    limits: Limits
    labels: tuple[str, ...]
    slot_ranges: tuple[tuple[int, int], ...]

    @classmethod
    def pack(cls, tasks: Sequence[Sequence[Task]], v_max: FloatArray, *, projection: str = "successive",
             bounded: bool = True, hold_speed: float = 1e-3,
             max_neighbours: int = MAX_NEIGHBOURS_DEFAULT,
             max_obstacles: int = MAX_OBSTACLES_DEFAULT,
             obstacles: Sequence[Sequence[Obstacle]] | None = None,
             safety: FilterParameters | None = None) -> Batch:
        """Pack B fleets' task stacks.

        Args:
            tasks: per fleet, its behaviours highest first; every fleet has the
                same kinds in the same order, the same number of vessels and
                obstacles, and its polygons the same numbers of vertices.
            v_max: (B, N) [m/s], or (N,) shared.
            projection: one of :data:`musv.nsb.fusion.PROJECTIONS`.
            bounded: enforce the ANSB speed bound.
            hold_speed: [m/s] plans slower than this hold the last heading (eq. 7).
            max_neighbours: vessel-avoidance instances per vessel at once.
            max_obstacles: obstacle-avoidance instances per vessel at once.
            obstacles: per fleet, its obstacles; by default those of the
                fleet's behaviours that have any (collision avoidance).
            safety: the safety filter after the fusion (:mod:`musv.safety`;
                its ``neighbour_range`` is not used: the engine takes each
                pair's ``separation + tau (v_max_i + v_max_j)``); None: off.
        """
        tasks = tuple(tuple(t) for t in tasks)
        if not tasks or not tasks[0]:
            raise ValueError("a batch needs at least one fleet with at least one behaviour")
        kinds = tuple(t.kind for t in tasks[0])
        if any(tuple(t.kind for t in fleet) != kinds for fleet in tasks):
            raise ValueError(f"every fleet of a batch must have the stack {kinds}")
        if len(set(kinds)) != len(kinds):
            raise ValueError(f"a behaviour may appear once in a stack, got {kinds}")
        if projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
        if max_neighbours < 1 or max_obstacles < 1:
            raise ValueError(f"max_neighbours and max_obstacles must be at least 1, got "
                             f"{max_neighbours} and {max_obstacles}")
        limits = Limits(max_obstacles=max_obstacles, max_neighbours=max_neighbours)
        if any(not type(task).__module__.startswith("musv.") for task in tasks[0]):
            keep_out_of_cache()  # a behaviour from outside the package
        n_batch = len(tasks)
        vm = np.asarray(v_max, dtype=float)
        n = vm.shape[-1]
        # A copy of its own, writeable like the batch's other arrays, so that
        # every batch gives the planner one type for it.
        vm = np.array(np.broadcast_to(vm, (n_batch, n)), dtype=float)
        # The behaviours' Data in one canonical order (by kind), so that every
        # order of one set of behaviours is one compiled planner; each level
        # says which of them it is. Behaviours that give an empty Data (the
        # package's own) are always in the set, so that every stack of them
        # shares one compiled planner.
        empties = {kind: task.empty(n_batch, n, limits) for kind, task in TASK_TYPES.items()}
        canonical = sorted(set(kinds) | {kind for kind, data in empties.items() if data is not None})
        behaviours = tuple(TASK_TYPES[kind].pack([fleet[kinds.index(kind)] for fleet in tasks], n, limits)
                           if kind in kinds else empties[kind] for kind in canonical)
        first = tasks[0]
        widths = [t.n_instances for t in first]
        slots = [t.n_slots(limits) for t in first]
        dense = np.concatenate([[0], np.cumsum(widths)[:-1]]).astype(np.int64)
        slot = np.concatenate([[0], np.cumsum(slots)[:-1]]).astype(np.int64)
        if obstacles is None:
            obstacles = [next((tuple(t.obstacles) for t in fleet if hasattr(t, "obstacles")), ())
                         for fleet in tasks]
        obstacles = tuple(tuple(o) for o in obstacles)
        shapes = [tuple((o.shape, len(o.vertices)) for o in obs) for obs in obstacles]
        if any(s != shapes[0] for s in shapes):
            raise ValueError("every fleet of a batch must have obstacles of the same shapes")
        stack = Stack(behaviours=behaviours,
                      order=np.array([canonical.index(k) for k in kinds], dtype=np.int64),
                      dense=dense, slot=slot,
                      first_slot=np.array([slot[kinds.index(k)] if k in kinds else 0 for k in canonical],
                                          dtype=np.int64),
                      projection=PROJECTIONS.index(projection),
                      bounded=bool(bounded), hold_speed=float(hold_speed),
                      max_levels=max(1, sum(t.max_levels(limits) for t in first)),
                      max_neighbours=int(max_neighbours), v_max=vm,
                      obstacle_margin=max([0.0, *(float(t.obstacle_margin()) for f in tasks for t in f)]),
                      free_plan=any(t.reads_free_plan for f in tasks for t in f),
                      safety=_safety(safety, vm, len(obstacles[0])))
        return cls(tasks=tasks, stack=stack, obstacles=obstacles, limits=limits,
                   labels=tuple(label for task in first for label in task.labels()),
                   slot_ranges=tuple((int(s), int(s) + k) for s, k in zip(slot, slots, strict=True)))

    @property
    def n_batch(self) -> int:
        """B, the number of fleets."""
        return self.stack.v_max.shape[0]

    @property
    def n_vessels(self) -> int:
        """N, vessels per fleet."""
        return self.stack.v_max.shape[1]

    @property
    def n_obstacles(self) -> int:
        """M, obstacles per fleet."""
        return len(self.obstacles[0])

    @property
    def v_max(self) -> FloatArray:
        """(B, N) [m/s] each vessel's speed limit."""
        return self.stack.v_max

    @property
    def max_neighbours(self) -> int:
        """K, vessel-avoidance instances a vessel carries at once."""
        return self.limits.max_neighbours

    @property
    def max_obstacles(self) -> int:
        """Obstacle-avoidance instances a vessel carries at once."""
        return self.limits.max_obstacles

    @property
    def slots(self) -> int:
        """Memory slots per vessel, all behaviours together (at least 1)."""
        return max(1, self.slot_ranges[-1][1]) if self.slot_ranges else 1

    @property
    def max_levels(self) -> int:
        """The most levels one vessel's stack can hold (at least 1)."""
        return self.stack.max_levels

    @functools.cached_property
    def moving_obstacles(self) -> bool:
        """Whether any fleet's obstacle moves (then :meth:`obstacles_at` packs them anew)."""
        return any(o.moving for obs in self.obstacles for o in obs)

    @functools.cached_property
    def _still_obstacles(self) -> tuple[np.ndarray, ...]:
        return self._pack_obstacles(0.0)

    def obstacles_at(self, t: float | FloatArray) -> tuple[np.ndarray, ...]:
        """``(shapes, circles, velocities, poly, index)`` of every fleet at time ``t`` [s].

        Packed by :func:`musv.obstacles.pack_obstacles` and stacked over the
        batch: the world's obstacles (:class:`musv.engine.groups.World`).
        Fixed obstacles are packed once.
        """
        if not self.moving_obstacles:
            return self._still_obstacles
        return self._pack_obstacles(t)

    def _pack_obstacles(self, t: float | FloatArray) -> tuple[np.ndarray, ...]:
        times = np.broadcast_to(np.asarray(t, dtype=float), (self.n_batch,))
        packed = [pack_obstacles(obs, float(tb)) for obs, tb in zip(self.obstacles, times, strict=True)]
        shapes, index = packed[0][0], packed[0][4]
        return (shapes, np.stack([p[1] for p in packed]), np.stack([p[2] for p in packed]),
                np.stack([p[3] for p in packed]), index)

    @functools.cached_property
    def obstacle_kinds(self) -> tuple:
        """The kinds (dtype, dimensions, layout, writeability) of :meth:`obstacles_at`'s arrays."""
        return _kinds(self._pack_obstacles(0.0))

    def initial_memory(self, headings: FloatArray) -> Memory:
        """Nothing active yet; headings as the fleets' own (B, N)."""
        return Memory.initial(self, headings)


@dataclass(frozen=True)
class Plan:
    """One step's plan for B fleets of N vessels (L dense levels when diagnostics were asked).

    Attributes:
        velocity: (B, N, 2) [m/s] planned (fused, bounded) velocity.
        heading: (B, N) [rad] expected heading, eq. 7.
        speed: (B, N) [m/s] ``|velocity|``.
        unbounded_velocity: (B, N, 2) [m/s] before the speed bound.
        left_out: (B, N) avoidance instances left out for want of slots.
        task_velocity, contribution: (B, N, L, 2) [m/s] each level's own
            velocity and what it adds (None without diagnostics).
        active, scale: (B, N, L) which levels act and their bound factor.
        filter_status: (B, N) int8, the safety filter's status for each plan
            (:class:`musv.safety.Status`; PASSED with the filter off).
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
    filter_status: np.ndarray | None = None


class Workspace:
    """Arrays :func:`plan` may reuse from call to call, for one batch.

    Without one, every call allocates its outputs, its memory and its grid
    afresh, which for a large fleet costs more than the planning itself
    (fresh pages are zeroed by the kernel on first touch). With one, the plan
    returned is overwritten by the next call and the memory by the call after
    it (two memories alternate), so a caller keeps only what it copies. A
    large batch's workspace also keeps the worker threads that plan it
    (:class:`musv.engine.threads.ThreadTeam`), started on its first call.
    """

    def __init__(self, batch: Batch) -> None:
        """Allocate the grid, the outputs and the two memories for ``batch``'s shapes."""
        b, n = batch.n_batch, batch.n_vessels
        size = table_size(n)
        filtered = batch.stack.safety.enabled
        self.grid = Grid(start=np.zeros((b, size + 1), dtype=np.uint32),
                         order=np.zeros((b, n if size > 1 else 0), dtype=np.uint32),
                         frame=np.zeros((b, FRAME_SIZE)),
                         cand=np.zeros((b, n if size > 1 else 0, batch.max_obstacles), dtype=np.int32),
                         n_cand=np.zeros((b, n), dtype=np.int32),
                         velocity=np.zeros((b, n if filtered else 0, 2)),
                         circles=np.zeros((b, batch.n_obstacles if filtered else 0, 5)),
                         n_circles=np.zeros(b, dtype=np.int64))
        self.output = Output(velocity=np.zeros((b, n, 2)), heading=np.zeros((b, n)), speed=np.zeros((b, n)),
                             unbounded=np.zeros((b, n, 2)), left_out=np.zeros((b, n), dtype=np.int64),
                             formation=np.full((b, n, 2), np.nan),
                             filter_status=np.full((b, n), PASSED, dtype=np.int8))
        # Zero-level diagnostics: what the planner gets when none are asked for.
        self.no_diagnostics = Diagnostics(np.empty((b, n, 0, 2)), np.empty((b, n, 0, 2)),
                                          np.empty((b, n, 0), dtype=np.bool_), np.empty((b, n, 0)))
        self.memories = tuple(Memory.initial(batch, np.zeros((b, n))) for _ in range(2))
        self.shapes = ((b, n, 2), (b, n))
        # The compiled entry of each planner function once Numba's dispatcher has
        # typed a call (see entry()).
        self._entries: dict[Any, Any] = {}
        self._team: ThreadTeam | None = None

    def team(self, threads: int) -> ThreadTeam:
        """Worker threads for a large batch's calls, kept between them (:mod:`musv.engine.threads`)."""
        if self._team is None or self._team.size != threads:
            self._team = ThreadTeam(threads)
        return self._team

    def entry(self, function: Any, memory: Memory, *args: Any) -> Any:
        """``function`` (a compiled planner function), or its compiled entry for ``args``.

        The compiled entry, typed once by the dispatcher from ``args``, serves a
        call that reads one of this workspace's :attr:`memories`, without
        diagnostics; any other call gets ``function`` itself.

        A call through the dispatcher types every argument anew, and typing the
        named groups (a stack's tuple of behaviours above all) costs tens of
        microseconds, a large part of a small fleet's step. The arguments of a
        workspace's calls have one type from call to call: the state is made
        contiguous float64, the obstacles are packed by the batch, the memories
        are this workspace's.
        """
        mine = (self.memories[0].instance, self.memories[1].instance)
        if memory.instance is not mine[0] and memory.instance is not mine[1]:
            return function
        entry = self._entries.get(function)
        if entry is None:
            signature = tuple(function.typeof_pyval(a) for a in args)
            function.compile(signature)  # compiles, or loads from the cache, once
            entry = self._entries[function] = function.get_overload(signature)
        return entry

    def __getstate__(self) -> dict:
        """What a copy or a pickle keeps: all but the compiled entries (found again on use)."""
        state = dict(self.__dict__)
        state["_entries"], state["_team"] = {}, None
        return state

    def next_memory(self, memory: Memory) -> Memory:
        """The buffer to write the next memory to: the one ``memory`` is not."""
        first = self.memories[0]
        return self.memories[1] if memory.instance is first.instance else first

    def diagnostics(self, batch: Batch) -> Diagnostics:
        """Fresh arrays for one step's dense record (every level of every vessel)."""
        b, n = self.shapes[1]
        levels = len(batch.labels)
        return Diagnostics(np.empty((b, n, levels, 2)), np.empty((b, n, levels, 2)),
                           np.empty((b, n, levels), dtype=np.bool_), np.empty((b, n, levels)))


def _safety(parameters: FilterParameters | None, v_max: np.ndarray, n_obstacles: int) -> Safety:
    """The engine's :class:`~musv.engine.groups.Safety` for ``parameters`` (None: off), one type both ways."""
    reciprocal = np.ones(v_max.shape, dtype=np.bool_)
    if parameters is None:
        return Safety(enabled=False, separation=0.0, tau=1.0, tau_obstacle=1.0, tau_ship=1.0, colregs=False,
                      dt=1.0, obstacle_margin=0.0, max_neighbours=0, reach=0.0, n_lines=0,
                      reciprocal=reciprocal)
    p = parameters
    k = int(p.max_neighbours)
    return Safety(enabled=True, separation=float(p.separation), tau=float(p.tau),
                  tau_obstacle=float(p.tau_obstacle), tau_ship=float(p.tau_ship), colregs=bool(p.colregs),
                  dt=float(p.dt),
                  obstacle_margin=float(p.obstacle_margin),
                  max_neighbours=k, reach=float(p.separation + 2.0 * p.tau * float(v_max.max(initial=0.0))),
                  n_lines=int(n_obstacles) + k, reciprocal=reciprocal)


def world(batch: Batch, positions: FloatArray, headings: FloatArray, speeds: FloatArray,
          obstacles: tuple[np.ndarray, ...]) -> World:
    """The :class:`~musv.engine.groups.World` of ``batch``'s fleets (broadcast to its shapes)."""
    vector_shape, scalar_shape = (batch.n_batch, batch.n_vessels, 2), (batch.n_batch, batch.n_vessels)
    return World(_contiguous(positions, vector_shape), _contiguous(headings, scalar_shape),
                 _contiguous(speeds, scalar_shape), *obstacles)


def plan(batch: Batch, positions: FloatArray, headings: FloatArray, speeds: FloatArray,
         time: float | FloatArray, memory: Memory, *, diagnostics: bool = False,
         obstacles: tuple[np.ndarray, ...] | None = None,
         workspace: Workspace | None = None) -> tuple[Plan, Memory]:
    """Plan every vessel of every fleet for this instant.

    Args:
        batch: the fleets' stacks.
        positions: (B, N, 2) [m].
        headings: (B, N) [rad] (feeds the moving-vessel compensation).
        speeds: (B, N) [m/s] (feeds the moving-vessel compensation).
        time: [s], one for all or (B,) (moving obstacles).
        memory: from :meth:`Batch.initial_memory` or the previous step.
        diagnostics: also return every dense level's velocity, contribution,
            activity and bound factor (memory O(N L); for logs of small fleets).
        obstacles: the fleets' obstacles already packed for ``time``
            (:meth:`Batch.obstacles_at`), to skip packing them again.
        workspace: arrays to reuse (see :class:`Workspace`); None allocates.

    Returns:
        The plan and the memory for the next step.
    """
    ws = workspace or Workspace(batch)
    new = ws.next_memory(memory)
    diag = ws.diagnostics(batch) if diagnostics else ws.no_diagnostics
    w = world(batch, positions, headings, speeds, obstacles or batch.obstacles_at(time))
    out = ws.output
    threads = threads_for(batch.n_batch * batch.n_vessels)
    # The compiled entry takes one type for each argument: the caller's obstacles
    # must be of the kinds the batch packs (Numba's entry does not check them).
    fast = workspace is not None and not diagnostics and (obstacles is None
                                                          or _kinds(obstacles) == batch.obstacle_kinds)
    if threads == 1:
        args: tuple = (w, batch.stack, ws.grid, memory, new, out, diag)
        (ws.entry(plan_batch_serial, memory, *args) if fast else plan_batch_serial)(*args)
    else:
        # A workspace's calls keep their threads; a one-off call starts its own.
        run = ws.team(threads).run if workspace is not None else functools.partial(in_threads, threads)
        args = (0, threads, w, batch.stack, ws.grid, memory, new, out)
        prepare = prepare_share if ws.grid.start.shape[1] > 2 else prepare_small_share  # a grid or none
        run(ws.entry(prepare, memory, *args) if fast else prepare, *args[2:])
        args = (0, threads, 8 * threads, w, batch.stack, ws.grid, memory, new, out, diag)
        run(ws.entry(plan_share, memory, *args) if fast else plan_share, *args[2:])
    if diagnostics:
        return Plan(out.velocity, new.heading, out.speed, out.unbounded, out.left_out, diag.task,
                    diag.contrib, diag.active, diag.scale, out.filter_status), new
    return Plan(out.velocity, new.heading, out.speed, out.unbounded, out.left_out,
                filter_status=out.filter_status), new


def threads_for(n_vessels: int) -> int:
    """Threads to plan ``n_vessels`` (fleets x vessels) with.

    One for a small batch, else Numba's thread count (``NUMBA_NUM_THREADS``,
    every core by default).
    """
    return 1 if n_vessels <= PARALLEL_ABOVE else thread_count()


def _kinds(arrays: tuple[np.ndarray, ...]) -> tuple:
    """What Numba's type of each array depends on: dtype, dimensions, layout, writeability."""
    return tuple((a.dtype, a.ndim, a.flags.c_contiguous, a.flags.writeable) if type(a) is np.ndarray
                 else None for a in arrays)


def _contiguous(values: FloatArray, shape: tuple[int, ...]) -> np.ndarray:
    """``values`` as an aligned, writeable, C-contiguous float array of ``shape``.

    Copied only if it must be: the compiled planner's one type for it.
    """
    if (type(values) is np.ndarray and (values.dtype is _FLOAT or values.dtype == _FLOAT)
            and values.shape == shape and values.flags.carray):
        return values
    return np.array(np.broadcast_to(np.asarray(values, dtype=float), shape), dtype=float, order="C")


#: The planner's float dtype, compared by identity in :func:`_contiguous` (cheaper than ``==``).
_FLOAT = np.dtype(np.float64)
