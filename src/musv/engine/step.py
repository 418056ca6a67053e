"""One fleet's step from Python, a few microseconds each: the path of :class:`musv.guidance.Guidance`.

A small fleet's plan costs a few microseconds of compiled work, so the Python
around the compiled call counts, and so does the call itself: Numba unboxes
every array it is given on every call (some 70 ns each) and the engine's
named groups hold about forty. :class:`FleetPlanner` therefore packs all that
does not change from step to step (the stack, the grid, the obstacles, the
buffers of the plan and of the memory) once into a Numba structref,
:class:`StepState`, which a call unboxes as one pointer; the compiled
:func:`plan_step` copies the fleet's state and memory into it, moves the
obstacles to the instant, and plans the fleet with the engine's own
:func:`~musv.engine.plan.plan_range`, as the closed loop does.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numba import types
from numba.experimental import structref

from musv.compiled import kernel
from musv.engine.batch import Batch, Workspace, world
from musv.engine.groups import Diagnostics, Memory, Output, World
from musv.engine.plan import STACK_TYPED, plan_fleet, plan_range, prepare_fleet, scratch
from musv.exceptions import MusvWarning
from musv.geometry import FloatArray
from musv.obstacles import CIRCLE, circle_at, pack_motion


@structref.register
class StepStateType(types.StructRef):
    """Numba's type of :class:`StepState` (one per type of its fields: of its stack above all)."""

    def preprocess_fields(self, fields: Any) -> tuple:
        """Fields typed as values, not literals (one compiled step for every batch of one stack)."""
        return tuple((name, types.unliteral(kind)) for name, kind in fields)


class StepState(structref.StructRefProxy):
    """What one fleet's step reads and writes apart from the fleet's state and memory.

    Attributes (as compiled code reads them):
        world: the fleet's :class:`~musv.engine.groups.World` (a batch of one),
            whose state :func:`plan_step` overwrites and whose circles it moves.
        stack, grid, diag: the engine's groups (no diagnostics: zero levels).
        memory_in, memory_out: the memory of the last step (copied in) and of this one.
        out: the plan.
        motion: how the obstacles move (:class:`musv.obstacles.Motion`).
        moving: whether any of them does.
        work: the planner's scratch (:func:`musv.engine.plan.scratch`).
        plan: (8 N,) the plan, packed (the ``PLAN_*`` offsets).
        kept: (N, 3 + 2K) the new memory, packed (the ``MEMORY_*`` columns).
    """

    def __new__(cls, world: World, stack: Any, grid: Any, diag: Any, memory_in: Memory,
                memory_out: Memory, out: Output, motion: Any, moving: bool, work: tuple,
                plan: FloatArray, kept: FloatArray) -> StepState:
        """Pack the groups (compiled code builds the structref)."""
        return structref.StructRefProxy.__new__(cls, world, stack, grid, diag, memory_in, memory_out, out,
                                                motion, moving, work, plan, kept)


structref.define_proxy(StepState, StepStateType, ["world", "stack", "grid", "diag", "memory_in", "memory_out",
                                                  "out", "motion", "moving", "work", "plan", "kept"])


#: Where each field of a plan lies in :attr:`StepState`'s ``plan`` buffer of ``8 N``
#: floats, in units of N: velocity (N, 2), heading (N,), speed (N,), the unbounded
#: velocity (N, 2), the instances left out (N,) and the safety filter's status (N,),
#: one after another (:func:`plan_field` reads them).
PLAN_VELOCITY, PLAN_HEADING, PLAN_SPEED, PLAN_UNBOUNDED, PLAN_LEFT_OUT, PLAN_STATUS, PLAN_WIDTH = \
    0, 2, 3, 4, 6, 7, 8
#: The columns of a packed memory, one row per vessel: the last heading, the free
#: plan (x, y), then the K instance slots (as floats: small integers, exact) and
#: their K onsets (:func:`pack_memory`, :func:`memory_fields`).
MEMORY_HEADING, MEMORY_FREE, MEMORY_SLOTS = 0, 1, 3


@kernel
def plan_step(state, positions, headings, speeds, time, memory):
    """Plan one fleet at ``time`` from its state and last memory into ``state``'s buffers.

    Args:
        state: the :class:`StepState`; the plan and the new memory are left in
            its ``plan`` and ``kept`` buffers.
        positions: (N, 2) [m].
        headings: (N,) [rad].
        speeds: (N,) [m/s].
        time: [s] (moving obstacles).
        memory: (N, 3 + 2K) the last step's memory, packed (the ``MEMORY_*`` columns).

    Returns:
        How many vessels' positions are not finite (NaN or infinite), counted
        while copying them: one such vessel makes the formation's centre, and
        with it every vessel's plan, NaN, and the caller warns (counting here
        costs nothing measurable; a NumPy check in Python on every step would).
    """
    world, memory_in, memory_out = state.world, state.memory_in, state.memory_out
    n, slots = positions.shape[0], memory_in.instance.shape[2]
    onsets = MEMORY_SLOTS + slots
    not_finite = 0
    for i in range(n):
        x, y = positions[i, 0], positions[i, 1]
        if not (np.isfinite(x) and np.isfinite(y)):
            not_finite += 1
        world.pos[0, i, 0], world.pos[0, i, 1] = x, y
        world.head[0, i], world.spd[0, i] = headings[i], speeds[i]
        memory_in.heading[0, i] = memory[i, MEMORY_HEADING]
        memory_in.free[0, i, 0], memory_in.free[0, i, 1] = memory[i, MEMORY_FREE], memory[i, MEMORY_FREE + 1]
        for s in range(slots):
            memory_in.instance[0, i, s] = np.int64(memory[i, MEMORY_SLOTS + s])
            memory_in.onset[0, i, s] = memory[i, onsets + s]
            # The slots no instance uses read -1 (and NaN onsets) in the new memory.
            memory_out.instance[0, i, s], memory_out.onset[0, i, s] = -1, np.nan
    if state.moving:
        for q in range(world.shapes.shape[0]):
            if world.shapes[q] == CIRCLE:
                world.circles[0, q, 0], world.circles[0, q, 1], world.obs_vel[0, q, 0], \
                    world.obs_vel[0, q, 1] = circle_at(state.motion, 0, q, time)
    stack, grid, out = state.stack, state.grid, state.out
    prepare_fleet(0, world, stack, grid, memory_in, memory_out, out)
    plan_range(np.int64(0), n, world, stack, grid, memory_in, memory_out, out, state.diag, state.work)
    # Packed for Python, which copies each buffer once (a copy of a small array
    # costs about as much as planning a vessel). Without a behaviour that reads
    # the free plan the engine leaves it unwritten, and the last one passes on.
    plan, kept = state.plan, state.kept
    free = memory_out.free if stack.free_plan else memory_in.free
    for i in range(n):
        plan[PLAN_VELOCITY * n + 2 * i], plan[PLAN_VELOCITY * n + 2 * i + 1] = \
            out.velocity[0, i, 0], out.velocity[0, i, 1]
        plan[PLAN_HEADING * n + i] = memory_out.heading[0, i]
        plan[PLAN_SPEED * n + i] = out.speed[0, i]
        plan[PLAN_UNBOUNDED * n + 2 * i], plan[PLAN_UNBOUNDED * n + 2 * i + 1] = \
            out.unbounded[0, i, 0], out.unbounded[0, i, 1]
        plan[PLAN_LEFT_OUT * n + i] = out.left_out[0, i]
        plan[PLAN_STATUS * n + i] = out.filter_status[0, i]
        kept[i, MEMORY_HEADING] = memory_out.heading[0, i]
        kept[i, MEMORY_FREE], kept[i, MEMORY_FREE + 1] = free[0, i, 0], free[0, i, 1]
        for s in range(slots):
            kept[i, MEMORY_SLOTS + s] = memory_out.instance[0, i, s]
            kept[i, onsets + s] = memory_out.onset[0, i, s]
    return not_finite


STACK_TYPED.append(plan_step)


def warn_not_finite(positions: FloatArray) -> None:
    """Warn, naming them, that some vessels' positions are not finite (the plan is NaN for all).

    Called only once the compiled step has counted such positions, so the
    NumPy work here costs nothing on a step with finite ones.
    """
    bad = np.flatnonzero(~np.isfinite(positions).all(axis=1))
    names = ", ".join(f"vessel {i} (USV{i + 1}) at {tuple(float(v) for v in positions[i])}" for i in bad)
    # stacklevel 4: the caller of Guidance.step (through FleetPlanner.__call__ or with_levels).
    warnings.warn(f"the position of {names} is not finite: the formation's centre, and with it every "
                  "vessel's planned velocity, is NaN this step", MusvWarning, stacklevel=4)


#: Numba's type of a float vector of any strides (the state and memory a call passes).
_VECTOR = types.Array(types.float64, 1, "A")


class FleetPlanner:
    """One fleet's step, its outputs the caller's to keep.

    The planner keeps the :class:`StepState` and, once typed, the compiled
    entry of :func:`plan_step`, which later calls take directly (Numba's
    dispatcher would type every argument again on every call). The state
    arrays may have any strides; the caller passes float64 arrays of the
    fleet's shapes, which compiled code reads unchecked, and the memory packed
    (:func:`pack_memory`). The plan and the new memory are written into the
    state's two packed buffers and each copied out once (a copy of a small
    array costs a quarter of a microsecond, and there were nine), so one
    planner serves one caller at a time.
    """

    def __init__(self, batch: Batch) -> None:
        """Take ``batch`` (one fleet: ``n_batch`` must be 1) and build its state."""
        if batch.n_batch != 1:
            raise ValueError(f"a FleetPlanner plans one fleet, the batch has {batch.n_batch}")
        self.batch = batch
        ws = Workspace(batch)
        shapes, circles, velocities, poly, index = (np.array(a) for a in batch.obstacles_at(0.0))
        n = batch.n_vessels
        world = World(np.zeros((1, n, 2)), np.zeros((1, n)), np.zeros((1, n)), shapes, circles, velocities,
                      poly, index)
        self._workspace = ws
        self._world, self._motion = world, pack_motion(list(batch.obstacles))
        #: Circles placed by :meth:`place_circle`: index -> (start x, y, vx, vy, radius, safe distance).
        self._placed: dict[int, tuple[float, ...]] = {}
        # The packed plan and memory the compiled step leaves, copied out after each call.
        self._plan = np.zeros(PLAN_WIDTH * n)
        self._kept = np.zeros((n, MEMORY_SLOTS + 2 * batch.slots))
        self._state = self._step_state(batch.moving_obstacles)
        self._entry: Any = None

    @property
    def memory_shape(self) -> tuple[int, int]:
        """The shape of this fleet's packed memory, ``(N, 3 + 2K)``."""
        n, width = self._kept.shape
        return n, width

    def __call__(self, positions: FloatArray, headings: FloatArray, speeds: FloatArray, time: float,
                 memory: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Plan the fleet for this instant; both arrays returned are fresh.

        Args:
            positions: (N, 2) [m], float64 as the rest.
            headings: (N,) [rad].
            speeds: (N,) [m/s].
            time: [s] (moving obstacles).
            memory: (N, 3 + 2K) the previous step's memory, packed
                (:func:`pack_memory`), C-contiguous.

        Returns:
            ``(plan, memory)``: the plan packed (8 N floats, :func:`plan_field`
            reads them) and the new memory packed (:func:`memory_fields`),
            whose slots that no instance uses read -1 (and NaN onsets).

        Warns:
            MusvWarning: if a vessel's position is not finite (the warning
                names it); the plan is then NaN for every vessel.
        """
        entry = self._entry
        if entry is None:
            entry = self._entry = self._compile()
        if entry(self._state, positions, headings, speeds, time, memory):
            warn_not_finite(positions)
        return self._plan.copy(), self._kept.copy()

    def with_levels(self, positions: FloatArray, headings: FloatArray, speeds: FloatArray, time: float,
                    heading: FloatArray, instance: np.ndarray, onset: FloatArray,
                    free: FloatArray) -> tuple[tuple, Diagnostics]:
        """The plan's and the new memory's arrays, and the dense record of every level (for logs and plots).

        The memory is given as its four arrays (``heading`` (N,), ``instance`` (N, K)
        int64, ``onset`` (N, K), ``free`` (N, 2)), not packed. Through Numba's
        dispatcher, with fresh arrays from compiled code: this path is for
        diagnostics, not for speed.

        Returns:
            ``((velocity, heading, speed, unbounded, left_out, instance, onset,
            free, filter_status), diagnostics)``, the heading shared by the plan
            and the memory.
        """
        if not np.isfinite(positions).all():  # this path's cost is not the hot path's
            warn_not_finite(positions)
        batch, grid = self.batch, self._workspace.grid  # rebuilt by every step
        w = world(batch, positions[None], headings[None], speeds[None], self._obstacles_at(time))
        last = Memory(*(np.ascontiguousarray(a[None]) for a in (heading, instance, onset, free)))
        diag = self._workspace.diagnostics(batch)
        velocity, _, speed, unbounded, left_out, new_heading, new_instance, new_onset, new_free, status = \
            plan_fleet(w, batch.stack, grid, last, diag)
        return ((velocity[0], new_heading[0], speed[0], unbounded[0], left_out[0], new_instance[0],
                 new_onset[0], new_free[0], status[0]), Diagnostics(*(a[0] for a in diag)))

    def _step_state(self, moving: bool) -> StepState:
        ws, batch = self._workspace, self.batch
        memory_in, memory_out = ws.memories
        return StepState(self._world, batch.stack, ws.grid, ws.no_diagnostics, memory_in, memory_out,
                         ws.output, self._motion, moving,
                         scratch(batch.stack.max_levels, batch.stack.max_neighbours,
                                 batch.stack.safety.n_lines, batch.stack.safety.max_neighbours),
                         self._plan, self._kept)

    def place_circle(self, q: int, centre: tuple[float, float], velocity: tuple[float, float],
                     radius: float, safe_distance: float, time: float) -> None:
        """Put circle ``q`` at ``centre`` at ``time``, moving on at ``velocity``, with a new size.

        For obstacles sensed as the session goes (a ship heard on AIS): the
        stack keeps its levels and the memory its instances, and from the next
        call on the circle is where its last report puts it. Its timed track,
        if it had one, is replaced by the constant velocity.

        Args:
            q: the obstacle's index (a circle's) in the batch.
            centre: ``(x, y)`` [m] at ``time``.
            velocity: ``(vx, vy)`` [m/s].
            radius: [m] the circle's radius.
            safe_distance: [m] its safe distance (radius and influence radius).
            time: [s] the instant of ``centre``, on the plans' clock.

        Raises:
            ValueError: if obstacle ``q`` is not a circle of the batch.
        """
        shapes = self._world.shapes
        if not 0 <= q < shapes.shape[0] or shapes[q] != CIRCLE:
            raise ValueError(f"obstacle {q} is not a circle of this guidance's {shapes.shape[0]} obstacles")
        motion = self._motion
        if motion.starts[q + 1] != motion.starts[q]:
            raise ValueError(f"obstacle {q} sails a timed track; only a constant-velocity circle is placed")
        vx, vy = float(velocity[0]), float(velocity[1])
        row = (float(centre[0]) - vx * time, float(centre[1]) - vy * time, vx, vy, float(radius),
               float(safe_distance))
        # Written into the arrays the compiled state holds (the same memory), so no new state.
        motion.start[0, q] = row[0:2]
        motion.velocity[0, q] = row[2:4]
        self._world.circles[0, q, 2:4] = row[4:6]
        if not self._placed and not self.batch.moving_obstacles:
            self._state = self._step_state(True)  # from now on the circles move each step
        self._placed[q] = row

    def _obstacles_at(self, time: float) -> tuple[np.ndarray, ...]:
        """The batch's obstacles at ``time``, with the circles :meth:`place_circle` placed."""
        packed = self.batch.obstacles_at(time)
        if not self._placed:
            return packed
        shapes, circles, velocities, poly, index = packed
        circles, velocities = circles.copy(), velocities.copy()
        for q, (x0, y0, vx, vy, radius, safe) in self._placed.items():
            circles[0, q] = (x0 + vx * time, y0 + vy * time, radius, safe)
            velocities[0, q] = (vx, vy)
        return shapes, circles, velocities, poly, index

    def _compile(self) -> Any:
        """The compiled entry of :func:`plan_step` for this state and arrays of any strides."""
        signature = (plan_step.typeof_pyval(self._state), types.Array(types.float64, 2, "A"), _VECTOR,
                     _VECTOR, types.float64, types.Array(types.float64, 2, "C"))
        plan_step.compile(signature)  # compiles, or loads from the cache, once
        return plan_step.get_overload(signature)

    def __getstate__(self) -> dict:
        """What a copy or a pickle keeps: the batch and the placed circles (the state is built again)."""
        return {"batch": self.batch, "placed": dict(self._placed)}

    def __setstate__(self, state: dict) -> None:
        """Build the state again from the batch, the placed circles placed again."""
        self.__init__(state["batch"])  # type: ignore[misc]
        for q, (x0, y0, vx, vy, radius, safe) in state.get("placed", {}).items():
            self.place_circle(q, (x0, y0), (vx, vy), radius, safe, 0.0)


def pack_memory(heading: FloatArray, free: FloatArray, instance: np.ndarray, onset: FloatArray) -> FloatArray:
    """A memory's four arrays as one ``(N, 3 + 2K)`` float array (the ``MEMORY_*`` columns).

    Raises:
        ValueError: if the shapes are not ``(N,)``, ``(N, 2)``, ``(N, K)`` and ``(N, K)``.
    """
    n = heading.shape[0] if heading.ndim == 1 else -1
    k = instance.shape[1] if instance.ndim == 2 else -1
    if n < 0 or k < 0 or free.shape != (n, 2) or instance.shape != (n, k) or onset.shape != (n, k):
        raise ValueError(f"a memory's arrays must be shaped (N,), (N, 2), (N, K) and (N, K) (heading, free, "
                         f"instance, onset), got {heading.shape}, {free.shape}, {instance.shape} and "
                         f"{onset.shape}")
    packed = np.empty((n, MEMORY_SLOTS + 2 * k))
    packed[:, MEMORY_HEADING] = heading
    packed[:, MEMORY_FREE:MEMORY_SLOTS] = free
    packed[:, MEMORY_SLOTS:MEMORY_SLOTS + k] = instance
    packed[:, MEMORY_SLOTS + k:] = onset
    return packed


def memory_fields(packed: FloatArray) -> dict[str, np.ndarray]:
    """A packed memory's arrays, each of its own: ``heading``, ``free``, ``instance`` (int64), ``onset``."""
    k = (packed.shape[1] - MEMORY_SLOTS) // 2
    return {"heading": packed[:, MEMORY_HEADING].copy(),
            "free": packed[:, MEMORY_FREE:MEMORY_SLOTS].copy(),
            "instance": packed[:, MEMORY_SLOTS:MEMORY_SLOTS + k].astype(np.int64),
            "onset": packed[:, MEMORY_SLOTS + k:].copy()}


def plan_field(packed: FloatArray, name: str) -> np.ndarray:
    """Field ``name`` of a packed plan (a view, or for the integer fields a converted copy).

    ``name`` is one of :data:`PLAN_FIELDS`: ``velocity`` (N, 2), ``heading``,
    ``speed``, ``unbounded_velocity`` (N, 2), ``left_out`` (int64) and
    ``filter_status`` (int8).
    """
    n = packed.shape[0] // PLAN_WIDTH
    offset, width, dtype = PLAN_FIELDS[name]
    values = packed[offset * n:(offset + width) * n]
    if width == 2:
        return values.reshape(n, 2)
    return values if dtype is None else values.astype(dtype)


#: A packed plan's fields: name -> (offset in units of N, columns, integer type or None).
PLAN_FIELDS: dict[str, tuple[int, int, Any]] = {
    "velocity": (PLAN_VELOCITY, 2, None), "heading": (PLAN_HEADING, 1, None), "speed": (PLAN_SPEED, 1, None),
    "unbounded_velocity": (PLAN_UNBOUNDED, 2, None), "left_out": (PLAN_LEFT_OUT, 1, np.int64),
    "filter_status": (PLAN_STATUS, 1, np.int8)}
