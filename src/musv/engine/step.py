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
from musv.safety.orca import PASSED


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
    """

    def __new__(cls, world: World, stack: Any, grid: Any, diag: Any, memory_in: Memory,
                memory_out: Memory, out: Output, motion: Any, moving: bool, work: tuple) -> StepState:
        """Pack the groups (compiled code builds the structref)."""
        return structref.StructRefProxy.__new__(cls, world, stack, grid, diag, memory_in, memory_out, out,
                                                motion, moving, work)


structref.define_proxy(StepState, StepStateType, ["world", "stack", "grid", "diag", "memory_in", "memory_out",
                                                  "out", "motion", "moving", "work"])


@kernel
def plan_step(state, positions, headings, speeds, time, heading, instance, onset, free):
    """Plan one fleet at ``time`` from its state and last memory into ``state``'s buffers.

    Args:
        state: the :class:`StepState`.
        positions: (N, 2) [m].
        headings: (N,) [rad].
        speeds: (N,) [m/s].
        time: [s] (moving obstacles).
        heading: (N,) [rad], the last step's memory, as are
        instance: (N, K),
        onset: (N, K) and
        free: (N, 2) [m/s].

    Returns:
        How many vessels' positions are not finite (NaN or infinite), counted
        while copying them: one such vessel makes the formation's centre, and
        with it every vessel's plan, NaN, and the caller warns (counting here
        costs nothing measurable; a NumPy check in Python on every step would).
    """
    world, memory_in, memory_out = state.world, state.memory_in, state.memory_out
    not_finite = 0
    for i in range(positions.shape[0]):
        x, y = positions[i, 0], positions[i, 1]
        if not (np.isfinite(x) and np.isfinite(y)):
            not_finite += 1
        world.pos[0, i, 0], world.pos[0, i, 1] = x, y
        world.head[0, i], world.spd[0, i] = headings[i], speeds[i]
        memory_in.heading[0, i] = heading[i]
        memory_in.free[0, i, 0], memory_in.free[0, i, 1] = free[i, 0], free[i, 1]
        for s in range(instance.shape[1]):
            memory_in.instance[0, i, s], memory_in.onset[0, i, s] = instance[i, s], onset[i, s]
            # The slots no instance uses read -1 (and NaN onsets) in the new memory.
            memory_out.instance[0, i, s], memory_out.onset[0, i, s] = -1, np.nan
    if state.moving:
        for q in range(world.shapes.shape[0]):
            if world.shapes[q] == CIRCLE:
                world.circles[0, q, 0], world.circles[0, q, 1], world.obs_vel[0, q, 0], \
                    world.obs_vel[0, q, 1] = circle_at(state.motion, 0, q, time)
    stack, grid = state.stack, state.grid
    prepare_fleet(0, world, stack, grid, memory_in, memory_out, state.out)
    plan_range(np.int64(0), positions.shape[0], world, stack, grid, memory_in, memory_out, state.out,
               state.diag, state.work)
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
    dispatcher would type every argument again on every call). The state and
    memory arrays may have any strides; the caller passes float64 arrays (int64
    instances) of the fleet's shapes, which compiled code reads unchecked. The
    plan is written into the state's buffers and copied out (cheaper than
    compiled code returning fresh arrays to Python), so one planner serves one
    caller at a time.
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
        memory_in, memory_out = ws.memories
        self._workspace = ws
        self._world, self._motion = world, pack_motion(list(batch.obstacles))
        #: Circles placed by :meth:`place_circle`: index -> (start x, y, vx, vy, radius, safe distance).
        self._placed: dict[int, tuple[float, ...]] = {}
        self._state = self._step_state(batch.moving_obstacles)
        out = ws.output
        # The (N, ...) views of the buffers, copied out after each call.
        self._outputs = (out.velocity[0], memory_out.heading[0], out.speed[0], out.unbounded[0],
                         out.left_out[0], memory_out.instance[0], memory_out.onset[0], memory_out.free[0],
                         out.filter_status[0])
        self._entry: Any = None
        # What a call need not copy: with the filter off every status reads PASSED (one
        # read-only array serves every call), and without a set-based avoidance the free
        # plan is never written (the memory's own passes on). Two copies of the nine.
        self._filtering, self._free_plan = bool(batch.stack.safety.enabled), bool(batch.stack.free_plan)
        passed = np.full(n, PASSED, dtype=out.filter_status.dtype)
        passed.flags.writeable = False
        self._passed = passed

    def __call__(self, positions: FloatArray, headings: FloatArray, speeds: FloatArray, time: float,
                 heading: FloatArray, instance: np.ndarray, onset: FloatArray,
                 free: FloatArray) -> tuple[np.ndarray, ...]:
        """Plan the fleet for this instant; every array returned is fresh.

        Args:
            positions: (N, 2) [m], float64 as the rest but ``instance``.
            headings: (N,) [rad].
            speeds: (N,) [m/s].
            time: [s] (moving obstacles).
            heading: (N,) [rad], the memory from the previous step, as are
            instance: (N, K) int64,
            onset: (N, K) and
            free: (N, 2).

        Returns:
            ``(velocity, heading, speed, unbounded, left_out, instance, onset, free,
            filter_status)``: the plan's (:class:`~musv.engine.groups.Output`) and
            then the new memory's arrays, the heading shared by both, and the
            safety filter's status of each vessel. The new memory's slots
            that no instance uses read -1 (and NaN onsets).

        Warns:
            MusvWarning: if a vessel's position is not finite (the warning
            names it); the plan is then NaN for every vessel.
        """
        entry = self._entry
        if entry is None:
            entry = self._entry = self._compile()
        if entry(self._state, positions, headings, speeds, time, heading, instance, onset, free):
            warn_not_finite(positions)
        velocity, new_heading, speed, unbounded, left_out, new_instance, new_onset, new_free, status = \
            self._outputs
        return (velocity.copy(), new_heading.copy(), speed.copy(), unbounded.copy(), left_out.copy(),
                new_instance.copy(), new_onset.copy(), new_free.copy() if self._free_plan else free,
                status.copy() if self._filtering else self._passed)

    def with_levels(self, positions: FloatArray, headings: FloatArray, speeds: FloatArray, time: float,
                    heading: FloatArray, instance: np.ndarray, onset: FloatArray,
                    free: FloatArray) -> tuple[tuple, Diagnostics]:
        """:meth:`__call__`'s arrays and the dense record of every level (for logs and plots).

        Through Numba's dispatcher, with fresh arrays from compiled code: this
        path is for diagnostics, not for speed.
        """
        if not np.isfinite(positions).all():  # this path's cost is not the hot path's
            warn_not_finite(positions)
        batch, grid = self.batch, self._workspace.grid  # rebuilt by every step
        w = world(batch, positions[None], headings[None], speeds[None], self._obstacles_at(time))
        memory = Memory(*(np.ascontiguousarray(a[None]) for a in (heading, instance, onset, free)))
        diag = self._workspace.diagnostics(batch)
        velocity, _, speed, unbounded, left_out, new_heading, new_instance, new_onset, new_free, status = \
            plan_fleet(w, batch.stack, grid, memory, diag)
        return ((velocity[0], new_heading[0], speed[0], unbounded[0], left_out[0], new_instance[0],
                 new_onset[0], new_free[0], status[0]), Diagnostics(*(a[0] for a in diag)))

    def _step_state(self, moving: bool) -> StepState:
        ws, batch = self._workspace, self.batch
        memory_in, memory_out = ws.memories
        return StepState(self._world, batch.stack, ws.grid, ws.no_diagnostics, memory_in, memory_out,
                         ws.output, self._motion, moving,
                         scratch(batch.stack.max_levels, batch.stack.max_neighbours,
                                 batch.stack.safety.n_lines, batch.stack.safety.max_neighbours))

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
        table = types.Array(types.float64, 2, "A")
        signature = (plan_step.typeof_pyval(self._state), table, _VECTOR, _VECTOR, types.float64, _VECTOR,
                     types.Array(types.int64, 2, "A"), table, table)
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
